"""Bridges: clusters of mutually stabilised spheres, their bases and geometry.

The paper's definition: "A bridge is a configuration of particles in which the
three-point stability conditions of two or more particles are linked; that is, two or
more particles are mutually stabilised." Spheres i and j are **mutually stabilised**
when j is in i's supporting triplet and i is in j's; a **bridge** is a connected cluster
(n >= 2) of the graph of mutual stabilisations; its **base** is the set of spheres that
support a bridge sphere but are not in the bridge (n_b of them). A **linear** bridge
rests on ``n_b = n + 2`` base particles ("all of the mutually stabilised particles are
in sequence, as in a string"), a **complex** one on ``n_b < n + 2``.

Because a branched tree of mutual stabilisations with distinct base spheres also has
``n_b = n + 2``, and a simple path whose spheres share a base sphere has ``n_b < n + 2``,
the catalogue also records ``path_like`` (the mutual graph of the bridge is a simple
path) and counts the bridges where the two definitions disagree. ``linear`` is the
paper's count rule ``n_b == n + 2``.

Geometry (main axis, Theta, azimuth, base extension b, end-to-end distance for `nudef`,
vertical extent for `zed`) is computed by `sim.bridges.geometry`; its module docstring
lists the choices made where the paper is silent.

Choices made here (named parameters of `find_bridges`):

- `stable_only` (default True): only the triplets of stable spheres are read (an
  unstable sphere's partial record is ignored), so unstable spheres are in no bridge.
- `floor_rule`: how a ``FLOOR`` entry of a bridge sphere's triplet counts (see
  `sim.bridges.geometry`; default ``"image"``: one base element per floor contact,
  placed at the mirror image of the sphere). ``n_base`` counts base spheres plus floor
  elements, ``n_base_spheres`` and ``n_floor`` count them separately.
- fractions are of mobile (non-base) spheres.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..observables import mutual_pairs
from ..packing import FLOOR, Packing
from .geometry import (
    AXIS_RULES,
    END_TO_END_RULES,
    FLOOR_RULES,
    NORMAL_WEIGHTS,
    end_spheres,
    main_axes,
    unwrap_members,
)

__all__ = ["BridgeCatalogue", "find_bridges", "TABLE_COLUMNS"]

#: columns of `BridgeCatalogue.table`, in order
TABLE_COLUMNS = (
    "bridge_id",
    "n",
    "n_base",
    "n_base_spheres",
    "n_floor",
    "n_mutual",
    "linear",
    "path_like",
    "theta",
    "azimuth",
    "axis_x",
    "axis_y",
    "axis_z",
    "n_triangles",
    "axis_method",
    "base_extension",
    "end_a",
    "end_b",
    "end_to_end",
    "vertical_extent",
    "horizontal_extent",
    "z_span",
    "z_mean",
)


@dataclasses.dataclass(frozen=True, eq=False)
class BridgeCatalogue:
    """The bridges of one packing (`find_bridges`).

    **Attributes:**

    - `table`: `pandas.DataFrame`, one row per bridge (columns `TABLE_COLUMNS`):
      ``n`` members, ``n_base`` base elements (spheres + floor elements),
      ``n_base_spheres``, ``n_floor``, ``n_mutual`` (edges of the mutual graph),
      ``linear`` (``n_base == n + 2``), ``path_like``, ``theta`` (rad, [0, pi/2]),
      ``azimuth`` (rad, [0, 2 pi)), ``axis_*`` (main axis, unnormalised vector sum of
      normals), ``n_triangles``, ``axis_method``, ``base_extension`` b, ``end_a``,
      ``end_b`` (end sphere ids), ``end_to_end``, ``vertical_extent`` (|dz| of the ends,
      `zed`), ``horizontal_extent`` (horizontal part of the end-to-end vector),
      ``z_span`` (max - min member z), ``z_mean``.
    - `labels`: ``(N,)`` bridge id of each sphere, -1 if in no bridge.
    - `packing`, `settings` (the parameters used).
    """

    packing: Packing
    table: pd.DataFrame
    labels: np.ndarray
    settings: dict[str, Any]
    _member_ptr: np.ndarray
    _member_ids: np.ndarray
    _base_ptr: np.ndarray
    _base_ids: np.ndarray
    _unwrapped: np.ndarray
    _base_pos: np.ndarray

    def __len__(self) -> int:
        return int(self._member_ptr.shape[0] - 1)

    def _check(self, k: int) -> int:
        k = int(k)
        if not 0 <= k < len(self):
            raise IndexError(f"bridge {k} out of range (0..{len(self) - 1})")
        return k

    def members(self, k: int) -> np.ndarray:
        """Sphere ids of bridge ``k`` (sorted)."""
        k = self._check(k)
        return self._member_ids[self._member_ptr[k] : self._member_ptr[k + 1]].copy()

    def base(self, k: int) -> np.ndarray:
        """Sphere ids of the base of bridge ``k`` (sorted; floor elements excluded, they
        are counted in ``table.n_floor``)."""
        k = self._check(k)
        ids = self._base_ids[self._base_ptr[k] : self._base_ptr[k + 1]]
        return np.sort(ids[ids >= 0])

    def unwrapped_members(self, k: int) -> np.ndarray:
        """Unwrapped centres ``(n, 3)`` of the members of bridge ``k`` (order of `members`)."""
        return self._unwrapped[self.members(k)].copy()

    def unwrapped_base(self, k: int) -> np.ndarray:
        """Unwrapped base element centres of bridge ``k`` (floor elements included)."""
        k = self._check(k)
        return self._base_pos[self._base_ptr[k] : self._base_ptr[k + 1]].copy()

    def summary(self) -> dict[str, Any]:
        """Counts and fractions (plain Python types, JSON-ready)."""
        t = self.table
        p = self.packing
        n_mobile = int((~p.is_base).sum())
        in_br = int(t["n"].sum())
        nb = len(t)
        lin = t["linear"].to_numpy(bool)
        pth = t["path_like"].to_numpy(bool)

        def counts(col: pd.Series) -> dict[str, int]:
            vc = col.value_counts().sort_index()
            return {str(int(k)): int(v) for k, v in vc.items()}

        return {
            "n_spheres": p.n,
            "n_mobile": n_mobile,
            "n_unstable": p.n_unstable,
            "n_mutual_pairs": int(t["n_mutual"].sum()),
            "n_bridges": nb,
            "n_in_bridges": in_br,
            "fraction_in_bridges": in_br / n_mobile if n_mobile else float("nan"),
            "n_linear": int(lin.sum()),
            "linear_fraction": float(lin.mean()) if nb else float("nan"),
            "n_path_like": int(pth.sum()),
            "n_linear_path_disagree": int((lin != pth).sum()),
            "n_linear_not_path": int((lin & ~pth).sum()),
            "n_path_not_linear": int((pth & ~lin).sum()),
            "n_floor_base_elements": int(t["n_floor"].sum()),
            "n_no_axis": int((t["axis_method"] == "none").sum()),
            "n_axis_unfiltered": int((t["axis_method"] == "delaunay_unfiltered").sum()),
            "largest_bridge": int(t["n"].max()) if nb else 0,
            "mean_size": float(t["n"].mean()) if nb else float("nan"),
            "counts_by_n": counts(t["n"]),
            "linear_counts_by_n": counts(t.loc[t["linear"], "n"]),
            "n_base_distribution": counts(t["n_base"]),
            "settings": dict(self.settings),
        }


def _csr(owner: np.ndarray, values: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(owner, kind="stable")
    ptr = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=k), out=ptr[1:])
    return ptr, values[order]


def find_bridges(
    packing: Packing,
    *,
    axis_rule: str = "delaunay",
    max_edge: float = 3.0,
    normal_weight: str = "unit",
    end_to_end_rule: str = "graph",
    floor_rule: str = "image",
    stable_only: bool = True,
) -> BridgeCatalogue:
    """Identify the bridges of `packing` from its supporting triplets and measure them.

    **Arguments:**

    - `packing`: a `sim.Packing` with supporting triplets (``supports``).
    - `axis_rule`: ``"delaunay"`` or ``"all_triplets"`` (triangulation of the base for
      the main axis, `sim.bridges.geometry`).
    - `max_edge`: longest admissible triangle edge (diameters) for a "connected triplet".
    - `normal_weight`: ``"unit"`` or ``"area"``.
    - `end_to_end_rule`: ``"graph"`` or ``"max"`` (end spheres of non-path bridges).
    - `floor_rule`: ``"image"`` or ``"ignore"`` (floor contacts in the base).
    - `stable_only`: read only the triplets of stable spheres.

    Returns a `BridgeCatalogue`. Implements the paper's bridge, base, linear/complex,
    main axis, Theta, b and `nudef`/`zed` quantities (module docstrings).
    """
    if not isinstance(packing, Packing):
        raise TypeError(f"find_bridges: packing must be a sim.Packing, got {type(packing)}")
    for name, val, allowed in (
        ("axis_rule", axis_rule, AXIS_RULES),
        ("normal_weight", normal_weight, NORMAL_WEIGHTS),
        ("end_to_end_rule", end_to_end_rule, END_TO_END_RULES),
        ("floor_rule", floor_rule, FLOOR_RULES),
    ):
        if val not in allowed:
            raise ValueError(f"find_bridges: {name} must be one of {allowed}, got {val!r}")
    settings = {
        "axis_rule": axis_rule,
        "max_edge": float(max_edge),
        "normal_weight": normal_weight,
        "end_to_end_rule": end_to_end_rule,
        "floor_rule": floor_rule,
        "stable_only": bool(stable_only),
    }
    n = packing.n
    sup = np.array(packing.supports)
    if stable_only:
        sup[~packing.stable | packing.is_base] = -1
    pk = packing.replace(supports=sup) if stable_only else packing
    pairs = mutual_pairs(pk)

    # connected clusters of the mutual graph; sizes >= 2 are bridges
    g = coo_matrix(
        (np.ones(pairs.shape[0], dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n)
    )
    _, comp = connected_components(g, directed=False)
    csize = np.bincount(comp)
    in_br = csize[comp] >= 2
    # bridge ids ordered by their lowest member id
    firsts = np.flatnonzero(in_br)
    uniq_comp, first_idx = np.unique(comp[firsts], return_index=True)
    order = np.argsort(firsts[first_idx], kind="stable")
    remap = np.full(csize.shape[0], -1, dtype=np.int64)
    remap[uniq_comp[order]] = np.arange(uniq_comp.shape[0])
    labels = np.where(in_br, remap[comp], -1)
    k = int(uniq_comp.shape[0])

    members = np.flatnonzero(labels >= 0)
    member_ptr, member_ids = _csr(labels[members], members, k)
    sizes = np.diff(member_ptr)
    # CSR adjacency of the mutual graph
    ei = np.concatenate([pairs[:, 0], pairs[:, 1]])
    ej = np.concatenate([pairs[:, 1], pairs[:, 0]])
    adj_ptr, adj = _csr(ei, ej, n) if n else (np.zeros(1, np.int64), ej)
    n_mutual = np.bincount(labels[pairs[:, 0]], minlength=k) if k else np.zeros(0, np.int64)
    deg = np.diff(adj_ptr)
    maxdeg = np.zeros(k, dtype=np.int64)
    if k:
        np.maximum.at(maxdeg, labels[members], deg[members])
    path_like = (n_mutual == sizes - 1) & (maxdeg <= 2)

    # base elements: (bridge, sphere) for supporting spheres outside the bridge, and
    # (bridge, floor) per floor slot of a member
    msup = sup[members]  # (M, 3)
    mlab = np.repeat(labels[members], 3)
    who = np.repeat(members, 3)
    s = msup.ravel()
    is_sph = s >= 0
    outside = is_sph & (labels[np.where(is_sph, s, 0)] != mlab)
    key = mlab[outside] * max(n, 1) + s[outside]
    ukey, first = np.unique(key, return_index=True)
    b_bridge = ukey // max(n, 1)
    b_sphere = ukey % max(n, 1)
    b_via = who[outside][first]
    floor_slot = s == FLOOR
    if floor_rule == "image":
        f_bridge = mlab[floor_slot]
        f_via = who[floor_slot]
    else:
        f_bridge = np.zeros(0, dtype=np.int64)
        f_via = np.zeros(0, dtype=np.int64)
    n_floor = np.bincount(f_bridge, minlength=k).astype(np.int64)
    n_base_sph = np.bincount(b_bridge, minlength=k).astype(np.int64)
    n_base = n_base_sph + n_floor
    linear = n_base == sizes + 2

    # unwrap members, then place base elements relative to a member they support
    upos = unwrap_members(packing.points, packing.box, member_ptr, member_ids, adj_ptr, adj)
    pts = packing.points
    bpos_s = upos[b_via] + packing.minimum_image(pts[b_sphere] - pts[b_via])
    bpos_f = upos[f_via] - np.outer(packing.diameters[f_via], [0.0, 0.0, 1.0])
    all_owner = np.concatenate([b_bridge, f_bridge])
    all_ids = np.concatenate([b_sphere, np.full(f_bridge.shape[0], FLOOR, dtype=np.int64)])
    all_pos = np.concatenate([bpos_s, bpos_f])
    order_b = np.argsort(all_owner, kind="stable")
    base_ptr = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(np.bincount(all_owner, minlength=k), out=base_ptr[1:])
    base_ids = all_ids[order_b]
    base_pos = all_pos[order_b]

    axis, n_tri, method = main_axes(
        base_pos, base_ptr, axis_rule=axis_rule, max_edge=max_edge, normal_weight=normal_weight
    )
    anorm = np.linalg.norm(axis, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.arccos(np.clip(axis[:, 2] / anorm, -1.0, 1.0))
    azimuth = np.mod(np.arctan2(axis[:, 1], axis[:, 0]), 2 * np.pi)
    azimuth[~np.isfinite(anorm)] = np.nan

    # base extension: radius of gyration of base centres about the vertical axis
    bown = np.repeat(np.arange(k), np.diff(base_ptr))
    cnt = np.maximum(np.diff(base_ptr), 1)
    cx = np.bincount(bown, base_pos[:, 0], minlength=k) / cnt
    cy = np.bincount(bown, base_pos[:, 1], minlength=k) / cnt
    r2 = (base_pos[:, 0] - cx[bown]) ** 2 + (base_pos[:, 1] - cy[bown]) ** 2
    b_ext = np.sqrt(np.bincount(bown, r2, minlength=k) / cnt)
    b_ext[np.diff(base_ptr) == 0] = np.nan

    ends = end_spheres(upos, member_ptr, member_ids, adj_ptr, adj, labels, rule=end_to_end_rule)
    e2e = upos[ends[:, 1]] - upos[ends[:, 0]] if k else np.zeros((0, 3))
    mown = labels[member_ids]
    zmax = np.full(k, -np.inf)
    zmin = np.full(k, np.inf)
    np.maximum.at(zmax, mown, upos[member_ids, 2])
    np.minimum.at(zmin, mown, upos[member_ids, 2])
    zmean = np.bincount(mown, upos[member_ids, 2], minlength=k) / np.maximum(sizes, 1)

    table = pd.DataFrame(
        {
            "bridge_id": np.arange(k, dtype=np.int64),
            "n": sizes.astype(np.int64),
            "n_base": n_base,
            "n_base_spheres": n_base_sph,
            "n_floor": n_floor,
            "n_mutual": n_mutual.astype(np.int64),
            "linear": linear,
            "path_like": path_like,
            "theta": theta,
            "azimuth": azimuth,
            "axis_x": axis[:, 0],
            "axis_y": axis[:, 1],
            "axis_z": axis[:, 2],
            "n_triangles": n_tri,
            "axis_method": pd.Series(method, dtype=object),
            "base_extension": b_ext,
            "end_a": ends[:, 0],
            "end_b": ends[:, 1],
            "end_to_end": np.linalg.norm(e2e, axis=1),
            "vertical_extent": np.abs(e2e[:, 2]),
            "horizontal_extent": np.hypot(e2e[:, 0], e2e[:, 1]),
            "z_span": zmax - zmin,
            "z_mean": zmean,
        },
        columns=list(TABLE_COLUMNS),
    )
    return BridgeCatalogue(
        packing=packing,
        table=table,
        labels=labels,
        settings=settings,
        _member_ptr=member_ptr,
        _member_ids=member_ids,
        _base_ptr=base_ptr,
        _base_ids=base_ids,
        _unwrapped=upos,
        _base_pos=base_pos,
    )
