"""Which reader reads a file: the format names, detection from the extension, and
`read_frame`, one frame with the right reader."""

from __future__ import annotations

import os
from collections.abc import Sequence

from .extxyz import read_extxyz
from .frame import ExternalFrame, FormatError
from .gsd import read_gsd
from .lammps import read_lammps_dump
from .table import read_csv

__all__ = ["FORMATS", "detect_format", "read_frame"]

FORMATS = ("lammps-dump", "extxyz", "gsd", "csv")
_EXTENSIONS = {
    ".dump": "lammps-dump",
    ".lammpstrj": "lammps-dump",
    ".lammps": "lammps-dump",
    ".liggghts": "lammps-dump",
    ".xyz": "extxyz",
    ".extxyz": "extxyz",
    ".gsd": "gsd",
    ".csv": "csv",
}


def detect_format(path: str | os.PathLike[str]) -> str:
    """Format name from the file extension (`FORMATS`)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext in _EXTENSIONS:
        return _EXTENSIONS[ext]
    name = os.path.basename(os.fspath(path)).lower()
    if "dump" in name or "lammpstrj" in name:
        return "lammps-dump"
    raise FormatError(
        f"{path}: cannot tell the format from the extension {ext!r}; pass format= one of {FORMATS}"
    )


def read_frame(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    frame: int = -1,
    rescale: bool = True,
    box: Sequence[float] | None = None,
    base_column: str | None = None,
) -> ExternalFrame:
    """Read one frame with the reader for `format` (default: from the extension).

    `box` and `base_column` are for CSV tables (`read_csv`); other formats state their
    box, and their per-particle columns are looked up by `sim.io.base.choose_base`."""
    fmt = format or detect_format(path)
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    if fmt == "lammps-dump":
        return read_lammps_dump(path, frame=frame, rescale=rescale)
    if fmt == "gsd":
        return read_gsd(path, frame=frame, rescale=rescale)
    if fmt == "extxyz":
        return read_extxyz(path, frame=frame, rescale=rescale)
    return read_csv(path, box=box, rescale=rescale, base_column=base_column)
