"""Output paths checked before any work: a named error instead of a late traceback.

Every command that writes checks each output first, with these functions, and only then
computes; the error is the simulator's `sim.io.OutputPathError`, so every command names a
bad output the same way. A file output (`check_output_file`, from `sim.io`) needs an
existing, writable parent folder and must not be a folder; a folder output of the main
job (`check_output_dir`) must not be a file, and its nearest existing ancestor must be a
writable folder (missing folders are created later, by the work, as ``mkdir -p``: the
default ``out/reproduce-PRESET`` works in a fresh checkout). Writability is probed by
creating and removing a temporary entry (permission bits say nothing for root, and
nothing for /proc or /sys), so a check leaves nothing behind.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from sim.io.outputs import OutputPathError as OutputPathError
from sim.io.outputs import check_output_file as check_output_file


def _probe(folder: Path, what: str, path: Path) -> None:
    try:
        d = tempfile.mkdtemp(prefix=".bridgestat-probe-", dir=folder)
        os.rmdir(d)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise OutputPathError(f"{what} {path}: cannot write in {folder} ({why})") from None


def check_output_dir(path: str | os.PathLike[str], *, what: str = "--out") -> Path:
    """Check that the folder ``path`` exists and is writable, or can be created (it is not a
    file, and its nearest existing ancestor is a writable folder); returns it as a
    `Path`. Creates nothing. Raises `OutputPathError`."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{what} {p}: is a file, not a folder")
    anc = p.absolute()
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise OutputPathError(f"{what} {p}: {anc} is a file, not a folder")
    _probe(anc, what, p)
    return p
