"""numba kernel of D²min for one frame (module level: compiled on first call, cached on disk).

Same inputs and outputs as the numpy path in ``_d2min.py`` (undirected pairs i < j
with reference separations d0): Lees-Edwards pair separations, the per-particle sums
X = sum d0 d0^T and Y = sum d d0^T (both ends of a pair receive the same terms, since
reversing a pair flips both d and d0), J = Y X^{-1}, and the residual sum, in two
passes over the pairs. The condition number uses the closed-form (trigonometric)
eigenvalues of the symmetric 3x3 X and the inverse its cofactors. Serial (``nogil``): frames run in parallel through the process
backend instead.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _d2min_frame_kernel(pos, bi, bj, d0, F, lat, lat_inv, periodic, n, min_neighbors, max_condition):
    m = bi.shape[0]
    X = np.zeros((n, 3, 3))
    Y = np.zeros((n, 3, 3))
    count = np.zeros(n, dtype=np.int64)
    d = np.empty((m, 3))
    pred = np.empty(3)
    raw = np.empty(3)
    s = np.empty(3)
    for e in range(m):
        a = bi[e]
        b = bj[e]
        for k in range(3):
            pred[k] = F[k, 0] * d0[e, 0] + F[k, 1] * d0[e, 1] + F[k, 2] * d0[e, 2]
        for k in range(3):
            raw[k] = pos[b, k] - pos[a, k] - pred[k]
        for k in range(3):
            s[k] = lat_inv[k, 0] * raw[0] + lat_inv[k, 1] * raw[1] + lat_inv[k, 2] * raw[2]
            if periodic[k]:
                s[k] -= np.rint(s[k])
        for k in range(3):
            d[e, k] = pred[k] + lat[k, 0] * s[0] + lat[k, 1] * s[1] + lat[k, 2] * s[2]
        count[a] += 1
        count[b] += 1
        for u in range(3):
            for v in range(3):
                x = d0[e, u] * d0[e, v]
                y = d[e, u] * d0[e, v]
                X[a, u, v] += x
                X[b, u, v] += x
                Y[a, u, v] += y
                Y[b, u, v] += y
    J = np.zeros((n, 3, 3))
    valid = np.zeros(n, dtype=np.bool_)
    Xi = np.empty((3, 3))
    for p in range(n):
        if count[p] < min_neighbors:
            continue
        A = X[p]
        # smallest and largest eigenvalue of the symmetric 3x3 A (closed form, trigonometric);
        # inlined, like the inverse below: a call to another jitted function would be a second cache entry
        p1 = A[0, 1] ** 2 + A[0, 2] ** 2 + A[1, 2] ** 2
        q3 = (A[0, 0] + A[1, 1] + A[2, 2]) / 3.0
        p2 = (A[0, 0] - q3) ** 2 + (A[1, 1] - q3) ** 2 + (A[2, 2] - q3) ** 2 + 2.0 * p1
        if p2 <= 0.0:
            lo = q3
            hi = q3
        else:
            pp = np.sqrt(p2 / 6.0)
            b00 = (A[0, 0] - q3) / pp
            b11 = (A[1, 1] - q3) / pp
            b22 = (A[2, 2] - q3) / pp
            b01 = A[0, 1] / pp
            b02 = A[0, 2] / pp
            b12 = A[1, 2] / pp
            r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
            if r <= -1.0:
                phi = np.pi / 3.0
            elif r >= 1.0:
                phi = 0.0
            else:
                phi = np.arccos(r) / 3.0
            hi = q3 + 2.0 * pp * np.cos(phi)
            lo = q3 + 2.0 * pp * np.cos(phi + 2.0 * np.pi / 3.0)
        if not (lo > 0 and hi > 0) or hi / lo > max_condition:
            continue
        c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
        c01 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
        c02 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
        det = A[0, 0] * c00 + A[1, 0] * c01 + A[2, 0] * c02
        Xi[0, 0] = c00 / det
        Xi[0, 1] = c01 / det
        Xi[0, 2] = c02 / det
        Xi[1, 0] = (A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]) / det
        Xi[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) / det
        Xi[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) / det
        Xi[2, 0] = (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]) / det
        Xi[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) / det
        Xi[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det
        for u in range(3):
            for v in range(3):
                J[p, u, v] = Y[p, u, 0] * Xi[0, v] + Y[p, u, 1] * Xi[1, v] + Y[p, u, 2] * Xi[2, v]
        valid[p] = True
    vals = np.zeros(n)
    for e in range(m):
        a = bi[e]
        b = bj[e]
        ra = 0.0
        rb = 0.0
        for k in range(3):
            ja = d[e, k] - (J[a, k, 0] * d0[e, 0] + J[a, k, 1] * d0[e, 1] + J[a, k, 2] * d0[e, 2])
            jb = d[e, k] - (J[b, k, 0] * d0[e, 0] + J[b, k, 1] * d0[e, 1] + J[b, k, 2] * d0[e, 2])
            ra += ja * ja
            rb += jb * jb
        vals[a] += ra
        vals[b] += rb
    for p in range(n):
        if not valid[p]:
            vals[p] = np.nan
    return vals, valid, count


def d2min_frame(pos, bi, bj, d0, F, lattice_box, n, min_neighbors, max_condition):
    """D²min of one frame from undirected reference pairs (see the module docstring)."""

    def f64(a):
        return np.require(a, np.float64, ["C", "W"])  # one numba signature whatever the input's flags

    return _d2min_frame_kernel(
        f64(pos),
        np.require(bi, np.int64, ["C", "W"]),
        np.require(bj, np.int64, ["C", "W"]),
        f64(d0),
        f64(F),
        f64(lattice_box.matrix),
        f64(lattice_box.inverse),
        np.array(lattice_box.periodic, dtype=np.bool_),
        int(n),
        int(min_neighbors),
        float(max_condition),
    )
