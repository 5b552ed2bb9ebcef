"""bridgestat calibrate: measure the steady-state volume fraction Phi(A) against shaking amplitude.

    bridgestat calibrate --n 2200 --amplitudes 0.05,0.1,0.3,0.5 --cycles 150 --out calib/

Runs one chain per amplitude from the same deposit (same per-cycle seeds), detects each
steady state and reports the mean bulk Phi and Z over the steady cycles with block
standard errors; writes calibration.json/.csv/.png/.pdf into --out (refusing to
overwrite). `bridgestat simulate --phi X --calibration DIR/calibration.json` then picks
the amplitude by interpolation; --target X here prints it (or says why it cannot).
"""

from __future__ import annotations

import argparse
import sys

from validation.commands.simulate import add_params_arguments, comma_list, params_from_args

HELP = "Measure the steady-state volume fraction Phi(A) against shaking amplitude"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, required=True, help="mobile spheres")
    parser.add_argument(
        "--amplitudes", type=comma_list(float), required=True, help="comma list of amplitudes A"
    )
    parser.add_argument("--cycles", type=int, default=150, help="cycles per amplitude")
    parser.add_argument("--seed", type=int, default=0, help="seed of deposit and cycles")
    parser.add_argument("--lx", type=float, help="cell width (default from N)")
    parser.add_argument("--ly", type=float, help="cell depth (default from N)")
    parser.add_argument("--window", type=int, default=10, help="steady-state test window")
    parser.add_argument("--workers", type=int, default=1, help="local processes")
    parser.add_argument("--out", help="directory for calibration.json/.csv/.png/.pdf")
    parser.add_argument(
        "--target", type=comma_list(float), help="also print the amplitude for these Phi targets"
    )
    add_params_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from sim import RunFileError
    from sim.chains.calibrate import amplitude_for_phi, calibrate
    from sim.chains.checks import check_target_phi

    try:
        targets = [check_target_phi(t) for t in args.target or []]  # before any work
        table = calibrate(
            args.n,
            args.amplitudes,
            seed=args.seed,
            cycles=args.cycles,
            lx=args.lx,
            ly=args.ly,
            params=params_from_args(args),
            window=args.window,
            workers=args.workers,
            progress=not args.no_progress,
            out_dir=args.out,
        )
    except (ValueError, OSError, RunFileError) as exc:
        print(f"bridgestat calibrate: error: {exc}", file=sys.stderr)
        return 2
    print(table.to_csv(), end="")
    if args.out:
        print(f"written: {args.out}/calibration.json, .csv, .png, .pdf")
    rc = 0
    for target in targets:
        try:
            print(f"Phi = {target}: amplitude A = {amplitude_for_phi(target, table):.4f}")
        except ValueError as exc:  # outside the measured range: the table says why
            print(f"Phi = {target}: {exc}", file=sys.stderr)
            rc = 1
    return rc
