"""`ModelParams` is what the theory accepts, with one validator (`check_parameter`).

Deterministic checks: the params= form and the keyword form give identical results (bit
for bit: the same arithmetic), a mix of both or a missing keyword is a TypeError, and a bad
value gets the same message whichever entry point sees it first.
"""

from __future__ import annotations

import numpy as np
import pytest

import theory
from theory import ModelParams
from theory.params import check_parameter

P = ModelParams(a=0.55, b=0.7, c=1.3, delta1=0.3, delta2=0.5, sigma0_2=0.02, phi0_var=0.1)
S = np.array([0.0, 1e-9, 0.3, 2.0, 40.0])
OU = dict(a=P.a, sigma_eq2=P.sigma_eq2, sigma0_2=P.sigma0_2)


@pytest.mark.parametrize(
    "fn",
    [
        theory.mean_angle_variance,
        theory.link_angle_variance,
        theory.vertical_extension_variance,
    ],
)
def test_closed_forms_params_equals_keywords(fn):
    assert np.array_equal(fn(S, P), fn(S, **OU))
    assert np.array_equal(fn(S, params=P), fn(S, **OU))


def test_two_parameter_forms_and_correlation():
    kw = dict(a=P.a, sigma_eq2=P.sigma_eq2)
    for fn in (theory.mean_angle_variance_stationary, theory.mean_angle_variance_asymptote):
        assert np.array_equal(fn(S[1:], P), fn(S[1:], **kw))
    assert np.array_equal(
        theory.link_angle_correlation(S, S[::-1], P),
        theory.link_angle_correlation(S, S[::-1], **OU),
    )


def test_nonlinear_moments_params_equals_keywords():
    m1 = theory.nonlinear_moments(S, P)
    m2 = theory.nonlinear_moments(S, **P.moment_kwargs())
    for f in ("theta_mean", "theta_var", "theta_m3", "Theta_mean", "Theta_var", "Theta_m3"):
        assert np.array_equal(getattr(m1, f), getattr(m2, f)), f
    st = theory.nonlinear_stationary(P)
    kw = {k: getattr(P, k) for k in ("a", "b", "c", "delta1", "delta2")}
    assert st == theory.nonlinear_stationary(**kw)


def test_mixing_or_missing_is_a_type_error():
    with pytest.raises(TypeError, match="not both"):
        theory.mean_angle_variance(S, P, a=0.5)
    with pytest.raises(TypeError, match="missing sigma0_2"):
        theory.mean_angle_variance(S, a=0.5, sigma_eq2=0.1)
    with pytest.raises(TypeError, match="not both"):
        theory.nonlinear_moments(S, P, b=1.0)
    with pytest.raises(TypeError, match="missing"):
        theory.nonlinear_moments(S, a=0.5)
    with pytest.raises(TypeError, match="ModelParams"):
        theory.nonlinear_moments(S, {"a": 0.5})


@pytest.mark.parametrize(
    ("name", "value"),
    [("a", 0.0), ("c", -1.0), ("delta1", -0.1), ("sigma0_2", np.nan), ("b", np.inf)],
)
def test_one_validator_one_message(name, value):
    with pytest.raises(ValueError) as ref:
        check_parameter(name, value)
    msg = str(ref.value)
    assert msg.startswith(name)
    kw = dict(a=0.55, b=0.7, c=1.3, delta1=0.3, delta2=0.5, sigma0_2=0.02)
    kw[name] = value
    with pytest.raises(ValueError) as e1:
        ModelParams(**kw)
    with pytest.raises(ValueError) as e2:
        theory.nonlinear_moments(1.0, **kw)
    assert str(e1.value) == str(e2.value) == msg
    if name in ("a", "sigma0_2"):
        ou = dict(a=0.55, sigma_eq2=0.1, sigma0_2=0.02)
        ou[name] = value
        with pytest.raises(ValueError) as e3:
            theory.mean_angle_variance(1.0, **ou)
        assert str(e3.value) == msg


def test_numpy_scalars_and_arrays():
    q = ModelParams(a=np.float32(0.5), b=np.int64(1), c=1, delta1=0.1, delta2=0.2, sigma0_2=0)
    assert isinstance(q.a, float) and q.a == 0.5 and q.b == 1.0
    with pytest.raises(ValueError, match="^a must be a real number"):
        ModelParams(a=np.array([0.5, 0.6]), b=0, c=1, delta1=0.1, delta2=0.2, sigma0_2=0)
    # the closed forms take arrays of parameters (every element checked)
    out = theory.mean_angle_variance(1.0, a=np.array([0.5, 1.0]), sigma_eq2=0.1, sigma0_2=0.0)
    assert out.shape == (2,)
    with pytest.raises(ValueError, match="^a must be > 0"):
        theory.mean_angle_variance(1.0, a=np.array([0.5, -1.0]), sigma_eq2=0.1, sigma0_2=0.0)
