"""The analysis conventions measured on a reproduce folder (paper/CONVENTIONS.md).

    python paper/conventions/measure.py DIR [N_BOOT]

DIR is the output of `bridgestat reproduce` (bridges.csv, configs.csv, runs/*.h5). Runs
`validation.analysis.analyse` under each convention (AnalysisOptions fields), re-identifies
the bridges with sim.find_bridges(end_to_end_rule="max") and (normal_weight="area"), and
writes DIR/conventions.json: {label: {key: [value, stderr, notes]}}, the common
stationary fit of each reading at a = 0.55 fixed, and the per-n profiles.
"""

import glob
import json
import sys
import time

import numpy as np
import pandas as pd

import sim
from theory import closed_forms as cf
from validation import analysis as A

rep = sys.argv[1]
runs = sorted(glob.glob(f"{rep}/runs/*.h5"))
B = pd.read_csv(f"{rep}/bridges.csv")
C = pd.read_csv(f"{rep}/configs.csv")
out = {}


def tab(**kw):
    tabs = []
    for i, p in enumerate(runs):
        run = sim.load_run(p)
        for k in range(len(run)):
            t = sim.find_bridges(run[k], **kw).table.copy()
            t.insert(0, "config", i * 1_000_000 + k)
            t.insert(1, "phi_target", float(C[C.config == i * 1_000_000 + k].phi_target.iloc[0]))
            tabs.append(t)
    return pd.concat(tabs, ignore_index=True)


NB = int(sys.argv[2]) if len(sys.argv) > 2 else 30
base = dict(n_boot=NB, theta_min_count=10)


def run(label, Bt=B, **kw):
    t = time.time()
    an = A.analyse(Bt, C, A.AnalysisOptions(**{**base, **kw}))
    out[label] = {k: [e.value, e.stderr, e.notes] for k, e in an.estimates.items()}
    print(label, f"{time.time() - t:.0f}s", flush=True)
    return an


an0 = run("default", nonlinear=True)
# a fixed at the paper's 0.55: sigma_eq2 of each reading (common stationary fit)


res = an0.results["figvar"]


def fixed_a(profs, a=0.55):
    s = np.concatenate([p.s for p in profs])
    y = np.concatenate([p.sigma2 for p in profs])
    se = np.concatenate([p.se for p in profs])
    g = np.asarray(cf.mean_angle_variance_stationary(s, a=a, sigma_eq2=1.0))
    w = 1 / se**2
    v = np.sum(w * g * y) / np.sum(w * g * g)
    chi2 = np.sum(w * (y - v * g) ** 2)
    return v, 1 / np.sqrt(np.sum(w * g * g)), chi2 / (len(y) - 1)


fx = {"sin_half_gaussian": fixed_a([r.profile for r in res.values() if r.profile is not None])}
for m in ("raw", "raw_half", "central", "projected"):
    fx[m] = fixed_a([r.alternatives[m][0] for r in res.values() if m in r.alternatives])
out["fixed_a_0.55"] = fx
prof = {
    f"{phi:g}": {
        "n": r.profile.n.tolist(),
        "sigma2": r.profile.sigma2.tolist(),
        **{m: r.alternatives[m][0].sigma2.tolist() for m in r.alternatives},
    }
    for phi, r in res.items()
    if r.profile is not None
}
out["profiles"] = prof
run("s=n", s_offset=0.0, s_offset_alt=1.0)
run("s=n-0.5", s_offset=0.5)
run("n>=3", theta_n_min=3)
run("n<=8", theta_n_max=8)
run("nu_all n>=4", nu_all_n_min=4)
run("nu_all n>=6,n<=20", nu_all_n_max=20)
t = time.time()
Bmax = tab(end_to_end_rule="max")
print("table max", time.time() - t, flush=True)
run("e2e max", Bt=Bmax, end_to_end_rule="max")
run("e2e max nu_all n>=4", Bt=Bmax, end_to_end_rule="max", nu_all_n_min=4)
t = time.time()
Barea = tab(normal_weight="area")
print("table area", time.time() - t, flush=True)
run("area normals", Bt=Barea)
json.dump(out, open(f"{rep}/conventions.json", "w"), default=float, indent=1)
