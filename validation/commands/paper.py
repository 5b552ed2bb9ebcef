"""bridgestat paper: write the figures, the table, report.pdf and reproduction.tex into paper/.

Runs the main job (`bridgestat reproduce`, same presets and options) with its outputs
in --out (default paper/, runs in out/paper-runs-PRESET), or takes the outputs of a
finished `bridgestat reproduce` (--results DIR), and writes report.pdf (always: the
comparison table and every figure, matplotlib only) and reproduction.tex: a LaTeX
report that says what was computed and includes the comparison table (results.tex)
and every figure. With pdflatex installed it also builds reproduction.pdf (otherwise
it says so and skips it). Existing outputs are refused unless --force; output paths
are checked before any work.

Examples:
  bridgestat paper                              # quick preset
  bridgestat paper --preset paper
  bridgestat paper --results out/reproduce-quick --out paper
"""

from __future__ import annotations

import argparse
import sys

HELP = "Write the figures, table, report.pdf and reproduction.tex into paper/"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from validation.arguments import bootstrap_argument

    parser.add_argument("--out", default="paper", help="output folder (default paper/)")
    parser.add_argument(
        "--preset", choices=("smoke", "quick", "paper"), default="quick", help="size of the job"
    )
    parser.add_argument(
        "--results",
        default=None,
        metavar="DIR",
        help="use the outputs of a finished `bridgestat reproduce` in DIR instead of running",
    )
    parser.add_argument(
        "--from",
        dest="runs",
        nargs="+",
        metavar="RUN",
        default=None,
        help="analyse these stored run files instead of simulating",
    )
    parser.add_argument(
        "--runs-dir", default=None, help="where new runs go (default out/paper-runs-PRESET)"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--bootstrap",
        type=bootstrap_argument,
        default=None,
        metavar="B",
        help="bootstrap replicates over configurations (integer >= 0; default: the preset's)",
    )
    parser.add_argument("--calibration", default=None)
    parser.add_argument("--force", action="store_true", help="replace existing outputs")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from validation.paper import write_paper

    try:
        res = write_paper(
            args.out,
            results=args.results,
            preset=args.preset,
            runs=args.runs,
            runs_dir=args.runs_dir,
            seed=args.seed,
            n_boot=args.bootstrap,
            calibration=args.calibration,
            force=args.force,
            progress=not args.no_progress,
        )
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"bridgestat paper: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {res.report_pdf} (comparison table and {len(res.figures)} figures)")
    print(f"wrote {res.tex} ({len(res.figures)} figures, table results.tex)")
    if res.latex_pdf is not None:
        print(f"wrote {res.latex_pdf}")
    elif res.latex_message == "pdflatex not found":
        print("pdflatex not found: skipping reproduction.pdf (install TeX Live to build it)")
    else:
        print(f"bridgestat paper: {res.latex_message}", file=sys.stderr)
        return 1
    return 0
