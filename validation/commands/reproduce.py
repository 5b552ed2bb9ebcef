"""bridgestat reproduce: the main job: simulate, analyse bridges, fit, compare with theory, plot.

Runs one steady-state chain per volume fraction (Phi = 0.56 and 0.58), finds the
bridges of every stored configuration, fits every law of the paper with bootstrap
errors over configurations, and writes into --out: results.json / results.md /
results.tex (the paper's numbers beside ours), bridges.csv, configs.csv and every
figure as PNG and PDF (figflin, figfall, figrlin, figrall, fig8, figgauss, figvar,
figzed, figphi, fignonlin, figazimuth).

Presets: smoke (seconds; for CI), quick (default: a few minutes, N = 1000, 20
configurations per Phi, reduced statistics), paper (N = 2200, 100 configurations per
Phi). A killed job resumes: run files in <out>/runs are continued, not redone.

Examples:
  bridgestat reproduce                          # quick preset into out/reproduce-quick
  bridgestat reproduce --preset paper --out out/paper-run
  bridgestat reproduce --from a.h5 b.h5 --out out/mine   # analyse stored runs
"""

from __future__ import annotations

import argparse
import sys

HELP = "The main job: simulate, analyse bridges, fit, compare with theory, plot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from validation.arguments import bootstrap_argument

    parser.add_argument(
        "--preset",
        choices=("smoke", "quick", "paper"),
        default="quick",
        help="size of the job (default quick: reduced statistics); with --from, the "
        "analysis options and bootstrap size of that preset",
    )
    parser.add_argument("--out", default=None, help="output folder (default out/reproduce-PRESET)")
    parser.add_argument(
        "--from",
        dest="runs",
        nargs="+",
        metavar="RUN",
        default=None,
        help="analyse these stored run files (HDF5, bridgestat simulate) instead of simulating",
    )
    parser.add_argument("--runs-dir", default=None, help="where new runs go (default OUT/runs)")
    parser.add_argument("--seed", type=int, default=1, help="master seed (default 1)")
    parser.add_argument(
        "--bootstrap",
        type=bootstrap_argument,
        default=None,
        metavar="B",
        help="bootstrap replicates over configurations (integer >= 0; default: the preset's)",
    )
    parser.add_argument(
        "--calibration",
        default=None,
        help="calibration table (bridgestat calibrate) to set each Phi by target",
    )
    parser.add_argument("--force", action="store_true", help="replace existing outputs in OUT")
    parser.add_argument("--no-figures", action="store_true", help="write the tables only")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from validation.report import summary
    from validation.reproduce import reproduce

    out = args.out or f"out/reproduce-{args.preset if not args.runs else 'from-runs'}"
    try:
        res = reproduce(
            out,
            preset=args.preset,
            runs=args.runs,
            runs_dir=args.runs_dir,
            seed=args.seed,
            n_boot=args.bootstrap,
            calibration=args.calibration,
            force=args.force,
            progress=not args.no_progress,
            make_figures=not args.no_figures,
        )
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"bridgestat reproduce: {exc}", file=sys.stderr)
        return 2
    print(f"results: {res.out_dir / 'results.md'}")
    print(summary(res.analysis))
    return 0
