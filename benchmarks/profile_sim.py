"""Where a restructuring cycle spends its time, kernel by kernel: a sampling profile of the
numba kernels with Linux ``perf``.

``perf`` cannot name the machine code that numba compiles at run time. This script runs
the cycles in a child process under ``perf record``, with numba's on-disk cache pointed
at an empty folder (kernels loaded from the cache do not keep the names of the functions
inside them). Before it exits, the child writes ``/tmp/perf-PID.map``: the address and
size of every function in the compiled library of every kernel of `sim`, the symbol file
that ``perf report`` reads for code made at run time. The report's samples are then
summed per function (numba's mangled names read back as ``sim.engine.domains._run_tile``
and so on; a function inlined into its caller counts as the caller; sizes from the symbol
table of each library's object code). The percentages are
of the samples in `sim`'s kernels: compilation, which takes most of the run, is left out.
The stage times come from `sim.CycleInfo`.

Run: ``python benchmarks/profile_sim.py [--n 2200] [--cycles 40] [--threads 1] [--top 25]``
(needs ``perf`` and ``kernel.perf_event_paranoid <= 2``; the first minute or so is numba
compiling every kernel afresh).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

_DIGITS = re.compile(r"\d+")


def kernel_name(mangled: str) -> str:
    """The dotted qualified name in a numba (Itanium-style) mangled symbol:
    ``_ZN3sim6engine7domains9_run_tileB4v143B38...E...`` -> ``sim.engine.domains._run_tile``;
    a name that is not of that form is returned unchanged."""
    if not mangled.startswith("_ZN"):
        return mangled
    parts = []
    k = 3
    while k < len(mangled):
        m = _DIGITS.match(mangled, k)
        if m is None:
            break
        n = int(m.group())
        start = m.end()
        parts.append(mangled[start : start + n])
        k = start + n
    return ".".join(parts) if parts else mangled


def elf_function_sizes(obj: bytes) -> dict[str, int]:
    """``{name: size}`` of the functions in the symbol table of an ELF64 little-endian
    object (numba's compiled library); empty if it is not one. (llvmlite's
    ``ObjectFileRef`` gives the sections of an object but not its symbols, and the
    package has no ELF reader among its dependencies: the table is read here.)"""
    if obj[:4] != b"\x7fELF" or obj[4] != 2 or obj[5] != 1:
        return {}
    shoff = struct.unpack_from("<Q", obj, 0x28)[0]
    shentsize, shnum = struct.unpack_from("<HH", obj, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", obj, shoff + k * shentsize) for k in range(shnum)]
    sizes = {}
    for sh in sections:
        if sh[1] != 2:  # SHT_SYMTAB
            continue
        strtab = sections[sh[6]]
        for off in range(sh[4], sh[4] + sh[5], 24):
            st_name, st_info, _other, _shndx, _value, st_size = struct.unpack_from(
                "<IBBHQQ", obj, off
            )
            if st_info & 0xF == 2 and st_size > 0:  # STT_FUNC
                start = strtab[4] + st_name
                end = obj.index(b"\0", start)
                sizes[obj[start:end].decode()] = int(st_size)
    return sizes


def sim_functions(package: str = "sim") -> list[tuple[int, str, int]]:
    """``(address, mangled name, size)`` of every function compiled so far in the libraries of
    the numba kernels of ``package`` (compiled in this process: the libraries loaded from
    numba's cache give no addresses; size 0 where the object's symbol table does not
    give it)."""
    from numba.core.registry import CPUDispatcher

    out = set()
    seen = set()
    for name, mod in list(sys.modules.items()):
        if mod is None or not (name == package or name.startswith(package + ".")):
            continue
        for obj in list(vars(mod).values()):
            if not isinstance(obj, CPUDispatcher) or id(obj) in seen:
                continue
            seen.add(id(obj))
            for cres in obj.overloads.values():
                lib = cres.library
                try:
                    names = [f.name for f in lib.get_defined_functions()]
                except Exception:  # loaded from the cache: only its entry point is known
                    names = [cres.fndesc.llvm_func_name]
                try:
                    sizes = elf_function_sizes(lib._get_compiled_object())
                except Exception:
                    sizes = {}
                for fn in names:
                    try:
                        addr = lib.get_pointer_to_function(fn)
                    except Exception:
                        continue
                    if addr:
                        out.add((int(addr), fn, sizes.get(fn, 0)))
    return sorted(out)


def write_perf_map(path: Path, functions: list[tuple[int, str, int]]) -> int:
    """Write ``functions`` as a perf map (``START SIZE NAME`` in hex, one per line): the
    size from the symbol table, or, where it is unknown, up to where the next function
    begins (at most 64 KiB). Returns the count."""
    with open(path, "w") as f:
        for k, (addr, name, size) in enumerate(functions):
            if size <= 0:
                end = functions[k + 1][0] if k + 1 < len(functions) else addr + 4096
                size = min(end - addr, 1 << 16)
            f.write(f"{addr:x} {size:x} {name}\n")
    return len(functions)


def child(n: int, cycles: int, threads: int, note: Path) -> None:
    """The profiled cycles; writes this process's perf map and its path into ``note``."""
    import sim

    side = 10.0 * math.sqrt(n / 2200.0)
    p = sim.deposit(n, lx=side, ly=side, seed=0)
    p = sim.restructure(p, seed=[0, 0], threads=threads)  # compiles every kernel
    stages = defaultdict(float)
    t0 = time.perf_counter()
    for c in range(cycles):
        p, info = sim.restructure(p, seed=[0, c + 1], return_info=True, threads=threads)
        stages["dilation"] += info.t_dilation
        stages["MC compression"] += info.t_compression
        stages["drop and roll"] += info.t_drop
    wall = time.perf_counter() - t0
    perf_map = Path(f"/tmp/perf-{os.getpid()}.map")  # where perf report looks for it
    count = write_perf_map(perf_map, sim_functions())
    note.write_text(str(perf_map))
    print(f"N = {n}, {cycles} cycles, {threads} thread(s): {wall / cycles:.4f} s per cycle")
    for k, v in stages.items():
        print(f"  {k:15s} {v / cycles:.4f} s per cycle ({100 * v / wall:.0f} %)")
    print(f"  ({count} functions in the perf map)")


def report(data: Path, top: int) -> None:
    out = subprocess.run(
        ["perf", "report", "-i", str(data), "--no-children", "--sort", "symbol", "--stdio"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    per = defaultdict(float)
    for line in out.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+\[\.\]\s+(\S+)", line)
        if m and m.group(2).startswith("_ZN3sim"):
            per[kernel_name(m.group(2))] += float(m.group(1))
    total = sum(per.values())
    if total == 0:
        sys.exit("profile_sim: no samples in sim's kernels (was the perf map written?)")
    print(f"\nsamples in sim's kernels, by function ({total:.1f} % of all samples):")
    for name, v in sorted(per.items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {100 * v / total:5.1f} %  {name}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2200, help="mobile spheres (default 2200)")
    ap.add_argument("--cycles", type=int, default=40, help="cycles profiled (default 40)")
    ap.add_argument("--threads", type=int, default=1, help="MC threads (default 1)")
    ap.add_argument("--top", type=int, default=25, help="functions listed (default 25)")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)  # the note of the map
    a = ap.parse_args()
    for name in ("n", "cycles", "threads", "top"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(a, name)}")
    if a.child is not None:
        child(a.n, a.cycles, a.threads, a.child)
        return
    if shutil.which("perf") is None:
        sys.exit("profile_sim: needs Linux perf on the PATH (e.g. apt install linux-perf)")
    with tempfile.TemporaryDirectory() as d:
        data = Path(d) / "perf.data"
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(d) / "numba-cache"))
        note = Path(d) / "map-path"
        cmd = [sys.executable, __file__, "--child", str(note), "--n", str(a.n)]
        cmd += ["--cycles", str(a.cycles), "--threads", str(a.threads)]
        subprocess.run(["perf", "record", "-q", "-F", "999", "-o", str(data), "--", *cmd],
                       env=env, check=True)
        try:
            report(data, a.top)
        finally:
            if note.exists():  # the child's map only (other processes' maps are theirs)
                Path(note.read_text()).unlink(missing_ok=True)


if __name__ == "__main__":
    main()
