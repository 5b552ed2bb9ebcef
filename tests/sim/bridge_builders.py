"""Analytic bridge configurations with known answers, for the bridge and reader tests.

`zigzag_bridge(n)`: a linear bridge of n touching unit spheres on n + 2 base spheres.
Bridge sphere k sits at ``(k dx, (-1)^k w, h)`` (a horizontal zig-zag, consecutive
spheres touching: ``dx^2 + 4 w^2 = 1``). Its supporting triplet is its neighbours in the
chain plus base spheres: one for an interior sphere (on the side away from its
neighbours), two for an end sphere. Every base sphere touches exactly one bridge sphere
at polar angle ``beta`` below the horizontal, so all base centres lie in the plane
``z = h - cos(beta)`` and the base is flat: the main axis is +z. Each bridge sphere has
exactly three contacts and the vertical projection of its centre lies strictly inside
the triangle of its three contact points (checked on construction), so the triplets are
the unique stable ones.
"""

from __future__ import annotations

import numpy as np

from sim import FLOOR, NO_SUPPORT, Packing


def _dir(angle: float, beta: float) -> np.ndarray:
    """Unit vector at horizontal angle `angle`, `beta` below the horizontal plane."""
    return np.array([np.sin(beta) * np.cos(angle), np.sin(beta) * np.sin(angle), -np.cos(beta)])


def zigzag_bridge(
    n: int, *, w: float = 0.25, beta: float = np.pi / 4, end_gap: float = np.radians(125.0)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points ``(n + n + 2, 3)``, supports and base mask of the zig-zag bridge.

    Ids: bridge spheres ``0..n-1`` (in chain order), then the base spheres. The base
    spheres' centres are at z = 0.5 (they would rest on a floor at z = 0)."""
    if n < 2:
        raise ValueError("n >= 2")
    dx = np.sqrt(1.0 - 4.0 * w * w)
    h = 0.5 + np.cos(beta)
    chain = np.array([[k * dx, (-1) ** k * w, h] for k in range(n)])
    pts = [*chain]
    sup = np.full((n, 3), NO_SUPPORT, dtype=np.int64)
    for k in range(n):
        nbrs = [j for j in (k - 1, k + 1) if 0 <= j < n]
        dirs = []
        for j in nbrs:
            d = chain[j] - chain[k]
            dirs.append(np.arctan2(d[1], d[0]))
        if len(nbrs) == 2:
            # base sphere opposite the mean direction of the two neighbours
            base_angles = [
                np.arctan2(
                    -(np.sin(dirs[0]) + np.sin(dirs[1])), -(np.cos(dirs[0]) + np.cos(dirs[1]))
                )
            ]
        else:
            base_angles = [dirs[0] + end_gap, dirs[0] - end_gap]
        ids = list(nbrs)
        for a in base_angles:
            ids.append(len(pts))
            pts.append(chain[k] + _dir(a, beta))
        sup[k] = ids
    pts = np.array(pts)
    nt = pts.shape[0]
    supports = np.full((nt, 3), NO_SUPPORT, dtype=np.int64)
    supports[:n] = sup
    is_base = np.zeros(nt, dtype=bool)
    is_base[n:] = True
    check_geometry(pts, supports[:n], contacts_expected=True)
    return pts, supports, is_base


def loop_bridge(
    m: int = 3, *, beta: float = np.pi / 4
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ring of m touching spheres (a regular polygon of side 1), each stabilised by its
    two ring neighbours and one base sphere outward-below: a complex bridge, n = m,
    n_b = m < m + 2, mutual graph a cycle."""
    rad = 0.5 / np.sin(np.pi / m)
    h = 0.5 + np.cos(beta)
    ang = 2 * np.pi * np.arange(m) / m
    ring = np.stack([rad * np.cos(ang), rad * np.sin(ang), np.full(m, h)], 1)
    base = ring + np.array([_dir(a, beta) for a in ang])
    pts = np.concatenate([ring, base])
    supports = np.full((2 * m, 3), NO_SUPPORT, dtype=np.int64)
    for k in range(m):
        supports[k] = [(k - 1) % m, (k + 1) % m, m + k]
    is_base = np.zeros(2 * m, dtype=bool)
    is_base[m:] = True
    check_geometry(pts, supports[:m], contacts_expected=True)
    return pts, supports, is_base


def check_geometry(pts: np.ndarray, sup: np.ndarray, *, contacts_expected: bool) -> None:
    """Assert: the listed supports touch, no other pair touches or overlaps, and each
    centre's vertical projection is strictly inside its contact triangle."""
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    np.fill_diagonal(d, np.inf)
    touching = np.abs(d - 1.0) < 1e-9
    assert np.all(d > 1.0 - 1e-9), "overlap in the analytic configuration"
    listed = np.zeros_like(touching)
    for i, row in enumerate(sup):
        for j in row:
            if j >= 0:
                listed[i, j] = listed[j, i] = True
    assert np.array_equal(touching, listed), "contacts differ from the listed supports"
    assert np.all(d[~touching] > 1.0 + 1e-3), "near-contact in the analytic configuration"
    for i, row in enumerate(sup):
        c = 0.5 * (pts[i] + pts[row])[:, :2]  # contact points, projected
        t = np.vstack([c.T, np.ones(3)])
        lam = np.linalg.solve(t, np.array([pts[i, 0], pts[i, 1], 1.0]))
        assert np.all(lam > 1e-3), f"sphere {i} not strictly inside its triangle: {lam}"


def rotation_y(alpha: float) -> np.ndarray:
    """Rotation about +y taking +z towards +x by `alpha`."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def as_packing(
    pts: np.ndarray,
    supports: np.ndarray,
    is_base: np.ndarray,
    *,
    box: tuple[float, float, float] = (30.0, 30.0, 10.0),
    shift: tuple[float, float, float] = (10.0, 10.0, 0.0),
    wrap: bool = True,
) -> Packing:
    """Packing in a periodic box, points shifted by `shift` and wrapped into the box."""
    p = pts + np.asarray(shift)
    if wrap:
        p[:, 0] = np.mod(p[:, 0], box[0])
        p[:, 1] = np.mod(p[:, 1], box[1])
    return Packing(
        points=p,
        box=[*box, 0, 0, 0],
        supports=supports,
        is_base=is_base,
        stable=np.ones(len(p), dtype=bool),
    )


def write_lammps_dump(
    path, p: Packing, *, ids, scaled=False, frames=2, drop_col=None, box_flags="pp pp ff"
):
    """A LAMMPS `dump custom` text file written by hand from packing `p` (atom order
    shuffled, ids arbitrary, base spheres type 2), with a first, different frame."""
    rng = np.random.default_rng(1)
    order = rng.permutation(p.n)
    cols = ["id", "type", "xs", "ys", "zs"] if scaled else ["id", "type", "x", "y", "z"]
    cols += ["radius", "vx"]
    if drop_col:
        cols.remove(drop_col)
    lo = np.array([0.0, 0.0, -0.5])
    hi = np.array([p.box[0], p.box[1], 10.0])
    out = []
    for f in range(frames):
        pts = p.points + (f - frames + 1) * 0.37  # only the last frame is the packing
        out += ["ITEM: TIMESTEP", str(1000 * f), "ITEM: NUMBER OF ATOMS", str(p.n)]
        out += [f"ITEM: BOX BOUNDS {box_flags}"] + [
            f"{float(lo[k])!r} {float(hi[k])!r}" for k in range(3)
        ]
        out += ["ITEM: ATOMS " + " ".join(cols)]
        for i in order:
            val = {
                "id": str(ids[i]),
                "type": "2" if p.is_base[i] else "1",
                "radius": repr(float(0.5 * p.diameters[i])),
                "vx": "0.0",
            }
            for k, a in enumerate("xyz"):
                val[a] = repr(float(pts[i, k]))
                val[a + "s"] = repr(float((pts[i, k] - lo[k]) / (hi[k] - lo[k])))
            out.append(" ".join(val[c] for c in cols))
    path.write_text("\n".join(out) + "\n")


def write_local_dump(path, pairs_ids):
    out = ["ITEM: TIMESTEP", "1000", "ITEM: NUMBER OF ENTRIES", str(len(pairs_ids))]
    out += ["ITEM: BOX BOUNDS pp pp ff", "0 1", "0 1", "0 1"]
    out += ["ITEM: ENTRIES index c_cont[1] c_cont[2] c_cont[3]"]
    for k, (a, b) in enumerate(pairs_ids):
        out.append(f"{k + 1} {a} {b} {0.5 + k:.3f}")
    path.write_text("\n".join(out) + "\n")


__all__ = [
    "FLOOR",
    "as_packing",
    "check_geometry",
    "loop_bridge",
    "rotation_y",
    "rotation_z",
    "write_lammps_dump",
    "write_local_dump",
    "zigzag_bridge",
]
