"""benchmarks/profile_sim.py: numba's mangled names read back, and the perf map of the
functions compiled in this process."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import numba
import numpy as np

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "profile_sim.py"
_spec = importlib.util.spec_from_file_location("profile_sim", _PATH)
profile_sim = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(profile_sim)


def test_kernel_name_reads_numba_mangling():
    @numba.njit
    def twice(x):
        return 2 * x

    twice(np.arange(3))
    (cres,) = twice.overloads.values()
    name = profile_sim.kernel_name(cres.fndesc.llvm_func_name)
    assert name.endswith(".twice") and "test_profile_sim" in name
    assert profile_sim.kernel_name("memcpy") == "memcpy"


def test_perf_map_lists_the_kernels_compiled_here(tmp_path, monkeypatch):
    probe = types.ModuleType("probepkg.kernels")

    @numba.njit
    def thrice(x):
        return 3 * x

    thrice(1.5)
    probe.thrice = thrice
    monkeypatch.setitem(sys.modules, "probepkg.kernels", probe)
    funcs = profile_sim.sim_functions("probepkg")
    assert any(profile_sim.kernel_name(n).endswith(".thrice") for _, n, _ in funcs)
    sizes = [z for _, n, z in funcs if profile_sim.kernel_name(n).endswith(".thrice")]
    assert all(16 <= z < 1 << 16 for z in sizes)  # from the object's symbol table
    assert profile_sim.sim_functions("nosuchpkg") == []
    path = tmp_path / "perf.map"
    assert profile_sim.write_perf_map(path, funcs) == len(funcs)
    rows = [line.split(" ", 2) for line in path.read_text().splitlines()]
    addrs = [int(a, 16) for a, _, _ in rows]
    assert addrs == sorted(addrs) and all(0 < int(z, 16) <= 1 << 16 for _, z, _ in rows)
    assert {n for _, _, n in rows} == {n for _, n, _ in funcs}
