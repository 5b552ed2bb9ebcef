"""The height order of the drop and roll's rounds: a stable sort of positive heights.

Each round of the collective drop and roll lists its active spheres in order of
increasing height, ties kept in scan order (`sim.engine.drop_and_roll.collective_drop`).
That is a stable argsort of positive float64 keys, redone every round (~200 rounds per
cycle): with a comparison mergesort it costs ~0.1 ms at N = 2200 and ~13 ms at N = 10^5
per round, a second per cycle at 10^5. `height_order` is a least-significant-digit radix
sort of the keys' IEEE-754 bit patterns, which for positive floats (every centre is at
least 1/2 above the floor) order exactly as the floats, in passes of 8 bits, skipping the
passes whose byte is the same for every key (the sign and most exponent bits of heights
within a factor of 2^k); the passes cover the upper 32 bits only, and an insertion sort
by the whole key finishes the order of the few heights that share them. Both are
stable, so the order is that of ``numpy.argsort(keys, kind="stable")``, element for
element: the rounds, and every result, are unchanged.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _radix(u, n, first, work_u, work_i, out_u, out_i, hist):
    """Stable LSD radix sort of ``u[:n]`` (uint64) by its bytes ``first`` to 7, in passes
    of 8 bits, skipping a pass whose byte is the same for every key: the keys in
    ``out_u[:n]``, their input positions in ``out_i[:n]``."""
    src_u = out_u
    src_i = out_i
    dst_u = work_u
    dst_i = work_i
    for k in range(n):
        src_u[k] = u[k]
        src_i[k] = k
    mask = np.uint64(255)
    in_out = True  # the sorted pairs are in out_u / out_i
    for p in range(first, 8):
        shift = np.uint64(8 * p)
        for d in range(256):
            hist[d] = 0
        for k in range(n):
            hist[np.int64((src_u[k] >> shift) & mask)] += 1
        if n == 0 or hist[np.int64((src_u[0] >> shift) & mask)] == n:
            continue  # every key has this byte: the pass would not move anything
        total = 0
        for d in range(256):
            c = hist[d]
            hist[d] = total
            total += c
        for k in range(n):
            d = np.int64((src_u[k] >> shift) & mask)
            j = hist[d]
            hist[d] = j + 1
            dst_u[j] = src_u[k]
            dst_i[j] = src_i[k]
        src_u, dst_u = dst_u, src_u
        src_i, dst_i = dst_i, src_i
        in_out = not in_out
    if not in_out:
        for k in range(n):
            out_u[k] = src_u[k]
            out_i[k] = src_i[k]


@njit(cache=True)
def height_order(keys, n, work_u, work_i, out_u, out_i, hist):
    """Stable ascending order of the positive floats ``keys[:n]`` (an int64 array of
    length ``n``, a view of ``out_i``). ``work_u``/``out_u`` (uint64) and
    ``work_i``/``out_i`` (int64) are scratch arrays of length >= n, ``hist`` an int64
    array of 256.

    The radix passes run on the upper 32 bits only (sign, exponent and the first 20
    mantissa bits: heights closer than ~1e-6 relative share them), then an insertion
    sort by the whole key, stable, puts the few keys that share their upper half in
    order: the order of the full radix sort with half its passes. Keys so close that the
    insertion sort would move them more than ``8 n`` places in all (not heights of a
    packing, but possible input) are sorted by the full radix sort instead."""
    u = keys[:n].view(np.uint64)
    _radix(u, n, 4, work_u, work_i, out_u, out_i, hist)
    budget = 8 * n + 64
    moves = 0
    for a in range(1, n):
        ku = out_u[a]
        if out_u[a - 1] <= ku:
            continue
        ki = out_i[a]
        b = a
        while b > 0 and out_u[b - 1] > ku:
            out_u[b] = out_u[b - 1]
            out_i[b] = out_i[b - 1]
            b -= 1
        out_u[b] = ku
        out_i[b] = ki
        moves += a - b
        if moves > budget:
            _radix(u, n, 0, work_u, work_i, out_u, out_i, hist)
            break
    return out_i[:n]


@njit(cache=True)
def ties_by_rank(order, n, sorted_u, item, rank):
    """Within each run of equal keys of a `height_order` result ``order[:n]`` (the keys
    sorted, as bit patterns, in ``sorted_u[:n]``: its ``out_u``), reorder by
    ``rank[item[order[a]]]`` ascending (insertion sort: runs have a few keys). The order
    by key, ties by rank, whatever order the keys were listed in: the drop and roll lists
    its spheres in memory order and breaks ties in scan order."""
    a = 0
    while a < n - 1:
        if sorted_u[a + 1] != sorted_u[a]:
            a += 1
            continue
        e = a + 2
        while e < n and sorted_u[e] == sorted_u[a]:
            e += 1
        for c in range(a + 1, e):
            v = order[c]
            rv = rank[item[v]]
            b = c
            while b > a and rank[item[order[b - 1]]] > rv:
                order[b] = order[b - 1]
                b -= 1
            order[b] = v
        a = e


@njit(cache=True)
def order_workspace(n):
    """Scratch arrays of `height_order` for up to ``n`` keys."""
    return (
        np.empty(n, dtype=np.uint64),
        np.empty(n, dtype=np.int64),
        np.empty(n, dtype=np.uint64),
        np.empty(n, dtype=np.int64),
        np.empty(256, dtype=np.int64),
    )
