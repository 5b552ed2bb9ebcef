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


def comma_list(kind: type) -> Any:
    """An argparse type: a comma-separated list of `kind` values."""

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


def _params_file(path: str) -> dict[str, Any]:
    try:
        with open(path) as fh:
            text = fh.read()
    except FileNotFoundError:
        raise FileNotFoundError(f"--params-file {path}: no such file") from None
    except OSError as exc:
        raise ValueError(f"--params-file {path}: cannot read it ({exc.strerror or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"--params-file {path}: invalid JSON at line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg}"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(
            f"--params-file {path}: expected a JSON object of RestructureParams fields "
            f'(e.g. {{"mc_sweeps": 500}}), got a JSON {type(data).__name__}'
        )
    return data


def params_from_args(args: argparse.Namespace) -> Any:
    """`RestructureParams` from --params-file and --param KEY=VALUE (or None)."""
    if not args.param and not args.params_file:
        return None
    import dataclasses

    from sim import RestructureParams

    d: dict[str, Any] = _params_file(args.params_file) if args.params_file else {}
    fields = {f.name for f in dataclasses.fields(RestructureParams)}
    unknown = sorted(set(d) - fields)
    if unknown:
        raise ValueError(
            f"--params-file {args.params_file}: not RestructureParams field(s) "
            f"{', '.join(unknown)} (fields: {', '.join(sorted(fields))})"
        )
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
    return RestructureParams(**d)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=comma_list(int), help="mobile spheres (comma list: ensemble)")
    ctrl = parser.add_mutually_exclusive_group()
    ctrl.add_argument("--phi", type=comma_list(float), help="target bulk volume fraction(s)")
    ctrl.add_argument("--amplitude", type=comma_list(float), help="shaking amplitude(s) A")
    parser.add_argument("--configs", type=int, help="configurations to store per chain")
    parser.add_argument("--seed", type=comma_list(int), help="master seed(s) (>= 0)")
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
        type=comma_list(float),
        default=comma_list(float)(DEFAULT_CALIBRATION_AMPLITUDES),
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
    parser.add_argument(
        "--threads",
        type=int,
        help="threads of the MC in this process: its tiles when a packing has more than "
        "mc_block mobile spheres, else a second thread drawing its trials ahead "
        "(default: all cores; ensemble workers take cores / workers each); no result "
        "depends on it",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _keywords(args: argparse.Namespace, params: Any) -> dict[str, Any]:
    """The command-line options as the keywords of `sim.ChainSpec.from_keywords` (the
    same names; the comma lists --n, --seed, --phi, --amplitude as given)."""
    return {
        "n": args.n,
        "seed": args.seed,
        "phi": args.phi,
        "amplitude": args.amplitude,
        "configs": args.configs,
        "lx": args.lx,
        "ly": args.ly,
        "every": args.every,
        "warmup": args.warmup,
        "max_warmup": args.max_warmup,
        "window": args.window,
        "min_tau_cycles": args.min_tau_cycles,
        "spacing_factor": args.spacing_factor,
        "params": params,
    }


def _calibration(args: argparse.Namespace, path: Path, **system: Any) -> Any:
    """The calibration table at `path`, measured there first when it does not exist."""
    from sim.chains.calibrate import calibration_for

    if not path.exists():
        if not path.parent.is_dir():
            raise FileNotFoundError(f"--calibration {path}: directory {path.parent} does not exist")
        print(
            f"bridgestat simulate: measuring the Phi(A) calibration for n = {system['n']} "
            f"into {path}",
            file=sys.stderr,
        )
    return calibration_for(
        path,
        amplitudes=args.calibration_amplitudes,
        cycles=args.calibration_cycles,
        workers=min(2, len(args.calibration_amplitudes)),
        progress=not args.no_progress,
        **system,
    )


def _one_chain(args: argparse.Namespace, kw: dict[str, Any], out: Path) -> int:
    from sim import ChainSpec, run_chain, summarize_run
    from sim.chains.store import check_run_output

    progress = not args.no_progress
    kw = {k: (v[0] if isinstance(v, list) else v) for k, v in kw.items()}
    if args.resume:
        if not out.exists():
            raise FileNotFoundError(
                f"--out {out}: no such run file to resume (leave out --resume to start it)"
            )
        path = run_chain(out, resume=True, progress=progress, **kw)
    else:
        check_run_output(out)  # before a calibration or a deposit runs
        if kw["phi"] is not None:
            # every other setting is named before the calibration (minutes) runs
            ChainSpec.from_keywords(**{**kw, "phi": None})
            cpath = (
                Path(args.calibration)
                if args.calibration
                else out.parent / f"calibration_n{kw['n']}.json"
            )
            system = {"n": kw["n"], "lx": kw["lx"], "ly": kw["ly"], "params": kw["params"]}
            kw["calibration"] = _calibration(args, cpath, **system)
        spec = ChainSpec.from_keywords(**kw)
        path = run_chain(spec, out, force=args.force, progress=progress)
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


def _ensemble(args: argparse.Namespace, kw: dict[str, Any], out: Path) -> int:
    from sim.chains.checks import check_n, check_target_phi
    from sim.chains.ensemble import expand_sweep, load_sweep, run_ensemble
    from sim.chains.store import check_output_dir

    if out.suffix.lower() in (".h5", ".hdf5"):
        raise ValueError(f"--out {out}: an ensemble writes a directory of run files")
    check_output_dir(out)
    if args.sweep:
        sweep = load_sweep(args.sweep)
        given = [k for k in ("n", "seed", "configs") if kw[k] is not None]
        if given:
            raise ValueError(
                f"--sweep: set {', '.join(given)} in the sweep file, not on the command line"
            )
    else:
        sweep = {k: v for k, v in kw.items() if v is not None}
        if args.calibration:
            sweep["calibration"] = args.calibration
        missing = [k for k in ("n", "seed", "configs") if sweep.get(k) is None]
        if missing:
            raise ValueError(f"missing {', '.join('--' + m for m in missing)}")
    ns = sweep["n"] if isinstance(sweep.get("n"), list) else [sweep.get("n")]
    for n in ns:
        check_n(n)
    phis = sweep.get("phi")
    for phi in phis if isinstance(phis, list) else [] if phis is None else [phis]:
        check_target_phi(phi)
    if "phi" in sweep and sweep.get("calibration") is None:
        out.mkdir(exist_ok=True)
        system = {"lx": sweep.get("lx"), "ly": sweep.get("ly"), "params": sweep.get("params")}
        sweep["calibration"] = {
            str(n): _calibration(args, out / f"calibration_n{n}.json", n=n, **system) for n in ns
        }
    results = run_ensemble(
        expand_sweep(sweep),
        out_dir=out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        force=args.force,
        progress=not args.no_progress,
    )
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
    return 1 if any(not r["ok"] for r in results) else 0


def _run(args: argparse.Namespace) -> int:
    if args.threads is not None:
        from sim.engine.restructure import set_mc_threads

        set_mc_threads(args.threads, "--threads")
    kw = _keywords(args, params_from_args(args))
    out = Path(args.out)
    lists = [v for v in (args.n, args.phi, args.amplitude, args.seed) if v is not None]
    if args.sweep is not None or any(len(v) > 1 for v in lists):
        return _ensemble(args, kw, out)
    return _one_chain(args, kw, out)


def run(args: argparse.Namespace) -> int:
    from sim import RunFileError, SteadyStateError

    try:
        return _run(args)
    except (ValueError, OSError, RunFileError) as exc:
        print(f"bridgestat simulate: error: {exc}", file=sys.stderr)
        return 2
    except SteadyStateError as exc:
        print(f"bridgestat simulate: {exc}", file=sys.stderr)
        return 3
