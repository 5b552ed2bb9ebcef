"""bridgestat study: the paper's numbers under a matrix of readings, side by side.

    bridgestat study paper/study/specs/screening.toml --out out/screening --workers 2
    bridgestat study SPEC.toml --out DIR --resume            # continue / reuse cells
    bridgestat study SPEC.toml --out DIR --scheduler tcp://host:8786
    bridgestat study --conclude paper/study/screening paper/study/finalists --out DIR

SPEC.toml lists sources of packings (simulator readings: RestructureParams overrides,
N, configurations, seeds, Phi by amplitude, a calibration table, or calibrate (the
reading's own Phi(A) measured first); DEM pours by LAMMPS; packing
files; run files) and identification conventions (recorded history or inferred
triplets with a rule of sim.bridges.triplets.TRIPLET_RULES and max_rise; axis and
end-to-end rules; AnalysisOptions overrides); see validation.study.spec for every key.
The whole SPEC is checked before anything runs.

Writes DIR/study.csv (long format: source, convention, phi, quantity, value, stderr;
phi "pooled" = the reading's headline numbers over all Phi), DIR/study.md (the table,
the spread of each quantity across readings, the joint-match ranking against the
paper's table) and DIR/study_*.png/pdf. Chains go to DIR/runs (resumed after a kill),
pours to DIR/pours, per-cell results to DIR/cells (a complete cell is never
recomputed). A finished DIR is refused unless --resume or --force.

--conclude CSV_OR_DIR... runs nothing: it reads finished study tables (study.csv, or
folders holding one with the spec.toml beside it) and writes DIR/conclusion.md and
DIR/conclusion.pdf: which of the paper's numbers are robust across the readings, which
move and by how much, simulator and DEM packings apart, the best joint match, and
whether any reading gives p, sigma_eq^2, tau and Z together
(validation.study.conclusion; `bridgestat paper --study` puts the same into the report).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Run a matrix of readings (sources x conventions x Phi) and score them against the paper"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", nargs="?", default=None, help="the study's SPEC file (TOML)")
    parser.add_argument(
        "--conclude",
        nargs="+",
        action="extend",
        default=None,
        metavar="CSV_OR_DIR",
        help="instead of running a SPEC: conclude on finished study tables (study.csv or "
        "their folders) into --out (conclusion.md, conclusion.pdf)",
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://...)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="reuse complete cells of DIR")
    mode.add_argument(
        "--force", action="store_true", help="recompute every cell (old cells moved aside)"
    )
    parser.add_argument("--no-figures", action="store_true", help="write the tables only")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _conclude(args: argparse.Namespace) -> int:
    from validation.study.conclusion import write_conclusion

    if args.spec is not None:
        print("bridgestat study: give a SPEC or --conclude, not both", file=sys.stderr)
        return 2
    try:
        md, pdf, res = write_conclusion(
            args.conclude, args.out, force=args.force, what="--conclude"
        )
    except (FileExistsError, ValueError) as exc:
        print(f"bridgestat study: {exc}", file=sys.stderr)
        return 2
    n = f"{len(res.readings)} readings of {len(res.tables)} studies"
    print(f"bridgestat study: {n} -> {md}, {pdf}")
    for line in res.summary():
        print(f"  {line}")
    return 0


def run(args: argparse.Namespace) -> int:
    from validation.study import SpecError, load_spec, run_study

    if args.conclude is not None:
        return _conclude(args)
    if args.spec is None:
        print("bridgestat study: give a SPEC file (or --conclude CSV_OR_DIR...)", file=sys.stderr)
        return 2
    if args.workers < 1:
        print("bridgestat study: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        print(f"bridgestat study: {args.spec}: {exc}", file=sys.stderr)
        return 2
    try:
        res = run_study(
            spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            force=args.force,
            progress=not args.no_progress,
            make_figures=not args.no_figures,
        )
    except (FileExistsError, ValueError, ImportError) as exc:
        print(f"bridgestat study: {exc}", file=sys.stderr)
        return 2
    print(
        f"bridgestat study: {len(res.computed)} computed, {len(res.reused)} reused, "
        f"{len(res.failures)} failed -> {res.out / 'study.md'}"
    )
    if res.scores:
        b = res.scores[0]
        print(f"  best joint match: {b.source} / {b.convention}, chi^2 = {b.chi2:.1f}")
    for k, v in res.failures.items():
        print(f"  failed {k}: {v}", file=sys.stderr)
    return 1 if res.failures else 0
