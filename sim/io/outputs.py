"""Output paths checked before any work: a command that would fail to write its results
says so at once, by name, and leaves nothing behind.

A check *probes* the place (creates and removes a file there) rather than trusting
permission bits, which say yes to root for ``/proc`` and read-only mounts. The rules:

- an output **folder** may be created, but its parent must exist and be a folder;
  an existing file where the folder should be is refused; outputs already in it are
  refused unless ``force`` (they are replaced only when the work is done);
- an output **file** needs an existing parent folder; an existing file is refused
  unless ``force``; an existing folder at its path is refused.

`OutputFolder` creates the folder at the check (so that the probe is real) and removes
it again if the work fails before anything is written (`discard`).
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from collections.abc import Sequence
from pathlib import Path

__all__ = ["OutputFolder", "OutputPathError", "check_output_file", "prepare_output_folder"]


class OutputPathError(ValueError):
    """An output path that cannot be written (message names the path and the reason)."""


def _probe(folder: Path, what: str) -> None:
    """Create and remove a file in `folder`; `OutputPathError` if that fails."""
    probe = folder / f".bridgestat-probe-{uuid.uuid4().hex}"
    try:
        with open(probe, "x", encoding="utf-8"):
            pass
    except OSError as exc:
        raise OutputPathError(f"{what}: cannot write in {folder} ({exc.strerror or exc})") from None
    try:
        probe.unlink()
    except OSError:  # pragma: no cover - a folder that accepts files but not removals
        pass


def _parent_folder(path: Path, what: str) -> Path:
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise OutputPathError(f"{what}: the folder {parent} does not exist")
    if not parent.is_dir():
        raise OutputPathError(f"{what}: {parent} is a file, not a folder")
    return parent


def check_output_file(
    path: str | os.PathLike[str],
    *,
    force: bool = False,
    what: str = "--out",
    force_hint: str | None = "pass --force to overwrite",
) -> Path:
    """Check that `path` can be written as a file (module docstring); returns it.
    `force_hint` ends the message for an existing file (None: no way to overwrite)."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{what} {path} is a folder; give a file name")
    if path.exists() and not force:
        hint = f" ({force_hint})" if force_hint else ""
        raise OutputPathError(f"{what} {path} exists; nothing is overwritten{hint}")
    _probe(_parent_folder(path, f"{what} {path}"), f"{what} {path}")
    return path


@dataclasses.dataclass
class OutputFolder:
    """An output folder that passed `prepare_output_folder` (created when it was not there)."""

    path: Path
    created: bool

    def discard(self) -> None:
        """Remove the folder again if this check created it and it is still empty."""
        if self.created:
            try:
                self.path.rmdir()
            except OSError:
                pass


def prepare_output_folder(
    path: str | os.PathLike[str],
    files: Sequence[str],
    *,
    force: bool = False,
    what: str = "--out",
) -> OutputFolder:
    """Check (and create, if absent) the output folder `path` for `files` (module
    docstring). Call `OutputFolder.discard` if the work then fails."""
    path = Path(path)
    label = f"{what} {path}"
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{label} is a file; an output folder is expected")
    created = False
    if not path.exists():
        _parent_folder(path, label)
        try:
            path.mkdir()
        except OSError as exc:
            raise OutputPathError(
                f"{label}: cannot create the folder ({exc.strerror or exc})"
            ) from None
        created = True
    out = OutputFolder(path, created)
    try:
        existing = [str(path / f) for f in files if (path / f).exists()]
        if existing and not force:
            raise OutputPathError(f"{', '.join(existing)} exist(s); pass --force to overwrite")
        for f in files:
            if (path / f).is_dir():
                raise OutputPathError(f"{label}: {path / f} is a folder, not a file")
        _probe(path, label)
    except OutputPathError:
        out.discard()
        raise
    return out
