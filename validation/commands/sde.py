"""bridgestat sde: integrate the coupled theta-phi SDEs (cou1, cou2) for an ensemble of paths.

A thin adapter: the flags become a `theory.ModelParams` and an engine
(`theory.FastEngine` / `theory.DiffraxEngine`); one call to `theory.ensemble_statistics`
runs the ensemble chunk by chunk (memory independent of --paths) and returns the moments
with their Monte Carlo standard errors, the exact moments (Thvar for b = 0,
theory.nonlinear_moments for b != 0), histograms over all paths and the first rows as
samples; `validation.sde_ensemble` writes FILE (.h5 or .npz: s, Theta samples -- at most
--max-samples rows --, hist_edges, hist_counts, hist_outside, ensemble_* and exact_*
moments, the parameters and engine settings) and the plot FILE-stem.png / .pdf.
Every output path is checked, and absurd sizes refused, before any work; existing files
are never overwritten unless --force is given.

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


def _count(flag: str):
    """argparse type: a positive count written as an integer or as 1e7 (integral)."""

    def parse(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            pass
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag}: expected an integer, got {text!r}") from None
        if not math.isfinite(x) or x != int(x):
            raise argparse.ArgumentTypeError(f"{flag}: expected an integer, got {text!r}")
        return int(x)

    return parse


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
    r.add_argument(
        "--paths", type=_count("--paths"), default=100000, help="number of paths (100000; 1e7 ok)"
    )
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
        type=_count("--max-samples"),
        default=1_000_000,
        help="store at most this many sample rows (histograms use all; 1e6)",
    )
    o.add_argument("--no-plot", action="store_true", help="skip the PNG/PDF plot")


def _err(msg: str) -> int:
    print(f"bridgestat sde: error: {msg}", file=sys.stderr)
    return 2


# the KDE of the plot uses the first rows (theory.predicted_theta_distributions)
_KDE_SAMPLES = 20000


def run(args: argparse.Namespace) -> int:
    from theory import DiffraxEngine, FastEngine, ModelParams, ensemble_statistics

    from ..sde_ensemble import OutputError, check_outputs, plot_ensemble, write_ensemble

    out = Path(args.out)
    try:
        check_outputs(out, plot=not args.no_plot, force=args.force)
    except OutputError as exc:
        return _err(str(exc))
    if args.paths < 1:
        return _err(f"--paths must be >= 1, got {args.paths}")
    if args.bins < 1:
        return _err(f"--bins must be >= 1, got {args.bins}")
    if args.max_samples < 0:
        return _err(f"--max-samples must be >= 0, got {args.max_samples}")
    s = sorted(args.s)
    try:
        d1 = float(args.delta1)
        a_ok = math.isfinite(args.a) and args.a > 0
        sigma0_2 = (
            args.sigma0_2 if args.sigma0_2 is not None else (d1 * d1 / args.a if a_ok else 0.0)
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
        opts = {"dt": args.dt} | (
            {} if args.chunk_size is None else {"chunk_size": args.chunk_size}
        )
        if args.method == "fast":
            engine = FastEngine(**opts)
        else:
            engine = DiffraxEngine(solver=args.solver, **opts)
        keep = max(args.max_samples, 0 if args.no_plot else _KDE_SAMPLES)
        res = ensemble_statistics(
            params,
            s,
            args.paths,
            seed=args.seed,
            engine=engine,
            bins=args.bins,
            keep_samples=keep,
            progress=not args.no_progress,
        )
    except ValueError as exc:
        return _err(str(exc).replace("n_paths=", "--paths "))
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
        "chunk_size": res.diagnostics.chunk_size,
        "exact_source": res.exact.source,
    }
    try:
        write_ensemble(out, res, attrs, max_samples=args.max_samples)
    except OSError as exc:
        return _err(f"--out {out}: {exc.strerror or exc}")
    mom, exact = res.moments, res.exact
    print(f"wrote {out} ({res.n_paths} paths, s = {res.s.tolist()})")
    print(f"{'s':>8} {'<Theta>':>11} {'exact':>11} {'Var':>11} {'exact':>11} {'z(var)':>7}")
    for k, sk in enumerate(res.s):
        print(
            f"{sk:8.3g} {mom.mean[k]:11.4e} {exact.mean[k]:11.4e} "
            f"{mom.var[k]:11.4e} {exact.var[k]:11.4e} {res.z_var[k]:7.2f}"
        )
    if not args.no_plot:
        plot_ensemble(out, params, res)
        print(f"wrote {out.with_suffix('.png')} and {out.with_suffix('.pdf')}")
    return 0
