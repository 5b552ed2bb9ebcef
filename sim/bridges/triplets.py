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
   `max_rise` above i's centre (default ``None``: every contact; `max_rise` applies to
   every rule). Supports above the centre must be admitted, since of two mutually
   stabilised spheres one is the higher: in restructured simulator packings (N = 2200,
   3 cycles) 34 % of the recorded triplet contacts lie above the sphere's centre and
   10 % more than 0.66 d above it. On that packing the default (``rule="lowest"``, no
   rise limit) reproduces the recorded triplet of 82 % of the spheres (4 of 2200
   without a stable triplet; fraction in bridges 0.90 against 0.89 recorded), against
   55 % with ``max_rise=0.5`` (704 without).
2. *Stable triplets*: every three candidates whose triangle of contact points, projected
   on the x-y plane, contains the vertical projection of i's centre (barycentric
   coordinates all ``>= -inside_tol``; the paper's triangle test).
3. *Admissible triplets* (rules ``largest_area``, ``most_central``, ``force``): the
   stable triplets with the fewest supports above i's centre, and among those the ones
   whose top support is no higher than the lowest top support any of them reaches
   (when that top is above the centre; otherwise every such triplet lies wholly below
   the centre and is admissible). A support above the centre pushes i down, so it is
   taken only where i cannot rest otherwise (mutual stabilisation), and then the lowest
   such. Without this restriction these rules prefer supports high around the equator
   (a wide projected triangle, a centred projection): on a restructured simulator
   packing (N = 1000, 8 x 8, 3 cycles; fraction in bridges 0.86, largest bridge 61
   spheres with ``lowest``) 42-45 % of the chosen supports lay above the centre
   instead of 26 %, nearly every contact pair became mutual, and the bridges merged
   into one of 905 (``largest_area``) or 783 (``most_central``) spheres, fraction
   0.95-0.96; restricted: 26 % above, largest bridge 169 / 147, fraction 0.87. On a
   LAMMPS rain pour (N = 2000, 12 x 12, friction 0.5, `sim.dem`): unrestricted largest
   bridge 1597 / 1283 spheres (fraction 0.94 / 0.90), restricted 35 / 20 (0.83 / 0.82;
   ``lowest``: 21, 0.80). The ``random`` control is left unrestricted and does merge
   (largest bridge 1001 of 2000 on that pour): the choice among stable triplets, not
   the contacts, makes the giant bridge.
4. *Choice* (`rule`, one of `TRIPLET_RULES`):

   - ``"lowest"`` (default): among all stable triplets, the lowest sum of
     support-centre heights (the most likely resting place under gravity);
   - ``"largest_area"``: the admissible triplet with the largest projected contact
     triangle;
   - ``"most_central"``: the admissible triplet whose smallest barycentric coordinate of
     the centre is largest (the most stable against tipping);
   - ``"force"`` (packings with measured contact forces, `contact_forces`): the
     admissible triplet that carries the most load, by its weakest member: the largest
     smallest measured normal force of its three contacts, ties by the largest sum of
     the three. A triplet's support is only as strong as its weakest contact, so a
     triplet with one idle contact (force ~ 0, a contact in the list that carries
     nothing) loses to one whose three contacts are all loaded;
   - ``"random"``: the control, a stable triplet drawn uniformly among all of i's
     stable triplets (no admissibility restriction), independently per sphere from
     `numpy.random.default_rng(seed)`; reproducible from `seed` (default 0).

   Exact ties go to the triplet enumerated first (candidates ordered by height, then
   by id).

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

TRIPLET_RULES = ("lowest", "largest_area", "most_central", "force", "random")
_LOWEST, _LARGEST_AREA, _MOST_CENTRAL, _FORCE, _RANDOM = range(len(TRIPLET_RULES))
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
    - `n_support_above`: mobile spheres whose chosen triplet has a support centre above
      their own centre (mutual stabilisation; ``largest_area`` / ``most_central`` /
      ``force`` take one only where no load-bearing triplet exists);
    - `rule`, `contact_tol`, `max_rise`, `n_contacts`, `seed` (``rule="random"``).
    """

    n_mobile: int
    n_with_triplet: int
    n_on_floor: int
    n_no_triplet: int
    n_ambiguous: int
    n_truncated: int
    n_contacts: int
    n_support_above: int
    rule: str
    contact_tol: float
    max_rise: float | None
    seed: int | None = None

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


@nb.njit(cache=True, inline="always")
def _triangle(ax, ay, bx, by, cx, cy):  # pragma: no cover
    """Smallest barycentric coordinate of the origin in the triangle (a, b, c) of
    projected contact points (-inf for a degenerate triangle) and twice its area."""
    ux = bx - ax
    uy = by - ay
    vx = cx - ax
    vy = cy - ay
    det = ux * vy - uy * vx
    if abs(det) < 1e-14:
        return -np.inf, 0.0
    px = -ax
    py = -ay
    lb = (px * vy - py * vx) / det
    lc = (ux * py - uy * px) / det
    la = 1.0 - lb - lc
    return min(la, min(lb, lc)), abs(det)


@nb.njit(cache=True)
def _infer_kernel(
    pts,
    lx,
    ly,
    radius,
    is_base,
    on_floor,
    nptr,
    nbr,
    nforce,
    max_rise,
    rule,
    inside_tol,
    uniform,
    out,
    nstable,
    above,
):  # pragma: no cover
    n = pts.shape[0]
    cand = np.empty(_MAX_CANDIDATES, dtype=np.int64)
    cx = np.empty(_MAX_CANDIDATES)
    cy = np.empty(_MAX_CANDIDATES)
    cz = np.empty(_MAX_CANDIDATES)
    cf = np.empty(_MAX_CANDIDATES)
    # rules that choose among the admissible triplets only (module docstring)
    restricted = rule == _LARGEST_AREA or rule == _MOST_CENTRAL or rule == _FORCE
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
                cf[pos] = cf[pos - 1]
                pos -= 1
            cand[pos] = j
            # contact point relative to the centre, projected (x, y); cz: height of j
            cx[pos] = radius[i] * dx / dist
            cy[pos] = radius[i] * dy / dist
            cz[pos] = dz
            cf[pos] = nforce[q]
            m += 1
        if cut:
            truncated += 1
        # sweep 0: every stable triplet (count, lowest reachable top support, and the
        # choice of the unrestricted rule); sweep 1: the restricted rules among the
        # admissible triplets, or the k-th stable triplet for the random control
        best = -np.inf
        best2 = -np.inf
        pa = -1
        pb = -1
        pc = -1
        count = 0
        top_min = np.inf
        up_min = 4
        for sweep in range(2):
            if sweep == 1:
                if count == 0 or not (restricted or rule == _RANDOM):
                    break
                target = min(int(uniform[i] * count), count - 1)
                ceiling = max(top_min, 0.0)
                best = -np.inf
                best2 = -np.inf
            k = 0
            for a in range(m):
                for b in range(a + 1, m):
                    for c in range(b + 1, m):
                        lmin, area = _triangle(cx[a], cy[a], cx[b], cy[b], cx[c], cy[c])
                        if lmin < -inside_tol:
                            continue
                        # candidates are sorted by height: cz[c] is the top support
                        n_up = (cz[a] > 0.0) + (cz[b] > 0.0) + (cz[c] > 0.0)
                        if sweep == 0:
                            count += 1
                            if n_up < up_min:
                                up_min = n_up
                                top_min = cz[c]
                            elif n_up == up_min:
                                top_min = min(top_min, cz[c])
                            if restricted or rule == _RANDOM:
                                continue
                            score = -(cz[a] + cz[b] + cz[c])  # lowest
                            score2 = 0.0
                        elif rule == _RANDOM:
                            if k == target:
                                pa = a
                                pb = b
                                pc = c
                            k += 1
                            continue
                        else:
                            if n_up > up_min or cz[c] > ceiling:
                                continue
                            score2 = 0.0
                            if rule == _LARGEST_AREA:
                                score = area
                            elif rule == _MOST_CENTRAL:
                                score = lmin
                            else:  # force: the weakest of the three, then their sum
                                score = min(cf[a], min(cf[b], cf[c]))
                                score2 = cf[a] + cf[b] + cf[c]
                        if score > best or (score == best and score2 > best2):
                            best = score
                            best2 = score2
                            pa = a
                            pb = b
                            pc = c
        nstable[i] = count
        if count > 0:
            out[i, 0] = cand[pa]
            out[i, 1] = cand[pb]
            out[i, 2] = cand[pc]
            above[i] = cz[pc] > 0.0
    return truncated


def infer_supports(
    packing: Packing,
    *,
    contact_pairs: np.ndarray | None = None,
    contact_forces: np.ndarray | None = None,
    contact_tol: float = DEFAULT_CONTACT_TOL,
    rule: str = "lowest",
    max_rise: float | None = None,
    floor_z: float | None = None,
    inside_tol: float = 1e-12,
    seed: int = 0,
) -> tuple[Packing, TripletReport]:
    """Infer every mobile sphere's supporting triplet from its contacts (module docstring).

    **Arguments:**

    - `packing`: positions, box, diameters and base mask are used; its ``supports`` and
      ``stable`` are replaced.
    - `contact_pairs`: optional ``(M, 2)`` sphere-index pairs (a contact list from the
      code that made the packing); default: `sim.contacts` within `contact_tol`.
    - `contact_forces`: optional ``(M,)`` measured normal force of each row of
      `contact_pairs` (required by, and only read by, ``rule="force"``; a pair listed
      twice keeps its larger force).
    - `contact_tol`: contact tolerance on the gap (diameters), also for the floor.
    - `rule`: one of `TRIPLET_RULES`: ``"lowest"``, ``"largest_area"``,
      ``"most_central"``, ``"force"``, ``"random"``.
    - `max_rise`: largest height of a support's centre above the sphere's (None: any);
      applies to every rule.
    - `floor_z`: height of a flat floor (None: no floor contacts).
    - `inside_tol`: tolerance of the triangle test on barycentric coordinates.
    - `seed`: seed of ``rule="random"`` (`numpy.random.default_rng`; default 0, so a
      run is reproducible; the other rules ignore it).

    Returns the packing with inferred ``supports`` / ``stable`` and a `TripletReport`.
    """
    if rule not in TRIPLET_RULES:
        raise ValueError(f"infer_supports: rule must be one of {TRIPLET_RULES}, got {rule!r}")
    contact_tol = float(contact_tol)
    if not np.isfinite(contact_tol) or contact_tol < 0:
        raise ValueError(f"infer_supports: contact_tol must be >= 0, got {contact_tol}")
    if max_rise is not None and not np.isfinite(float(max_rise)):
        raise ValueError(f"infer_supports: max_rise must be finite or None, got {max_rise}")
    if rule == "force" and contact_forces is None:
        raise ValueError(
            "infer_supports: rule='force' needs contact_forces (the measured normal force of "
            "each contact in contact_pairs, e.g. from a LAMMPS local dump)"
        )
    if contact_forces is not None and contact_pairs is None:
        raise ValueError("infer_supports: contact_forces needs contact_pairs (one force per row)")
    if rule == "random":
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"infer_supports: seed must be an integer >= 0, got {seed!r}")
    n = packing.n
    if contact_pairs is None:
        pairs = contacts(packing, tol=contact_tol)
        forces = np.zeros(pairs.shape[0])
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
            raise ValueError(
                f"infer_supports: contact_pairs[{r}] = {pairs[r].tolist()} invalid: a row "
                f"holds two distinct sphere indices of the packing, 0 to {n - 1} (0-based "
                "positions in the packing, not the file's particle ids: the readers map ids)"
            )
        if contact_forces is None:
            forces = np.zeros(pairs.shape[0])
        else:
            forces = np.asarray(contact_forces, dtype=float)
            if forces.shape != (pairs.shape[0],):
                raise ValueError(
                    f"infer_supports: contact_forces must have shape ({pairs.shape[0]},) "
                    f"(one per contact pair), got {forces.shape}"
                )
            if not np.all(np.isfinite(forces)):
                r = int(np.argwhere(~np.isfinite(forces))[0][0])
                raise ValueError(f"infer_supports: contact_forces[{r}] = {forces[r]} not finite")
        pairs, inv = np.unique(np.sort(pairs, axis=1), axis=0, return_inverse=True)
        merged = np.full(pairs.shape[0], -np.inf)
        np.maximum.at(merged, inv.ravel(), forces)
        forces = merged
    ei = np.concatenate([pairs[:, 0], pairs[:, 1]])
    ej = np.concatenate([pairs[:, 1], pairs[:, 0]])
    ef = np.concatenate([forces, forces])
    order = np.lexsort((ej, ei))
    nbr = ej[order].astype(np.int64)
    nforce = np.ascontiguousarray(ef[order], dtype=float)
    nptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ei, minlength=n), out=nptr[1:])
    radius = 0.5 * packing.diameters
    pts = np.ascontiguousarray(packing.points)
    if floor_z is None:
        on_floor = np.zeros(n, dtype=bool)
    else:
        on_floor = (pts[:, 2] - radius - float(floor_z) <= contact_tol) & ~packing.is_base
    if rule == "random":
        uniform = np.random.default_rng(int(seed)).random(n)
    else:
        uniform = np.zeros(n)
    out = np.full((n, 3), NO_SUPPORT, dtype=np.int64)
    nstable = np.zeros(n, dtype=np.int64)
    above = np.zeros(n, dtype=bool)
    truncated = _infer_kernel(
        pts,
        packing.lx,
        packing.ly,
        np.ascontiguousarray(radius),
        np.ascontiguousarray(packing.is_base),
        on_floor,
        nptr,
        nbr,
        nforce,
        np.inf if max_rise is None else float(max_rise),
        TRIPLET_RULES.index(rule),
        float(inside_tol),
        uniform,
        out,
        nstable,
        above,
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
        n_support_above=int((mobile & above).sum()),
        rule=rule,
        contact_tol=contact_tol,
        max_rise=None if max_rise is None else float(max_rise),
        seed=int(seed) if rule == "random" else None,
    )
    return packing.replace(supports=out, stable=stable), report
