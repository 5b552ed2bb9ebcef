"""Bit-for-bit regression: fixed seeds give exactly the packings, run files, bridges tables,
results.json numbers and SDE ensembles recorded in `recorded.json` (made by
`python -m tests.regression.fingerprint tests/regression/recorded.json` before the package's
internal reorganisation). A deliberate change of the numbers (a new algorithm, a changed
random stream) re-records the file in a commit of its own that says why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.regression import fingerprint as fp

RECORDED = json.loads((Path(__file__).with_name("recorded.json")).read_text())


def _same(got, want, where):
    assert got == want, f"{where}: not bit-for-bit equal to the recorded fingerprint"


def test_restructure_and_bridges_bit_for_bit():
    got = fp.restructure_fingerprint()
    for k, v in RECORDED["restructure"].items():
        _same(got[k], v, f"restructure/{k}")


def test_commands_bit_for_bit(tmp_path):
    got = fp.cli_fingerprint(tmp_path)
    want = RECORDED["cli"]
    for k in ("simulate", "analyze_bridges", "analyze_summary", "reproduce_bridges"):
        _same(got[k], want[k], f"cli/{k}")
    for k, v in want["results"].items():
        _same(got["results"].get(k), v, f"results.json/{k}")


@pytest.mark.parametrize("key", ["fast_b0.0", "fast_b0.7"])
def test_sde_bit_for_bit(key):
    _same(fp.sde_fingerprint()[key], RECORDED["sde"][key], f"sde/{key}")
