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
