"""The tables of paper/CONVENTIONS.md from a conventions.json (measure.py):

python paper/conventions/table.py DIR/conventions.json
"""

import json
import math
import sys

d = json.load(open(sys.argv[1]))


def f(k, lab="default", p=3):
    v = d[lab].get(k)
    if v is None or v[0] is None or not math.isfinite(v[0]):
        return "n/a"
    se = v[1]
    return f"{v[0]:.{p}f} ± {se:.{p}f}" if se is not None and math.isfinite(se) else f"{v[0]:.{p}f}"


D = "default"
print("| reading of <Θ²>(n) | map n -> s | sizes | fit | σ²_eq | a |")
print("|---|---|---|---|---|---|")
rows = [
    (
        "sin-corrected half-Gaussian σ² (today)",
        "n - 1",
        "all",
        "stationary",
        f("sigma_eq2"),
        f("a"),
    ),
    (
        "sin-corrected half-Gaussian σ²",
        "n - 1",
        "all",
        "full (σ²_0 free)",
        f("sigma_eq2_full"),
        f("a_full"),
    ),
    (
        "sin-corrected half-Gaussian σ²",
        "n",
        "all",
        "stationary",
        f("sigma_eq2_alt_s"),
        f("a_alt_s"),
    ),
    (
        "sin-corrected half-Gaussian σ²",
        "n - 0.5",
        "all",
        "stationary",
        f("sigma_eq2", "s=n-0.5"),
        f("a", "s=n-0.5"),
    ),
    (
        "sin-corrected half-Gaussian σ²",
        "n - 1",
        "n ≥ 3",
        "stationary",
        f("sigma_eq2", "n>=3"),
        f("a", "n>=3"),
    ),
    (
        "sin-corrected half-Gaussian σ²",
        "n - 1",
        "n ≤ 8",
        "stationary",
        f("sigma_eq2", "n<=8"),
        f("a", "n<=8"),
    ),
    (
        "sin-corrected, area-weighted normals",
        "n - 1",
        "all",
        "stationary",
        f("sigma_eq2", "area normals"),
        f("a", "area normals"),
    ),
    ("raw <Θ²>", "n - 1", "all", "stationary", f("sigma_eq2_raw"), f("a_raw")),
    (
        "<Θ²>/2 (per tilt component)",
        "n - 1",
        "all",
        "stationary",
        f("sigma_eq2_raw_half"),
        f("a_raw_half"),
    ),
    (
        "projected tilts (<Θx²>+<Θy²>)/2",
        "n - 1",
        "all",
        "stationary",
        f("sigma_eq2_projected"),
        f("a_projected"),
    ),
    (
        "central Var Θ = <Θ²> - <Θ>²",
        "n - 1",
        "all",
        "stationary",
        f("sigma_eq2_central"),
        f("a_central"),
    ),
    (
        "central Var Θ",
        "n",
        "all",
        "stationary",
        f("sigma_eq2_central", "s=n"),
        f("a_central", "s=n"),
    ),
]
for r in rows:
    print("| " + " | ".join(r) + " |")
print()
print("a fixed at 0.55 (common stationary fit, σ²_eq only; χ²/dof):")
print()
print("| reading | σ²_eq at a = 0.55 | χ²/dof |")
print("|---|---|---|")
for m, (v, se, c) in d["fixed_a_0.55"].items():
    print(f"| {m} | {v:.4f} ± {se:.4f} | {c:.2f} |")
print()
print("| quantity | value |")
print("|---|---|")
for k in (
    "sigma2_n4",
    "sigma2_n4_hist",
    "nonlinear_b",
    "nonlinear_b_signed",
    "nonlinear_b2_signed",
    "nonlinear_b_signed_dchi2",
):
    print(f"| {k} | {f(k, p=4)} |")
print()
print("signed fit test:", d[D].get("nonlinear_b_signed", [None, None, ""])[2])
print()
print("| end-to-end rule | nu_all fit sizes | nu_all |")
print("|---|---|---|")
for lab, rule, rng in (
    ("default", "graph", "n ≥ 6"),
    ("nu_all n>=4", "graph", "n ≥ 4"),
    ("nu_all n>=6,n<=20", "graph", "6 ≤ n ≤ 20"),
    ("e2e max", "max", "n ≥ 6"),
    ("e2e max nu_all n>=4", "max", "n ≥ 4"),
):
    if lab in d:
        print(f"| {rule} | {rng} | {f('nu_all', lab)} |")
print()
for phi, p in d["profiles"].items():
    print(f"profile Φ = {phi}: n = {p['n']}")
    for m in ("sigma2", "raw", "raw_half", "central", "projected"):
        if m in p:
            print(f"  {m}: " + ", ".join(f"{x:.4f}" for x in p[m]))
