"""Invariants of a simulator packing (ALGORITHMS.md section 1).

`check_packing` verifies, independently of the simulator's own bookkeeping:

1. no sphere-sphere overlap beyond ``overlap_tol`` (default ``1e-9`` d), no sphere
   below the floor (centre below ``1/2 - overlap_tol``);
2. every stable mobile sphere has a valid supporting record: either three sphere ids,
   each within ``contact_tol`` of contact, satisfying the stability criterion
   (``"triangle"``: the centre's vertical projection lies in the triangle of the three
   supports' centres; ``"cone"``: the weight is held by non-negative normal forces
   along the three contact normals), or ``(FLOOR, -1, -1)`` with the sphere touching
   the floor ``z = 1/2`` within ``contact_tol``;
3. base spheres and unstable spheres carry ``NO_SUPPORT`` in every slot;
4. the count of unstable mobile spheres (reported, not a failure).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from ..packing import FLOOR, NO_SUPPORT, Packing

__all__ = ["CheckReport", "OverlapError", "PackingInvariantError", "check_packing"]


class PackingInvariantError(RuntimeError):
    """Raised by ``check=True`` runs when `check_packing` finds a violation."""


class OverlapError(PackingInvariantError, ValueError):
    """An input packing that is not a hard-sphere packing (overlapping spheres, or a
    centre below the floor): the simulator refuses it before any work."""


@dataclasses.dataclass(frozen=True)
class CheckReport:
    """Result of `check_packing`.

    - `n_overlaps`, `max_overlap`: overlapping pairs beyond the tolerance (and the
      largest overlap ``1 - distance``, 0 if none); `n_below_floor`.
    - `bad_support`: ids of stable mobile spheres whose support record fails.
    - `bad_sentinel`: ids of base/unstable spheres with a non-empty support record.
    - `n_unstable`: mobile spheres with ``stable = False`` (not a violation).
    - `n_floor_supported`: spheres resting on the floor alone.
    """

    n_overlaps: int
    max_overlap: float
    n_below_floor: int
    bad_support: tuple[int, ...]
    bad_sentinel: tuple[int, ...]
    n_unstable: int
    n_floor_supported: int

    @property
    def ok(self) -> bool:
        return (
            self.n_overlaps == 0
            and self.n_below_floor == 0
            and not self.bad_support
            and not self.bad_sentinel
        )

    def raise_if_failed(self, where: str = "packing") -> None:
        if not self.ok:
            raise PackingInvariantError(f"{where}: invariant violated: {self}")


def _max_overlap_pairs(packing: Packing, tol: float) -> tuple[int, float]:
    pts = packing.wrapped_points()
    lx, ly = packing.lx, packing.ly
    pts[:, 0] = np.where(pts[:, 0] >= lx, 0.0, pts[:, 0])
    pts[:, 1] = np.where(pts[:, 1] >= ly, 0.0, pts[:, 1])
    pts[:, 2] -= pts[:, 2].min()
    tree = cKDTree(pts, boxsize=[lx, ly, pts[:, 2].max() + 4.0])
    pairs = tree.query_pairs(1.0, output_type="ndarray")
    if pairs.size == 0:
        return 0, 0.0
    d = packing.minimum_image(packing.points[pairs[:, 1]] - packing.points[pairs[:, 0]])
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    ov = 1.0 - dist
    bad = ov > tol
    return int(bad.sum()), float(max(0.0, ov.max()))


def check_packing(
    packing: Packing,
    *,
    contact_tol: float = 1e-6,
    overlap_tol: float = 1e-9,
    criterion: str = "triangle",
    triangle_eps: float = 1e-9,
) -> CheckReport:
    """Check the invariants listed in the module docstring; returns a `CheckReport`.

    The simulator works with unit diameters; a packing with other diameters raises
    `ValueError`. ``triangle_eps`` is the tolerance on the barycentric coordinates
    (triangle rule) or on the normal forces (cone rule).
    """
    if criterion not in ("triangle", "cone"):
        raise ValueError(
            f"check_packing: criterion must be 'triangle' or 'cone', got {criterion!r}"
        )
    if not np.all(packing.diameters == 1.0):
        raise ValueError("check_packing: only unit diameters are supported by the simulator")
    n = packing.n
    n_ov, max_ov = _max_overlap_pairs(packing, overlap_tol) if n > 1 else (0, 0.0)
    z = packing.points[:, 2]
    n_below = int(np.sum(z < 0.5 - overlap_tol))
    sup = packing.supports
    mob = ~packing.is_base
    st = packing.stable & mob
    empty = np.all(sup == NO_SUPPORT, axis=1)
    bad_sentinel = np.flatnonzero(~st & ~empty)

    floor_row = (sup[:, 0] == FLOOR) & (sup[:, 1] == NO_SUPPORT) & (sup[:, 2] == NO_SUPPORT)
    sph_row = np.all(sup >= 0, axis=1)
    ok = np.zeros(n, dtype=bool)
    fr = st & floor_row
    ok[fr] = z[fr] - 0.5 <= contact_tol
    idx = np.flatnonzero(st & sph_row)
    if idx.size:
        d = packing.minimum_image(packing.points[idx, None, :] - packing.points[sup[idx]])
        dist = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
        touch = np.all(dist - 1.0 <= contact_tol, axis=1)
        nrm = d / dist[..., None]
        if criterion == "triangle":
            e = -d[..., :2]
            e1, e2, e3 = e[:, 0], e[:, 1], e[:, 2]

            def cross(a, b):
                return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

            area = cross(e2 - e1, e3 - e1)
            good_area = np.abs(area) > 1e-14
            safe = np.where(good_area, area, 1.0)
            c1 = cross(e2, e3) / safe
            c2 = cross(e3, e1) / safe
            c3 = cross(e1, e2) / safe
            crit = good_area & (c1 >= -triangle_eps) & (c2 >= -triangle_eps) & (c3 >= -triangle_eps)
        else:
            mat = np.transpose(nrm, (0, 2, 1))  # columns = normals
            det = np.linalg.det(mat)
            good = np.abs(det) > 1e-12
            lam = np.zeros((idx.size, 3))
            if np.any(good):
                rhs = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (int(good.sum()), 3))
                lam[good] = np.linalg.solve(mat[good], rhs[..., None])[..., 0]
            crit = good & np.all(lam >= -triangle_eps, axis=1)
        ok[idx] = touch & crit
    bad_support = np.flatnonzero(st & ~ok)
    return CheckReport(
        n_overlaps=n_ov,
        max_overlap=max_ov,
        n_below_floor=n_below,
        bad_support=tuple(int(i) for i in bad_support),
        bad_sentinel=tuple(int(i) for i in bad_sentinel),
        n_unstable=int((mob & ~packing.stable).sum()),
        n_floor_supported=int(fr.sum()),
    )
