"""Brandes edge-betweenness kernels: a parallel numba kernel and a pure-python reference.

Both have the signature ``(indptr, indices, bond_index, sources, n_bonds, n_chunks)``
and return the *directed* sum over the given sources

.. math:: S_e = \\sum_{s \\in \\text{sources}} \\delta_s(e), \\qquad
          \\delta_s(e) = \\sum_{t \\ne s} \\sigma(s, t | e) / \\sigma(s, t),

(the caller halves it for undirected graphs). Path counts sigma are float64, so
graphs whose path counts pass 2**63 (long ladders of diamonds, large grids) stay
correct to rounding; they would overflow in int64 and are exact in float64 up to
2**53 and to 1 ulp per operation beyond.

The numba kernel splits the sources into ``n_chunks`` strided chunks (chunk c
takes sources c, c + n_chunks, ...), runs one chunk per parallel iteration with
its own BFS work arrays and its own accumulator row, and sums the rows at the end.
"""

from __future__ import annotations

from collections import deque

import numpy as np

_NUMBA_KERNELS = None


def _kernels():
    """Compile (once, lazily, cached on disk) and return the numba kernels."""
    global _NUMBA_KERNELS
    if _NUMBA_KERNELS is not None:
        return _NUMBA_KERNELS
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def _one_chunk(indptr, indices, bond_index, sources, c, n_chunks, acc):
        n = len(indptr) - 1
        dist = np.full(n, -1, dtype=np.int32)
        sigma = np.zeros(n, dtype=np.float64)
        delta = np.zeros(n, dtype=np.float64)
        order = np.empty(n, dtype=np.int32)
        for t in range(c, len(sources), n_chunks):
            s = sources[t]
            order[0] = s
            dist[s] = 0
            sigma[s] = 1.0
            head = 0
            tail = 1
            while head < tail:
                v = order[head]
                head += 1
                dv = dist[v] + 1
                sv = sigma[v]
                for p in range(indptr[v], indptr[v + 1]):
                    w = indices[p]
                    dw = dist[w]
                    if dw < 0:
                        dist[w] = dv
                        sigma[w] = sv
                        order[tail] = w
                        tail += 1
                    elif dw == dv:
                        sigma[w] += sv
            for q in range(tail - 1, 0, -1):
                w = order[q]
                coeff = (1.0 + delta[w]) / sigma[w]
                dprev = dist[w] - 1
                for p in range(indptr[w], indptr[w + 1]):
                    v = indices[p]
                    if dist[v] == dprev:
                        x = sigma[v] * coeff
                        acc[bond_index[p]] += x
                        delta[v] += x
            for q in range(tail):
                w = order[q]
                dist[w] = -1
                sigma[w] = 0.0
                delta[w] = 0.0

    @nb.njit(cache=True, parallel=True, nogil=True)
    def brandes(indptr, indices, bond_index, sources, n_bonds, n_chunks):
        acc = np.zeros((n_chunks, n_bonds), dtype=np.float64)
        for c in nb.prange(n_chunks):
            _one_chunk(indptr, indices, bond_index, sources, c, n_chunks, acc[c])
        out = np.zeros(n_bonds, dtype=np.float64)
        for c in range(n_chunks):
            out += acc[c]
        return out

    _NUMBA_KERNELS = {"brandes": brandes}
    return _NUMBA_KERNELS


def brandes_numba(indptr, indices, bond_index, sources, n_bonds: int, n_chunks: int) -> np.ndarray:
    """Directed Brandes dependency sum over ``sources`` (numba, parallel over source chunks)."""
    n = len(indptr) - 1
    itype = np.int32 if max(n, len(indices)) < 2**31 - 1 else np.int64
    n_chunks = max(1, min(int(n_chunks), len(sources)))
    if len(sources) == 0 or n_bonds == 0:
        return np.zeros(n_bonds, dtype=np.float64)
    return _kernels()["brandes"](
        np.asarray(indptr, np.int64),
        np.asarray(indices, itype),
        np.asarray(bond_index, itype),
        np.asarray(sources, np.int64),
        int(n_bonds),
        n_chunks,
    )


def brandes_python(indptr, indices, bond_index, sources, n_bonds: int, n_chunks: int = 1) -> np.ndarray:
    """Reference: textbook Brandes (BFS with predecessor lists, stack), pure python floats."""
    n = len(indptr) - 1
    nbrs = [
        list(zip(indices[indptr[p] : indptr[p + 1]].tolist(), bond_index[indptr[p] : indptr[p + 1]].tolist()))
        for p in range(n)
    ]
    acc = [0.0] * n_bonds
    for s in np.asarray(sources).tolist():
        pred = [[] for _ in range(n)]
        sigma = [0.0] * n
        dist = [-1] * n
        sigma[s] = 1.0
        dist[s] = 0
        stack = []
        queue = deque([s])
        while queue:
            v = queue.popleft()
            stack.append(v)
            for w, e in nbrs[v]:
                if dist[w] < 0:
                    dist[w] = dist[v] + 1
                    queue.append(w)
                if dist[w] == dist[v] + 1:
                    sigma[w] += sigma[v]
                    pred[w].append((v, e))
        delta = [0.0] * n
        while stack:
            w = stack.pop()
            for v, e in pred[w]:
                c = sigma[v] / sigma[w] * (1.0 + delta[w])
                acc[e] += c
                delta[v] += c
    return np.array(acc, dtype=np.float64)
