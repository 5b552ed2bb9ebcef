"""Finding and running LAMMPS.

Two engines, tried in this order (`find_lammps`):

1. a ``lmp`` executable on the PATH whose ``lmp -h`` lists the GRANULAR package (for
   example Debian's ``lammps``; the PyPI wheel also installs one, a small launcher);
2. the PyPI ``lammps`` wheel's Python module. The wheel is built against MPICH and
   its ``liblammps.so`` needs ``libmpi.so.12``, which the PyPI ``mpich`` wheel ships in
   ``<prefix>/lib``; that library is loaded explicitly (``ctypes.CDLL`` with
   ``RTLD_GLOBAL``) before ``import lammps``, so no loader variable is needed.

Both run the deck in a child process with the run folder as working directory, so a
LAMMPS error or crash never takes the caller down; the log is ``log.lammps``.
Without either, `LammpsNotFoundError` says how to install LAMMPS.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import re
import shutil
import subprocess
import sys

__all__ = ["INSTALL_HINT", "LammpsEngine", "LammpsError", "LammpsNotFoundError", "find_lammps"]

INSTALL_HINT = (
    "LAMMPS with the GRANULAR package is needed: pip install 'bridgestat[dem]' (the PyPI "
    "wheels lammps and mpich), or a system lmp executable (Debian/Ubuntu: apt install lammps)"
)

# run by the Python engine in the child process: load MPICH, then LAMMPS
_CHILD = r"""
import ctypes, sys
from importlib import metadata
lib = [p for p in (metadata.files("mpich") or []) if p.name == "libmpi.so.12"]
if lib:
    ctypes.CDLL(str(lib[0].locate()), mode=ctypes.RTLD_GLOBAL)
import lammps
lmp = lammps.lammps(cmdargs=["-log", "log.lammps", "-screen", "none", "-nocite"])
try:
    lmp.file(sys.argv[1])
finally:
    lmp.close()
"""

_PROBE = r"""
import ctypes, sys
from importlib import metadata
lib = [p for p in (metadata.files("mpich") or []) if p.name == "libmpi.so.12"]
if lib:
    ctypes.CDLL(str(lib[0].locate()), mode=ctypes.RTLD_GLOBAL)
import lammps
lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
print(lmp.version(), int(lmp.has_package("GRANULAR")))
lmp.close()
"""


class LammpsNotFoundError(RuntimeError):
    """No LAMMPS with the GRANULAR package is installed (the message says how to get one)."""


class LammpsError(RuntimeError):
    """LAMMPS stopped with an error (the message quotes the log)."""


@dataclasses.dataclass(frozen=True)
class LammpsEngine:
    """A usable LAMMPS: `kind` ``"executable"`` (`path`) or ``"python"`` (the wheel)."""

    kind: str
    path: str
    version: str

    def command(self, deck: str) -> list[str]:
        if self.kind == "executable":
            return [self.path, "-in", deck, "-log", "log.lammps", "-screen", "none", "-nocite"]
        return [sys.executable, "-c", _CHILD, deck]

    def run(self, deck: str, *, cwd: str, timeout: float | None = None) -> str:
        """Run `deck` (a file name in `cwd`); returns the log text."""
        proc = subprocess.run(
            self.command(deck), cwd=cwd, capture_output=True, text=True, timeout=timeout
        )
        log_path = os.path.join(cwd, "log.lammps")
        log = open(log_path).read() if os.path.exists(log_path) else ""
        if proc.returncode != 0 or "ERROR" in log:
            err = [ln for ln in log.splitlines() if "ERROR" in ln]
            tail = "\n".join(err[-3:] or log.splitlines()[-10:] or proc.stderr.splitlines()[-10:])
            raise LammpsError(f"LAMMPS ({self.kind}) failed (rc {proc.returncode}):\n{tail}")
        return log


def _probe_executable(path: str) -> str | None:
    try:
        out = subprocess.run([path, "-h"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    if not re.search(r"\bGRANULAR\b", out):
        return None
    m = re.search(r"Parallel Simulator\s*-\s*(.+)", out) or re.search(r"LAMMPS \((.+?)\)", out)
    return m.group(1).strip() if m else "unknown"


def _probe_python() -> str | None:
    try:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120
        )
    except (OSError, subprocess.SubprocessError):
        return None
    parts = out.stdout.split()
    if out.returncode != 0 or len(parts) != 2 or parts[1] != "1":
        return None
    return parts[0]


@functools.lru_cache(maxsize=4)
def find_lammps(prefer: str = "auto") -> LammpsEngine:
    """The LAMMPS to use (module docstring). `prefer`: ``"auto"``, ``"executable"`` or
    ``"python"``. Raises `LammpsNotFoundError` when none is usable."""
    if prefer not in ("auto", "executable", "python"):
        raise ValueError(f"find_lammps: prefer must be auto/executable/python, got {prefer!r}")
    if prefer in ("auto", "executable"):
        for name in ("lmp", "lmp_serial"):
            path = shutil.which(name)
            if path and (ver := _probe_executable(path)):
                return LammpsEngine("executable", path, ver)
    if prefer in ("auto", "python"):
        ver = _probe_python()
        if ver:
            return LammpsEngine("python", sys.executable, ver)
    raise LammpsNotFoundError(INSTALL_HINT)
