"""bridgestat sde: integrate the coupled theta-phi SDEs (cou1, cou2) for an ensemble of paths.

Runs `theory.simulate_paths` (progress bar), then writes to FILE (.h5 or .npz):
  s, Theta samples (at most --max-samples rows), histograms of Theta(s) over all paths
  (edges, counts), ensemble mean/var/third central moment with their Monte Carlo standard
  errors, the exact moments (Thvar for b = 0, theory.nonlinear_moments for b != 0), and
  the parameters and engine settings; and a plot FILE-stem.png / .pdf of the predicted
  distributions of Theta(s): the histograms with the exact Gaussian (b = 0) or a kernel
  density estimate and the Gaussian with the exact mean and variance (b != 0) overlaid.
Existing files are never overwritten unless --force is given.

Example:
  bridgestat sde --a 0.55 --b 0 --delta1 0.2262 --paths 100000 --s 1,2,4,8 --out ens.h5
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

HELP = "Integrate the coupled theta-phi SDEs for an ensemble of paths; write samples and plots"


def _float_list(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--s: expected comma-separated numbers, got {text!r}"
        ) from None
    if not vals:
        raise argparse.ArgumentTypeError("--s: empty list")
    return vals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("model (cou1, cou2; noise normalised as in `white`)")
    g.add_argument("--a", type=float, default=0.55, help="relaxation rate of theta (>0; 0.55)")
    g.add_argument("--b", type=float, default=0.0, help="coupling to phi^2 (0: linear `ou`)")
    g.add_argument("--c", type=float, default=1.0, help="relaxation rate of phi (>0; 1)")
    g.add_argument(
        "--delta1",
        type=float,
        default=math.sqrt(0.093 * 0.55),
        help="noise amplitude Delta_1 (default: sigma_eq^2 = 0.093 at a = 0.55)",
    )
    g.add_argument("--delta2", type=float, default=0.3, help="noise amplitude Delta_2 (0.3)")
    g.add_argument(
        "--sigma0-2",
        dest="sigma0_2",
        type=float,
        default=None,
        help="variance of theta_0 (default: sigma_eq^2 = delta1^2/a, stationary)",
    )
    g.add_argument(
        "--phi0-var",
        type=float,
        default=None,
        help="variance of phi_0 (default: delta2^2/c, stationary)",
    )
    r = parser.add_argument_group("ensemble")
    r.add_argument("--paths", type=int, default=100000, help="number of paths (100000)")
    r.add_argument(
        "--s",
        type=_float_list,
        default=[1.0, 2.0, 4.0, 8.0],
        help="comma-separated lengths s (1,2,4,8)",
    )
    r.add_argument("--method", choices=("fast", "diffrax"), default="fast")
    r.add_argument(
        "--solver",
        choices=("shark", "sra1"),
        default="shark",
        help="diffrax solver (method=diffrax)",
    )
    r.add_argument("--dt", type=float, default=0.01, help="maximal step (0.01)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--chunk-size", type=int, default=None, help="paths per chunk")
    r.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    o = parser.add_argument_group("output")
    o.add_argument("--out", required=True, help="output file (.h5 or .npz)")
    o.add_argument("--force", action="store_true", help="overwrite existing output files")
    o.add_argument("--bins", type=int, default=80, help="histogram bins per s (80)")
    o.add_argument(
        "--max-samples",
        type=int,
        default=1_000_000,
        help="store at most this many sample rows (histograms use all; 1e6)",
    )
    o.add_argument("--no-plot", action="store_true", help="skip the PNG/PDF plot")


def _err(msg: str) -> int:
    print(f"bridgestat sde: error: {msg}", file=sys.stderr)
    return 2


def _sample_moments(x):
    import numpy as np

    n = x.shape[0]
    mu = x.mean(0)
    d = x - mu
    v = (d**2).mean(0)
    m3 = (d**3).mean(0)
    m4 = (d**4).mean(0)
    m6 = (d**6).mean(0)
    return {
        "mean": mu,
        "mean_se": np.sqrt(v / n),
        "var": v,
        "var_se": np.sqrt(np.maximum(m4 - v**2, 0) / n),
        "m3": m3,
        "m3_se": np.sqrt(np.maximum(m6 - m3**2 - 6 * m4 * v + 9 * v**3, 0) / n),
    }


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from theory import ModelParams, mean_angle_variance, nonlinear_moments, simulate_paths

    out = Path(args.out)
    if out.suffix not in (".h5", ".hdf5", ".npz"):
        return _err(f"--out {out}: the suffix must be .h5, .hdf5 or .npz")
    targets = [out] + ([] if args.no_plot else [out.with_suffix(".png"), out.with_suffix(".pdf")])
    existing = [str(p) for p in targets if p.exists()]
    if existing and not args.force:
        return _err(f"refusing to overwrite {', '.join(existing)} (use --force)")
    if not out.parent.exists():
        return _err(f"--out {out}: directory {out.parent} does not exist")
    if args.paths < 1:
        return _err(f"--paths must be >= 1, got {args.paths}")
    if args.bins < 1:
        return _err(f"--bins must be >= 1, got {args.bins}")
    if args.max_samples < 0:
        return _err(f"--max-samples must be >= 0, got {args.max_samples}")
    try:
        d1 = float(args.delta1)
        sigma0_2 = (
            args.sigma0_2
            if args.sigma0_2 is not None
            else (d1 * d1 / args.a if args.a > 0 else 0.0)
        )
        params = ModelParams(
            a=args.a,
            b=args.b,
            c=args.c,
            delta1=d1,
            delta2=args.delta2,
            sigma0_2=sigma0_2,
            phi0_var=args.phi0_var,
        )
    except ValueError as exc:
        return _err(str(exc))
    s = np.asarray(sorted(args.s), dtype=np.float64)
    try:
        res = simulate_paths(
            params,
            s,
            args.paths,
            seed=args.seed,
            method=args.method,
            dt=args.dt,
            chunk_size=args.chunk_size,
            progress=not args.no_progress,
            solver=args.solver,
        )
    except ValueError as exc:
        return _err(str(exc))
    Theta = res.Theta
    mom = _sample_moments(Theta)
    if params.b == 0.0:
        ex_var = np.asarray(
            mean_angle_variance(
                s, a=params.a, sigma_eq2=params.sigma_eq2, sigma0_2=params.sigma0_2
            ),
            dtype=np.float64,
        )
        exact = {"mean": np.zeros_like(s), "var": ex_var, "m3": np.zeros_like(s)}
    else:
        nm = nonlinear_moments(s, **params.moment_kwargs())
        exact = {"mean": nm.Theta_mean, "var": nm.Theta_var, "m3": nm.Theta_m3}
    # histograms over all paths, range mean +- 6 exact sd (clipped counts reported)
    edges = np.empty((len(s), args.bins + 1))
    counts = np.empty((len(s), args.bins), dtype=np.int64)
    outside = np.empty(len(s), dtype=np.int64)
    for k in range(len(s)):
        sd = math.sqrt(max(exact["var"][k], 0.0)) or float(np.std(Theta[:, k])) or 1.0
        lo, hi = exact["mean"][k] - 6 * sd, exact["mean"][k] + 6 * sd
        counts[k], edges[k] = np.histogram(Theta[:, k], bins=args.bins, range=(lo, hi))
        outside[k] = Theta.shape[0] - counts[k].sum()
    n_keep = min(args.max_samples, Theta.shape[0])
    payload = {
        "s": s,
        "Theta": Theta[:n_keep],
        "hist_edges": edges,
        "hist_counts": counts,
        "hist_outside": outside,
        "n_paths": np.int64(Theta.shape[0]),
        **{f"ensemble_{k}": v for k, v in mom.items()},
        **{f"exact_{k}": v for k, v in exact.items()},
    }
    attrs = {
        "a": params.a,
        "b": params.b,
        "c": params.c,
        "delta1": params.delta1,
        "delta2": params.delta2,
        "sigma0_2": params.sigma0_2,
        "phi0_var": params.phi0_var,
        "sigma_eq2": params.sigma_eq2,
        "method": args.method,
        "solver": args.solver,
        "dt": args.dt,
        "seed": args.seed,
        "chunk_size": res.meta["chunk_size"],
        "exact_source": "Thvar (theory.mean_angle_variance)"
        if params.b == 0
        else "theory.nonlinear_moments",
    }
    if out.suffix == ".npz":
        np.savez(out, **payload, **{f"attr_{k}": np.asarray(v) for k, v in attrs.items()})
    else:
        import h5py

        with h5py.File(out, "w") as f:
            for k, v in payload.items():
                f.create_dataset(k, data=v)
            for k, v in attrs.items():
                f.attrs[k] = v
    print(f"wrote {out} ({Theta.shape[0]} paths, s = {s.tolist()})")
    print(f"{'s':>8} {'<Theta>':>11} {'exact':>11} {'Var':>11} {'exact':>11} {'z(var)':>7}")
    for k in range(len(s)):
        z = (mom["var"][k] - exact["var"][k]) / mom["var_se"][k] if mom["var_se"][k] > 0 else 0
        print(
            f"{s[k]:8.3g} {mom['mean'][k]:11.4e} {exact['mean'][k]:11.4e} "
            f"{mom['var'][k]:11.4e} {exact['var'][k]:11.4e} {z:7.2f}"
        )
    if not args.no_plot:
        _plot(params, s, Theta, edges, counts, exact, out)
        print(f"wrote {out.with_suffix('.png')} and {out.with_suffix('.pdf')}")
    return 0


def _plot(params, s, Theta, edges, counts, exact, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from theory import predicted_theta_distributions

    dists = predicted_theta_distributions(params, s, samples=Theta)
    ncol = min(len(s), 4)
    nrow = math.ceil(len(s) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.0 * nrow), squeeze=False)
    n = Theta.shape[0]
    for k, ax in enumerate(axes.ravel()):
        if k >= len(s):
            ax.set_visible(False)
            continue
        w = np.diff(edges[k])
        centres = 0.5 * (edges[k][1:] + edges[k][:-1])
        ax.step(centres, counts[k] / (n * w), where="mid", color="0.4", lw=1, label="ensemble")
        x = np.linspace(edges[k][0], edges[k][-1], 400)
        d = dists[k]
        gauss = np.exp(-0.5 * (x - d.mean) ** 2 / d.var) / math.sqrt(2 * math.pi * d.var)
        if d.gaussian:
            ax.plot(x, gauss, "C0", label="exact Gaussian (Thvar)")
        else:
            ax.plot(x, d.pdf(x), "C1", label="KDE")
            ax.plot(x, gauss, "C0--", lw=1, label="Gaussian, exact mean/var")
            ax.text(
                0.02,
                0.97,
                f"mean {d.mean:.3g}\nvar {d.var:.3g}\nskew {d.skewness:.3g}",
                transform=ax.transAxes,
                va="top",
                fontsize=7,
            )
        ax.set_title(f"s = {s[k]:g}", fontsize=9)
        ax.set_xlabel(r"$\Theta$ (rad)")
        if k == 0:
            ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"Theta(s): a={params.a:g}, b={params.b:g}, c={params.c:g}, "
        f"D1={params.delta1:.3g}, D2={params.delta2:.3g}, n={n}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    fig.savefig(out.with_suffix(".pdf"))
    plt.close(fig)
