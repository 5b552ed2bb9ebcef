"""bridgestat paper: write the figures, the table, report.pdf and reproduction.tex into paper/.

Runs the main job (`bridgestat reproduce`, same presets and options) with its outputs
in --out (default paper/, runs in out/paper-runs-PRESET), or takes the outputs of a
finished `bridgestat reproduce` (--results DIR), and writes report.pdf (always: the
comparison table and every figure, matplotlib only) and reproduction.tex: a LaTeX
report that says what was computed and includes the comparison table (results.tex)
and every figure. With pdflatex installed it also builds reproduction.pdf (otherwise
it says so and skips it). With --study (study.csv tables of `bridgestat study`, or
their folders) the conclusion computed from them (what is robust across the readings,
what moves, the best joint match, whether any reading gives p, sigma_eq^2, tau and Z
together) is added to report.pdf and reproduction.tex and written to
study_conclusion.md. Existing outputs are refused unless --force; output paths and
study tables are checked before any work.

Examples:
  bridgestat paper                              # quick preset
  bridgestat paper --preset paper
  bridgestat paper --results out/reproduce-quick --out paper
  bridgestat paper --results paper --out paper --force \\
      --study paper/study/screening paper/study/collectivity paper/study/finalists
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
    parser.add_argument(
        "--study",
        nargs="+",
        action="extend",
        default=None,
        metavar="CSV_OR_DIR",
        help="study.csv tables of `bridgestat study` (or folders holding one): add their "
        "conclusion to the report (repeatable)",
    )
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
            study=args.study,
            force=args.force,
            progress=not args.no_progress,
        )
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"bridgestat paper: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {res.report_pdf} (comparison table and {len(res.figures)} figures)")
    print(f"wrote {res.tex} ({len(res.figures)} figures, table results.tex)")
    if res.conclusion is not None:
        c = res.conclusion
        best = "none" if c.best is None else f"{c.best.label} (chi^2 = {c.best.score.chi2:.1f})"
        head = (
            "yes: " + ", ".join(r.label for r in c.headline_matches) if c.headline_matches else "no"
        )
        print(
            f"wrote {res.conclusion_md} ({len(c.readings)} readings of {len(c.tables)} studies; "
            f"robust: {', '.join(c.robust()) or 'none'}; best joint match: {best}; "
            f"p, sigma_eq^2, tau and Z together: {head})"
        )
    if res.latex_pdf is not None:
        print(f"wrote {res.latex_pdf}")
    elif res.latex_message == "pdflatex not found":
        print("pdflatex not found: skipping reproduction.pdf (install TeX Live to build it)")
    else:
        print(f"bridgestat paper: {res.latex_message}", file=sys.stderr)
        return 1
    return 0
