"""The one cell list of gelnet: binning, counting sort, the 27-cell stencil, pair lists and their CSR layout.

Used by contact search (:func:`gelnet.topology.contact_network`), the FIRE quench's pair list
(:func:`gelnet.mechanics.minimize`), D2min's neighbour pairs and the embedded simulation engine's parallel force
kernels (:func:`pair_csr`, :func:`minus_partner_forces`, :func:`counting_sort`).

The cell list works in fractional space: along axis k it uses ``n_k = floor(w_k / rcut)`` cells, where ``w_k`` is
the perpendicular width of the box, so each cell is at least ``rcut`` thick and the 27 neighbouring cells hold every
candidate, for any tilt. Non-periodic axes use the bounding range of the data and no wrap. Minimum image by
:func:`gelnet.lib.pbc.minimum_image_fractional`.

All kernels are module-level ``njit(cache=True)`` functions: importing this module compiles nothing, and the
on-disk cache is reused across processes.
"""

from __future__ import annotations

import numba as nb  # importing numba compiles nothing; kernels compile on first call, cached on disk
import numpy as np

from .pbc import minimum_image_fractional

__all__ = [
    "cell_grid",
    "sort_into_cells",
    "neighbour_cells",
    "counting_sort",
    "pair_csr",
    "minus_partner_forces",
    "cell_pairs",
    "cell_list_contacts",
    "gap_pairs_kernel",
    "gap_pairs",
]


@nb.njit(cache=True, nogil=True, inline="always")
def _axis_cell(c, n, periodic):
    """Cell index c along an axis of n cells: wrapped when periodic, -1 outside an open axis."""
    if periodic:
        return c % n
    return c if 0 <= c < n else -1


@nb.njit(cache=True, nogil=True, inline="always")
def neighbour_cells(ca0, cb0, ce0, n0, n1, n2, periodic, seen):
    """The distinct cells of the 3 x 3 x 3 stencil around cell (ca0, cb0, ce0), into ``seen``; returns how many.

    Periodic axes wrap; open axes drop cells outside the grid; an axis with fewer than 3 cells would visit a
    cell twice, so duplicates are dropped (order: a, b, e from -1 to 1, the first visit kept).
    """
    nseen = 0
    for a in range(-1, 2):
        ca = _axis_cell(ca0 + a, n0, periodic[0])
        if ca < 0:
            continue
        for b in range(-1, 2):
            cb = _axis_cell(cb0 + b, n1, periodic[1])
            if cb < 0:
                continue
            for e in range(-1, 2):
                ce = _axis_cell(ce0 + e, n2, periodic[2])
                if ce < 0:
                    continue
                c = (ca * n1 + cb) * n2 + ce
                dup = False
                for t in range(nseen):
                    if seen[t] == c:
                        dup = True
                        break
                if not dup:
                    seen[nseen] = c
                    nseen += 1
    return nseen


@nb.njit(cache=True, nogil=True)
def counting_sort(keys, nkeys):
    """Stable counting sort of integer ``keys`` in [0, nkeys): bucket starts (nkeys + 1,) and the indices in key order.

    The indices with key c are ``order[start[c]:start[c + 1]]``, increasing. O(N + nkeys), serial.
    """
    n = keys.shape[0]
    start = np.zeros(nkeys + 1, dtype=np.int64)
    for p in range(n):
        start[keys[p] + 1] += 1
    for c in range(nkeys):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for p in range(n):
        c = keys[p]
        order[fill[c]] = p
        fill[c] += 1
    return start, order


@nb.njit(cache=True, nogil=True)
def pair_csr(pi, pj, n):
    """Finder rows and partner incidence of a half pair list grouped by finder (``pi`` non-decreasing).

    The pairs found by p are ``fstart[p]:fstart[p+1]``; ``inc[pstart[p]:pstart[p+1]]`` lists the pairs
    q with ``pj[q] == p`` in increasing q. O(N + M), serial (once per pair-list build). Used by the
    deterministic parallel force kernels of the FIRE quench and of the embedded engine.
    """
    fstart, _ = counting_sort(pi, n)
    pstart, inc = counting_sort(pj, n)
    return fstart, pstart, inc


@nb.njit(cache=True, nogil=True, inline="always")
def minus_partner_forces(fx, fy, fz, p, pstart, inc, pf):
    """(fx, fy, fz) minus the per-pair forces ``pf`` of the pairs where p is the partner, in pair order (the fixed
    order that makes the parallel force kernels deterministic)."""
    for k in range(pstart[p], pstart[p + 1]):
        q = inc[k]
        fx -= pf[q, 0]
        fy -= pf[q, 1]
        fz -= pf[q, 2]
    return fx, fy, fz


@nb.njit(cache=True, parallel=True, nogil=True)
def cell_pairs(s, matrix, periodic, ncell, lo, span, rcut, radii, delta):
    n = s.shape[0]
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    cidx, start, order = sort_into_cells(s, periodic, ncell, lo, span)
    # particle data in cell order, for memory locality in the pair loop
    ss = np.empty((n, 3), dtype=np.float64)
    rs = np.empty(n, dtype=np.float64)
    cs = np.empty((n, 3), dtype=np.int64)
    for t in nb.prange(n):
        q = order[t]
        for k in range(3):
            ss[t, k] = s[q, k]
            cs[t, k] = cidx[q, k]
        rs[t] = radii[q]
    r2max = rcut * rcut
    # neighbour cell offsets along each axis, deduplicated when an axis has < 3 cells
    nper = np.zeros(n, dtype=np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            offs = np.zeros(n + 1, dtype=np.int64)
            for p in range(n):
                offs[p + 1] = offs[p] + nper[p]
            total = offs[n]
            out_i = np.empty(total, dtype=np.int64)
            out_j = np.empty(total, dtype=np.int64)
            out_v = np.empty((total, 3), dtype=np.float64)
            out_h = np.empty(total, dtype=np.float64)
        for p in nb.prange(n):
            cnt = 0
            if pass_ == 1:
                pos = offs[p]
            d = np.empty(3, dtype=np.float64)
            seen = np.empty(27, dtype=np.int64)
            nseen = neighbour_cells(cs[p, 0], cs[p, 1], cs[p, 2], n0, n1, n2, periodic, seen)
            for u in range(nseen):
                c = seen[u]
                for q in range(max(start[c], p + 1), start[c + 1]):
                    for k in range(3):
                        d[k] = ss[q, k] - ss[p, k]
                    minimum_image_fractional(d, periodic)
                    x = matrix[0, 0] * d[0] + matrix[0, 1] * d[1] + matrix[0, 2] * d[2]
                    y = matrix[1, 1] * d[1] + matrix[1, 2] * d[2]
                    z = matrix[2, 2] * d[2]
                    r2 = x * x + y * y + z * z
                    if r2 > r2max:
                        continue
                    h = np.sqrt(r2) - rs[p] - rs[q]
                    if h > delta:
                        continue
                    if pass_ == 1:
                        op, oq = order[p], order[q]
                        sg = 1.0
                        if op > oq:
                            op, oq = oq, op
                            sg = -1.0
                        out_i[pos] = op
                        out_j[pos] = oq
                        out_v[pos, 0] = sg * x
                        out_v[pos, 1] = sg * y
                        out_v[pos, 2] = sg * z
                        out_h[pos] = h
                        pos += 1
                    cnt += 1
            if pass_ == 0:
                nper[p] = cnt
    return out_i, out_j, out_v, out_h


def _fractional_setup(s, periodic):
    """Lower corner and span of the fractional range covered by cells, per axis."""
    lo = np.empty(3)
    span = np.empty(3)
    for k in range(3):
        if periodic[k]:
            lo[k], span[k] = -0.5, 1.0
        else:
            a, b = (float(s[:, k].min()), float(s[:, k].max())) if len(s) else (0.0, 1.0)
            pad = max(1e-9, 1e-9 * abs(b - a))
            lo[k], span[k] = a - pad, (b - a) + 2 * pad
    return lo, span


def cell_grid(s, matrix, periodic, rcut):
    """Fractional range (lo, span) and cell counts per axis, each cell at least ``rcut`` thick.

    The thickness of a fractional slab along k is span_k * w_k with w_k = 1/|row k of M^{-1}|;
    the cell count is bounded in very sparse open systems to keep memory linear in N.
    """
    periodic = np.asarray(periodic, dtype=np.bool_)
    lo, span = _fractional_setup(s, periodic)
    widths = 1.0 / np.linalg.norm(np.linalg.inv(matrix), axis=1)
    cap = max(8 * len(s), 27)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        counts = np.floor(span * widths / rcut)
    # clip before the integer cast (radii of 1e-300 give 1e300 cells) and multiply in float (no int64 overflow)
    ncell = np.clip(np.nan_to_num(counts, nan=1.0, posinf=cap), 1, cap).astype(np.int64)
    while float(np.prod(ncell.astype(np.float64))) > cap:
        ncell = np.maximum(1, ncell // 2)
    return lo, span, ncell


@nb.njit(cache=True, nogil=True)
def sort_into_cells(s, periodic, ncell, lo, span):
    """Serial binning: per-particle cell coordinates (N, 3), cell start offsets and particles in cell order."""
    n = s.shape[0]
    n1, n2 = ncell[1], ncell[2]
    ntot = ncell[0] * n1 * n2
    cidx = np.empty((n, 3), dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for p in range(n):
        for k in range(3):
            u = (s[p, k] - lo[k]) / span[k]
            if periodic[k]:
                u -= np.floor(u)
            c = np.int64(u * ncell[k])
            if c < 0:
                c = 0
            if c >= ncell[k]:
                c = ncell[k] - 1
            cidx[p, k] = c
        cell_of[p] = (cidx[p, 0] * n1 + cidx[p, 1]) * n2 + cidx[p, 2]
    start, order = counting_sort(cell_of, ntot)
    return cidx, start, order


def cell_list_contacts(s, matrix, periodic, radii, delta, rcut):
    """Contacts with h <= delta from a numba cell list. Returns i, j, vectors, h (unsorted within rows)."""
    periodic = np.asarray(periodic, dtype=np.bool_)
    lo, span, ncell = cell_grid(s, matrix, periodic, rcut)
    # fresh writable C-contiguous copies: numba compiles (and caches) one specialisation per array layout and
    # read-only flag, so always passing the same kind keeps a single cached kernel
    return cell_pairs(
        np.array(s, dtype=np.float64, order="C"),
        np.array(matrix, dtype=np.float64, order="C"),
        np.array(periodic, dtype=np.bool_),
        np.array(ncell, dtype=np.int64),
        np.array(lo, dtype=np.float64),
        np.array(span, dtype=np.float64),
        float(rcut),
        np.array(radii, dtype=np.float64, order="C"),
        float(delta),
    )


@nb.njit(cache=True, nogil=True)
def gap_pairs_kernel(s, matrix, periodic, ncell, lo, span, radii, gap):
    """Pairs i < j with surface gap <= ``gap`` (minimum image), from fractional coordinates ``s``.

    Serial cell list in fractional space: ``ncell[k]`` cells along axis k, each at least
    ``2 max(radii) + gap`` thick (the caller chooses ncell); non-periodic axes span
    ``[lo, lo + span)``. Returns (i, j) int64 arrays.
    """
    n = s.shape[0]
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    cidx, start, order = sort_into_cells(s, periodic, ncell, lo, span)
    cap = 8 * n + 16
    out_i = np.empty(cap, dtype=np.int64)
    out_j = np.empty(cap, dtype=np.int64)
    m = 0
    d = np.empty(3)
    seen = np.empty(27, dtype=np.int64)
    for p in range(n):
        nseen = neighbour_cells(cidx[p, 0], cidx[p, 1], cidx[p, 2], n0, n1, n2, periodic, seen)
        for u in range(nseen):
            c = seen[u]
            for t in range(start[c], start[c + 1]):
                q = order[t]
                if q <= p:
                    continue
                for k in range(3):
                    d[k] = s[q, k] - s[p, k]
                minimum_image_fractional(d, periodic)
                x = matrix[0, 0] * d[0] + matrix[0, 1] * d[1] + matrix[0, 2] * d[2]
                y = matrix[1, 0] * d[0] + matrix[1, 1] * d[1] + matrix[1, 2] * d[2]
                z = matrix[2, 0] * d[0] + matrix[2, 1] * d[1] + matrix[2, 2] * d[2]
                h = np.sqrt(x * x + y * y + z * z) - radii[p] - radii[q]
                if h > gap:
                    continue
                if m == cap:
                    cap *= 2
                    ni = np.empty(cap, dtype=np.int64)
                    nj = np.empty(cap, dtype=np.int64)
                    ni[:m] = out_i[:m]
                    nj[:m] = out_j[:m]
                    out_i = ni
                    out_j = nj
                out_i[m] = p
                out_j[m] = q
                m += 1
    return out_i[:m].copy(), out_j[:m].copy()


def gap_pairs(positions, box, radii, gap):
    """Pairs i < j with surface gap <= ``gap`` (serial cell list, minimum image in ``box``): (i, j) int64 arrays.

    The serial kernel (no thread start-up) because the FIRE quench rebuilds its pair list often.
    """
    s = box.fractional(positions)
    periodic = np.asarray(box.periodic, dtype=np.bool_)
    lo, span, ncell = cell_grid(s, box.matrix, periodic, 2.0 * float(radii.max()) + gap)
    return gap_pairs_kernel(
        np.ascontiguousarray(s), np.ascontiguousarray(box.matrix, dtype=np.float64), periodic, ncell, lo, span,
        np.ascontiguousarray(radii, dtype=np.float64), float(gap),
    )
