"""Random-walk kernels: numba (parallel) and a pure-Python reference with identical output.

Both implementations draw from the same counter-based generator, so for the same
``key`` they return the same walks bit for bit, whatever the number of threads:

* walk ``w`` owns a SplitMix64 stream whose state starts at
  ``key XOR (w * 0xD1B54A32D192ED03)`` (mod 2**64); each draw adds the golden-ratio
  increment and applies the SplitMix64 finaliser (Steele, Lea & Flood 2014);
* a draw ``z`` becomes a uniform float ``u = (z >> 11) * 2**-53`` and a neighbour
  index ``floor(u * degree)``.

First-order walks (p = q = 1) pick a uniform neighbour at each step. Second-order
(node2vec) walks use rejection sampling: from ``v`` (having come from ``t``), propose
a uniform neighbour ``x`` and accept it with probability ``alpha_pq(t, x) / alpha_max``
where ``alpha_pq = 1/p`` if ``x == t``, 1 if ``x`` is a neighbour of ``t`` and ``1/q``
otherwise; membership is a binary search in the sorted CSR row of ``t``. The accepted
``x`` is then distributed exactly as node2vec's ``alpha_pq``-weighted transition, with
no per-edge tables (memory linear in the number of bonds).
"""

from __future__ import annotations

import numpy as np

from . import _walk_numba  # numba kernel: compiled on first call, cached on disk

__all__ = ["walks_numba", "walks_python"]

_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_WALK_MULT = 0xD1B54A32D192ED03
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53



def walks_numba(indptr, indices, starts, walk_length, key, inv_p, inv_q, second_order):
    """Walks from each start node (numba, parallel over walks). See the module docstring.

    Parameters
    ----------
    indptr, indices : int64 arrays
        Symmetric CSR adjacency with sorted rows.
    starts : (n_walks,) int64
        Start node of each walk (walk ``w`` uses stream ``w``).
    walk_length : int
        Nodes per walk (the start included).
    key : int
        64-bit stream key.
    inv_p, inv_q : float
        1/p and 1/q (ignored unless ``second_order``).
    second_order : bool
        Use node2vec's second-order rule; False gives uniform first-order walks.

    Returns
    -------
    (n_walks, walk_length) int64, padded with -1 after a node without neighbours.
    """
    return _walk_numba.walks(
        np.ascontiguousarray(indptr, dtype=np.int64),
        np.ascontiguousarray(indices, dtype=np.int64),
        np.ascontiguousarray(starts, dtype=np.int64),
        int(walk_length),
        np.uint64(int(key) & _MASK),
        float(inv_p),
        float(inv_q),
        bool(second_order),
    )


def _mix_py(z: int) -> int:
    z = ((z ^ (z >> 30)) * _M1) & _MASK
    z = ((z ^ (z >> 27)) * _M2) & _MASK
    return z ^ (z >> 31)


def walks_python(indptr, indices, starts, walk_length, key, inv_p, inv_q, second_order):
    """Pure-Python reference of :func:`walks_numba` (same arguments, same output bit for bit)."""
    indptr = [int(x) for x in indptr]
    indices = [int(x) for x in indices]
    starts = [int(x) for x in starts]
    walk_length = int(walk_length)
    key = int(key) & _MASK
    inv_p, inv_q = float(inv_p), float(inv_q)
    amax = max(inv_p, 1.0, inv_q)
    out = np.full((len(starts), walk_length), -1, dtype=np.int64)
    for w, v in enumerate(starts):
        state = key ^ ((w * _WALK_MULT) & _MASK)
        row = [v]
        t = -1
        for _ in range(1, walk_length):
            a = indptr[v]
            d = indptr[v + 1] - a
            if d == 0:
                break
            while True:
                state = (state + _GOLDEN) & _MASK
                u = float(_mix_py(state) >> 11) * _TO_UNIT
                x = indices[a + int(u * d)]
                if not second_order or t < 0:
                    break
                if x == t:
                    alpha = inv_p
                elif x in set(indices[indptr[t] : indptr[t + 1]]):
                    alpha = 1.0
                else:
                    alpha = inv_q
                state = (state + _GOLDEN) & _MASK
                u = float(_mix_py(state) >> 11) * _TO_UNIT
                if u * amax < alpha:
                    break
            row.append(x)
            t, v = v, x
        out[w, : len(row)] = row
    return out
