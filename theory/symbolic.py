"""Symbolic derivations of the paper's theory (Mehta, Barker & Luck 2004), with sympy.

Every result is DERIVED from the model equations -- nothing here types in an answer
except `printed_forms`, which transcribes the formulas as the paper prints them so that
`check_derivations` can prove  simplify(derived - printed) == 0  label by label.

Derivation chain (labels are the paper's equation labels):

- `ou`: the homogeneous equation d theta/ds = -a theta is solved with `dsolve` for the
  propagator G(s) = e^{-a s}; variation of constants gives
  theta(s) = theta_0 G(s) + Delta_1 int_0^s G(s - u) dW(u), with E[dW(u) dW(u')] =
  2 delta(u - u') du du' (noise normalisation `white`).
- `thcor`: E[theta(s) theta(s')] by the Ito isometry on the ordered region s = s' + tau,
  tau > 0 (no Abs, no Min: all symbols positive); the other ordering by symmetry.
- `thvar_link`: thcor at s = s'; `sigma_eq2`: its s -> infinity limit, Delta_1^2 / a.
- `Thvar`: (1/s^2) int_0^s int_0^s thcor = (2/s^2) int_0^s dv int_0^v du thcor(v, u)
  (ordered region u < v), then Delta_1^2 = a sigma_eq^2.
- `thas`: the leading large-s term, lim_{s->oo} s <Theta^2>(s) / s (also in Delta_1 form).
- `zed`: dz/ds = sin theta ~ theta (series) gives Z = s Theta; <Z^2> = s^2 <Theta^2>, its
  asymptote lim <Z^2>/s times s, and the exponent lim log <Z^2> / (2 log s) = 1/2.
- `fexp`: normalisation, mean and tail sum P(N >= n) = p^n of f_n = (1 - p) p^n by
  summation (geometric series with 0 < p < 1).
- survival: dS/ds = -alpha S, S(0) = 1 solved with `dsolve`; f(s) = -dS/ds, its
  normalisation; alpha from matching S(n) to the tail sum of `fexp`: alpha = -ln p.
- beyond the paper (`cou1`, `cou2`, b != 0): stationary <theta> from the closed moment
  hierarchy (`theory.moments`), compared with the form in ALGORITHMS.md section 3
  (-b Delta_2^2 / (a c)); stationary Var theta from the hierarchy, compared with an
  independent Ito/Isserlis double integral of the phi^2 forcing.

Cost and caching.  All derivations and their checks take ~4 s CPU (sympy's integrate,
limit and simplify, spread over ~30 steps; no single step dominates).  They are cached
twice: in the process (`functools.lru_cache`) and on disk, as `sympy.srepr` text in
`$BRIDGESTAT_CACHE_DIR` (default `$XDG_CACHE_HOME/bridgestat`, i.e. `~/.cache/bridgestat`),
under a key made of the source of this module and of `theory.hierarchy` and the sympy
version -- any change to a derivation or to sympy derives afresh.  A cache entry is
written only when the expressions survive the srepr round trip unchanged; an unreadable
entry is ignored.  `BRIDGESTAT_NO_CACHE=1` skips the disk cache; `derivations_cached()`
says whether this process read its results from it, and `derivation_time()` /
`derivation_cpu_time()` are the times this process spent (loading, when cached).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import sympy as sp

__all__ = [
    "DESCRIPTIONS",
    "Check",
    "check_derivations",
    "derivation_cpu_time",
    "derivation_time",
    "derivations",
    "derivations_cached",
    "printed_forms",
    "symbols",
]

# ---------------------------------------------------------------------------- symbols
a, s, s2, u, v, tau = sp.symbols("a s s' u v tau", positive=True)
delta1 = sp.Symbol("Delta_1", positive=True)
sigma_eq2 = sp.Symbol("sigma_eq^2", positive=True)
sigma0_2 = sp.Symbol("sigma_0^2", positive=True)
p, alpha = sp.symbols("p alpha", positive=True)
n, m = sp.symbols("n m", integer=True, nonnegative=True)
theta0 = sp.Symbol("theta_0", real=True)


def symbols() -> dict[str, sp.Symbol]:
    """The symbols used in the derivations, by name."""
    return {
        "a": a,
        "s": s,
        "s'": s2,
        "tau": tau,
        "Delta_1": delta1,
        "sigma_eq^2": sigma_eq2,
        "sigma_0^2": sigma0_2,
        "p": p,
        "alpha": alpha,
        "n": n,
    }


# ------------------------------------------------------------------------- OU / thcor
def _propagator() -> sp.Expr:
    """G(s) from the homogeneous part of `ou`: d theta/ds = -a theta, theta(0) = 1."""
    th = sp.Function("theta")
    sol = sp.dsolve(sp.Eq(th(s).diff(s), -a * th(s)), th(s), ics={th(0): 1})
    return sol.rhs


def _ordered_covariance(G: sp.Expr, rate_noise2: sp.Expr, var0: sp.Expr) -> sp.Expr:
    """E[x(s' + tau) x(s')] for x(s) = x_0 G(s) + D int_0^s G(s-u) dW(u) (tau > 0).

    Ito isometry: E[int f dW int g dW] = 2 int f g du (noise normalisation `white`), so
    the noise part is 2 D^2 int_0^{s'} G(s' + tau - u) G(s' - u) du; `rate_noise2` is D^2.
    """
    big = s2 + tau
    noise = 2 * rate_noise2 * sp.integrate(G.subs(s, big - u) * G.subs(s, s2 - u), (u, 0, s2))
    return sp.simplify(var0 * G.subs(s, big) * G.subs(s, s2) + noise)


def _in_sigma_eq(expr: sp.Expr) -> sp.Expr:
    """Rewrite Delta_1^2 as a sigma_eq^2 (definition of sigma_eq^2 derived below)."""
    return sp.simplify(expr.subs(delta1, sp.sqrt(a * sigma_eq2)))


# ----------------------------------------------------------------------- disk cache
def _cache_file(kind: str) -> Path | None:
    """Where the disk cache keeps `kind` ("derivations" or "checks"), or None (disabled)."""
    if os.environ.get("BRIDGESTAT_NO_CACHE", "").strip() not in ("", "0"):
        return None
    root = os.environ.get("BRIDGESTAT_CACHE_DIR")
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "bridgestat")
    h = hashlib.sha256(sp.__version__.encode())
    for name in ("symbolic.py", "hierarchy.py"):
        h.update(Path(__file__).with_name(name).read_bytes())
    return Path(root) / f"{kind}-{h.hexdigest()[:20]}.json"


def _cache_read(kind: str) -> object | None:
    path = _cache_file(kind)
    if path is None:
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # absent or unreadable: derive afresh


def _cache_write(kind: str, doc: object) -> None:
    path = _cache_file(kind)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(doc), encoding="utf-8")
        os.replace(tmp, path)  # atomic: a reader sees the old entry or the whole new one
    except OSError:
        pass  # an unwritable cache only costs the next run the derivation time


def _to_text(expr: sp.Expr) -> str | None:
    """srepr of `expr` if it reads back identical (else None: do not cache)."""
    text = sp.srepr(expr)
    return text if sp.sympify(text) == expr else None


def _from_text(text: str) -> sp.Expr:
    return sp.sympify(text)


_CACHED: dict[str, bool] = {}


def derivations_cached() -> bool:
    """True when this process read the derivations (and checks) from the disk cache."""
    _derive()
    return _CACHED.get("derivations", False)


@lru_cache(maxsize=1)
def _derive() -> tuple[dict[str, sp.Expr], float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    doc = _cache_read("derivations")
    if isinstance(doc, dict):
        try:
            out = {label: _from_text(text) for label, text in doc.items()}
        except Exception:  # a damaged entry: derive afresh
            out = None
        if out is not None:
            _CACHED["derivations"] = True
            return out, time.perf_counter() - t0, time.process_time() - c0
    out = _derive_afresh()
    texts = {label: _to_text(expr) for label, expr in out.items()}
    if all(v is not None for v in texts.values()):
        _cache_write("derivations", texts)
    _CACHED["derivations"] = False
    return out, time.perf_counter() - t0, time.process_time() - c0


def _derive_afresh() -> dict[str, sp.Expr]:
    out: dict[str, sp.Expr] = {}
    G = _propagator()
    out["ou"] = sp.Eq(sp.Symbol("theta(s)"), theta0 * G)  # homogeneous solution (propagator)

    cov_ord = _ordered_covariance(G, delta1**2, sigma0_2)  # E theta(s'+tau) theta(s'), tau > 0
    var_link = sp.simplify(cov_ord.subs(tau, 0).subs(s2, s))
    out["sigma_eq2"] = sp.limit(var_link, s, sp.oo)
    out["thvar_link"] = _in_sigma_eq(var_link)
    f_ord = _in_sigma_eq(cov_ord)  # in terms of (s', tau)

    def thcor_at(big: sp.Expr, small: sp.Expr) -> sp.Expr:
        return f_ord.subs({tau: big - small, s2: small}, simultaneous=True)

    out["thcor"] = sp.Piecewise((thcor_at(s, s2), s >= s2), (thcor_at(s2, s), True))

    # Thvar: (1/s^2) * 2 * int_0^s dv int_0^v du C(v, u)  (ordered region u < v)
    C_vu = f_ord.subs({tau: v - u, s2: u}, simultaneous=True)
    inner = sp.integrate(sp.expand(C_vu), (u, 0, v))
    double = sp.integrate(sp.expand(inner), (v, 0, s))
    thvar = sp.simplify(2 * double / s**2)
    out["Thvar"] = thvar
    out["Thvar_s0"] = sp.limit(thvar, s, 0)

    # thas: leading large-s behaviour
    lead = sp.limit(s * thvar, s, sp.oo)
    out["thas"] = sp.simplify(lead / s)
    out["thas_Delta"] = sp.simplify(out["thas"].subs(sigma_eq2, delta1**2 / a))

    # zed: dz/ds = sin(theta) ~ theta => Z = int_0^s theta = s Theta; <Z^2> = s^2 <Theta^2>
    th = sp.Symbol("theta", real=True)
    slope = sp.series(sp.sin(th), th, 0, 2).removeO()  # = theta (small-angle)
    z2 = sp.simplify(s**2 * thvar * (slope / th) ** 2)
    z2_lead = sp.limit(z2 / s, s, sp.oo) * s
    out["zed"] = sp.simplify(z2_lead.subs(sigma_eq2, delta1**2 / a))
    out["zed_exponent"] = sp.limit(sp.log(z2) / (2 * sp.log(s)), s, sp.oo)

    # fexp: geometric series in a generic x, then x -> p with 0 < p < 1
    x = sp.Symbol("x")
    lt1 = sp.Q.lt(p, 1)

    def geometric(weight: sp.Expr, lower: sp.Expr = 0, index: sp.Symbol = n) -> sp.Expr:
        """(1 - p) sum_{index >= lower} weight * p^index, with 0 < p < 1."""
        res = (1 - x) * sp.summation(weight * x**index, (index, lower, sp.oo))
        return sp.simplify(sp.refine(sp.piecewise_fold(res.subs(x, p)), lt1))

    out["fexp_norm"] = geometric(1)
    out["fexp_mean"] = geometric(n)
    out["fexp_tail"] = geometric(1, lower=n, index=m)

    # continuum: dS/ds = -alpha S, S(0) = 1
    S = sp.Function("S")
    surv = sp.dsolve(sp.Eq(S(s).diff(s), -alpha * S(s)), S(s), ics={S(0): 1}).rhs
    out["survival"] = surv
    dens = sp.simplify(-sp.diff(surv, s))
    out["length_density"] = dens
    out["length_density_norm"] = sp.integrate(dens, (s, 0, sp.oo))
    out["length_density_mean"] = sp.integrate(s * dens, (s, 0, sp.oo))
    # alpha from S(n) = P(N >= n) = p^n for all n
    log_s = sp.expand_log(sp.log(surv.subs(s, n)), force=True)  # -alpha n
    log_tail = sp.expand_log(sp.log(out["fexp_tail"]), force=True)  # n log p
    sol = sp.solve(sp.Eq(log_s, log_tail), alpha)
    out["alpha"] = sp.simplify(sol[0])

    # beyond the paper: stationary statistics of cou1/cou2 from the moment hierarchy
    from . import moments as _m

    stat = _m.stationary_moments_symbolic()
    out["theta_mean_stationary"] = stat["theta_mean"]
    out["theta_var_stationary"] = stat["theta_var"]
    out["theta_m3_stationary"] = stat["theta_m3"]
    out["Theta_var_rate"] = stat["Theta_var_rate"]
    return out


def derivations() -> dict[str, sp.Expr]:
    """All derived results, keyed by the paper's labels (cached; see module docstring).

    Keys: `ou` (propagator solution), `thcor` (Piecewise over the two orderings of s, s'),
    `thvar_link`, `sigma_eq2`, `Thvar`, `Thvar_s0` (its s -> 0 limit), `thas`,
    `thas_Delta`, `zed` (<Z^2> asymptote), `zed_exponent`, `fexp_norm`, `fexp_mean`,
    `fexp_tail`, `survival`, `length_density`, `length_density_norm`,
    `length_density_mean`, `alpha`, and beyond the paper `theta_mean_stationary`,
    `theta_var_stationary`, `theta_m3_stationary`, `Theta_var_rate` (symbols of
    `theory.moments`).
    """
    return dict(_derive()[0])


def derivation_time() -> float:
    """Wall time (s) the first call to `derivations` took in this process (all derivations
    together; reading them when `derivations_cached()`)."""
    return _derive()[1]


def derivation_cpu_time() -> float:
    """CPU time (s) of the first call to `derivations` in this process (insensitive to
    machine load; reading them when `derivations_cached()`)."""
    return _derive()[2]


# -------------------------------------------------------------------- printed forms
@lru_cache(maxsize=1)
def printed_forms() -> dict[str, sp.Expr]:
    """The formulas as the paper (or, beyond it, the design notes) prints them, transcribed.

    Results that have no printed form of their own are absent (`ou`, `thcor`'s ordering
    pieces, `theta_m3_stationary`); `theta_var_stationary` and `Theta_var_rate` are
    compared with independent derivations (see `_independent_forms`).
    """
    e = sp.exp
    return {
        "ou": sp.Eq(sp.Symbol("theta(s)"), theta0 * e(-a * s)),
        "thcor": sigma_eq2 * e(-a * sp.Abs(s - s2)) + (sigma0_2 - sigma_eq2) * e(-a * (s + s2)),
        "thvar_link": sigma_eq2 + (sigma0_2 - sigma_eq2) * e(-2 * a * s),
        "sigma_eq2": delta1**2 / a,
        "Thvar": 2 * sigma_eq2 * (a * s - 1 + e(-a * s)) / (a**2 * s**2)
        + (sigma0_2 - sigma_eq2) * (1 - e(-a * s)) ** 2 / (a**2 * s**2),
        "Thvar_s0": sigma0_2,
        "thas": 2 * sigma_eq2 / (a * s),
        "thas_Delta": 2 * delta1**2 / (a**2 * s),
        "zed": 2 * (delta1 / a) ** 2 * s,
        "zed_exponent": sp.Rational(1, 2),
        "fexp_norm": sp.Integer(1),
        "fexp_mean": p / (1 - p),
        "fexp_tail": p**n,
        "survival": e(-alpha * s),
        "length_density": alpha * e(-alpha * s),
        "length_density_norm": sp.Integer(1),
        "length_density_mean": 1 / alpha,
        "alpha": -sp.log(p),
        "theta_mean_stationary": _stat_symbols()["printed_mean"],
    }


def _stat_symbols() -> dict[str, sp.Expr]:
    from . import moments as _m

    return {"printed_mean": -_m.b * _m.delta2**2 / (_m.a * _m.c)}


@lru_cache(maxsize=1)
def _independent_forms() -> dict[str, sp.Expr]:
    """Independent derivations of the beyond-paper stationary results.

    theta_st = theta_OU + psi with psi = -b int_{-oo}^s e^{-a(s-u)} (phi^2 - <phi^2>) du;
    stationary phi is OU with covariance (Delta_2^2/c) e^{-c|t|} (derived with the same
    propagator machinery), so by Isserlis Cov(phi^2(u), phi^2(u')) = 2 (Delta_2^2/c)^2
    e^{-2c|u-u'|}; Var psi is the double integral over the ordered region (x = s - u
    > y = s - u').  The rate 2D of Var Theta ~ 2D/s is 2 int_0^oo of the stationary
    covariance of theta, with the cross term between the two independent parts zero.
    """
    from . import moments as _m

    A, B, Cc, D1, D2 = _m.a, _m.b, _m.c, _m.delta1, _m.delta2
    x = sp.Symbol("x", positive=True)
    G = _propagator()
    # stationary phi covariance at lag tau: limit s' -> oo of the ordered covariance
    cov_phi = sp.limit(_ordered_covariance(G.subs(a, Cc), D2**2, 0), s2, sp.oo)
    var_phi = cov_phi.subs(tau, 0)
    cov_phi2 = sp.simplify(2 * cov_phi**2)  # Isserlis, lag tau
    # Var psi = b^2 int int e^{-a x} e^{-a y} Cov(phi^2)(x - y) dx dy = 2 x the ordered
    # region y < x, written with the lag t = x - y > 0 (x from t to oo, then t from 0 to
    # oo: no spurious resonance at a = 2c)
    t = sp.Symbol("t", positive=True)
    integrand = sp.exp(-A * x) * sp.exp(-A * (x - t)) * cov_phi2.subs(tau, t)
    var_psi = (
        2 * B**2 * sp.integrate(sp.integrate(sp.expand(integrand), (x, t, sp.oo)), (t, 0, sp.oo))
    )
    # stationary OU part: sigma_eq^2 = Delta_1^2 / a, mean from 0 = -a m - b <phi^2>
    mean = sp.solve(sp.Eq(0, -A * sp.Symbol("m") - B * var_phi), sp.Symbol("m"))[0]
    var_ou = sp.limit(
        _ordered_covariance(G.subs(a, A), D1**2, 0).subs(tau, 0).subs(s2, s), s, sp.oo
    )
    # rate: 2 int_0^oo Cov_theta(t) dt; Cov_theta = Cov_OU + Cov_psi, with
    # int_0^oo Cov_OU = var_ou / a and int_R Cov_psi = b^2 int_R Cov(phi^2) / a^2
    int_cov_ou = var_ou / A
    int_cov_psi_full = B**2 * 2 * sp.integrate(cov_phi2, (tau, 0, sp.oo)) / A**2
    rate = sp.simplify(2 * (int_cov_ou + int_cov_psi_full / 2))
    # third cumulant: only psi contributes (theta_OU is Gaussian and independent);
    # kappa_3(phi^2(x), phi^2(y), phi^2(z)) = 8 C(y-x) C(z-y) C(z-x) (Isserlis), and the
    # triple integral is 6 x the ordered region x < y < z, written with the lags
    # y = x + t1, z = x + t1 + t2
    t1, t2 = sp.symbols("t1 t2", positive=True)
    C = sp.Lambda(tau, cov_phi)
    k3_integrand = sp.exp(-A * (3 * x + 2 * t1 + t2)) * 8 * C(t1) * C(t2) * C(t1 + t2)
    k3 = (
        6
        * (-B) ** 3
        * sp.integrate(sp.expand(k3_integrand), (x, 0, sp.oo), (t1, 0, sp.oo), (t2, 0, sp.oo))
    )
    return {
        "theta_mean_stationary": sp.simplify(mean),
        "theta_var_stationary": sp.simplify(var_ou + var_psi),
        "theta_m3_stationary": sp.factor(sp.simplify(k3)),
        "Theta_var_rate": rate,
    }


#: label -> (left-hand side in LaTeX, what it is); the right-hand side is the derivation
DESCRIPTIONS: dict[str, tuple[str, str]] = {
    "ou": (r"\theta(s)", "`ou` without noise: propagator from dsolve"),
    "sigma_eq2": (r"\sigma_{\rm eq}^2", "equilibrium link-angle variance, lim s->oo"),
    "thvar_link": (r"\langle\theta^2\rangle(s)", "link-angle variance, `thcor` at s = s'"),
    "thcor": (r"\langle\theta(s)\theta(s')\rangle", "`thcor`, Ito isometry, ordered region"),
    "Thvar": (r"\langle\Theta^2\rangle(s)", "`Thvar`: `thcor` integrated over `Thdef`"),
    "Thvar_s0": (r"\lim_{s\to0}\langle\Theta^2\rangle(s)", "`Thvar` at s -> 0"),
    "thas": (r"\langle\Theta^2\rangle(s)\ (s\to\infty)", "`thas`, leading large-s term"),
    "thas_Delta": (r"\langle\Theta^2\rangle(s)\ (s\to\infty)", "`thas` in Delta_1"),
    "zed": (r"\langle Z^2\rangle(s)\ (s\to\infty)", "`zed`: s^2 `Thvar`, leading term"),
    "zed_exponent": (
        r"\lim_{s\to\infty}\frac{\ln\langle Z^2\rangle^{1/2}}{\ln s}",
        "`zed`: Z_n ~ n^{1/2}",
    ),
    "fexp_norm": (r"\sum_{n\ge0} f_n", "`fexp` normalisation over n >= 0"),
    "fexp_mean": (r"\sum_{n\ge0} n f_n", "`fexp` mean"),
    "fexp_tail": (r"\sum_{m\ge n} f_m", "`fexp` tail, P(N >= n)"),
    "survival": (r"S(s)", "dS/ds = -alpha S, S(0) = 1"),
    "length_density": (r"f(s)", "f(s) = -dS/ds, continuum `fexp`"),
    "length_density_norm": (r"\int_0^\infty f(s)\,ds", "normalisation of f(s)"),
    "length_density_mean": (r"\int_0^\infty s f(s)\,ds", "mean length"),
    "alpha": (r"\alpha", "S(n) = P(N >= n)  =>  alpha = -ln p"),
    "theta_mean_stationary": (
        r"\langle\theta\rangle_{\rm st}",
        "beyond paper: `cou1`/`cou2` hierarchy",
    ),
    "theta_var_stationary": (
        r"{\rm Var}\,\theta_{\rm st}",
        "beyond paper: `cou1`/`cou2` hierarchy",
    ),
    "theta_m3_stationary": (
        r"\langle(\theta-\langle\theta\rangle)^3\rangle_{\rm st}",
        "beyond paper: `cou1`/`cou2` hierarchy",
    ),
    "Theta_var_rate": (
        r"\lim_{s\to\infty} s\,{\rm Var}\,\Theta(s)",
        "beyond paper: 2 D, with D the integrated covariance of theta",
    ),
}


# --------------------------------------------------------------------------- checks
@dataclass(frozen=True)
class Check:
    """Outcome of comparing one derived result with its printed form."""

    label: str
    derived: sp.Expr
    printed: sp.Expr | None
    matched: bool | None  # None: nothing printed to compare with
    how: str


def _zero(expr: sp.Expr) -> bool:
    return sp.simplify(expr) == 0


def _matches(label: str, derived: sp.Expr, printed: sp.Expr) -> tuple[bool, str]:
    if isinstance(derived, sp.Eq):
        ok = _zero(derived.rhs - printed.rhs) and derived.lhs == printed.lhs
        return ok, "simplify(rhs_derived - rhs_printed) == 0"
    if label == "thcor":
        ok1 = _zero((derived - printed).subs(s, s2 + tau))
        ok2 = _zero((derived - printed).subs(s2, s + tau))
        return ok1 and ok2, "simplify(derived - printed) == 0 on s = s'+tau and s' = s+tau"
    return _zero(derived - printed), "simplify(derived - printed) == 0"


def check_derivations() -> list[Check]:
    """Compare every derived result with its printed form (sympy proof of equality).

    A result with a printed form (paper, or the design notes for the stationary mean) is matched
    when  simplify(derived - printed) == 0; a beyond-paper result is compared with an
    independent derivation.  Cached: the proofs run once per process.
    """
    return list(_check_all())


@lru_cache(maxsize=1)
def _check_all() -> tuple[Check, ...]:
    der = derivations()
    doc = _cache_read("checks") if _CACHED.get("derivations") else None
    if isinstance(doc, list) and [d[0] for d in doc] == list(der):
        try:
            return tuple(
                Check(label, der[label], None if pr is None else _from_text(pr), ok, how)
                for label, pr, ok, how in doc
            )
        except Exception:  # a damaged entry: check afresh
            pass
    checks = _check_all_afresh(der)
    texts = [None if c.printed is None else _to_text(c.printed) for c in checks]
    if all(tx is not None or c.printed is None for tx, c in zip(texts, checks, strict=True)):
        _cache_write(
            "checks",
            [[c.label, tx, c.matched, c.how] for c, tx in zip(checks, texts, strict=True)],
        )
    return checks


def _check_all_afresh(der: dict[str, sp.Expr]) -> tuple[Check, ...]:
    printed = printed_forms()
    indep = _independent_forms()
    out = []
    for label, expr in der.items():
        if label in printed:
            ok, how = _matches(label, expr, printed[label])
            how += " (paper / design notes)"
            if label in indep:
                ok = ok and _zero(expr - indep[label])
                how += "; and == independent Ito/Isserlis derivation"
            out.append(Check(label, expr, printed[label], ok, how))
        elif label in indep:
            ok = _zero(expr - indep[label])
            out.append(
                Check(label, expr, indep[label], ok, "== independent Ito/Isserlis derivation")
            )
        else:
            out.append(Check(label, expr, None, None, "no printed form (beyond the paper)"))
    return tuple(out)
