"""Bit-for-bit regression: fixed seeds give exactly the packings, run files, bridges tables,
results.json numbers and SDE ensembles recorded in `recorded.json` (made by
`python -m tests.regression.fingerprint tests/regression/recorded.json` before the package's
internal reorganisation). A deliberate change of the numbers (a new algorithm, a changed
random stream) re-records the file in a commit of its own that says why."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from tests.regression import fingerprint as fp

RECORDED = json.loads((Path(__file__).with_name("recorded.json")).read_text())
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def got(tmp_path_factory) -> dict:
    """The fingerprints, computed in a fresh process in the numeric environment of the
    record (`fingerprint.PINNED_ENV`: numpy and OpenBLAS read it when they load)."""
    out = tmp_path_factory.mktemp("fingerprint") / "got.json"
    env = dict(os.environ)
    if platform.machine().lower() in ("x86_64", "amd64"):
        env.update(fp.PINNED_ENV)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    subprocess.run(
        [sys.executable, "-m", "tests.regression.fingerprint", str(out)],
        cwd=ROOT,
        env=env,
        check=True,
    )
    return json.loads(out.read_text())


def _same(got, want, where):
    assert got == want, f"{where}: not bit-for-bit equal to the recorded fingerprint"


def test_restructure_and_bridges_bit_for_bit(got):
    for k, v in RECORDED["restructure"].items():
        _same(got["restructure"][k], v, f"restructure/{k}")


def test_commands_bit_for_bit(got):
    want = RECORDED["cli"]
    for k in ("simulate", "analyze_bridges", "analyze_summary", "reproduce_bridges"):
        _same(got["cli"][k], want[k], f"cli/{k}")
    for k, v in want["results"].items():
        _same(got["cli"]["results"].get(k), v, f"results.json/{k}")


@pytest.mark.parametrize("key", ["fast_b0.0", "fast_b0.7"])
def test_sde_bit_for_bit(got, key):
    _same(got["sde"][key], RECORDED["sde"][key], f"sde/{key}")


def test_packings_bit_for_bit_in_any_numeric_environment():
    """The simulator's packings (numba kernels) need no pinning: the same bits in this
    process, whatever numpy and OpenBLAS dispatch to."""
    got = fp.restructure_fingerprint()
    for k in ("deposit", "cycle0", "cycle1"):
        _same(got[k], RECORDED["restructure"][k], f"restructure/{k} (unpinned)")
