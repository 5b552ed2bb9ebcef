"""Supporting triplets inferred from contacts, for packings without a deposition history.

The paper: "The detailed history of a stabilisation process identifies a unique set of
bridges, since the stabilising triplet for each sphere is well defined. While it is
impossible to determine bridge distributions uniquely from an array of coordinates
representing particle positions, we are able via our algorithm to obtain ones that are
the most likely to be the result of a given stabilisation process." Packings written by
other codes (DEM, experiments) carry no history, so each sphere's triplet is chosen
here by a stated static rule. Keep the recorded triplets for the simulator's own
packings (ALGORITHMS.md section 5: re-deriving them moved the bridge fraction by 2-4
points); `infer_supports` is for packings from elsewhere, and can be run on a
simulator packing to compare.

**Rule.** For each mobile (non-base) sphere i:

1. *Candidates*: the spheres in contact with i (from a contact list, or centre distance
   ``<= (d_i + d_j)/2 + contact_tol``, `sim.contacts`) whose centre is at most
   `max_rise` above i's centre (default ``None``: every contact). Supports above the
   centre must be admitted, since of two mutually stabilised spheres one is the higher:
   in restructured simulator packings (N = 2200, 3 cycles) 34 % of the recorded
   triplet contacts lie above the sphere's centre and 10 % more than 0.66 d above it.
   On that packing the default (``rule="lowest"``, no rise limit) reproduces the
   recorded triplet of 82 % of the spheres (4 of 2200 without a stable triplet;
   fraction in bridges 0.90 against 0.89 recorded), against 55 % with
   ``max_rise=0.5`` (704 without) and 46-55 % for the other rules.
2. *Stable triplets*: every three candidates whose triangle of contact points, projected
   on the x-y plane, contains the vertical projection of i's centre (barycentric
   coordinates all ``>= -inside_tol``; the paper's triangle test).
3. *Choice* (`rule`): ``"lowest"`` (default) -- the triplet with the lowest sum of
   support-centre heights (the most likely resting place under gravity);
   ``"largest_area"`` -- the largest projected contact triangle; ``"most_central"`` --
   the triplet whose smallest barycentric coordinate of the centre is largest (the most
   stable against tipping). Exact ties go to the lowest ids.

A mobile sphere touching the floor (``z - d/2 - floor_z <= contact_tol``, when a floor
height is given) is held by the floor alone (its contact point is straight below the
centre): its triplet is ``[FLOOR, NO_SUPPORT, NO_SUPPORT]``. A mobile sphere with no
stable triplet keeps ``NO_SUPPORT`` and is marked unstable; they are counted in the
`TripletReport`, never hidden. Base spheres get no triplet and are stable.
"""

from __future__ import annotations

import dataclasses

import numba as nb
import numpy as np

from ..observables import DEFAULT_CONTACT_TOL, contacts
from ..packing import FLOOR, NO_SUPPORT, Packing

__all__ = ["TRIPLET_RULES", "TripletReport", "infer_supports"]

TRIPLET_RULES = ("lowest", "largest_area", "most_central")
_MAX_CANDIDATES = 24


@dataclasses.dataclass(frozen=True)
class TripletReport:
    """Outcome of `infer_supports`.

    - `n_mobile`: mobile (non-base) spheres;
    - `n_with_triplet`: mobile spheres given a sphere triplet;
    - `n_on_floor`: mobile spheres held by the floor;
    - `n_no_triplet`: mobile spheres with no stable candidate triplet (left unstable);
    - `n_ambiguous`: spheres with more than one stable candidate triplet (the rule chose);
    - `n_truncated`: spheres with more than 24 candidate contacts (only the 24 lowest
      were tried);
    - `rule`, `contact_tol`, `max_rise`, `n_contacts`.
    """

    n_mobile: int
    n_with_triplet: int
    n_on_floor: int
    n_no_triplet: int
    n_ambiguous: int
    n_truncated: int
    n_contacts: int
    rule: str
    contact_tol: float
    max_rise: float | None

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


@nb.njit(cache=True)
def _infer_kernel(
    pts, lx, ly, radius, is_base, on_floor, nptr, nbr, max_rise, rule, inside_tol, out, nstable
):  # pragma: no cover
    n = pts.shape[0]
    cand = np.empty(_MAX_CANDIDATES, dtype=np.int64)
    cx = np.empty(_MAX_CANDIDATES)
    cy = np.empty(_MAX_CANDIDATES)
    cz = np.empty(_MAX_CANDIDATES)
    truncated = 0
    for i in range(n):
        if is_base[i]:
            continue
        if on_floor[i]:
            out[i, 0] = -2
            nstable[i] = 1
            continue
        # candidates, lowest first (insertion into a sorted list of at most 24)
        m = 0
        cut = False
        for q in range(nptr[i], nptr[i + 1]):
            j = nbr[q]
            dz = pts[j, 2] - pts[i, 2]
            if dz > max_rise:
                continue
            dx = pts[j, 0] - pts[i, 0]
            dy = pts[j, 1] - pts[i, 1]
            dx -= lx * np.round(dx / lx)
            dy -= ly * np.round(dy / ly)
            dist = np.sqrt(dx * dx + dy * dy + dz * dz)
            if m == _MAX_CANDIDATES:
                cut = True
                if dz >= cz[m - 1]:
                    continue
                m -= 1
            pos = m
            while pos > 0 and cz[pos - 1] > dz:
                cand[pos] = cand[pos - 1]
                cx[pos] = cx[pos - 1]
                cy[pos] = cy[pos - 1]
                cz[pos] = cz[pos - 1]
                pos -= 1
            cand[pos] = j
            # contact point relative to the centre, projected (x, y); cz: height of j
            cx[pos] = radius[i] * dx / dist
            cy[pos] = radius[i] * dy / dist
            cz[pos] = dz
            m += 1
        if cut:
            truncated += 1
        best = -np.inf
        count = 0
        ba = -1
        bb = -1
        bc = -1
        for a in range(m):
            for b in range(a + 1, m):
                for c in range(b + 1, m):
                    ux = cx[b] - cx[a]
                    uy = cy[b] - cy[a]
                    vx = cx[c] - cx[a]
                    vy = cy[c] - cy[a]
                    det = ux * vy - uy * vx
                    if abs(det) < 1e-14:
                        continue
                    # barycentric coordinates of the origin
                    px = -cx[a]
                    py = -cy[a]
                    lb = (px * vy - py * vx) / det
                    lc = (ux * py - uy * px) / det
                    la = 1.0 - lb - lc
                    lmin = min(la, min(lb, lc))
                    if lmin < -inside_tol:
                        continue
                    count += 1
                    if rule == 0:
                        score = -(cz[a] + cz[b] + cz[c])
                    elif rule == 1:
                        score = abs(det)
                    else:
                        score = lmin
                    if score > best:
                        best = score
                        ba = a
                        bb = b
                        bc = c
        nstable[i] = count
        if count > 0:
            out[i, 0] = cand[ba]
            out[i, 1] = cand[bb]
            out[i, 2] = cand[bc]
    return truncated


def infer_supports(
    packing: Packing,
    *,
    contact_pairs: np.ndarray | None = None,
    contact_tol: float = DEFAULT_CONTACT_TOL,
    rule: str = "lowest",
    max_rise: float | None = None,
    floor_z: float | None = None,
    inside_tol: float = 1e-12,
) -> tuple[Packing, TripletReport]:
    """Infer every mobile sphere's supporting triplet from its contacts (module docstring).

    **Arguments:**

    - `packing`: positions, box, diameters and base mask are used; its ``supports`` and
      ``stable`` are replaced.
    - `contact_pairs`: optional ``(M, 2)`` sphere-index pairs (a contact list from the
      code that made the packing); default: `sim.contacts` within `contact_tol`.
    - `contact_tol`: contact tolerance on the gap (diameters), also for the floor.
    - `rule`: ``"lowest"``, ``"largest_area"`` or ``"most_central"``.
    - `max_rise`: largest height of a support's centre above the sphere's (None: any).
    - `floor_z`: height of a flat floor (None: no floor contacts).
    - `inside_tol`: tolerance of the triangle test on barycentric coordinates.

    Returns the packing with inferred ``supports`` / ``stable`` and a `TripletReport`.
    """
    if rule not in TRIPLET_RULES:
        raise ValueError(f"infer_supports: rule must be one of {TRIPLET_RULES}, got {rule!r}")
    contact_tol = float(contact_tol)
    if not np.isfinite(contact_tol) or contact_tol < 0:
        raise ValueError(f"infer_supports: contact_tol must be >= 0, got {contact_tol}")
    if max_rise is not None and not np.isfinite(float(max_rise)):
        raise ValueError(f"infer_supports: max_rise must be finite or None, got {max_rise}")
    n = packing.n
    if contact_pairs is None:
        pairs = contacts(packing, tol=contact_tol)
    else:
        pairs = np.asarray(contact_pairs)
        if pairs.size == 0:
            pairs = np.zeros((0, 2), dtype=np.int64)
        if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.dtype.kind not in "iu":
            raise ValueError(
                f"infer_supports: contact_pairs must be an (M, 2) integer array, got "
                f"shape {pairs.shape} dtype {pairs.dtype}"
            )
        pairs = pairs.astype(np.int64)
        bad = (pairs < 0) | (pairs >= n) | (pairs[:, :1] == pairs[:, 1:])
        if np.any(bad):
            r = int(np.argwhere(bad)[0][0])
            raise ValueError(f"infer_supports: contact_pairs[{r}] = {pairs[r].tolist()} invalid")
        pairs = np.unique(np.sort(pairs, axis=1), axis=0)
    ei = np.concatenate([pairs[:, 0], pairs[:, 1]])
    ej = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((ej, ei))
    nbr = ej[order].astype(np.int64)
    nptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ei, minlength=n), out=nptr[1:])
    radius = 0.5 * packing.diameters
    pts = np.ascontiguousarray(packing.points)
    if floor_z is None:
        on_floor = np.zeros(n, dtype=bool)
    else:
        on_floor = (pts[:, 2] - radius - float(floor_z) <= contact_tol) & ~packing.is_base
    out = np.full((n, 3), NO_SUPPORT, dtype=np.int64)
    nstable = np.zeros(n, dtype=np.int64)
    truncated = _infer_kernel(
        pts,
        packing.lx,
        packing.ly,
        np.ascontiguousarray(radius),
        np.ascontiguousarray(packing.is_base),
        on_floor,
        nptr,
        nbr,
        np.inf if max_rise is None else float(max_rise),
        TRIPLET_RULES.index(rule),
        float(inside_tol),
        out,
        nstable,
    )
    mobile = ~packing.is_base
    has = (out[:, 0] >= 0) | (out[:, 0] == FLOOR)
    stable = packing.is_base | has
    report = TripletReport(
        n_mobile=int(mobile.sum()),
        n_with_triplet=int((mobile & (out[:, 0] >= 0)).sum()),
        n_on_floor=int(on_floor.sum()),
        n_no_triplet=int((mobile & ~has).sum()),
        n_ambiguous=int((mobile & ~on_floor & (nstable > 1)).sum()),
        n_truncated=int(truncated),
        n_contacts=int(pairs.shape[0]),
        rule=rule,
        contact_tol=contact_tol,
        max_rise=None if max_rise is None else float(max_rise),
    )
    return packing.replace(supports=out, stable=stable), report
