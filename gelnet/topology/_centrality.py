"""Edge betweenness centrality (exact and source-sampled), top-fraction selection and CCDFs."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .._validation import check_array, check_choice, check_float, check_int, check_rng
from ..errors import InvalidInputError
from ..lib import numba_threads
from . import _centrality_kernels as K
from ._network import ContactNetwork

__all__ = ["edge_betweenness", "top_fraction", "ccdf", "sampling_for_overlap"]

_METHODS = ("auto", "numba", "python")
_NORMALIZED = ("none", "bonds", "pairs")

# Measured on gel-like networks from benchmarks/gelgen.py (benchmarks/bench_topology.py, 2 cores):
# fraction of sources k/N -> Jaccard overlap of the sampled top-10 % set with the exact one, for each
# system size (docs/topology.md). sampling_for_overlap interpolates the *worse* of the sizes.
_MEASURED_OVERLAP = {
    # N: ((k/N, ...), (mean overlap, ...)); 3 seeds at 2k, 2 at 16k; k = N is exact
    2000: ((0.05, 0.1, 0.25, 0.5, 1.0), (0.759, 0.864, 0.942, 0.966, 1.0)),
    16000: (
        (0.00625, 0.0125, 0.03125, 0.0625, 0.125, 0.25, 0.5, 1.0),
        (0.772, 0.749, 0.790, 0.836, 0.920, 0.948, 0.967, 1.0),
    ),
}


def _n_threads(n_jobs, func) -> int:
    import numba

    avail = numba.config.NUMBA_NUM_THREADS
    if n_jobs is None:
        return int(numba.get_num_threads())
    n_jobs = check_int(n_jobs, "n_jobs", func, allow_none=True)
    if n_jobs == 0 or n_jobs < -1:
        raise InvalidInputError(f"The 'n_jobs' parameter of {func} must be None, -1 or an int >= 1. Got {n_jobs} instead.")
    return avail if n_jobs == -1 else min(n_jobs, avail)


def sampling_for_overlap(target_overlap: float, n_particles: int, *, fraction: float = 0.1) -> int:
    """Number of sampled sources k expected to keep ``target_overlap`` of the exact top-10 % set.

    The estimate is empirical, not a bound: it interpolates (linearly in log k/N)
    the Jaccard overlap between the sampled and exact top-10 % bond sets measured
    on gel-like networks of 2k and 16k particles (mean coordination ≈ 6; table in
    docs/topology.md), taking at each k/N the *worse* of the two sizes, and returns
    ``ceil(k/N * n_particles)``. Individual draws scatter around the mean by a few
    percent, and graphs unlike gels (lattices, trees) can need more or fewer
    sources. Targets above the largest measured sampled overlap return
    ``n_particles`` (exact).

    Parameters
    ----------
    target_overlap : float in (0, 1]
        Wanted mean Jaccard overlap |A ∩ B| / |A ∪ B| of the top sets.
    n_particles : int
    fraction : float
        The top fraction the table was measured for; only 0.1 is tabulated.

    Returns
    -------
    int
        k in [1, n_particles].

    Examples
    --------
    >>> sampling_for_overlap(1.0, 16000)
    16000
    """
    func = "sampling_for_overlap"
    target = check_float(target_overlap, "target_overlap", func, low=0.0, high=1.0, low_inclusive=False)
    n = check_int(n_particles, "n_particles", func, low=1)
    fraction = check_float(fraction, "fraction", func, low=0.0, high=1.0, low_inclusive=False)
    if not math.isclose(fraction, 0.1):
        raise InvalidInputError(
            f"The 'fraction' parameter of {func} must be 0.1: the sampling table was measured for the top 10 %. "
            f"Got {fraction!r} instead."
        )
    grid = np.unique(np.concatenate([np.asarray(v[0]) for v in _MEASURED_OVERLAP.values()]))
    worst = np.min(
        [np.interp(np.log(grid), np.log(np.asarray(x)), np.asarray(y)) for x, y in _MEASURED_OVERLAP.values()], axis=0
    )
    worst = np.maximum.accumulate(worst)  # monotone in k
    if target >= 1.0 or target > worst[-2]:
        return n
    if target <= worst[0]:
        return max(1, min(n, math.ceil(grid[0] * n)))
    m = int(np.searchsorted(worst, target))
    lo, hi = worst[m - 1], worst[m]
    t = 0.0 if hi == lo else (target - lo) / (hi - lo)
    frac = math.exp(math.log(grid[m - 1]) + t * (math.log(grid[m]) - math.log(grid[m - 1])))
    return max(1, min(n, math.ceil(frac * n)))


def edge_betweenness(
    network: ContactNetwork,
    *,
    normalized: str = "none",
    k: int | None = None,
    seed=None,
    sources=None,
    target_overlap: float | None = None,
    method: str = "auto",
    n_jobs: int | None = None,
) -> np.ndarray:
    r"""Edge betweenness centrality of every bond (Brandes), exact or with sampled sources.

    .. math:: B_e = \sum_{\{a, b\},\ a \ne b} \frac{\sigma(a, b | e)}{\sigma(a, b)}

    over *unordered* pairs of particles, with sigma(a, b) the number of shortest
    paths between a and b on the unweighted contact graph and sigma(a, b | e) the
    number of those through bond e. This is networkx's
    ``edge_betweenness_centrality(G, normalized=False)``; the paper's
    :math:`\sum_{a \ne b}` over ordered pairs is twice it, which cancels in every
    ranking and in the paper's figures only through the normalisation (use
    ``2 * B`` for the ordered-pair sum). Pairs in different connected components
    have no path and contribute nothing.

    Parameters
    ----------
    network : ContactNetwork
    normalized : {"none", "bonds", "pairs"}
        "none": B_e as above. "bonds": B_e / n_bonds (the paper's figures, for
        comparing networks of different sizes). "pairs": B_e / (N (N - 1) / 2), the
        fraction of all particle pairs (networkx's ``normalized=True``).
    k : int, optional
        Sample ``k`` distinct sources uniformly without replacement,
        ``numpy.random.default_rng(seed).choice(N, k, replace=False)``, and rescale
        the sum by N / k, which makes it unbiased (each source is drawn with
        probability k / N). ``k = N`` is exact. Default: exact (all sources).
    seed : None, int or numpy.random.Generator
        Controls the sampled sources only.
    sources : array_like of int, optional
        Explicit source particles: return the *partial* sum
        :math:`\tfrac12 \sum_{s \in S} \delta_s(e)` (not rescaled), so that the parts
        of a partition of all particles add up to the exact result. Use it to split
        one graph across processes or dask workers::

            parts = [edge_betweenness(net, sources=chunk) for chunk in np.array_split(np.arange(N), 8)]
            B = np.sum(parts, axis=0)

        Normalisations are linear and may be applied to the parts.
    target_overlap : float, optional
        Choose ``k`` with :func:`sampling_for_overlap` so that the sampled top-10 %
        set is expected to overlap (Jaccard) the exact one by this much; an
        empirical estimate from gel networks (docs/topology.md). 1 means exact.
    method : {"auto", "numba", "python"}
        "numba" (behind "auto"): Brandes for batches of up to 64 sources at once
        (multi-source BFS with 64-bit masks; floating-point work only on the
        shortest-path-DAG edges of each source), batches spread over threads, one
        workspace and one accumulator row per thread; sparse sampled sources
        (k < N/8) run one at a time. "python": textbook Brandes with predecessor
        lists, the reference.
    n_jobs : int, optional
        Threads for the numba kernel (None: numba's current setting; -1: all).
        Results agree between thread counts to rounding (the order of the final sum
        changes), not bit for bit.

    Returns
    -------
    (n_bonds,) float64
        In bond order (``network.i``, ``network.j``).

    Notes
    -----
    Cost O(N_sources * n_bonds) time and O(n_threads * (n_bonds + 64 * 16 B * N))
    memory (the batch work arrays, capped at 256 MiB per thread by using fewer
    sources per batch). Path counts are float64 (exact up to 2**53, correctly
    rounded beyond, no overflow below ~1e308), so long ladders whose path counts
    pass 2**63 stay correct. Measured: exact EBC of a 16k-particle gel costs
    ≈ 8.5 s of CPU time on this (shared, loaded) 2-core machine, the same with one
    thread or two, i.e. ≈ 4.3 s on 2 free cores (was ≈ 15 s of CPU before the
    batched kernel; igraph ≈ 34-50 s; docs/topology.md).

    Examples
    --------
    >>> from gelnet.topology import ContactNetwork, edge_betweenness
    >>> path = ContactNetwork.from_edges([0, 1, 2], [1, 2, 3])   # 0-1-2-3
    >>> edge_betweenness(path).tolist()
    [3.0, 4.0, 3.0]
    """
    func = "edge_betweenness"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(
            f"The 'network' parameter of {func} must be a gelnet.topology.ContactNetwork. Got {type(network).__name__} instead."
        )
    check_choice(normalized, "normalized", func, _NORMALIZED)
    check_choice(method, "method", func, _METHODS)
    n = network.n_particles
    given = [name for name, v in (("k", k), ("sources", sources), ("target_overlap", target_overlap)) if v is not None]
    if len(given) > 1:
        raise InvalidInputError(f"{func} takes at most one of 'k', 'sources' and 'target_overlap'. Got {', '.join(given)}.")
    scale = 1.0
    if target_overlap is not None:
        k = sampling_for_overlap(target_overlap, max(n, 1))
    if sources is not None:
        src = check_array(sources, "sources", func, shape=(None,), dtype=np.int64)
        if len(src) and (src.min() < 0 or src.max() >= n):
            raise InvalidInputError(f"The 'sources' parameter of {func} must index particles 0..{n - 1}. Got values outside.")
        if len(np.unique(src)) != len(src):
            raise InvalidInputError(f"The 'sources' parameter of {func} must not repeat a particle. Got duplicates.")
    elif k is not None:
        k = check_int(k, "k", func, low=1, high=max(n, 1))
        src = np.sort(check_rng(seed, func).choice(n, k, replace=False)).astype(np.int64)
        scale = n / k
    else:
        src = np.arange(n, dtype=np.int64)
    if method == "python":
        raw = K.brandes_python(network.indptr, network.indices, network.bond_index, src, network.n_bonds)
    else:
        threads = _n_threads(n_jobs, func)
        with numba_threads(threads):
            indptr, indices, bond_index, inv = _relabelled_csr(network)
            # sorted new labels: consecutive sources of a batch are close in the graph
            raw = K.brandes_numba(indptr, indices, bond_index, np.sort(inv[src]), network.n_bonds, threads)
    out = raw * (0.5 * scale)
    if normalized == "bonds" and network.n_bonds:
        out /= network.n_bonds
    elif normalized == "pairs" and n > 1:
        out /= n * (n - 1) / 2.0
    return out


def _relabelled_csr(network: ContactNetwork):
    """CSR adjacency with particles relabelled by reverse Cuthill-McKee, bond ids kept.

    Neighbouring particles get nearby labels, so the BFS work arrays are touched
    locally and a batch of consecutive sources is a compact patch of the graph,
    which the batched kernel needs: at 16k particles it runs 5x faster than with
    a random labelling (1.6x faster than with gelgen's labels). Returns the CSR
    arrays and ``inv`` (old label -> new label).
    """
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    n = network.n_particles
    order = reverse_cuthill_mckee(network.to_scipy(), symmetric_mode=True).astype(np.int64)
    inv = np.empty(n, dtype=np.int64)
    inv[order] = np.arange(n)
    deg = np.diff(network.indptr)[order]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(deg, out=indptr[1:])
    starts = network.indptr[order]
    gather = np.repeat(starts - indptr[:-1], deg) + np.arange(indptr[-1])
    return indptr, inv[network.indices[gather]], network.bond_index[gather], inv


def top_fraction(values, fraction: float = 0.1, *, ties: str = "index", rtol: float = 1e-9) -> np.ndarray:
    r"""Mask of the largest ``fraction`` of ``values`` (e.g. the high-EBC bonds), with deterministic ties.

    The number selected is :math:`m = \lceil f n \rceil` (computed so that
    ``0.1 * 30`` gives 3, not 4), i.e. at least the fraction asked for; ``n = 0``
    gives an empty mask. Values within ``rtol`` (relative) of the m-th largest are
    *tied* with it; ties at the boundary are resolved by ``ties``:

    - "index" (default): exactly m items; tied ones with the lowest index (bond order)
      go in first.
    - "include": every tied item goes in (>= m items).
    - "exclude": no tied item goes in (<= m items).

    The tolerance makes the selection independent of last-bit differences between
    summation orders (threads, methods); ``rtol=0`` compares exactly.

    Parameters
    ----------
    values : (n,) array_like of float
        Finite values (NaN is an error).
    fraction : float in [0, 1]
    ties : {"index", "include", "exclude"}
    rtol : float >= 0

    Returns
    -------
    (n,) bool

    Examples
    --------
    >>> top_fraction([1.0, 3.0, 3.0, 2.0, 0.5], 0.2).tolist()
    [False, True, False, False, False]
    >>> top_fraction([1.0, 3.0, 3.0, 2.0, 0.5], 0.2, ties="include").tolist()
    [False, True, True, False, False]
    """
    func = "top_fraction"
    v = check_array(values, "values", func, shape=(None,), dtype=np.float64)
    fraction = check_float(fraction, "fraction", func, low=0.0, high=1.0)
    check_choice(ties, "ties", func, ("index", "include", "exclude"))
    rtol = check_float(rtol, "rtol", func, low=0.0)
    n = len(v)
    m = min(n, math.ceil(fraction * n - 1e-9 * max(n, 1)))
    mask = np.zeros(n, dtype=bool)
    if m <= 0:
        return mask
    order = np.lexsort((np.arange(n), -v))  # descending value, then ascending index
    t = v[order[m - 1]]
    tol = rtol * abs(t)
    above = v > t + tol
    tied = ~above & (v >= t - tol)
    mask |= above
    if ties == "include":
        mask |= tied
    elif ties == "index":
        need = m - int(above.sum())
        if need > 0:
            mask[np.flatnonzero(tied)[:need]] = True
    return mask


def ccdf(values, classes=None, *, inclusive: bool = True):
    r"""Complementary CDF of ``values`` within each bond class (Fig. 1f), as a tidy DataFrame.

    For each class C and each distinct value x taken in it,

    .. math:: \bar F_C(x) = |\{e \in C : v_e \ge x\}| / |C|

    (``inclusive=False``: ``v_e > x``, which is 0 at the largest value and loses it on a
    log axis).

    Parameters
    ----------
    values : (n,) array_like of float
        E.g. EBC per bond.
    classes : mapping of name -> (n,) bool mask, or (n,) array of labels, optional
        Classes may overlap when given as masks (e.g. {"SB": ..., "MB": ..., "other": ...}
        or {"tetrahedra": ..., "high_ebc": ...}). A label array gives one class per
        distinct label. None: one class "all".
    inclusive : bool

    Returns
    -------
    pandas.DataFrame
        Columns ``class``, ``value``, ``ccdf``, ``n`` (class size), one row per
        distinct value per class, values ascending. Empty classes have no rows.

    Examples
    --------
    >>> ccdf([1.0, 2.0, 2.0, 4.0])["ccdf"].tolist()
    [1.0, 0.75, 0.25]
    """
    import pandas as pd

    func = "ccdf"
    v = check_array(values, "values", func, shape=(None,), dtype=np.float64)
    n = len(v)
    if classes is None:
        masks = {"all": np.ones(n, dtype=bool)}
    elif isinstance(classes, Mapping):
        masks = {}
        for name, m in classes.items():
            m = np.asarray(m)
            if m.shape != (n,) or m.dtype != bool:
                raise InvalidInputError(
                    f"The 'classes' parameter of {func} must map names to bool masks of shape ({n},). "
                    f"Got {m.dtype} of shape {m.shape} for {name!r}."
                )
            masks[str(name)] = m
    else:
        lab = np.asarray(classes)
        if lab.shape != (n,):
            raise InvalidInputError(f"The 'classes' parameter of {func} must have shape ({n},). Got shape {lab.shape}.")
        masks = {str(c): lab == c for c in pd.unique(lab)}
    frames = []
    for name, m in masks.items():
        x = np.sort(v[m])
        if len(x) == 0:
            continue
        uniq, first = np.unique(x, return_index=True)
        if inclusive:
            above = len(x) - first
        else:
            last = np.r_[first[1:], len(x)]
            above = len(x) - last
        frames.append(pd.DataFrame({"class": name, "value": uniq, "ccdf": above / len(x), "n": len(x)}))
    if not frames:
        return pd.DataFrame({"class": pd.Series(dtype=str), "value": pd.Series(dtype=float),
                             "ccdf": pd.Series(dtype=float), "n": pd.Series(dtype=np.int64)})
    return pd.concat(frames, ignore_index=True)

