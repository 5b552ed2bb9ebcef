"""Contact lists from other codes: LAMMPS local dumps (``compute property/local``,
``pair/local``) and plain text / CSV tables of particle-id pairs."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence

import numpy as np

from .frame import FormatError, _floats, _open_lines
from .lammps import _lammps_frames, _lammps_header, _pick

__all__ = ["FORCE_NAMES", "read_contact_forces", "read_contact_list", "read_contacts"]


_ID_NAMES = (
    ("patom1", "patom2"),
    ("id1", "id2"),
    ("atom1", "atom2"),
    ("i", "j"),
    ("id_i", "id_j"),
)


FORCE_NAMES = ("fn", "force", "fnorm", "normal_force", "f_n")
"""Header names (case-insensitive) recognised as the normal-force column of a contact list."""


@dataclasses.dataclass(frozen=True)
class _ContactTable:
    """The numeric body of a contact file: column names, values and each row's line."""

    path: str
    names: list[str]
    has_header: bool
    data: np.ndarray
    lines: np.ndarray  # 1-based line number of each row

    @property
    def width(self) -> int:
        return len(self.names)


def _by_timestep(path: str, lines: list[str], starts: list[int], timestep: str) -> int:
    """The frame of a multi-frame local dump whose TIMESTEP is ``timestep``."""
    found = [i0 for i0 in starts if i0 + 1 < len(lines) and lines[i0 + 1].strip() == timestep]
    if not found:
        have = [lines[i0 + 1].strip() for i0 in starts if i0 + 1 < len(lines)]
        shown = ", ".join(have[:8]) + (", ..." if len(have) > 8 else "")
        raise FormatError(
            f"{path}: no frame at timestep {timestep} (the particle frame's); its "
            f"{len(have)} frame(s) are at timesteps {shown}"
        )
    return found[-1]


def _read_table(path: str, frame: int, timestep: str | None = None) -> _ContactTable:
    lines = _open_lines(path)
    names: list[str] | None = None
    if any(ln.startswith("ITEM: TIMESTEP") for ln in lines[:5]):
        starts = _lammps_frames(path, lines)
        if timestep is not None and len(starts) > 1:
            i0 = _by_timestep(path, lines, starts, timestep)
        else:
            i0 = _pick(path, starts, frame) if len(starts) > 1 else starts[0]
        count, i, _ = _lammps_header(path, lines, i0, "ENTRIES")
        if i >= len(lines) or not lines[i].startswith("ITEM: ENTRIES"):
            raise FormatError(f"{path}:{i + 1}: truncated file or missing 'ITEM: ENTRIES' header")
        names = lines[i].split()[2:]
        first = i + 1
        rows = []
        for r in range(count):
            j = first + r
            if j >= len(lines) or lines[j].startswith("ITEM:"):
                raise FormatError(
                    f"{path}:{j + 1}: truncated file: 'ITEM: NUMBER OF ENTRIES' says {count}, "
                    f"found {r} entry lines"
                )
            rows.append(lines[j].split())
        line_no = np.arange(first + 1, first + 1 + count, dtype=np.int64)
    else:
        body = [
            (k, ln) for k, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")
        ]
        if body:
            toks0 = _split(body[0][1])
            try:
                [float(t) for t in toks0]
            except ValueError:
                names = toks0
                body = body[1:]
        rows = [_split(ln) for _, ln in body]
        line_no = np.array([k + 1 for k, _ in body], dtype=np.int64)
    has_header = names is not None
    width = len(names) if names else (len(rows[0]) if rows else 0)
    names = names or [f"column {k + 1}" for k in range(width)]
    data = _floats(path, rows, line_no, names) if rows else np.zeros((0, width))
    if width < 2:
        first_line = int(line_no[0]) if line_no.size else 1
        raise FormatError(f"{path}:{first_line}: a contact list needs two id columns")
    return _ContactTable(path, names, has_header, data, line_no)


def _split(line: str) -> list[str]:
    return line.replace(",", " ").split()


def _column_index(table: _ContactTable, c: int | str, what: str) -> int:
    """A column given by header name or 1-based position."""
    if isinstance(c, str) and not c.strip().isdigit():
        if c not in table.names:
            raise FormatError(
                f"{table.path}: no {what} column {c!r} (columns: {' '.join(table.names)})"
            )
        return table.names.index(c)
    k = int(c) - 1
    if not 0 <= k < table.width:
        raise FormatError(f"{table.path}: {what} column {c} out of range 1..{table.width}")
    return k


def _id_columns(
    table: _ContactTable, ids: np.ndarray, columns: Sequence[int | str] | None
) -> list[int]:
    if columns is not None:
        if len(columns) != 2:
            raise FormatError(f"{table.path}: contact_columns must name two columns, got {columns}")
        return [_column_index(table, c, "contact") for c in columns]
    low = [nm.lower() for nm in table.names]
    for a, b in _ID_NAMES:
        if a in low and b in low:
            return [low.index(a), low.index(b)]
    ints, known = [], []
    data = table.data
    for k in range(table.width):
        v = data[:, k]
        if not np.all(v == np.round(v)):
            continue
        if v.size and np.array_equal(v, np.arange(1, v.size + 1)) and table.width > 2:
            continue  # a running index column
        ints.append(k)
        if np.all(np.isin(v.astype(np.int64), ids)):
            known.append(k)
    # prefer columns of known ids; else integer columns (unknown ids named below)
    sel = known[:2] if len(known) >= 2 else ints[:2]
    if len(sel) != 2:
        raise FormatError(
            f"{table.path}: cannot find two particle-id columns among {' '.join(table.names)}; "
            "pass contact_columns (1-based positions or names)"
        )
    return sel


def _force_column(table: _ContactTable, force_column: int | str | None) -> int | None:
    """The force column: given, or detected by header name (`FORCE_NAMES`); None if absent."""
    if force_column is not None:
        return _column_index(table, force_column, "force")
    low = [nm.lower() for nm in table.names]
    for nm in FORCE_NAMES:
        if nm in low:
            return low.index(nm)
    return None


def _pair_indices(table: _ContactTable, sel: list[int], ids: np.ndarray) -> np.ndarray:
    """``(rows, 2)`` indices into `ids` of each row's two particles (file ids checked)."""
    pair_ids = table.data[:, sel]
    if not np.all(pair_ids == np.round(pair_ids)):
        r = int(np.argwhere(pair_ids != np.round(pair_ids))[0][0])
        raise FormatError(
            f"{table.path}:{int(table.lines[r])}: contact columns {sel[0] + 1},{sel[1] + 1} "
            "are not integer ids"
        )
    pair_ids = pair_ids.astype(np.int64)
    if ids.size == 0:
        if pair_ids.size:
            raise FormatError(f"{table.path}: contacts given for a packing without particles")
        return np.zeros((0, 2), np.int64)
    order = np.argsort(ids)
    pos = np.searchsorted(ids[order], pair_ids)
    pos = np.clip(pos, 0, ids.size - 1)
    found = ids[order][pos] == pair_ids
    if not np.all(found):
        r = int(np.argwhere(~found)[0][0])
        raise FormatError(
            f"{table.path}:{int(table.lines[r])}: contact {pair_ids[r].tolist()} names a "
            "particle id absent from the packing"
        )
    return order[pos]


def read_contacts(
    path: str | os.PathLike[str],
    *,
    ids: np.ndarray,
    columns: Sequence[int | str] | None = None,
    frame: int = -1,
) -> np.ndarray:
    """Contact list -> ``(M, 2)`` particle index pairs (indices into `ids`, the file ids
    of the packing's particles in order), each pair once, ``i < j``, sorted.

    Accepts a LAMMPS local dump (``ITEM: ENTRIES ...``, e.g. from ``compute
    property/local patom1 patom2``; the last frame by default) or a plain text / CSV
    table (an optional header line, whitespace or commas). The two id columns are
    `columns` (1-based positions or header names) or detected: header names
    ``patom1/patom2``, ``id1/id2``, ``atom1/atom2``, ``i/j``; else the first two
    columns whose values are all integers and all among `ids` (else the first two
    integer columns), skipping a running index column (1..M). Errors name the file
    line and the particle by its file id.
    """
    pairs, _ = read_contact_list(path, ids=ids, columns=columns, frame=frame, forces=False)
    return pairs


def read_contact_forces(
    path: str | os.PathLike[str],
    *,
    ids: np.ndarray,
    force_column: int | str | None = None,
    columns: Sequence[int | str] | None = None,
    frame: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """Contact list with the normal force of each contact -> ``(pairs, forces)``.

    `pairs` is what `read_contacts` returns (``(M, 2)`` int64 indices into `ids`) and
    `forces` the ``(M,)`` float64 force of each pair, in the file's units. The force
    column is `force_column` (a header name such as ``c_pl[2]`` or ``fn``, or a 1-based
    position) or detected by header name (`FORCE_NAMES`: ``fn``, ``force``, ``fnorm``,
    ``normal_force``, ``f_n``); `FormatError` if there is none. A pair listed twice
    (both orders, or ghost copies) must carry the same force; forces must be finite.
    """
    pairs, forces = read_contact_list(
        path, ids=ids, columns=columns, frame=frame, force_column=force_column, forces=True
    )
    assert forces is not None
    return pairs, forces


def read_contact_list(
    path: str | os.PathLike[str],
    *,
    ids: np.ndarray,
    columns: Sequence[int | str] | None = None,
    force_column: int | str | None = None,
    frame: int = -1,
    forces: bool | None = None,
    timestep: str | int | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Contact pairs and, when asked or available, their normal forces.

    A multi-frame LAMMPS local dump is read at frame `frame` (Python index, default the
    last), or, when `timestep` is given (the particle frame's TIMESTEP), at the frame of
    that timestep (a named error when there is none), so that particles and contacts
    are of the same instant. A single-frame file is read whatever its timestep.

    ``forces=True``: the force column is required (`read_contact_forces`);
    ``forces=False``: forces are not read (`read_contacts`); ``forces=None`` (default):
    read when `force_column` is given or a header names a force column (`FORCE_NAMES`),
    else ``None``.
    """
    path = os.fspath(path)
    ids = np.asarray(ids, dtype=np.int64)
    table = _read_table(path, frame, None if timestep is None else str(timestep).strip())
    sel = _id_columns(table, ids, columns)
    fcol = None
    if forces is not False:
        fcol = _force_column(table, force_column)
        if fcol is None and forces:
            raise FormatError(
                f"{path}: no force column among {' '.join(table.names)} (looked for "
                f"{', '.join(FORCE_NAMES)}); pass force_column (a header name or 1-based "
                "position)"
            )
        if fcol is not None and fcol in sel:
            raise FormatError(
                f"{path}: the force column {table.names[fcol]!r} is one of the id columns"
            )
    idx = _pair_indices(table, sel, ids)
    keep = idx[:, 0] != idx[:, 1]
    idx = np.sort(idx[keep], axis=1)
    if fcol is None:
        pairs = np.unique(idx, axis=0) if idx.size else np.zeros((0, 2), np.int64)
        return pairs, None
    f = table.data[keep, fcol]
    rows = table.lines[keep]
    bad = ~np.isfinite(f)
    if np.any(bad):
        r = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"{path}:{int(rows[r])}: force {f[r]} in column {table.names[fcol]!r} is not finite"
        )
    if idx.size == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.float64)
    pairs, first, inverse = np.unique(idx, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    out = f[first].astype(np.float64)
    differ = np.flatnonzero(np.abs(f - out[inverse]) > 1e-12 * np.maximum(np.abs(f), 1.0))
    if differ.size:
        r = int(differ[0])
        r0 = int(first[inverse[r]])
        raise FormatError(
            f"{path}:{int(rows[r])}: contact {ids[idx[r]].tolist()} (file ids) is listed again "
            f"with force {float(f[r])!r}, line {int(rows[r0])} gives {float(f[r0])!r}"
        )
    return pairs.astype(np.int64), out
