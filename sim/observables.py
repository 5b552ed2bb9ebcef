"""Structural observables of a packing: bulk volume fraction, contacts, coordination,
mutual stabilisations.

The paper (section "Simulation details") quotes a steady-state bulk volume fraction
Phi ~ 0.55-0.61, a mean coordination number Z = 4.6 +- 0.1 and up to ~70 % of the
spheres in bridges (clusters of mutually stabilised spheres). These functions measure
the same quantities on a `Packing`.

**The bulk slab.** Phi and Z are measured away from the rough base and the free
surface. The slab is ``[z_lo, z_hi]`` with

- ``z_lo = (top of the base) + margin_bottom``, the top of the base being the highest
  point of any base sphere, ``max(z_i + d_i/2)`` over base spheres (0 if there is no
  base);
- ``z_hi = (free surface) - margin_top``. The free surface is located column by
  column: the x-y cell is divided into square columns of side about
  ``surface_column`` (default 2 d), the surface height of each column is the highest
  point ``z_i + d_i/2`` of a mobile sphere whose centre lies in it, and the free
  surface is the *median* over columns (empty columns are skipped). The median of the
  column maxima is robust to a few spheres sticking out of a rough surface.

Volumes are exact sphere-slab intersections (difference of two spherical caps), so
spheres cut by the slab boundaries contribute their exact share.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from .packing import Packing

__all__ = [
    "bulk_slab",
    "bulk_mask",
    "volume_fraction",
    "contacts",
    "coordination",
    "SupportHeights",
    "support_heights",
    "mutual_pairs",
    "mutual_fraction",
]

DEFAULT_MARGIN_BOTTOM = 3.0
DEFAULT_MARGIN_TOP = 3.0
DEFAULT_CONTACT_TOL = 1e-6


def _check_margin(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite non-negative length, got {value}")
    return value


def bulk_slab(
    packing: Packing,
    *,
    margin_bottom: float = DEFAULT_MARGIN_BOTTOM,
    margin_top: float = DEFAULT_MARGIN_TOP,
    surface_column: float = 2.0,
) -> tuple[float, float]:
    """The bulk slab ``(z_lo, z_hi)`` (see the module docstring for how it is located).

    Raises `ValueError` if the slab is empty (``z_hi <= z_lo``: the deposit is too thin
    for the margins) or the packing has no mobile sphere.
    """
    margin_bottom = _check_margin("margin_bottom", margin_bottom)
    margin_top = _check_margin("margin_top", margin_top)
    surface_column = float(surface_column)
    if not np.isfinite(surface_column) or surface_column <= 0:
        raise ValueError(f"surface_column must be positive, got {surface_column}")
    pts = packing.wrapped_points()
    r = 0.5 * packing.diameters
    base = packing.is_base
    mob = ~base
    if not np.any(mob):
        raise ValueError("bulk_slab: the packing has no mobile sphere")
    base_top = float(np.max(pts[base, 2] + r[base])) if np.any(base) else 0.0
    nx = max(1, int(np.round(packing.lx / surface_column)))
    ny = max(1, int(np.round(packing.ly / surface_column)))
    ix = np.minimum((pts[mob, 0] / packing.lx * nx).astype(np.int64), nx - 1)
    iy = np.minimum((pts[mob, 1] / packing.ly * ny).astype(np.int64), ny - 1)
    col = ix * ny + iy
    top = np.full(nx * ny, -np.inf)
    np.maximum.at(top, col, pts[mob, 2] + r[mob])
    surface = float(np.median(top[np.isfinite(top)]))
    z_lo = base_top + margin_bottom
    z_hi = surface - margin_top
    if not z_hi > z_lo:
        raise ValueError(
            f"bulk_slab: empty bulk slab (base top {base_top:.3f} + margin_bottom "
            f"{margin_bottom} >= surface {surface:.3f} - margin_top {margin_top}); "
            "deposit more spheres or reduce the margins"
        )
    return z_lo, z_hi


def bulk_mask(
    packing: Packing,
    *,
    margin_bottom: float = DEFAULT_MARGIN_BOTTOM,
    margin_top: float = DEFAULT_MARGIN_TOP,
) -> np.ndarray:
    """Mobile spheres whose centres lie in the bulk slab (`bulk_slab`)."""
    z_lo, z_hi = bulk_slab(packing, margin_bottom=margin_bottom, margin_top=margin_top)
    z = packing.points[:, 2]
    return (~packing.is_base) & (z >= z_lo) & (z <= z_hi)


def _volume_below(h: np.ndarray, zc: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Volume of the sphere (centre height zc, radius r) below the plane z = h."""
    u = np.clip(h - (zc - r), 0.0, 2.0 * r)
    return np.pi * u * u * (3.0 * r - u) / 3.0


def volume_fraction(
    packing: Packing,
    *,
    margin_bottom: float = DEFAULT_MARGIN_BOTTOM,
    margin_top: float = DEFAULT_MARGIN_TOP,
) -> float:
    """Bulk volume fraction Phi: sphere volume inside the bulk slab / slab volume.

    Every sphere (base included, though with the default margins none reaches the
    slab) contributes its exact intersection with the slab ``[z_lo, z_hi]``
    (`bulk_slab`); the slab volume is ``Lx Ly (z_hi - z_lo)``.
    """
    z_lo, z_hi = bulk_slab(packing, margin_bottom=margin_bottom, margin_top=margin_top)
    zc = packing.points[:, 2]
    r = 0.5 * packing.diameters
    vol = _volume_below(np.full_like(zc, z_hi), zc, r) - _volume_below(
        np.full_like(zc, z_lo), zc, r
    )
    return float(vol.sum() / (packing.lx * packing.ly * (z_hi - z_lo)))


def contacts(packing: Packing, *, tol: float = DEFAULT_CONTACT_TOL) -> np.ndarray:
    """All sphere-sphere contacts: pairs ``(i, j)``, ``i < j``, with centre distance
    ``<= (d_i + d_j)/2 + tol`` (periodic minimum image in x and y, open z).

    Returns an ``(M, 2)`` int64 array sorted lexicographically. Uses
    `scipy.spatial.cKDTree` with a periodic box in x, y; z is made effectively open by a
    box height larger than the packing plus the search radius. Contacts with the flat
    floor are not sphere pairs and are not listed.
    """
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"contacts: tol must be finite and >= 0, got {tol}")
    n = packing.n
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    pts = packing.wrapped_points()
    lx, ly = packing.lx, packing.ly
    # cKDTree requires coordinates in [0, boxsize); guard the upper edge after mod.
    pts[:, 0] = np.where(pts[:, 0] >= lx, 0.0, pts[:, 0])
    pts[:, 1] = np.where(pts[:, 1] >= ly, 0.0, pts[:, 1])
    dmax = float(packing.diameters.max())
    rsearch = dmax + tol
    zmin = float(pts[:, 2].min())
    pts[:, 2] -= zmin
    lz = float(pts[:, 2].max()) + 2.0 * rsearch + 1.0
    tree = cKDTree(pts, boxsize=[lx, ly, lz])
    pairs = tree.query_pairs(rsearch, output_type="ndarray").astype(np.int64)
    if pairs.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = packing.minimum_image(packing.points[pairs[:, 1]] - packing.points[pairs[:, 0]])
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    sig = 0.5 * (packing.diameters[pairs[:, 0]] + packing.diameters[pairs[:, 1]])
    pairs = pairs[dist <= sig + tol]
    pairs = np.sort(pairs, axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def coordination(
    packing: Packing,
    *,
    tol: float = DEFAULT_CONTACT_TOL,
    margin_bottom: float = DEFAULT_MARGIN_BOTTOM,
    margin_top: float = DEFAULT_MARGIN_TOP,
    pairs: np.ndarray | None = None,
    mask: np.ndarray | None = None,
) -> float:
    """Mean contact number Z of the bulk mobile spheres (`bulk_mask`).

    Counts, for each bulk sphere, every sphere (mobile or base) within
    ``(d_i + d_j)/2 + tol`` (`contacts`), or its pairs in a given contact list `pairs`
    (``(M, 2)`` indices, e.g. from the code that made the packing). `mask` replaces the
    bulk slab by another selection of spheres (e.g. all mobile spheres of a packing too
    thin for a slab). The paper reports Z = 4.6 +- 0.1 for its restructured packings; a
    sequential deposit (each sphere on three spheres already at rest, no contact
    shared) gives Z close to 6. A consistency check for triplet-recorded packings is
    ``Z ~ 6 - 2 M / N`` (M mutual pairs, `mutual_pairs`).
    """
    if mask is None:
        mask = bulk_mask(packing, margin_bottom=margin_bottom, margin_top=margin_top)
    else:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (packing.n,):
            raise ValueError(f"coordination: mask must have shape ({packing.n},)")
    nb = int(mask.sum())
    if nb == 0:
        raise ValueError("coordination: no mobile sphere in the bulk slab")
    if pairs is None:
        pairs = contacts(packing, tol=tol)
    cnt = np.bincount(np.asarray(pairs, dtype=np.int64).ravel(), minlength=packing.n)
    return float(cnt[mask].sum() / nb)


@dataclasses.dataclass(frozen=True)
class SupportHeights:
    """How high the supports of a packing's triplets sit (`support_heights`)."""

    n_triplet_contacts: int
    fraction_above_centre: float
    fraction_above_half_d: float
    max_rise: float

    def to_dict(self) -> dict[str, float | int]:
        return dataclasses.asdict(self)


def support_heights(packing: Packing) -> SupportHeights:
    """Heights of the supporting spheres relative to the spheres they hold.

    Over every sphere-sphere contact of a supporting triplet (mobile sphere i, support
    j >= 0; floor contacts excluded), the rise ``z_j - z_i``: the fraction of contacts
    with the support's centre above i's centre (rise > 0), and above it by more than
    half the pair's mean diameter (rise > (d_i + d_j)/4), and the largest rise. Of two
    mutually stabilised spheres one supports the other from above, so some rises are
    positive in any packing; a triplet rule that reaches far shows as a large fraction
    above 0.5 d. On a restructured simulator packing (600 mobile spheres, 3 cycles) the
    recorded triplets give 28 % above the centre and 11 % above 0.5 d; triplets inferred
    by `sim.infer_supports` give 25 % / 8 % (rule ``"lowest"``), 41 % / 16 %
    (``"largest_area"``) and 43 % / 23 % (``"most_central"``).
    """
    sup = packing.supports
    i = np.repeat(np.arange(packing.n), 3)
    j = sup.ravel()
    ok = (j >= 0) & np.repeat(~packing.is_base, 3)
    i, j = i[ok], j[ok]
    if i.size == 0:
        return SupportHeights(0, float("nan"), float("nan"), float("nan"))
    z = packing.points[:, 2]
    rise = z[j] - z[i]
    half_d = 0.25 * (packing.diameters[i] + packing.diameters[j])
    return SupportHeights(
        n_triplet_contacts=int(i.size),
        fraction_above_centre=float(np.mean(rise > 0)),
        fraction_above_half_d=float(np.mean(rise > half_d)),
        max_rise=float(rise.max()),
    )


def mutual_pairs(packing: Packing) -> np.ndarray:
    """Mutually stabilised pairs ``(i, j)``, ``i < j``: j is in i's supporting triplet and
    i is in j's. Returns an ``(M, 2)`` int64 array (sorted)."""
    sup = packing.supports
    n = packing.n
    if n == 0:
        return np.zeros((0, 2), dtype=np.int64)
    i = np.repeat(np.arange(n), 3)
    j = sup.ravel()
    ok = j >= 0
    i, j = i[ok], j[ok]
    back = np.any(sup[j] == i[:, None], axis=1)
    i, j = i[back], j[back]
    keep = i < j
    pairs = np.stack([i[keep], j[keep]], axis=1).astype(np.int64)
    pairs = np.unique(pairs, axis=0) if pairs.size else pairs.reshape(0, 2)
    return pairs


def mutual_fraction(packing: Packing, *, mask: np.ndarray | None = None) -> float:
    """Fraction of mobile spheres that take part in at least one mutual stabilisation
    (`mutual_pairs`). These are the spheres that belong to bridges (the paper: up to
    ~70 %). `mask` optionally restricts the spheres counted (e.g. `bulk_mask`); it is
    combined with "mobile"."""
    mob = ~packing.is_base
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (packing.n,):
            raise ValueError(f"mutual_fraction: mask must have shape ({packing.n},)")
        mob = mob & mask
    nm = int(mob.sum())
    if nm == 0:
        raise ValueError("mutual_fraction: no mobile sphere selected")
    pairs = mutual_pairs(packing)
    inpair = np.zeros(packing.n, dtype=bool)
    inpair[pairs.ravel()] = True
    return float((inpair & mob).sum() / nm)
