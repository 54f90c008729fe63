"""Kernels for rigid units: 4-cliques and pentagonal bipyramids from sorted CSR adjacency.

Each function comes twice with the same signature: a numba kernel (parallel over
particles or bonds, two passes: count, then fill at prefix-summed offsets, so the
output order is deterministic) and a pure-python reference built on sets and
``itertools.combinations`` that shares no code with it.

Inputs are the CSR arrays of :class:`~gelnet.topology.ContactNetwork`
(``indptr``, ``indices`` with every neighbour list sorted ascending) and, for
bipyramids, the bond end points ``i < j``.
"""

from __future__ import annotations

from itertools import combinations, permutations

import numba as nb  # compiles nothing on import; kernels compile on first call, cached on disk
import numpy as np


@nb.njit(cache=True, nogil=True, inline="always")
def _adjacent(indptr, indices, u, v):
    # binary search v in the sorted neighbour list of u
    lo = indptr[u]
    hi = indptr[u + 1]
    while lo < hi:
        mid = (lo + hi) >> 1
        w = indices[mid]
        if w < v:
            lo = mid + 1
        elif w > v:
            hi = mid
        else:
            return True
    return False

@nb.njit(cache=True, nogil=True)
def _common_above(indptr, indices, a, pb, b, buf):
    # neighbours of a after position pb (all > b since sorted) that are also neighbours of b (> b)
    m = 0
    x = pb + 1
    xe = indptr[a + 1]
    y = indptr[b]
    ye = indptr[b + 1]
    while y < ye and indices[y] <= b:
        y += 1
    while x < xe and y < ye:
        u = indices[x]
        w = indices[y]
        if u < w:
            x += 1
        elif u > w:
            y += 1
        else:
            buf[m] = u
            m += 1
            x += 1
            y += 1
    return m

@nb.njit(cache=True, nogil=True)
def _cliques_of(indptr, indices, a, buf, out, start, fill):
    cnt = 0
    for pb in range(indptr[a], indptr[a + 1]):
        b = indices[pb]
        if b <= a:
            continue
        m = _common_above(indptr, indices, a, pb, b, buf)
        for x in range(m):
            c = buf[x]
            for y in range(x + 1, m):
                d = buf[y]
                if _adjacent(indptr, indices, c, d):
                    if fill:
                        r = start + cnt
                        out[r, 0] = a
                        out[r, 1] = b
                        out[r, 2] = c
                        out[r, 3] = d
                    cnt += 1
    return cnt

@nb.njit(cache=True, parallel=True, nogil=True)
def four_cliques(indptr, indices):
    n = len(indptr) - 1
    maxdeg = 0
    for p in range(n):
        maxdeg = max(maxdeg, indptr[p + 1] - indptr[p])
    counts = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty((0, 4), dtype=np.int64)
    for a in nb.prange(n):
        buf = np.empty(maxdeg, dtype=np.int64)
        counts[a + 1] = _cliques_of(indptr, indices, a, buf, dummy, 0, False)
    for a in range(n):
        counts[a + 1] += counts[a]
    out = np.empty((counts[n], 4), dtype=np.int64)
    for a in nb.prange(n):
        if counts[a + 1] > counts[a]:
            buf = np.empty(maxdeg, dtype=np.int64)
            _cliques_of(indptr, indices, a, buf, out, counts[a], True)
    return out

@nb.njit(cache=True, nogil=True)
def _rings_of(indptr, indices, a, b, buf, adj, induced, out, start, fill):
    # common neighbours of a and b (all of them), then 5-cycles among them
    m = 0
    x = indptr[a]
    xe = indptr[a + 1]
    y = indptr[b]
    ye = indptr[b + 1]
    while x < xe and y < ye:
        u = indices[x]
        w = indices[y]
        if u < w:
            x += 1
        elif u > w:
            y += 1
        else:
            buf[m] = u
            m += 1
            x += 1
            y += 1
    if m < 5:
        return 0
    for p in range(m):
        adj[p, p] = False
        for q in range(p + 1, m):
            e = _adjacent(indptr, indices, buf[p], buf[q])
            adj[p, q] = e
            adj[q, p] = e
    cnt = 0
    # cycle (i0 i1 i2 i3 i4): i0 the smallest position, i1 < i4 fixes the direction
    for i0 in range(m):
        for i1 in range(i0 + 1, m):
            if not adj[i0, i1]:
                continue
            for i2 in range(i0 + 1, m):
                if i2 == i1 or not adj[i1, i2]:
                    continue
                if induced and adj[i0, i2]:
                    continue
                for i3 in range(i0 + 1, m):
                    if i3 == i1 or i3 == i2 or not adj[i2, i3]:
                        continue
                    if induced and (adj[i0, i3] or adj[i1, i3]):
                        continue
                    for i4 in range(i1 + 1, m):
                        if i4 == i2 or i4 == i3 or not adj[i3, i4] or not adj[i4, i0]:
                            continue
                        if induced and (adj[i1, i4] or adj[i2, i4]):
                            continue
                        if fill:
                            r = start + cnt
                            out[r, 0] = a
                            out[r, 1] = b
                            out[r, 2] = buf[i0]
                            out[r, 3] = buf[i1]
                            out[r, 4] = buf[i2]
                            out[r, 5] = buf[i3]
                            out[r, 6] = buf[i4]
                        cnt += 1
    return cnt

@nb.njit(cache=True, parallel=True, nogil=True)
def bipyramids(indptr, indices, bi, bj, induced):
    n = len(indptr) - 1
    nb_ = len(bi)
    maxdeg = 0
    for p in range(n):
        maxdeg = max(maxdeg, indptr[p + 1] - indptr[p])
    counts = np.zeros(nb_ + 1, dtype=np.int64)
    dummy = np.empty((0, 7), dtype=np.int64)
    for e in nb.prange(nb_):
        buf = np.empty(maxdeg, dtype=np.int64)
        adj = np.empty((maxdeg, maxdeg), dtype=np.bool_)
        counts[e + 1] = _rings_of(indptr, indices, bi[e], bj[e], buf, adj, induced, dummy, 0, False)
    for e in range(nb_):
        counts[e + 1] += counts[e]
    out = np.empty((counts[nb_], 7), dtype=np.int64)
    for e in nb.prange(nb_):
        if counts[e + 1] > counts[e]:
            buf = np.empty(maxdeg, dtype=np.int64)
            adj = np.empty((maxdeg, maxdeg), dtype=np.bool_)
            _rings_of(indptr, indices, bi[e], bj[e], buf, adj, induced, out, counts[e], True)
    return out


def _kernels():
    """The numba kernels by name (module level, so numba's disk cache is reused across processes)."""
    return {"four_cliques": four_cliques, "bipyramids": bipyramids}


# ----------------------------------------------------------------------------
# numba entry points


def four_cliques_numba(indptr, indices) -> np.ndarray:
    """(T, 4) int64 4-cliques, rows ascending, rows in lexicographic order."""
    return _kernels()["four_cliques"](np.asarray(indptr, np.int64), np.asarray(indices, np.int64))


def bipyramids_numba(indptr, indices, bi, bj, induced: bool) -> np.ndarray:
    """(P, 7) int64: apexes (a < b) then the ring; rows ordered by axis bond then ring."""
    return _kernels()["bipyramids"](
        np.asarray(indptr, np.int64), np.asarray(indices, np.int64), np.asarray(bi, np.int64),
        np.asarray(bj, np.int64), bool(induced),
    )


# ----------------------------------------------------------------------------
# pure-python references (sets and combinations; no shared code with the kernels)


def _neighbour_sets(indptr, indices):
    return [set(int(x) for x in indices[indptr[p] : indptr[p + 1]]) for p in range(len(indptr) - 1)]


def four_cliques_python(indptr, indices) -> np.ndarray:
    """Reference: for every a, every 3-subset of its higher neighbours that is a triangle."""
    nbr = _neighbour_sets(indptr, indices)
    rows = []
    for a in range(len(nbr)):
        up = sorted(x for x in nbr[a] if x > a)
        for b, c, d in combinations(up, 3):
            if c in nbr[b] and d in nbr[b] and d in nbr[c]:
                rows.append((a, b, c, d))
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


def _canonical_ring(cycle):
    # start at the smallest member, go towards its smaller ring neighbour
    k = cycle.index(min(cycle))
    r = cycle[k:] + cycle[:k]
    if r[1] > r[-1]:
        r = [r[0]] + r[1:][::-1]
    return tuple(r)


def bipyramids_python(indptr, indices, bi, bj, induced: bool) -> np.ndarray:
    """Reference: for every bond, every 5-subset of the common neighbours, test every Hamiltonian cycle."""
    nbr = _neighbour_sets(indptr, indices)
    rows = []
    for a, b in zip(np.asarray(bi).tolist(), np.asarray(bj).tolist()):
        common = sorted(nbr[a] & nbr[b])
        for five in combinations(common, 5):
            n_edges = sum(1 for u, v in combinations(five, 2) if v in nbr[u])
            if induced and n_edges != 5:
                continue
            rings = set()
            first = five[0]
            for rest in permutations(five[1:]):
                cyc = (first,) + rest
                if all(cyc[(t + 1) % 5] in nbr[cyc[t]] for t in range(5)):
                    rings.add(_canonical_ring(list(cyc)))
            for ring in sorted(rings):
                rows.append((a, b) + ring)
    return np.array(rows, dtype=np.int64).reshape(-1, 7)
