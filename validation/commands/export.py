"""bridgestat export: export a stored configuration to GSD or extended XYZ.

    bridgestat export run.h5 --config 3 --format gsd --out frame.gsd
    bridgestat export run.h5 --config 3 --out frame.xyz

Writes configuration K of a run file (sim.load_run) for OVITO / freud, with per-particle
properties: is_base, stable, and the bridge membership from sim.find_bridges (bridge id,
-1 outside bridges, and the size of the sphere's bridge, 0 outside). Writers are
sim.write_gsd / sim.write_extxyz. The format is --format or the extension of --out (a
mismatch is refused). The output is checked before any work (its folder must exist and
take files) and never overwritten.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "Export a stored configuration to GSD or extended XYZ"

#: output format -> the extensions its files take
FORMAT_EXTENSIONS = {"gsd": (".gsd",), "xyz": (".xyz", ".extxyz")}


def output_format(out: Path, fmt: str | None) -> str:
    """The format to write: --format, which must fit the extension of --out; else the
    format of that extension."""
    ext = out.suffix.lower()
    by_ext = next((f for f, exts in FORMAT_EXTENSIONS.items() if ext in exts), None)
    if fmt is None:
        if by_ext is None:
            raise ValueError(
                f"--out {out}: cannot tell the format from the extension {ext!r}; name the "
                "file .gsd, .xyz or .extxyz, or pass --format"
            )
        return by_ext
    if by_ext != fmt:
        raise ValueError(
            f"--format {fmt} does not fit --out {out} (a {fmt} file is named "
            f"{' or '.join('*' + e for e in FORMAT_EXTENSIONS[fmt])})"
        )
    return fmt


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_file", help="run file written by `bridgestat simulate`")
    parser.add_argument("--config", type=int, default=-1, help="configuration (default: last)")
    parser.add_argument(
        "--format",
        choices=tuple(FORMAT_EXTENSIONS),
        default=None,
        help="output format (default: from the extension of --out: .gsd, .xyz/.extxyz)",
    )
    parser.add_argument("--out", required=True, help="output file")
    parser.add_argument("--no-bridges", action="store_true", help="skip the bridge analysis")


def properties(packing, *, bridges: bool = True) -> dict:  # noqa: ANN001
    """Per-particle properties exported with a configuration."""
    import numpy as np

    import sim

    props = {
        "is_base": packing.is_base.astype(np.int32),
        "stable": packing.stable.astype(np.int32),
    }
    if bridges:
        cat = sim.find_bridges(packing)
        labels = np.asarray(cat.labels, dtype=np.int32)
        sizes = np.zeros(packing.n, dtype=np.int32)
        if len(cat):
            per = np.bincount(labels[labels >= 0], minlength=len(cat))
            sizes[labels >= 0] = per[labels[labels >= 0]]
        props["bridge"] = labels
        props["bridge_size"] = sizes
    return props


def run(args: argparse.Namespace) -> int:
    try:
        import sim
        from sim.chains.store import RunFileError
        from validation.outputs import check_output_file

        out = Path(args.out)
        fmt = output_format(out, args.format)
        if not Path(args.run_file).exists():
            raise FileNotFoundError(f"{args.run_file}: no such file")
        check_output_file(out)
        if out.exists():
            raise FileExistsError(f"--out {out} exists; nothing is overwritten")
        run_ = sim.load_run(args.run_file)
        if len(run_) == 0:
            raise ValueError(f"{args.run_file}: no configuration stored yet")
        k = args.config if args.config >= 0 else len(run_) + args.config
        if not 0 <= k < len(run_):
            raise ValueError(
                f"--config {args.config}: the run has configurations 0..{len(run_) - 1}"
            )
        packing = run_[k]
        props = properties(packing, bridges=not args.no_bridges)
        if fmt == "gsd":
            sim.write_gsd(packing, out, properties=props)
        else:
            sim.write_extxyz(packing, out, properties=props)
    except (ValueError, FileExistsError, FileNotFoundError, RunFileError) as exc:
        print(f"bridgestat export: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{out}: configuration {k} of {args.run_file} (cycle {run_.cycles[k]}), "
        f"properties {', '.join(props)}"
    )
    return 0
