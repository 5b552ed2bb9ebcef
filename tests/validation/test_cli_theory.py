"""`bridgestat theory`: prints every derivation, writes .json/.tex, refuses the rest."""

import json

import pytest

from theory import symbolic as sym
from validation.cli import main


def test_prints_every_label_and_matches(capsys):
    rc = main(["theory"])
    out = capsys.readouterr().out
    assert rc == 0
    for label in sym.derivations():
        assert f"{label} " in out
    assert "MISMATCH" not in out
    n = len(sym.derivations())
    assert f"{n} derivations" in out and f"{n} matched" in out
    assert r"\frac{\Delta_{1}^{2}}{a}" in out  # sigma_eq^2 in LaTeX


def test_writes_json_and_refuses_overwrite(tmp_path, capsys):
    out = tmp_path / "theory.json"
    assert main(["theory", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    labels = [r["label"] for r in doc["derivations"]]
    assert labels == list(sym.derivations())
    assert doc["all_matched"] is True
    assert all(r["matched"] is True for r in doc["derivations"])
    before = out.read_text()
    assert main(["theory", "--out", str(out)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert out.read_text() == before
    assert main(["theory", "--out", str(out), "--force"]) == 0


def test_writes_tex(tmp_path):
    out = tmp_path / "theory.tex"
    assert main(["theory", "--out", str(out)]) == 0
    tex = out.read_text()
    assert tex.startswith(r"\documentclass")
    assert tex.count(r"\begin{align*}") == len(sym.derivations())
    assert r"\end{document}" in tex


@pytest.mark.parametrize("name", ["theory.txt", "theory", "theory.pdf"])
def test_refuses_other_extensions(tmp_path, capsys, name):
    out = tmp_path / name
    assert main(["theory", "--out", str(out)]) == 2
    assert "unsupported extension" in capsys.readouterr().err
    assert not out.exists()


def test_mismatch_gives_nonzero_exit(monkeypatch, capsys):
    good = sym.check_derivations()
    bad = [good[0].__class__(c.label, c.derived, c.printed, False, c.how) for c in good[:1]]
    monkeypatch.setattr(sym, "check_derivations", lambda: bad + good[1:])
    assert main(["theory"]) == 1
    assert "MISMATCH" in capsys.readouterr().out
