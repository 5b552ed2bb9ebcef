"""Extended XYZ files (OVITO, ASE): reader and writer."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping

import numpy as np

from ..packing import Packing
from .frame import (
    ExternalFrame,
    FormatError,
    _check_properties,
    _check_unique_ids,
    _finish,
    _open_lines,
    _refuse_existing,
)

__all__ = ["read_extxyz", "write_extxyz"]

_KV = re.compile(r'(\w+)=("([^"]*)"|(\S+))')


def _parse_comment(line: str) -> dict[str, str]:
    return {
        m.group(1).lower(): (m.group(3) if m.group(3) is not None else m.group(4))
        for m in _KV.finditer(line)
    }


def read_extxyz(
    path: str | os.PathLike[str], *, frame: int = -1, rescale: bool = True
) -> ExternalFrame:
    """A frame of an extended XYZ file: ``Lattice="ax ay az bx by bz cx cy cz"``
    (orthorhombic only), ``Properties=name:type:ncols:...`` (types S, R, I, L), ``pbc``.
    Positions ``pos``; ``radius`` or ``diameter`` (else 1); base flag from an
    ``is_base`` property, or species ``B`` / ``base``; files written by `write_extxyz`
    also carry ``stable`` and ``supports``. Without a Lattice x and y are non-periodic."""
    path = os.fspath(path)
    lines = _open_lines(path)
    starts = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        try:
            cnt = int(lines[i].strip())
        except ValueError:
            raise FormatError(
                f"{path}:{i + 1}: expected the number of atoms, got {lines[i]!r}"
            ) from None
        if i + 2 + cnt > len(lines):
            raise FormatError(
                f"{path}:{len(lines)}: truncated file: the frame at line {i + 1} declares {cnt} "
                f"atoms, found {max(len(lines) - i - 2, 0)} atom lines"
            )
        starts.append((i, cnt))
        i += 2 + cnt
    if not starts:
        raise FormatError(f"{path}:1: empty extended XYZ file")
    try:
        i0, n = starts[frame]
    except IndexError:
        raise FormatError(
            f"{path}: frame {frame} requested, the file has {len(starts)} frame(s)"
        ) from None
    kv = _parse_comment(lines[i0 + 1])
    spec = kv.get("properties", "species:S:1:pos:R:3")
    parts = spec.split(":")
    if len(parts) % 3:
        raise FormatError(f"{path}:{i0 + 2}: malformed Properties= {spec!r}")
    cols: dict[str, tuple[str, int, int]] = {}
    c = 0
    for k in range(0, len(parts), 3):
        nm, ty, nc = parts[k], parts[k + 1].upper(), parts[k + 2]
        if ty not in "SRIL" or not nc.isdigit():
            raise FormatError(f"{path}:{i0 + 2}: malformed Properties= entry {nm}:{ty}:{nc}")
        cols[nm.lower()] = (ty, c, int(nc))
        c += int(nc)
    width = c
    if "pos" not in cols:
        raise FormatError(f"{path}:{i0 + 2}: missing column 'pos' in Properties= {spec!r}")
    rows = [lines[i0 + 2 + r].split() for r in range(n)]
    for r, toks in enumerate(rows):
        if len(toks) != width:
            raise FormatError(
                f"{path}:{i0 + 3 + r}: expected {width} values (Properties={spec}), "
                f"found {len(toks)}"
            )
    table = np.array(rows, dtype=object).reshape(n, width)

    def column(name: str) -> np.ndarray:
        ty, c0, nc = cols[name]
        block = table[:, c0 : c0 + nc]
        if ty == "S":
            return block[:, 0].astype(str)
        if ty == "L":
            up = np.char.upper(block.astype(str))
            ok = np.isin(up, ["T", "F", "TRUE", "FALSE", "1", "0"])
            if not np.all(ok):
                r = int(np.argwhere(~ok)[0][0])
                raise FormatError(f"{path}:{i0 + 3 + r}: non-logical value in column {name!r}")
            v = np.isin(up, ["T", "TRUE", "1"])
        else:
            try:
                v = block.astype(np.float64)
            except ValueError:
                for r in range(n):
                    for t in block[r]:
                        try:
                            float(t)
                        except ValueError:
                            raise FormatError(
                                f"{path}:{i0 + 3 + r}: non-numeric value {t!r} in column {name!r}"
                            ) from None
                raise
            if ty == "I":
                v = v.astype(np.int64)
        return v[:, 0] if nc == 1 else v

    pts = column("pos")
    if "radius" in cols:
        diam = 2.0 * column("radius")
    elif "diameter" in cols:
        diam = column("diameter")
    else:
        diam = np.ones(n)
    species = column("species") if "species" in cols else None
    is_base = column("is_base").astype(bool) if "is_base" in cols else None
    if is_base is None and species is not None and np.any(np.isin(species, ["B", "base"])):
        is_base = np.isin(species, ["B", "base"])
    stable = column("stable").astype(bool) if "stable" in cols else None
    supports = column("supports").astype(np.int64) if "supports" in cols else None
    if supports is not None and supports.shape != (n, 3):
        raise FormatError(f"{path}:{i0 + 2}: 'supports' must have 3 columns")
    line_no = np.arange(i0 + 3, i0 + 3 + n, dtype=np.int64)
    ids = column("id").astype(np.int64) if "id" in cols else np.arange(n, dtype=np.int64)
    _check_unique_ids(path, ids, line_no)
    skip = {"pos", "radius", "diameter", "species", "is_base", "stable", "supports", "id"}
    props = {nm: column(nm) for nm in cols if nm not in skip and cols[nm][0] != "S"}
    own = "bridgestat_box" in kv
    if "lattice" in kv:
        try:
            lat = np.array(kv["lattice"].split(), dtype=np.float64).reshape(3, 3)
        except ValueError:
            raise FormatError(f"{path}:{i0 + 2}: malformed Lattice= {kv['lattice']!r}") from None
        if np.any(lat - np.diag(np.diag(lat))):
            raise FormatError(f"{path}:{i0 + 2}: only orthorhombic lattices are supported")
        pbc = kv.get("pbc", "T T T").upper().split()
        periodic = (pbc[0] in ("T", "TRUE", "1"), pbc[1] in ("T", "TRUE", "1"))
        lo = np.zeros(3)
        hi = np.diag(lat).copy()
    else:
        periodic = (False, False)
        lo = np.full(3, np.nan)
        hi = np.full(3, np.nan)
    fr = _finish(
        path,
        pts,
        diam,
        lo,
        hi,
        periodic,
        rescale and not own,
        ids=ids,
        lines=line_no,
        types=species,
        is_base=is_base,
        stable=stable,
        supports=supports,
        properties=props,
        info={"format": "extxyz", "frames": len(starts)},
    )
    if own:
        fr.box = np.array(kv["bridgestat_box"].split(), dtype=np.float64)
        fr.points = np.array(pts, dtype=np.float64)
    return fr


def write_extxyz(
    packing: Packing,
    path: str | os.PathLike[str],
    *,
    properties: Mapping[str, np.ndarray] | None = None,
    overwrite: bool = False,
) -> None:
    """Write `packing` as one extended XYZ frame (OVITO, ASE): species ``B`` (base) /
    ``M`` (mobile), ``pos``, ``radius``, ``is_base``, ``stable``, ``supports`` and the
    extra per-particle `properties`; ``Lattice`` from the box, ``pbc="T T F"``. Floats
    are written with 17 significant digits, so `read_extxyz` reads them back exactly."""
    path = os.fspath(path)
    props = _check_properties(packing, properties)
    for name in list(props):
        if name.lower() in ("is_base", "stable"):
            same = np.array_equal(props[name].astype(bool), getattr(packing, name.lower()))
            if not same:
                raise ValueError(f"property {name!r} differs from the packing's own {name}")
            del props[name]  # already written as a column
        elif name.lower() in ("species", "pos", "radius", "supports", "id"):
            raise ValueError(f"property name {name!r} is reserved in extended XYZ output")
    _refuse_existing(path, overwrite)
    box = packing.box
    spec = ["species:S:1", "pos:R:3", "radius:R:1", "is_base:L:1", "stable:L:1", "supports:I:3"]
    cols: list[np.ndarray] = [
        np.where(packing.is_base, "B", "M").astype(object)[:, None],
        np.array([[repr(float(v)) for v in row] for row in packing.points], dtype=object),
        np.array([repr(float(v)) for v in 0.5 * packing.diameters], dtype=object)[:, None],
        np.where(packing.is_base, "T", "F").astype(object)[:, None],
        np.where(packing.stable, "T", "F").astype(object)[:, None],
        packing.supports.astype(str).astype(object),
    ]
    for name, arr in props.items():
        a2 = arr.reshape(packing.n, -1)
        if arr.dtype == bool:
            spec.append(f"{name}:L:{a2.shape[1]}")
            cols.append(np.where(a2, "T", "F").astype(object))
        elif arr.dtype.kind in "iu":
            spec.append(f"{name}:I:{a2.shape[1]}")
            cols.append(a2.astype(str).astype(object))
        else:
            spec.append(f"{name}:R:{a2.shape[1]}")
            cols.append(np.vectorize(lambda v: repr(float(v)), otypes=[object])(a2))
    lattice = " ".join(repr(float(v)) for v in (box[0], 0, 0, 0, box[1], 0, 0, 0, box[2]))
    header = (
        f'Lattice="{lattice}" Properties={":".join(spec)} pbc="T T F" '
        f'bridgestat_box="{" ".join(repr(float(v)) for v in box)}"'
    )
    body = np.concatenate(cols, axis=1) if packing.n else np.zeros((0, 1), dtype=object)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(f"{packing.n}\n{header}\n")
        for row in body:
            fh.write(" ".join(row) + "\n")
    os.replace(tmp, path)
