"""Symbolic derivations (theory.symbolic): sympy proves derived - printed == 0, label by label."""

import pytest
import sympy as sp

from theory import moments as mo
from theory import symbolic as sym

REQUIRED = [
    "thcor",
    "thvar_link",
    "sigma_eq2",
    "Thvar",
    "thas",
    "zed",
    "fexp_norm",
    "fexp_mean",
    "survival",
    "alpha",
    "theta_mean_stationary",
]


def test_required_labels_are_derived():
    der = sym.derivations()
    for label in REQUIRED:
        assert label in der
        assert isinstance(der[label], sp.Basic)
    assert set(sym.DESCRIPTIONS) == set(der)


@pytest.mark.parametrize("label", list(sym.derivations()))
def test_derived_equals_printed(label):
    checks = {c.label: c for c in sym.check_derivations()}
    c = checks[label]
    assert c.matched is True, (label, c.how, c.derived, c.printed)


def test_checker_rejects_wrong_forms():
    """The comparison can fail: perturbed printed forms are rejected."""
    der, printed = sym.derivations(), sym.printed_forms()
    wrong_thvar = printed["Thvar"].subs(sym.sigma0_2, 2 * sym.sigma0_2)
    assert not sym._matches("Thvar", der["Thvar"], wrong_thvar)[0]
    # the 'white' normalisation matters: with <eta eta'> = delta one would get Delta^2/(2a)
    assert not sym._matches("sigma_eq2", der["sigma_eq2"], sym.delta1**2 / (2 * sym.a))[0]
    # thcor without the transient term
    assert not sym._matches(
        "thcor", der["thcor"], sym.sigma_eq2 * sp.exp(-sym.a * sp.Abs(sym.s - sym.s2))
    )[0]


def test_thcor_is_markov_regression():
    """For s > s', d/ds <theta(s) theta(s')> = -a <theta(s) theta(s')> (drift of `ou`)."""
    c = sym.derivations()["thcor"].subs(sym.s, sym.s2 + sym.tau)
    assert sp.simplify(sp.diff(c, sym.tau) + sym.a * c) == 0


def test_stationary_nonlinear_reduce_to_paper_at_b0():
    der = sym.derivations()
    assert sp.simplify(der["theta_var_stationary"].subs(mo.b, 0) - mo.delta1**2 / mo.a) == 0
    assert der["theta_m3_stationary"].subs(mo.b, 0) == 0
    # Theta_var_rate at b = 0 is the coefficient of 1/s in `thas`
    rate0 = der["Theta_var_rate"].subs(mo.b, 0)
    assert sp.simplify(rate0 - (der["thas_Delta"] * sym.s)) == 0


def test_derivation_time_is_recorded():
    # measured, not asserted against a wall-clock limit (reported in the README)
    assert sym.derivation_time() > 0


def test_disk_cache_round_trip(tmp_path):
    """A second process reads the derivations and checks from the disk cache, and they are
    identical (srepr) to those derived afresh; a damaged entry is ignored."""
    import json
    import os
    import subprocess
    import sys

    code = (
        "import json\n"
        "import sympy as sp\n"
        "from theory import symbolic as sym\n"
        "d = sym.derivations(); c = sym.check_derivations()\n"
        "print(json.dumps({'cached': sym.derivations_cached(),"
        " 'd': {k: sp.srepr(v) for k, v in d.items()},"
        " 'c': [[x.label, x.matched, x.how, sp.srepr(x.printed)] for x in c]}))\n"
    )
    env = dict(os.environ, BRIDGESTAT_CACHE_DIR=str(tmp_path))
    env.pop("BRIDGESTAT_NO_CACHE", None)

    def run():
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
        )
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    first, second = run(), run()
    assert first["cached"] is False and second["cached"] is True
    assert first["d"] == second["d"] and first["c"] == second["c"]
    assert first["d"] == {k: sp.srepr(v) for k, v in sym.derivations().items()}  # afresh here
    files = sorted(tmp_path.iterdir())
    assert [f.name.split("-")[0] for f in files] == ["checks", "derivations"]
    for f in files:
        f.write_text("{not json")
    assert run()["cached"] is False
