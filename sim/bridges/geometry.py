"""Geometry of bridges: unwrapping across the periodic boundary, main axis, Theta,
azimuth, base extension b and end-to-end distances (ALGORITHMS.md section 2).

The paper (section "Simulation details", figure ``figbig``) defines

- the **main axis** of a bridge from "a triangulation of its base particles. Triangles
  are constructed by choosing all possible connected triplets of base particles: the
  vector sum of their normals is defined to be the direction of the main axis";
- the **orientation angle** Theta between the main axis and the z axis;
- the **base extension** b, "the radius of gyration of the base particles about the
  z-axis";
- the **diameter** R_n, ``R_n^2`` = mean squared end-to-end distance over bridges of
  size n (`nudef`), and the vertical extension ``Z = z(s) - z(0)`` of a linear bridge
  (`zed`).

Where the paper is silent this module makes the following choices (each a named
parameter of `sim.find_bridges`):

- **Triangulation** (`axis_rule`): ``"delaunay"`` (default) -- the Delaunay
  triangulation of the base centres projected on their best-fit plane (least squares,
  the plane through the centroid normal to the smallest principal axis; bases of up to
  24 points by an exact empty-circumcircle numba kernel, larger ones by qhull; where
  points are co-circular, one of the valid triangulations), keeping the
  triangles whose three 3D edges are at most `max_edge` long (default 3 d: the largest
  distance between two spheres supporting two touching bridge spheres, so that only
  "connected" triplets survive). ``"all_triplets"`` -- literally every triplet of base
  centres whose three edges are at most `max_edge`. If no triangle survives the edge cut
  the unfiltered Delaunay triangles are used (``axis_method = "delaunay_unfiltered"``);
  a base with fewer than three points or collinear points has no axis (NaN,
  ``axis_method = "none"``). All of these are counted in the summary.
- **Normals** (`normal_weight`): each triangle's normal is oriented upwards (n_z >= 0)
  and is summed either as a unit vector (``"unit"``, default: "the vector sum of their
  normals") or weighted by the triangle's area (``"area"``).
- Theta is in ``[0, pi/2]`` (upward normals), the azimuth ``atan2(A_y, A_x)`` in
  ``[0, 2 pi)``.
- **End-to-end** (`end_to_end_rule`): for a bridge whose mutual-stabilisation graph is a
  simple path the end spheres are the two ends of the path. In general ``"graph"``
  (default) takes the ends of a longest shortest path found by a double sweep: a
  breadth-first search from the lowest-id member finds the farthest member a (in graph
  steps; ties: larger Euclidean distance, then lower id), a second one from a finds the
  farthest member b. This is exact (the graph diameter) for paths and trees -- every
  linear bridge -- and a lower bound of it for graphs with loops, in O(edges) even for
  percolating clusters of 1000+ spheres. ``"max"`` takes the two members farthest
  apart in space (O(n^2)).
  The end-to-end distance is the Euclidean distance between the two end spheres'
  centres (unwrapped).
- **Vertical extent** is ``|z_b - z_a|`` between the two end spheres (the paper's
  ``Z = z(s) - z(0)``, `zed`), **horizontal extent** the length of the horizontal
  component of the end-to-end vector; ``z_span`` (max - min z of the members) is given
  as well.
- **Floor supports** (`floor_rule`): ``"image"`` (default) counts a floor contact as one
  base element located at the mirror image of the supported sphere in the floor (the
  centre of a virtual touching sphere straight below it, ``z - d``), so that a bridge
  touching the floor where the rough base has a gap is classified like one resting on
  a sphere there; ``"ignore"`` drops floor contacts from the base entirely.

Unwrapping: each bridge is unwrapped by a breadth-first search over its
mutual-stabilisation graph from its lowest-id member, every step adding the
minimum-image displacement; every base sphere is then placed at the minimum image
relative to a member it supports. A bridge spanning more than half the box along one
edge is thus still unwrapped consistently along the edges of its graph.
"""

from __future__ import annotations

import itertools

import numba as nb
import numpy as np

__all__ = [
    "AXIS_RULES",
    "NORMAL_WEIGHTS",
    "END_TO_END_RULES",
    "FLOOR_RULES",
    "unwrap_members",
    "end_spheres",
    "main_axes",
]

AXIS_RULES = ("delaunay", "all_triplets")
NORMAL_WEIGHTS = ("unit", "area")
END_TO_END_RULES = ("graph", "max")
FLOOR_RULES = ("image", "ignore")

#: largest base size for which ``axis_rule="all_triplets"`` enumerates every triplet
ALL_TRIPLETS_MAX_BASE = 60


@nb.njit(cache=True)
def _unwrap_kernel(pts, lx, ly, member_ptr, member_ids, adj_ptr, adj, out):  # pragma: no cover
    n = pts.shape[0]
    seen = np.zeros(n, dtype=np.bool_)
    queue = np.empty(member_ids.shape[0], dtype=np.int64)
    for k in range(member_ptr.shape[0] - 1):
        root = member_ids[member_ptr[k]]
        out[root, 0] = pts[root, 0]
        out[root, 1] = pts[root, 1]
        out[root, 2] = pts[root, 2]
        seen[root] = True
        head = 0
        tail = 0
        queue[tail] = root
        tail += 1
        while head < tail:
            u = queue[head]
            head += 1
            for q in range(adj_ptr[u], adj_ptr[u + 1]):
                v = adj[q]
                if seen[v]:
                    continue
                seen[v] = True
                dx = pts[v, 0] - pts[u, 0]
                dy = pts[v, 1] - pts[u, 1]
                dx -= lx * np.round(dx / lx)
                dy -= ly * np.round(dy / ly)
                out[v, 0] = out[u, 0] + dx
                out[v, 1] = out[u, 1] + dy
                out[v, 2] = pts[v, 2]
                queue[tail] = v
                tail += 1


def unwrap_members(
    points: np.ndarray,
    box: np.ndarray,
    member_ptr: np.ndarray,
    member_ids: np.ndarray,
    adj_ptr: np.ndarray,
    adj: np.ndarray,
) -> np.ndarray:
    """Unwrapped centres of all bridge members, shape ``(N, 3)`` (rows of spheres in no
    bridge are NaN). BFS over the mutual-stabilisation graph (CSR ``adj_ptr, adj``) of
    each bridge (CSR ``member_ptr, member_ids``) from its first member."""
    out = np.full(points.shape, np.nan)
    _unwrap_kernel(
        np.ascontiguousarray(points, dtype=np.float64),
        float(box[0]),
        float(box[1]),
        member_ptr,
        member_ids,
        adj_ptr,
        adj,
        out,
    )
    return out


@nb.njit(cache=True)
def _sweep(src, upos, adj_ptr, adj, label, k, dist, queue):  # pragma: no cover
    """BFS from `src` inside bridge `k`; the farthest member (ties: larger Euclidean
    distance from `src`, then lower id)."""
    dist[src] = 0
    head = 0
    tail = 0
    queue[tail] = src
    tail += 1
    while head < tail:
        u = queue[head]
        head += 1
        for q in range(adj_ptr[u], adj_ptr[u + 1]):
            v = adj[q]
            if label[v] == k and dist[v] < 0:
                dist[v] = dist[u] + 1
                queue[tail] = v
                tail += 1
    best = src
    best_g = 0
    best_e = 0.0
    for t in range(tail):
        v = queue[t]
        ex = upos[v, 0] - upos[src, 0]
        ey = upos[v, 1] - upos[src, 1]
        ez = upos[v, 2] - upos[src, 2]
        e = ex * ex + ey * ey + ez * ez
        g = dist[v]
        if g > best_g or (g == best_g and (e > best_e or (e == best_e and v < best))):
            best = v
            best_g = g
            best_e = e
    for t in range(tail):
        dist[queue[t]] = -1
    return best


@nb.njit(cache=True)
def _ends_kernel(
    upos, member_ptr, member_ids, adj_ptr, adj, label, use_graph, ends
):  # pragma: no cover
    n = upos.shape[0]
    dist = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    for k in range(member_ptr.shape[0] - 1):
        a0 = member_ptr[k]
        m = member_ptr[k + 1] - a0
        if use_graph:
            a = _sweep(member_ids[a0], upos, adj_ptr, adj, label, k, dist, queue)
            b = _sweep(a, upos, adj_ptr, adj, label, k, dist, queue)
            ends[k, 0] = min(a, b)
            ends[k, 1] = max(a, b)
            continue
        best_e = -1.0
        for s in range(m):
            src = member_ids[a0 + s]
            for t in range(s + 1, m):
                dst = member_ids[a0 + t]
                ex = upos[dst, 0] - upos[src, 0]
                ey = upos[dst, 1] - upos[src, 1]
                ez = upos[dst, 2] - upos[src, 2]
                e = ex * ex + ey * ey + ez * ez
                if e > best_e:
                    best_e = e
                    ends[k, 0] = src
                    ends[k, 1] = dst


def end_spheres(
    upos: np.ndarray,
    member_ptr: np.ndarray,
    member_ids: np.ndarray,
    adj_ptr: np.ndarray,
    adj: np.ndarray,
    labels: np.ndarray,
    *,
    rule: str = "graph",
) -> np.ndarray:
    """The two end spheres ``(K, 2)`` of each bridge (lower id first; see the module
    docstring for `rule`). For a simple path ``"graph"`` gives the path's two ends."""
    if rule not in END_TO_END_RULES:
        raise ValueError(f"end_to_end_rule must be one of {END_TO_END_RULES}, got {rule!r}")
    k = member_ptr.shape[0] - 1
    ends = np.zeros((k, 2), dtype=np.int64)
    if k:
        _ends_kernel(upos, member_ptr, member_ids, adj_ptr, adj, labels, rule == "graph", ends)
    return ends


#: bases up to this size are triangulated by the numba kernel `_small_delaunay`, larger
#: ones by `scipy.spatial.Delaunay` (qhull)
SMALL_DELAUNAY_MAX = 24


@nb.njit(cache=True)
def _separated(ax, ay, bx, by, cx, cy, px, py, qx, qy, rx, ry, eps):  # pragma: no cover
    """Whether an edge of triangle abc (counter-clockwise) separates it from pqr."""
    xs = (ax, bx, cx)
    ys = (ay, by, cy)
    for e in range(3):
        x0 = xs[e]
        y0 = ys[e]
        x1 = xs[(e + 1) % 3]
        y1 = ys[(e + 1) % 3]
        ex = x1 - x0
        ey = y1 - y0
        if (
            ex * (py - y0) - ey * (px - x0) <= eps
            and ex * (qy - y0) - ey * (qx - x0) <= eps
            and ex * (ry - y0) - ey * (rx - x0) <= eps
        ):
            return True
    return False


@nb.njit(cache=True)
def _small_delaunay(xy, base_ptr, max_m, tri_out, tri_owner):  # pragma: no cover
    """Delaunay triangles of every base with 3 <= m <= max_m points (2D coordinates
    `xy`, CSR `base_ptr`): all triangles whose circumcircle holds no other point,
    then, for co-circular points (several valid triangulations), a greedy pass keeping
    a triangle only if it does not overlap one already kept. Returns the count."""
    nt = 0
    cap = 64 * max_m
    keep = np.empty((cap, 3), dtype=np.int64)
    for k in range(base_ptr.shape[0] - 1):
        a0 = base_ptr[k]
        m = base_ptr[k + 1] - a0
        if m < 3 or m > max_m:
            continue
        scale = 0.0
        for t in range(m):
            for c in range(2):
                v = abs(xy[a0 + t, c] - xy[a0, c])
                if v > scale:
                    scale = v
        if scale == 0.0:
            continue
        eps_o = 1e-12 * scale * scale
        eps_c = 1e-10 * scale * scale * scale * scale
        nk = 0
        for i in range(m):
            for j in range(i + 1, m):
                for l in range(j + 1, m):
                    a = a0 + i
                    b = a0 + j
                    c = a0 + l
                    ax = xy[a, 0]
                    ay = xy[a, 1]
                    bx = xy[b, 0]
                    by = xy[b, 1]
                    cx = xy[c, 0]
                    cy = xy[c, 1]
                    o = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
                    if abs(o) <= eps_o:
                        continue
                    if o < 0:  # make abc counter-clockwise
                        b, c = c, b
                        bx, by, cx, cy = cx, cy, bx, by
                    empty = True
                    for q in range(m):
                        d = a0 + q
                        if d == a or d == b or d == c:
                            continue
                        dx = xy[d, 0]
                        dy = xy[d, 1]
                        adx = ax - dx
                        ady = ay - dy
                        bdx = bx - dx
                        bdy = by - dy
                        cdx = cx - dx
                        cdy = cy - dy
                        det = (
                            (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy)
                            - (bdx * bdx + bdy * bdy) * (adx * cdy - cdx * ady)
                            + (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady)
                        )
                        if det > eps_c:
                            empty = False
                            break
                    if not empty:
                        continue
                    ok = True
                    for u in range(nk):
                        p_ = keep[u, 0]
                        q_ = keep[u, 1]
                        r_ = keep[u, 2]
                        if not (
                            _separated(
                                ax,
                                ay,
                                bx,
                                by,
                                cx,
                                cy,
                                xy[p_, 0],
                                xy[p_, 1],
                                xy[q_, 0],
                                xy[q_, 1],
                                xy[r_, 0],
                                xy[r_, 1],
                                eps_o,
                            )
                            or _separated(
                                xy[p_, 0],
                                xy[p_, 1],
                                xy[q_, 0],
                                xy[q_, 1],
                                xy[r_, 0],
                                xy[r_, 1],
                                ax,
                                ay,
                                bx,
                                by,
                                cx,
                                cy,
                                eps_o,
                            )
                        ):
                            ok = False
                            break
                    if ok and nk < cap:
                        keep[nk, 0] = a
                        keep[nk, 1] = b
                        keep[nk, 2] = c
                        nk += 1
        for u in range(nk):
            tri_out[nt, 0] = keep[u, 0]
            tri_out[nt, 1] = keep[u, 1]
            tri_out[nt, 2] = keep[u, 2]
            tri_owner[nt] = k
            nt += 1
    return nt


def _triangles_of(coords2d: np.ndarray, rule: str) -> tuple[np.ndarray, bool]:
    """Triangles (T, 3) of local indices and whether a triangulation exists."""
    m = coords2d.shape[0]
    if m < 3:
        return np.zeros((0, 3), dtype=np.int64), False
    if rule == "all_triplets":
        if m > ALL_TRIPLETS_MAX_BASE:
            raise ValueError(
                f"axis_rule='all_triplets': a base of {m} spheres exceeds "
                f"{ALL_TRIPLETS_MAX_BASE}; use axis_rule='delaunay'"
            )
        idx = np.array(list(itertools.combinations(range(m), 3)), dtype=np.int64)
        return idx, True
    if m == 3:
        return np.array([[0, 1, 2]], dtype=np.int64), True
    from scipy.spatial import Delaunay, QhullError

    try:
        tri = Delaunay(coords2d)
    except QhullError:
        return np.zeros((0, 3), dtype=np.int64), False
    return tri.simplices.astype(np.int64), True


def main_axes(
    base_pos: np.ndarray,
    base_ptr: np.ndarray,
    *,
    axis_rule: str = "delaunay",
    max_edge: float = 3.0,
    normal_weight: str = "unit",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Main axis of each bridge from its base (unwrapped base centres ``base_pos`` in
    CSR blocks ``base_ptr``).

    Returns ``axis`` (K, 3) (NaN where undefined), ``n_triangles`` (K,) and ``method``
    (K,) strings: ``"triangles"``, ``"delaunay_unfiltered"`` or ``"none"``.
    """
    if axis_rule not in AXIS_RULES:
        raise ValueError(f"axis_rule must be one of {AXIS_RULES}, got {axis_rule!r}")
    if normal_weight not in NORMAL_WEIGHTS:
        raise ValueError(f"normal_weight must be one of {NORMAL_WEIGHTS}, got {normal_weight!r}")
    max_edge = float(max_edge)
    if not max_edge > 0:
        raise ValueError(f"max_edge must be positive, got {max_edge}")
    nbr = base_ptr.shape[0] - 1
    sizes = np.diff(base_ptr)
    owner = np.repeat(np.arange(nbr), sizes)
    # best-fit plane of each base: centred second moments, batched eigh
    cnt = np.maximum(sizes, 1).astype(np.float64)
    cen = np.stack([np.bincount(owner, base_pos[:, c], minlength=nbr) for c in range(3)], 1).astype(
        np.float64
    )
    cen /= cnt[:, None]
    d = base_pos - cen[owner]
    cov = np.zeros((nbr, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            v = np.bincount(owner, d[:, a] * d[:, b], minlength=nbr)
            cov[:, a, b] = v
            cov[:, b, a] = v
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues: columns 2, 1 span the plane
    e1 = vecs[:, :, 2]
    e2 = vecs[:, :, 1]
    u = np.einsum("ij,ij->i", d, e1[owner])
    w = np.einsum("ij,ij->i", d, e2[owner])
    coords = np.stack([u, w], 1)

    tri_list: list[np.ndarray] = []
    tri_owner: list[np.ndarray] = []
    ok = np.zeros(nbr, dtype=bool)
    if axis_rule == "delaunay":
        # small bases in one numba pass (2 m - 2 - h <= 2 m triangles each)
        small = (sizes >= 3) & (sizes <= SMALL_DELAUNAY_MAX)
        cap = int(2 * sizes[small].sum()) + 1
        t_out = np.empty((cap, 3), dtype=np.int64)
        o_out = np.empty(cap, dtype=np.int64)
        nt = _small_delaunay(
            np.ascontiguousarray(coords), base_ptr, SMALL_DELAUNAY_MAX, t_out, o_out
        )
        tri_list.append(t_out[:nt])
        tri_owner.append(o_out[:nt])
        ok[o_out[:nt]] = True
        rest = np.flatnonzero(sizes > SMALL_DELAUNAY_MAX)
    else:
        rest = np.flatnonzero(sizes >= 3)
    for k in rest:
        a0, a1 = int(base_ptr[k]), int(base_ptr[k + 1])
        t, exists = _triangles_of(coords[a0:a1], axis_rule)
        if exists and t.shape[0]:
            ok[k] = True
            tri_list.append(t + a0)
            tri_owner.append(np.full(t.shape[0], k, dtype=np.int64))
    axis = np.full((nbr, 3), np.nan)
    n_tri = np.zeros(nbr, dtype=np.int64)
    method = np.full(nbr, "none", dtype=object)
    if not tri_list or sum(t.shape[0] for t in tri_list) == 0:
        return axis, n_tri, method
    tris = np.concatenate(tri_list)
    towner = np.concatenate(tri_owner)
    p0, p1, p2 = base_pos[tris[:, 0]], base_pos[tris[:, 1]], base_pos[tris[:, 2]]
    nrm = np.cross(p1 - p0, p2 - p0)
    nrm[nrm[:, 2] < 0] *= -1.0
    area2 = np.linalg.norm(nrm, axis=1)
    good = area2 > 1e-12
    longest = np.max(
        np.stack(
            [
                np.linalg.norm(p1 - p0, axis=1),
                np.linalg.norm(p2 - p1, axis=1),
                np.linalg.norm(p0 - p2, axis=1),
            ],
            1,
        ),
        axis=1,
    )
    keep = good & (longest <= max_edge)
    has_kept = np.bincount(towner[keep], minlength=nbr) > 0
    if axis_rule == "delaunay":
        # fall back to the unfiltered triangles where the edge cut removed all of them
        use = keep | (good & ~has_kept[towner])
    else:
        use = keep
    if normal_weight == "unit":
        vec = np.where(good[:, None], nrm / np.where(good, area2, 1.0)[:, None], 0.0)
    else:
        vec = 0.5 * nrm
    for c in range(3):
        axis[:, c] = np.bincount(towner[use], vec[use, c], minlength=nbr)
    n_tri = np.bincount(towner[use], minlength=nbr).astype(np.int64)
    defined = ok & (n_tri > 0) & (np.linalg.norm(axis, axis=1) > 0)
    axis[~defined] = np.nan
    method[defined & has_kept] = "triangles"
    method[defined & ~has_kept] = "delaunay_unfiltered"
    n_tri[~defined] = 0
    return axis, n_tri, method
