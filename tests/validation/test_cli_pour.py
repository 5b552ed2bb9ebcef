"""`bridgestat pour`: errors without LAMMPS or with bad input, and a short pour read back
by `bridgestat analyze` (where LAMMPS is installed)."""

from __future__ import annotations

import json

import pytest

import sim.dem
from sim.dem import LammpsNotFoundError, find_lammps
from validation.cli import main

ARGS = ["--n", "300", "--lx", "6", "--ly", "6", "--friction", "0.5", "--seed", "1"]


def test_pour_without_lammps_says_how_to_install(tmp_path, monkeypatch, capsys):
    def missing(prefer="auto"):
        raise LammpsNotFoundError(sim.dem.runner.INSTALL_HINT)

    monkeypatch.setattr(sim.dem, "find_lammps", missing)
    rc = main(["pour", *ARGS, "--protocol", "rain", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'bridgestat[dem]'" in err and "apt install lammps" in err
    assert not (tmp_path / "p").exists()


def test_pour_bad_input_and_existing_output(tmp_path, capsys):
    rc = main(["pour", *ARGS[:1], "0", *ARGS[2:], "--protocol", "rain", "--out", str(tmp_path)])
    assert rc == 2 and "n must be an integer >= 1" in capsys.readouterr().err
    (tmp_path / "pour.json").write_text("{}")
    rc = main(["pour", *ARGS, "--protocol", "gentle", "--out", str(tmp_path)])
    assert rc == 2 and "already holds pour.json" in capsys.readouterr().err
    assert (tmp_path / "pour.json").read_text() == "{}"  # nothing overwritten
    with pytest.raises(SystemExit):
        main(["pour", *ARGS, "--protocol", "drizzle", "--out", str(tmp_path / "q")])


def _have_lammps() -> bool:
    try:
        find_lammps()
    except LammpsNotFoundError:
        return False
    return True


@pytest.mark.skipif(not _have_lammps(), reason="LAMMPS not installed ([dem] extra)")
def test_short_pour_is_read_by_analyze(tmp_path, capsys):
    out = tmp_path / "p"
    rc = main(["pour", *ARGS, "--protocol", "rain", "--max-time", "4", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0 and "not at rest after 4" in cap.err
    printed = json.loads(cap.out)
    info = json.loads((out / "pour.json").read_text())
    assert printed["steps"] == info["steps"] == 40000 and info["n_mobile"] == 300
    dump, contacts = str(out / "particles.dump"), str(out / "contacts.dump")
    # no other option: base spheres by type, forces from the fn column
    rc = main(["analyze", dump, "--contacts", contacts, "--out", str(tmp_path / "r")])
    assert rc == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["n_base"] == info["n_base"]
    assert summary["triplet_inference"]["n_mobile"] == 300
    assert summary["triplet_inference"]["n_contacts"] == info["n_contacts"]
    rc = main(
        ["analyze", dump, "--contacts", contacts, "--rule", "force", "--out", str(tmp_path / "f")]
    )
    assert rc == 0
    forced = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert forced["triplet_inference"]["rule"] == "force"
