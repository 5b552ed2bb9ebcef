"""The closed moment hierarchy of the nonlinear model (`cou1`, `cou2`), derived with sympy.

With white noises normalised as in `white` and dI = theta ds, the generator

    L = (-a theta - b phi^2) d_theta - c phi d_phi + theta d_I
        + Delta_1^2 d_theta^2 + Delta_2^2 d_phi^2

maps a monomial theta^i phi^j I^k of weight 2i + j + 2k to monomials of the same or lower
weight, so the moment equations dm/ds = A m close order by order (see `theory.moments`,
which evaluates their exact solution numerically).  This module holds the symbolic part
(sympy is imported here only, so that `import theory` stays light).
"""

from __future__ import annotations

from functools import cache

import sympy as sp

__all__ = [
    "TARGETS",
    "generator",
    "moment_equations",
    "numeric_system",
    "stationary_fn",
    "stationary_moments_symbolic",
    "weight",
]

# symbols of the model (all positive except the coupling b, which may have either sign)
a, c, delta1, delta2 = sp.symbols("a c Delta_1 Delta_2", positive=True)
b = sp.Symbol("b", real=True)
mu = sp.Symbol("mu", real=True)  # shift of theta (numerically: the stationary mean)
theta, phi, I = sp.symbols("theta phi I", real=True)

#: the moments the public functions return: theta', theta'^2, theta'^3, I', I'^2, I'^3
TARGETS: tuple[tuple[int, int, int], ...] = (
    (1, 0, 0),
    (2, 0, 0),
    (3, 0, 0),
    (0, 0, 1),
    (0, 0, 2),
    (0, 0, 3),
)


def weight(m: tuple[int, int, int]) -> int:
    """Weight of theta^i phi^j I^k: 2i + j + 2k."""
    i, j, k = m
    return 2 * i + j + 2 * k


def generator(f: sp.Expr, *, shift: sp.Expr = mu) -> sp.Expr:
    """Ito generator of (theta', phi, I') applied to f(theta', phi, I').

    theta' = theta - shift, I' = I - shift s, so the drift of theta' is
    -a (theta' + shift) - b phi^2 and that of I' is theta'.  Diffusion coefficients are
    Delta_1^2 and Delta_2^2 (noise normalisation `white`: <eta eta'> = 2 delta).
    """
    drift_theta = -a * (theta + shift) - b * phi**2
    return sp.expand(
        drift_theta * sp.diff(f, theta)
        - c * phi * sp.diff(f, phi)
        + theta * sp.diff(f, I)
        + delta1**2 * sp.diff(f, theta, 2)
        + delta2**2 * sp.diff(f, phi, 2)
    )


def _as_moments(expr: sp.Expr) -> dict[tuple[int, int, int], sp.Expr]:
    poly = sp.Poly(expr, theta, phi, I)
    return {tuple(int(e) for e in mon): coeff for mon, coeff in poly.terms()}


@cache
def moment_equations(
    targets: tuple[tuple[int, int, int], ...] = TARGETS,
) -> tuple[tuple[tuple[int, int, int], ...], sp.Matrix]:
    """The closed moment hierarchy d m/ds = A m (derived with sympy from the generator).

    Returns `(monomials, A)`: the exponents (i, j, k) of E[theta'^i phi^j I'^k] -- the
    closure of `targets` under the generator, ordered by (weight, i + 2k, i) so that A is
    lower triangular -- and the sympy matrix A in the symbols a, b, c, Delta_1, Delta_2, mu.
    """
    rhs: dict[tuple[int, int, int], dict[tuple[int, int, int], sp.Expr]] = {}
    todo = list(targets)
    while todo:
        m = todo.pop()
        if m in rhs:
            continue
        i, j, k = m
        rhs[m] = _as_moments(generator(theta**i * phi**j * I**k)) if m != (0, 0, 0) else {}
        todo.extend(n for n in rhs[m] if n not in rhs)
    rhs.setdefault((0, 0, 0), {})
    monomials = tuple(sorted(rhs, key=lambda m: (weight(m), m[0] + 2 * m[2], m[0], m[2])))
    index = {m: n for n, m in enumerate(monomials)}
    A = sp.zeros(len(monomials), len(monomials))
    for m, terms in rhs.items():
        for n, coeff in terms.items():
            A[index[m], index[n]] += coeff
    return monomials, A


@cache
def numeric_system():
    """(monomials, A(a, b, c, Delta_1, Delta_2, mu) as a numpy function), cached."""
    monomials, A = moment_equations()
    A_fn = sp.lambdify((a, b, c, delta1, delta2, mu), A, modules="numpy")
    return monomials, A_fn


@cache
def stationary_moments_symbolic() -> dict[str, sp.Expr]:
    """Stationary mean, variance and third central moment of theta (sympy closed forms).

    Solves the stationary equations A m = 0 of the (theta, phi) part of the hierarchy
    (unshifted variables, mu = 0) exactly with sympy (forward substitution), and adds the
    rate 2 D of Var Theta(s) ~ 2 D / s, D = int_0^oo Cov_st(theta(0), theta(t)) dt, from
    the stationary moments and the weight-2 block of the hierarchy (conditional means).
    """
    targets = ((1, 0, 0), (2, 0, 0), (3, 0, 0))
    monomials, A = moment_equations(targets)
    A = A.subs(mu, 0)
    # A is lower triangular in this ordering with diagonal -(a i + c j) != 0 except for
    # m_000 = 1 (no I moments in this closure): solve A m = 0 by forward substitution
    sol: dict[tuple[int, int, int], sp.Expr] = {}
    for r, mon in enumerate(monomials):
        if mon == (0, 0, 0):
            sol[mon] = sp.Integer(1)
            continue
        rest = sum((A[r, k] * sol[monomials[k]] for k in range(r)), sp.Integer(0))
        sol[mon] = sp.cancel(-rest / A[r, r])
    m1, m2, m3 = (sp.factor(sol[(n, 0, 0)]) for n in (1, 2, 3))
    var = sp.factor(sp.simplify(m2 - m1**2))
    m3c = sp.factor(sp.simplify(m3 - 3 * m1 * m2 + 2 * m1**3))
    # D = int_0^oo Cov_st(theta(0), theta(t)) dt from the same hierarchy: the centred
    # conditional means y = (phi^2 - <phi^2>, theta - <theta>) obey dy/dt = M y (the
    # weight-2 block of A), so int_0^oo E[y(t) | y(0)] dt = -M^{-1} y(0) and
    # D = (-M^{-1})[theta, :] . (Cov_st(theta, phi^2), Var_st theta).
    idx = {mm: r for r, mm in enumerate(monomials)}
    blk = [idx[(0, 2, 0)], idx[(1, 0, 0)]]
    M = sp.Matrix(2, 2, lambda r, k: A[blk[r], blk[k]])
    cov_theta_phi2 = sol[(1, 2, 0)] - m1 * sol[(0, 2, 0)]
    D = (-M.inv())[1, :] * sp.Matrix([cov_theta_phi2, var])
    rate = sp.factor(sp.simplify(2 * D[0]))
    return {
        "theta_mean": m1,
        "theta_var": var,
        "theta_m3": m3c,
        "Theta_var_rate": rate,
    }


@cache
def stationary_fn():
    """(keys, the stationary statistics as a function of (a, b, c, Delta_1, Delta_2))."""
    exprs = stationary_moments_symbolic()
    keys = ("theta_mean", "theta_var", "theta_m3", "Theta_var_rate")
    return keys, sp.lambdify((a, b, c, delta1, delta2), [exprs[k] for k in keys], "math")
