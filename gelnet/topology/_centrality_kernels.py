"""Brandes edge-betweenness kernels: a parallel numba kernel and a pure-python reference.

Both have the signature ``(indptr, indices, bond_index, sources, n_bonds, n_chunks)``
and return the *directed* sum over the given sources

.. math:: S_e = \\sum_{s \\in \\text{sources}} \\delta_s(e), \\qquad
          \\delta_s(e) = \\sum_{t \\ne s} \\sigma(s, t | e) / \\sigma(s, t),

(the caller halves it for undirected graphs). Path counts sigma are float64, so
graphs whose path counts pass 2**63 (long ladders of diamonds, large grids) stay
correct to rounding; they would overflow in int64 and are exact in float64 up to
2**53 and to 1 ulp per operation beyond.

The numba kernel records the shortest-path DAG during the BFS (the in-edges of each
particle, stored in its own CSR row), so the dependency pass touches only DAG edges.
It splits the sources into ``n_chunks`` strided chunks (chunk c
takes sources c, c + n_chunks, ...), runs one chunk per parallel iteration with
its own BFS work arrays and its own accumulator row, and sums the rows at the end.
"""

from __future__ import annotations

from collections import deque

import numba as nb  # compiles nothing on import; kernels compile on first call, cached on disk
import numpy as np


#: below this many edge visits (sources x directed edges) the kernel runs serially
SERIAL_WORK = 2_000_000


@nb.njit(cache=True, nogil=True)
def _one_chunk(indptr, indices, bond_index, sources, c, n_chunks, acc):
    n = len(indptr) - 1
    dist = np.full(n, -1, dtype=np.int32)
    sigma = np.zeros(n, dtype=np.float64)
    delta = np.zeros(n, dtype=np.float64)
    order = np.empty(n + 1, dtype=indices.dtype)
    # predecessor edges of w (its shortest-path DAG in-edges) at slots indptr[w] .. indptr[w] + npred[w]:
    # the predecessor particle and the bond
    npred = np.zeros(n, dtype=np.int32)
    pred_v = np.empty(len(indices), dtype=indices.dtype)
    pred_e = np.empty(len(indices), dtype=bond_index.dtype)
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
                # branch-free: the outcome (new, another predecessor, neither) is unpredictable.
                # Writes for "neither" land in w's unused predecessor slots (a neighbour writes
                # into w's row at most once, so the slot index stays below indptr[w + 1]).
                w = indices[p]
                dw = dist[w]
                new = dw < 0
                hit = new | (dw == dv)
                dist[w] = dv if new else dw
                order[tail] = w
                tail += np.int64(new)
                sigma[w] += sv if hit else 0.0
                q = indptr[w] + npred[w]
                pred_v[q] = v
                pred_e[q] = bond_index[p]
                npred[w] += np.int32(hit)
        for q in range(tail - 1, 0, -1):
            w = order[q]
            coeff = (1.0 + delta[w]) / sigma[w]
            base = indptr[w]
            for r in range(base, base + npred[w]):
                v = pred_v[r]
                x = sigma[v] * coeff
                acc[pred_e[r]] += x
                delta[v] += x
        for q in range(tail):
            w = order[q]
            dist[w] = -1
            sigma[w] = 0.0
            delta[w] = 0.0
            npred[w] = 0

@nb.njit(cache=True, parallel=True, nogil=True)
def brandes(indptr, indices, bond_index, sources, n_bonds, n_chunks):
    acc = np.zeros((n_chunks, n_bonds), dtype=np.float64)
    for c in nb.prange(n_chunks):
        _one_chunk(indptr, indices, bond_index, sources, c, n_chunks, acc[c])
    out = np.zeros(n_bonds, dtype=np.float64)
    for c in range(n_chunks):
        out += acc[c]
    return out

@nb.njit(cache=True, nogil=True)
def brandes_serial(indptr, indices, bond_index, sources, n_bonds):
    acc = np.zeros(n_bonds, dtype=np.float64)
    _one_chunk(indptr, indices, bond_index, sources, 0, 1, acc)
    return acc


def _kernels():
    """The numba kernels by name (module level, so numba's disk cache is reused across processes)."""
    return {"brandes": brandes, "brandes_serial": brandes_serial}


def brandes_numba(indptr, indices, bond_index, sources, n_bonds: int, n_chunks: int) -> np.ndarray:
    """Directed Brandes dependency sum over ``sources`` (numba, parallel over source chunks)."""
    n = len(indptr) - 1
    itype = np.int32 if max(n, len(indices)) < 2**31 - 1 else np.int64
    n_chunks = max(1, min(int(n_chunks), len(sources)))
    if len(sources) == 0 or n_bonds == 0:
        return np.zeros(n_bonds, dtype=np.float64)
    args = (np.asarray(indptr, np.int64), np.asarray(indices, itype), np.asarray(bond_index, itype),
            np.asarray(sources, np.int64), int(n_bonds))
    # small jobs run serially: waking the thread pool costs more than they do
    if n_chunks == 1 or len(sources) * len(indices) < SERIAL_WORK:
        return _kernels()["brandes_serial"](*args)
    return _kernels()["brandes"](*args, n_chunks)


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
