"""Fingerprints of what the package computes for fixed seeds, through public entry points only.

`python -m tests.regression.fingerprint OUT.json` records them; `test_regression.py` recomputes
them and requires bit-for-bit equality with the committed record (float64 bytes hashed with
SHA-256, scalar results compared exactly). The entry points used (the `bridgestat` commands
and `sim.deposit` / `sim.restructure` / `sim.find_bridges` / `theory.simulate_paths`) are the
stable public surface, so the record survives internal reorganisation: any change of a bit in
a packing, a run file, a bridges table, results.json or an SDE ensemble is caught.

**Numeric environment.** Bit-for-bit holds for a given seed in a given numeric environment.
Two libraries choose their kernels by CPU at run time and differ in the last bits between
choices: numpy's SIMD transcendental functions (``arccos``, ``arctan2``, ``exp``... in the
bridges' angles, the SDE's fast path; AVX-512 against AVX2) and OpenBLAS's kernels (in the
fits of results.json). The record is made, and checked, with numpy held to its x86-64-v3
(AVX2) dispatch and OpenBLAS to its Haswell kernels (`PINNED_ENV`), the environment of every
machine without AVX-512; the numba kernels of the simulator give the same bits on AVX2 and
AVX-512 machines.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

#: The numeric environment of the record (module docstring): numpy's AVX-512 dispatch targets
#: (names of numpy 2.4 and of earlier versions; absent ones are ignored) switched off, and
#: OpenBLAS's Haswell (AVX2) kernels; both are read when the libraries load.
PINNED_ENV = {
    "NPY_DISABLE_CPU_FEATURES": (
        "X86_V4 AVX512_ICL AVX512_SPR AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL"
    ),
    "OPENBLAS_CORETYPE": "Haswell",
}


def _h(*arrays) -> str:
    m = hashlib.sha256()
    for a in arrays:
        a = np.asarray(a)
        if a.dtype == object:  # strings: hash the text, not the object pointers
            a = np.array([str(x) for x in a.ravel()], dtype="U")
        a = np.ascontiguousarray(a)
        m.update(str(a.dtype).encode())
        m.update(str(a.shape).encode())
        m.update(a.tobytes())
    return m.hexdigest()[:32]


def _packing(p) -> str:
    return _h(p.points, p.supports, p.is_base, p.stable)


def restructure_fingerprint() -> dict:
    import sim

    p = sim.deposit(300, lx=6.0, ly=6.0, seed=11)
    out = {"deposit": _packing(p)}
    for k, amp in enumerate((0.3, 0.1)):
        p = sim.restructure(p, sim.RestructureParams(amplitude=amp), seed=100 + k)
        out[f"cycle{k}"] = _packing(p)
    cat = sim.find_bridges(p)
    tab = cat.table
    out["bridges"] = _h(*[np.asarray(tab[c]) for c in sorted(tab.columns)])
    return out


def _run_file(path: Path) -> dict:
    import sim

    run = sim.load_run(path)
    return {
        "n": len(run),
        "cycles": [int(c) for c in run.cycles],
        "configs": [_packing(run[k]) for k in range(len(run))],
        "phi": _h(run.phi),
        "Z": _h(run.Z),
    }


def _csv(path: Path) -> str:
    import pandas as pd

    tab = pd.read_csv(path)
    return _h(*[tab[c].to_numpy() for c in sorted(tab.columns) if tab[c].dtype.kind in "fiub"])


def cli_fingerprint(work: Path) -> dict:
    from validation.cli import main

    out: dict = {}
    run = work / "run.h5"
    rc = main(["simulate", "--n", "200", "--amplitude", "0.3", "--configs", "3", "--seed", "5",
               "--every", "2", "--warmup", "4", "--out", str(run), "--no-progress"])
    assert rc == 0
    out["simulate"] = _run_file(run)
    rc = main(["analyze", str(run), "--out", str(work / "an")])
    assert rc == 0
    out["analyze_bridges"] = _csv(work / "an" / "bridges.csv")
    summ = json.loads((work / "an" / "summary.json").read_text())
    out["analyze_summary"] = {k: summ[k] for k in ("n_bridges", "fraction_in_bridges", "Z")
                              if k in summ}
    rc = main(["reproduce", "--preset", "smoke", "--out", str(work / "rep"), "--no-progress",
               "--no-figures"])
    assert rc == 0
    res = json.loads((work / "rep" / "results.json").read_text())
    out["results"] = {
        k: [v.get("value"), v.get("stderr")]
        for k, v in sorted(res.items())
        if isinstance(v, dict) and "value" in v
    }
    out["reproduce_bridges"] = _csv(work / "rep" / "bridges.csv")
    return out


def sde_fingerprint() -> dict:
    import theory

    out = {}
    for b in (0.0, 0.7):
        P = theory.ModelParams(a=0.55, b=b, c=1.0, delta1=0.2262, delta2=0.3, sigma0_2=0.05)
        r = theory.simulate_paths(P, [1.0, 4.0], 2000, seed=3, dt=0.05)
        out[f"fast_b{b}"] = _h(np.asarray(r.Theta))
    return out


def fingerprint() -> dict:
    with tempfile.TemporaryDirectory() as d:
        return {
            "restructure": restructure_fingerprint(),
            "cli": cli_fingerprint(Path(d)),
            "sde": sde_fingerprint(),
        }


if __name__ == "__main__":
    Path(sys.argv[1]).write_text(json.dumps(fingerprint(), indent=1, sort_keys=True) + "\n")
