"""Output paths checked before any work: a named error instead of a late traceback.

Every command that writes checks each output first, with these functions, and only then
computes. A file output (`check_output_file`) needs an existing, writable parent folder
and must not be a folder; a folder output (`check_output_dir`) must not be a file, and
its nearest existing ancestor must be a writable folder (missing folders are created
later, by the work, as ``mkdir -p``). Writability is probed by creating and removing a
temporary entry (permission bits say nothing for root, and nothing for /proc or /sys),
so a check leaves nothing behind.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that cannot be written (named, found before any work)."""


def _probe(folder: Path, what: str, path: Path) -> None:
    try:
        d = tempfile.mkdtemp(prefix=".bridgestat-probe-", dir=folder)
        os.rmdir(d)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise OutputPathError(f"{what} {path}: cannot write in {folder} ({why})") from None


def check_output_file(path: str | os.PathLike[str], *, what: str = "--out") -> Path:
    """Check that the file ``path`` can be written (its folder exists and is writable, it is
    not itself a folder); returns it as a `Path`. Raises `OutputPathError`."""
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{what} {p}: is a folder, not a file")
    parent = p.parent
    if not parent.exists():
        raise OutputPathError(f"{what} {p}: folder {parent} does not exist (create it first)")
    if not parent.is_dir():
        raise OutputPathError(f"{what} {p}: {parent} is a file, not a folder")
    _probe(parent, what, p)
    return p


def check_output_dir(path: str | os.PathLike[str], *, what: str = "--out") -> Path:
    """Check that the folder ``path`` exists and is writable, or can be created (it is not a
    file, and its nearest existing ancestor is a writable folder); returns it as a
    `Path`. Creates nothing. Raises `OutputPathError`."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{what} {p}: is a file, not a folder")
    anc = p.absolute()
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise OutputPathError(f"{what} {p}: {anc} is a file, not a folder")
    _probe(anc, what, p)
    return p
