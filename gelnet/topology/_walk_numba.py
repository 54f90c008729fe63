"""numba kernel of the random walks (imported lazily by :mod:`._walk_kernels`; see its docstring).

Module-level ``njit`` functions (not closures) so that numba's on-disk cache is reused
between processes; nothing is compiled until the first call.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_WALK_MULT = np.uint64(0xD1B54A32D192ED03)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


@nb.njit(cache=True, nogil=True, inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(cache=True, nogil=True, inline="always")
def _is_neighbor(indptr, indices, t, x):
    lo = indptr[t]
    hi = indptr[t + 1]
    while lo < hi:
        mid = (lo + hi) >> 1
        if indices[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo < indptr[t + 1] and indices[lo] == x


@nb.njit(cache=True, parallel=True, nogil=True)
def walks(indptr, indices, starts, walk_length, key, inv_p, inv_q, second_order):
    nw = starts.shape[0]
    out = np.full((nw, walk_length), -1, dtype=np.int64)
    amax = max(inv_p, 1.0, inv_q)
    for w in nb.prange(nw):
        state = key ^ (np.uint64(w) * _WALK_MULT)
        v = starts[w]
        out[w, 0] = v
        t = np.int64(-1)
        for s in range(1, walk_length):
            a = indptr[v]
            d = indptr[v + 1] - a
            if d == 0:
                break
            while True:
                state = state + _GOLDEN
                z = _mix(state)
                u = np.float64(z >> _S11) * _TO_UNIT
                x = indices[a + np.int64(u * d)]
                if not second_order or t < 0:
                    break
                if x == t:
                    alpha = inv_p
                elif _is_neighbor(indptr, indices, t, x):
                    alpha = 1.0
                else:
                    alpha = inv_q
                state = state + _GOLDEN
                z = _mix(state)
                u = np.float64(z >> _S11) * _TO_UNIT
                if u * amax < alpha:
                    break
            out[w, s] = x
            t = v
            v = x
    return out
