"""bridgestat simulate: run steady-state restructuring chains and store configurations (HDF5).

One chain:

    bridgestat simulate --n 2200 --phi 0.58 --configs 100 --seed 1 --out run.h5
    bridgestat simulate --n 2200 --amplitude 0.3 --configs 100 --seed 1 --out run.h5

The chain warms up until the steady state is detected, measures the autocorrelation
time of Phi and stores a configuration every ceil(2 tau) cycles (or every --every
cycles). --phi picks the amplitude from a calibration table (--calibration FILE; if the
file does not exist it is measured first and written there; default
<out dir>/calibration_n<N>.json).

A killed run continues with --resume (identical, configuration by configuration, to an
uninterrupted run). An existing output is refused unless --resume, or --force, which
moves the old file aside to <stem>.old-<UTC time>.h5 (nothing stored is ever deleted or
overwritten).

Ensembles: comma lists (--n 500,2200 --phi 0.56,0.58 --seed 1,2,3) or --sweep FILE
(JSON/TOML, see sim.chains.ensemble) run one chain per combination into the directory --out,
in --workers local processes, or on a Dask cluster with --scheduler tcp://host:8786.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

HELP = "Run steady-state restructuring chains and store configurations (HDF5)"

DEFAULT_CALIBRATION_AMPLITUDES = "0.05,0.1,0.15,0.2,0.3"


def _list(kind: type) -> Any:
    def parse(text: str) -> list[Any]:
        try:
            vals = [kind(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated list of {kind.__name__}, got {text!r}"
            ) from None
        if not vals:
            raise argparse.ArgumentTypeError("empty list")
        return vals

    return parse


def add_params_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared with `bridgestat calibrate`: the restructuring parameters."""
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set a RestructureParams field (repeatable), e.g. --param mc_sweeps=500",
    )
    parser.add_argument(
        "--params-file", metavar="JSON", help="RestructureParams as JSON (to_dict layout)"
    )


def params_from_args(args: argparse.Namespace) -> Any:
    """`RestructureParams` from --params-file and --param KEY=VALUE (or None)."""
    if not args.param and not args.params_file:
        return None
    import dataclasses

    import sim

    d: dict[str, Any] = {}
    if args.params_file:
        with open(args.params_file) as fh:
            d.update(json.load(fh))
    fields = {f.name for f in dataclasses.fields(sim.RestructureParams)}
    for item in args.param:
        if "=" not in item:
            raise ValueError(f"--param {item!r}: expected KEY=VALUE")
        key, val = item.split("=", 1)
        key = key.strip()
        if key not in fields:
            raise ValueError(
                f"--param {key}: not a RestructureParams field "
                f"(fields: {', '.join(sorted(fields))})"
            )
        try:
            d[key] = json.loads(val)
        except json.JSONDecodeError:
            d[key] = val
    base = sim.RestructureParams().to_dict()
    base.update(d)
    return sim.RestructureParams.from_dict(base)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=_list(int), help="mobile spheres (comma list: ensemble)")
    ctrl = parser.add_mutually_exclusive_group()
    ctrl.add_argument("--phi", type=_list(float), help="target bulk volume fraction(s)")
    ctrl.add_argument("--amplitude", type=_list(float), help="shaking amplitude(s) A")
    parser.add_argument("--configs", type=int, help="configurations to store per chain")
    parser.add_argument("--seed", type=_list(int), help="master seed(s) (>= 0)")
    parser.add_argument("--out", required=True, help="run file (.h5); a directory for ensembles")
    parser.add_argument("--lx", type=float, help="cell width (default from N)")
    parser.add_argument("--ly", type=float, help="cell depth (default from N)")
    parser.add_argument("--every", type=int, help="store every K cycles (default 2 tau_Phi)")
    parser.add_argument(
        "--warmup", type=int, help="fixed warm-up cycles (default: detect the steady state)"
    )
    parser.add_argument("--max-warmup", type=int, help="warm-up (and tau) budget in cycles (2000)")
    parser.add_argument(
        "--min-tau-cycles", type=int, help="steady cycles to measure tau on, at least (100)"
    )
    parser.add_argument("--window", type=int, help="steady-state test window in cycles (20)")
    parser.add_argument(
        "--spacing-factor",
        type=float,
        help="store every ceil(F tau_Phi) cycles (F = 2); larger F: less correlated samples",
    )
    add_params_arguments(parser)
    parser.add_argument("--calibration", help="calibration table (JSON) for --phi")
    parser.add_argument(
        "--calibration-amplitudes",
        type=_list(float),
        default=_list(float)(DEFAULT_CALIBRATION_AMPLITUDES),
        help=f"amplitudes measured when a calibration is needed ({DEFAULT_CALIBRATION_AMPLITUDES})",
    )
    parser.add_argument(
        "--calibration-cycles", type=int, default=120, help="cycles per calibration amplitude"
    )
    act = parser.add_mutually_exclusive_group()
    act.add_argument("--resume", action="store_true", help="continue an existing run file")
    act.add_argument("--force", action="store_true", help="move an existing file aside first")
    parser.add_argument("--sweep", help="sweep file (JSON or TOML) for an ensemble")
    parser.add_argument("--scheduler", help="Dask scheduler address (ensembles on a cluster)")
    parser.add_argument("--workers", type=int, help="local worker processes (ensembles)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _calibration_for(
    args: argparse.Namespace, n: int, lx: float | None, ly: float | None, params: Any, path: Path
) -> str:
    """Path of a calibration table matching (n, cell, params); measured if absent."""
    from sim.chains.calibrate import calibrate, matching_calibration

    if path.exists():
        matching_calibration(path, n=n, lx=lx, ly=ly, params=params)
        return str(path)
    print(
        f"bridgestat simulate: measuring the Phi(A) calibration for n = {n} into {path}",
        file=sys.stderr,
    )
    table = calibrate(
        n,
        args.calibration_amplitudes,
        seed=0,
        cycles=args.calibration_cycles,
        lx=lx,
        ly=ly,
        params=params,
        workers=min(2, len(args.calibration_amplitudes)),
        progress=not args.no_progress,
    )
    table.save(path)
    return str(path)


def _run(args: argparse.Namespace) -> int:
    from sim.chains.chain import (
        _check_n,
        check_amplitude,
        check_target_phi,
        run_chain,
        summarize_run,
    )

    # name a bad value before anything (a calibration, a deposit) runs
    for v in args.n or []:
        _check_n(v)
    for v in args.phi or []:
        check_target_phi(v)
    for v in args.amplitude or []:
        check_amplitude(v)

    params = params_from_args(args)
    progress = not args.no_progress
    out = Path(args.out)
    lists = [v for v in (args.n, args.phi, args.amplitude, args.seed) if v is not None]
    ensemble = args.sweep is not None or any(len(v) > 1 for v in lists)

    if ensemble:
        from sim.chains.ensemble import expand_sweep, load_sweep, run_ensemble

        if args.sweep:
            sweep = load_sweep(args.sweep)
            given = {
                k: v
                for k, v in (("n", args.n), ("seed", args.seed), ("configs", args.configs))
                if v is not None
            }
            if given:
                raise ValueError(
                    f"--sweep: set {', '.join(given)} in the sweep file, not on the command line"
                )
        else:
            sweep = {"n": args.n, "seed": args.seed, "configs": args.configs}
            if args.phi:
                sweep["phi"] = args.phi
            if args.amplitude:
                sweep["amplitude"] = args.amplitude
            for key in ("lx", "ly", "every", "warmup"):
                if getattr(args, key) is not None:
                    sweep[key] = getattr(args, key)
            for key in ("max_warmup", "window", "min_tau_cycles", "spacing_factor"):
                if getattr(args, key) is not None:
                    sweep[key] = getattr(args, key)
            if params is not None:
                sweep["params"] = params.to_dict()
            if args.calibration:
                sweep["calibration"] = args.calibration
        missing = [k for k in ("n", "seed", "configs") if sweep.get(k) is None]
        if missing:
            raise ValueError(f"missing {', '.join('--' + m for m in missing)}")
        if out.suffix.lower() in (".h5", ".hdf5"):
            raise ValueError(f"--out {out}: an ensemble writes a directory of run files")
        out.mkdir(parents=True, exist_ok=True)
        if "phi" in sweep and sweep.get("calibration") is None:
            p = sweep.get("params")
            import sim

            pobj = sim.RestructureParams.from_dict(p) if p else None
            ns = sweep["n"] if isinstance(sweep["n"], list) else [sweep["n"]]
            sweep["calibration"] = {
                str(n): _calibration_for(
                    args, n, sweep.get("lx"), sweep.get("ly"), pobj, out / f"calibration_n{n}.json"
                )
                for n in ns
            }
        specs = expand_sweep(sweep)
        results = run_ensemble(
            specs,
            out_dir=out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            force=args.force,
            progress=progress,
        )
        bad = [r for r in results if not r["ok"]]
        for r in results:
            state = "ok" if r["ok"] else f"FAILED: {r['error']}"
            extra = ""
            if r["ok"] and "phi_mean" in r:
                extra = (
                    f" Phi = {r['phi_mean']:.4f} +- {r['phi_se']:.4f}, Z = {r['Z_mean']:.3f},"
                    f" tau = {r['tau_phi']}, warm-up {r['warmup_cycles']}"
                )
            print(f"{r['file']}: {state}{extra}")
        print(f"summary: {out / 'ensemble_summary.json'}")
        return 1 if bad else 0

    # ---- one chain
    single = {
        k: (v[0] if v else None)
        for k, v in (
            ("n", args.n),
            ("seed", args.seed),
            ("phi", args.phi),
            ("amplitude", args.amplitude),
        )
    }
    calibration = None
    if single["phi"] is not None and not (args.resume and out.exists()):
        if single["n"] is None:
            raise ValueError("missing --n")
        cpath = (
            Path(args.calibration)
            if args.calibration
            else out.parent / f"calibration_n{single['n']}.json"
        )
        calibration = _calibration_for(args, single["n"], args.lx, args.ly, params, cpath)
    path = run_chain(
        out,
        n=single["n"],
        configs=args.configs,
        seed=single["seed"],
        lx=args.lx,
        ly=args.ly,
        amplitude=single["amplitude"],
        phi=single["phi"],
        calibration=calibration,
        params=params,
        every=args.every,
        warmup=args.warmup,
        max_warmup=args.max_warmup,
        window=args.window,
        min_tau_cycles=args.min_tau_cycles,
        spacing_factor=args.spacing_factor,
        resume=args.resume,
        force=args.force,
        progress=progress,
    )
    s = summarize_run(path)
    keys = (
        "configs",
        "cycles",
        "warmup_cycles",
        "tau_phi",
        "tau_phi_final",
        "spacing",
        "phi_mean",
        "phi_se",
        "Z_mean",
        "Z_se",
        "seconds_per_cycle",
        "unstable_per_cycle",
    )
    print(json.dumps({k: s.get(k) for k in keys}, indent=1))
    return 0


def run(args: argparse.Namespace) -> int:
    from sim.chains.chain import SteadyStateError
    from sim.chains.store import RunFileError

    try:
        return _run(args)
    except (ValueError, FileExistsError, FileNotFoundError, RunFileError) as exc:
        print(f"bridgestat simulate: error: {exc}", file=sys.stderr)
        return 2
    except SteadyStateError as exc:
        print(f"bridgestat simulate: {exc}", file=sys.stderr)
        return 3
