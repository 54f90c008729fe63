"""Brandes edge-betweenness kernels: a parallel numba kernel and a pure-python reference.

Both have the signature ``(indptr, indices, bond_index, sources, n_bonds, n_chunks)``
and return the *directed* sum over the given sources

.. math:: S_e = \\sum_{s \\in \\text{sources}} \\delta_s(e), \\qquad
          \\delta_s(e) = \\sum_{t \\ne s} \\sigma(s, t | e) / \\sigma(s, t),

(the caller halves it for undirected graphs). Path counts sigma are float64, so
graphs whose path counts pass 2**63 (long ladders of diamonds, large grids) stay
correct to rounding; they would overflow in int64 and are exact in float64 up to
2**53 and to 1 ulp per operation beyond.

The numba kernel runs Brandes for a *batch* of up to 64 sources at once
(multi-source BFS with bit sets, as in MS-BFS): each particle carries a 64-bit
mask of the batch's sources that have reached it, and the BFS advances level by
level over the *union* frontier, an entry (particle v, mask of the sources for
which v is at this level) per particle and level. One 64-bit AND per edge and
entry decides for all sources at once which of them see the edge as a
shortest-path-DAG edge; only those (source, edge) pairs, about 30 % of the edge
visits on gels, do floating-point work: path counts are pushed along them during
the BFS, and the dependency pass reads them again level by level in reverse,

.. math:: c_v = 1/\\sigma_v + \\sum_{w:\\ d_w = d_v + 1} c_w, \\qquad
          \\delta_s(v \\to w) = \\sigma_v c_w,

with :math:`c_v = (1 + \\delta_v)/\\sigma_v`, accumulated per directed CSR slot (no
scattered writes) and mapped to bonds at the end. Consecutive sources in the
caller's reverse Cuthill-McKee labelling are close in the graph, so a node is
typically at only ~9 distinct levels across the 64 sources of a batch: the bit-set
part costs ~9/64 of a one-source BFS per source. Work arrays (sigma and c for
each (particle, lane)) take 16 x lanes bytes per particle per thread, so fewer
lanes are used on very large graphs (:func:`lanes_for`).

Sources are split into batches of ``lanes`` consecutive entries of ``sources``;
batch b goes to chunk b mod ``n_chunks``, one chunk per parallel iteration with
its own work arrays and accumulator row; the rows are summed at the end.

Sparse sources (sampled k well below N) make poor batches; ``lanes = 1`` runs the
one-source kernel instead (``_one_chunk_scalar``: a BFS that records the
shortest-path DAG in each particle's own CSR row, branch-free, then the dependency
pass over DAG edges only), chunked over sources the same way.
"""

from __future__ import annotations

from collections import deque

import numba as nb  # compiles nothing on import; kernels compile on first call, cached on disk
import numpy as np
from numba.cpython.unsafe.numbers import trailing_zeros

#: below this many edge visits (sources x directed edges) the kernel runs serially
SERIAL_WORK = 2_000_000


#: most sources per batch (bits of a uint64 mask)
MAX_LANES = 64

#: sources sparser than 1 in SCALAR_BELOW of the labels they span run one at a time (lanes = 1, the scalar kernel)
SCALAR_BELOW = 8

#: work-array budget per thread for :func:`lanes_for`, bytes
LANE_BYTES = 256 * 2**20


def lanes_for(n_particles: int, n_sources: int | None = None, span: int | None = None) -> int:
    """Sources per batch; 1 selects the one-source-at-a-time kernel.

    From the density of the sources over the labels they ``span`` (max - min + 1,
    default all particles): 64 when at least 3/4 of the labels are sources (all
    sources, or a contiguous block of labels: a batch is 64 neighbouring particles),
    16 down to 1 in SCALAR_BELOW labels (sampled sources are spread out, so a batch
    spans more BFS levels; at 16k particles 16 lanes beat 64 by 10-20 % at k = N/4
    and by 1.5x at k = N/2), and 1 below that (k = N/16 ran 1.1-1.35x faster one
    source at a time than in batches of 16, k = N/4 1.5x slower). Then halved until
    the work arrays (16 B per particle and lane) fit LANE_BYTES.
    """
    n = max(int(n_particles), 1)
    span = n if span is None else max(int(span), 1)
    if n_sources is None or 4 * n_sources >= 3 * span:
        lanes = MAX_LANES
    elif SCALAR_BELOW * n_sources >= span:
        lanes = 16
    else:
        return 1
    while lanes > 1 and 16 * lanes * n > LANE_BYTES:
        lanes //= 2
    return lanes


@nb.njit(cache=True, nogil=True)
def _grow(a, need):
    if need <= len(a):
        return a
    b = np.empty(max(need, 2 * len(a)), dtype=a.dtype)
    b[: len(a)] = a
    return b


@nb.njit(cache=True, nogil=True)
def _one_chunk(indptr, indices, sources, c, n_chunks, lanes, acc):
    """Batches c, c + n_chunks, ... of ``lanes`` sources each; adds sigma_v c_w to acc[slot of v -> w]."""
    n = len(indptr) - 1
    L = lanes  # stride of the per-(particle, lane) arrays
    zero = np.uint64(0)
    one = np.uint64(1)
    seen = np.zeros(n, dtype=np.uint64)  # lanes (sources of the batch) that have reached the particle
    nxt = np.zeros(n, dtype=np.uint64)  # lanes reaching it at the next level
    lvl = np.zeros(n, dtype=np.uint64)  # dependency pass: lanes for which it is at level dd + 1
    sigma = np.zeros(n * L, dtype=np.float64)
    coef = np.empty(n * L, dtype=np.float64)  # (1 + delta) / sigma, set before it is read
    cand = np.empty(n, dtype=indices.dtype)
    lptr = np.empty(n + 2, dtype=np.int64)  # level d's entries are ent[lptr[d]:lptr[d + 1]]
    ent = np.empty(4 * n + L, dtype=indices.dtype)  # union frontier entries: particle ...
    msk = np.empty(4 * n + L, dtype=np.uint64)  # ... and the lanes for which it is at that level
    n_batches = (len(sources) + L - 1) // L
    for bt in range(c, n_batches, n_chunks):
        tail = 0
        for b in range(L):
            t = bt * L + b
            if t < len(sources):
                s = sources[t]
                bit = one << np.uint64(b)
                seen[s] |= bit  # |=: a repeated source is counted once per repeat, like the reference
                sigma[s * L + b] = 1.0
                ent[tail] = s
                msk[tail] = bit
                tail += 1
        lptr[0] = 0
        lptr[1] = tail
        d = 0
        while True:
            # level d -> d + 1: lanes of v at level d that reach w for the first time are DAG lanes of v -> w
            nc = 0
            for q in range(lptr[d], lptr[d + 1]):
                v = ent[q]
                m = msk[q]
                vb = v * L
                for p in range(indptr[v], indptr[v + 1]):
                    w = indices[p]
                    add = m & ~seen[w]
                    if add != zero:
                        if nxt[w] == zero:
                            cand[nc] = w
                            nc += 1
                        nxt[w] |= add
                        wb = w * L
                        while add != zero:
                            b = trailing_zeros(add)
                            sigma[wb + b] += sigma[vb + b]
                            add &= add - one
            if nc == 0:
                break
            ent = _grow(ent, tail + nc)
            msk = _grow(msk, tail + nc)
            for k in range(nc):
                w = cand[k]
                m = nxt[w]
                nxt[w] = zero
                seen[w] |= m
                ent[tail] = w
                msk[tail] = m
                tail += 1
            d += 1
            lptr[d + 1] = tail
        # dependency pass, deepest level first; lvl holds the masks of level dd + 1
        for q in range(lptr[d], lptr[d + 1]):
            v = ent[q]
            m = msk[q]
            lvl[v] = m
            vb = v * L
            while m != zero:
                b = trailing_zeros(m)
                coef[vb + b] = 1.0 / sigma[vb + b]
                m &= m - one
        for dd in range(d - 1, -1, -1):
            for q in range(lptr[dd], lptr[dd + 1]):
                v = ent[q]
                m = msk[q]
                vb = v * L
                mm = m
                while mm != zero:
                    b = trailing_zeros(mm)
                    coef[vb + b] = 1.0 / sigma[vb + b]
                    mm &= mm - one
                for p in range(indptr[v], indptr[v + 1]):
                    w = indices[p]
                    bits = m & lvl[w]
                    if bits != zero:
                        wb = w * L
                        tot = 0.0
                        while bits != zero:
                            b = trailing_zeros(bits)
                            x = coef[wb + b]
                            tot += sigma[vb + b] * x
                            coef[vb + b] += x
                            bits &= bits - one
                        acc[p] += tot
            for q in range(lptr[dd + 1], lptr[dd + 2]):
                lvl[ent[q]] = zero
            for q in range(lptr[dd], lptr[dd + 1]):
                lvl[ent[q]] = msk[q]
        for q in range(tail):
            v = ent[q]
            m = msk[q]
            seen[v] = zero
            lvl[v] = zero
            vb = v * L
            while m != zero:
                b = trailing_zeros(m)
                sigma[vb + b] = 0.0
                m &= m - one


@nb.njit(cache=True, nogil=True)
def _to_bonds(acc, bond_index, n_bonds):
    out = np.zeros(n_bonds, dtype=np.float64)
    for c in range(acc.shape[0]):
        for p in range(acc.shape[1]):
            out[bond_index[p]] += acc[c, p]
    return out


@nb.njit(cache=True, parallel=True, nogil=True)
def brandes(indptr, indices, bond_index, sources, n_bonds, lanes, n_chunks):
    acc = np.zeros((n_chunks, len(indices)), dtype=np.float64)
    for c in nb.prange(n_chunks):
        _one_chunk(indptr, indices, sources, c, n_chunks, lanes, acc[c])
    return _to_bonds(acc, bond_index, n_bonds)


@nb.njit(cache=True, nogil=True)
def brandes_serial(indptr, indices, bond_index, sources, n_bonds, lanes):
    acc = np.zeros((1, len(indices)), dtype=np.float64)
    _one_chunk(indptr, indices, sources, 0, 1, lanes, acc[0])
    return _to_bonds(acc, bond_index, n_bonds)


# ---- one source at a time: faster than batches when the sources are sparse (sampled k << N)


@nb.njit(cache=True, nogil=True)
def _one_chunk_scalar(indptr, indices, bond_index, sources, c, n_chunks, acc):
    """One source at a time (for sparse sources): BFS recording the shortest-path DAG, then the dependency pass."""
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
def brandes_scalar(indptr, indices, bond_index, sources, n_bonds, n_chunks):
    acc = np.zeros((n_chunks, n_bonds), dtype=np.float64)
    for c in nb.prange(n_chunks):
        _one_chunk_scalar(indptr, indices, bond_index, sources, c, n_chunks, acc[c])
    out = np.zeros(n_bonds, dtype=np.float64)
    for c in range(n_chunks):
        out += acc[c]
    return out


@nb.njit(cache=True, nogil=True)
def brandes_scalar_serial(indptr, indices, bond_index, sources, n_bonds):
    acc = np.zeros(n_bonds, dtype=np.float64)
    _one_chunk_scalar(indptr, indices, bond_index, sources, 0, 1, acc)
    return acc


def brandes_numba(indptr, indices, bond_index, sources, n_bonds: int, n_chunks: int, *, lanes: int | None = None) -> np.ndarray:
    """Directed Brandes dependency sum over ``sources`` (numba, batches of sources, parallel over chunks of batches).

    Batches take consecutive entries of ``sources``; sources close in the graph
    (consecutive labels after a bandwidth-reducing relabelling, sorted) make the
    batches cheap. ``lanes`` (sources per batch, 1..64; 1 runs the scalar
    one-source kernel) defaults to :func:`lanes_for`.
    """
    n = len(indptr) - 1
    if len(sources) == 0 or n_bonds == 0:
        return np.zeros(n_bonds, dtype=np.float64)
    itype = np.int32 if max(n, len(indices)) < 2**31 - 1 else np.int64
    span = int(np.max(sources)) - int(np.min(sources)) + 1
    lanes = lanes_for(n, len(sources), span) if lanes is None else int(lanes)
    if not 1 <= lanes <= MAX_LANES:
        raise ValueError(f"lanes must be in 1..{MAX_LANES}. Got {lanes}.")
    n_batches = -(-len(sources) // lanes)
    n_chunks = max(1, min(int(n_chunks), n_batches))
    args = (np.asarray(indptr, itype), np.asarray(indices, itype), np.asarray(bond_index, itype),
            np.asarray(sources, itype), int(n_bonds), lanes)
    serial = n_chunks == 1 or len(sources) * len(indices) < SERIAL_WORK  # waking the thread pool costs more
    if lanes == 1:
        return brandes_scalar_serial(*args[:-1]) if serial else brandes_scalar(*args[:-1], n_chunks)
    return brandes_serial(*args) if serial else brandes(*args, n_chunks)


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
