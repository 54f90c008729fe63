"""Topological clusters: node2vec -> UMAP -> Gaussian mixtures with BIC over k -> real-space validation."""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._validation import check_array, check_choice, check_float, check_int, check_rng
from ..errors import InvalidInputError, NotConvergedError
from ..lib.optional import require
from ._embedding import node_embedding
from ._network import ContactNetwork

__all__ = [
    "Clusters",
    "ValidationReport",
    "clusters",
    "gaussian_mixture_bic",
    "merge_clusters",
    "modularity_communities",
    "partition_agreement",
    "validate_clusters",
]

_K_SEARCHES = ("golden", "coarse-to-fine", "exhaustive")
#: Partition methods of :func:`clusters`.
METHODS = ("gmm", "leiden", "louvain")
#: Model-selection criteria of :func:`gaussian_mixture_bic`.
CRITERIA = ("bic", "bic-k", "icl")

#: Settings of the two presets; explicit arguments override them.
PRESETS = {
    "paper": dict(walks_per_node=20, walk_length=80, dimensions=128, window=10, epochs=5, umap_epochs=None, n_init=5,
                  k_rtol=0.0, k_patience=3, search_sample=None, search_tol=None, umap_knn="umap",
                  umap_neighbors=12, umap_min_dist=0.0, criterion="bic", merge=False),
    "fast": dict(walks_per_node=10, walk_length=40, dimensions=64, window=10, epochs=1, umap_epochs=200, n_init=2,
                 k_rtol=0.1, k_patience=1, search_sample=4000, search_tol=1e-2, umap_knn="exact",
                 umap_neighbors=15, umap_min_dist=0.1, criterion="bic", merge=False),
    # "fast" + a more global UMAP graph + the modularity merge of the mixture's pieces (docs/clusters.md, calibration)
    "calibrated": dict(walks_per_node=10, walk_length=40, dimensions=64, window=10, epochs=1, umap_epochs=200, n_init=2,
                       k_rtol=0.1, k_patience=1, search_sample=4000, search_tol=1e-2, umap_knn="exact",
                       umap_neighbors=60, umap_min_dist=0.1, criterion="bic", merge=True),
}
#: Reference network size (bonds) of the merge step (preset "calibrated"): clusters a and b merge while
#: e_ab > d_a d_b / (2 M), i.e. modularity at resolution m / M, the same criterion at every system size
#: (measured on the planted gels and on gels of 2,000-9,213 particles, docs/clusters.md).
MERGE_REFERENCE_BONDS = 6000.0

#: Below this many particles in the largest connected component the pipeline does
#: not run: the whole component becomes one cluster (see :func:`clusters`).
MIN_NODES = 20


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class ValidationReport:
    """What real-space validation changed.

    Attributes
    ----------
    events : pandas.DataFrame
        One row per piece of a disconnected cluster: ``pass``, ``cluster`` (label
        before relabelling), ``cluster_size``, ``piece_size``, ``action`` ("kept",
        "split" or "reassigned") and ``target`` (the cluster the piece ends in).
    n_disconnected : int
        Clusters found disconnected (over all passes).
    n_reassigned : int
        Particles moved to a neighbouring cluster.
    n_new_clusters : int
        Clusters created by splitting.
    n_passes : int
        Passes until every cluster was connected (the last pass changes nothing).
    """

    events: object
    n_disconnected: int
    n_reassigned: int
    n_new_clusters: int
    n_passes: int

    def to_dataframe(self):
        """The event table."""
        return self.events.copy()


@dataclass(frozen=True, eq=False)
class Clusters:
    """Result of :func:`clusters`.

    Attributes
    ----------
    labels : (n_particles,) int64
        Cluster of each particle, 0..k-1 ordered by decreasing size (ties: smallest
        member first); -1 outside the largest connected component.
    k : int
        Number of clusters after real-space validation.
    k_bic : int
        Number of mixture components chosen by minimum BIC.
    bic : pandas.DataFrame
        Every k evaluated (columns ``k``, ``bic``, ``converged``), sorted by k: the BIC
        curve of single-init fits (each k with its own seed, so the curve does not
        depend on the search order). With ``search_sample`` (preset "fast" above 4,000
        particles) these are the subsample estimates of :func:`gaussian_mixture_bic`.
    bic_refit : float
        BIC of the refit of ``k_bic`` with ``n_init`` initialisations.
    nodes : (n_lcc,) int64
        Particles of the largest connected component (rows of ``embedding``).
    embedding : (n_lcc, umap_dims) float64 or None
        UMAP coordinates (kept with ``keep_embedding=True``).
    validation : ValidationReport
    params : dict
        The settings used (preset resolved) and the integer seeds passed to each stage.
    timings : dict
        Seconds per stage: walks, word2vec, umap, gmm, validation.
    notes : tuple of str
        Warnings raised inside third-party steps (UMAP, scikit-learn), recorded rather
        than re-emitted, and the tiny-component fallback if it applied.
    agreement : (n_particles,) float64 or None
        With ``n_seeds > 1``: per particle, the mean over the other seeds' partitions of
        the Jaccard index between its consensus cluster and its cluster there
        (:func:`partition_agreement`; 1: every seed put exactly the same particles with
        it); NaN outside the LCC. None with one seed.
    bridge_agreement : (n_bonds,) float64 or None
        With ``n_seeds > 1``: per bond, the fraction of the other seeds' partitions that
        agree with the consensus on whether the bond is a bridge (its ends in two
        clusters): the ``bridge_confidence`` of :func:`bond_table`. NaN for bonds outside
        the LCC. None with one seed.
    seed_ari : (n_seeds, n_seeds) float64 or None
        Adjusted Rand index between every two seeds' partitions (LCC particles).
    runs : (n_seeds, n_particles) int64 or None
        Every seed's labels; ``labels`` is the row ``params["consensus_run"]``.
    """

    labels: np.ndarray
    k: int
    k_bic: int
    bic: object
    bic_refit: float
    nodes: np.ndarray
    embedding: np.ndarray | None
    validation: ValidationReport
    params: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    notes: tuple = ()
    agreement: np.ndarray | None = None
    bridge_agreement: np.ndarray | None = None
    seed_ari: np.ndarray | None = None
    runs: np.ndarray | None = None

    @property
    def seed_agreement(self) -> float:
        """Mean ARI between the seeds' partitions (off-diagonal of ``seed_ari``; NaN with one seed)."""
        if self.seed_ari is None:
            return float("nan")
        m = len(self.seed_ari)
        return float((self.seed_ari.sum() - m) / (m * (m - 1)))

    @property
    def bic_curve(self) -> np.ndarray:
        """(m, 2) array of (k, BIC) for every k evaluated."""
        return self.bic[["k", "bic"]].to_numpy(dtype=np.float64)

    @property
    def sizes(self) -> np.ndarray:
        """(k,) particles per cluster."""
        return np.bincount(self.labels[self.labels >= 0], minlength=self.k)

    def to_dataframe(self):
        """One row per particle: ``particle``, ``cluster`` (-1 outside the LCC), ``in_lcc``."""
        import pandas as pd

        return pd.DataFrame(
            {"particle": np.arange(len(self.labels)), "cluster": self.labels, "in_lcc": self.labels >= 0}
        )

    def __repr__(self) -> str:
        return f"Clusters(k={self.k}, k_bic={self.k_bic}, n_lcc={len(self.nodes)}, n_particles={len(self.labels)})"


# ----------------------------------------------------------------------------- k search
def _ascending_scan(F, lo, hi, ratio, patience):
    """Evaluate F on a geometric grid lo..hi (ratio), stopping after ``patience`` grid
    points in a row above the running minimum. Returns the grid evaluated."""
    grid = [lo]
    while grid[-1] < hi:
        grid.append(min(hi, max(grid[-1] + 1, int(np.ceil(grid[-1] * ratio)))))
    done = []
    best = np.inf
    worse = 0
    for k in grid:
        v = F(k)
        done.append(k)
        if v < best:
            best, worse = v, 0
        else:
            worse += 1
            if worse >= patience:
                break
    return done


def _best(cache):
    return min(cache, key=lambda k: (cache[k], k))


def _bracket(grid, kbest):
    b = grid.index(kbest)
    return grid[max(b - 1, 0)], grid[min(b + 1, len(grid) - 1)]


def _polish(F, cache, lo, hi, radius=2):
    """Local descent: evaluate every k within ``radius`` of the best until it stops moving."""
    while True:
        kb = _best(cache)
        for k in range(max(lo, kb - radius), min(hi, kb + radius) + 1):
            F(k)
        if _best(cache) == kb:
            return kb


def search_k(
    f: Callable[[int], float],
    k_min: int,
    k_max: int,
    method: str = "golden",
    *,
    ratio: float = 1.5,
    patience: int = 3,
    rtol: float = 0.0,
):
    """Minimise ``f`` over the integers ``k_min..k_max``; return (best k, {k: f(k)} of every k evaluated).

    ``"exhaustive"`` evaluates every k. The other two start with an ascending
    geometric scan (k_{n+1} = ceil(ratio k_n)) that stops once ``patience`` grid points
    in a row lie above the running minimum (so large, expensive k are fitted only while
    the curve still falls), bracket the best grid point by its grid neighbours, and then

    * ``"golden"``: golden-section search inside the bracket (O(log width) fits);
    * ``"coarse-to-fine"``: repeated geometric/linear grids of 8 points inside the
      bracket, re-bracketing around the best, down to spacing 1 (more fits, more robust);

    and both finish with a local descent that evaluates every k within 2 of the best
    until the best stops moving. The minimum over everything evaluated is returned
    (ties: smallest k). With ``rtol > 0`` the refinement stops once the bracket is
    narrower than ``rtol * k`` and there is no final descent: k is then known to about
    ``rtol`` relative precision (useful at large k, where each fit costs seconds and the
    BIC curve is flat and noisy near its minimum).
    """
    cache: dict[int, float] = {}

    def F(k):
        k = int(k)
        if k not in cache:
            cache[k] = float(f(k))
        return cache[k]

    if method == "exhaustive":
        for k in range(k_min, k_max + 1):
            F(k)
        return _best(cache), cache
    grid = _ascending_scan(F, k_min, k_max, ratio, patience)
    a, b = _bracket(grid, _best(cache))
    if method == "golden":
        invphi = (np.sqrt(5.0) - 1.0) / 2.0
        while b - a > max(3.0, rtol * a):
            c = a + int(round((b - a) * (1.0 - invphi)))
            d = a + int(round((b - a) * invphi))
            if d <= c:
                d = c + 1
            if F(c) <= F(d):
                b = d
            else:
                a = c
    else:
        while b - a > max(8.0, rtol * a):
            pts = np.unique(np.round(np.geomspace(a, b, 8)).astype(int))
            for k in pts:
                F(k)
            inside = sorted(k for k in cache if a <= k <= b)
            kb = min(inside, key=lambda k: (cache[k], k))
            a, b = _bracket(inside, kb)
    if rtol > 0 and b - a > 8:
        return _best(cache), cache
    for k in range(a, b + 1):
        F(k)
    return _polish(F, cache, k_min, k_max), cache


def _mixture():
    mixture = require("sklearn.mixture", "scikit-learn", "clusters", extra="clusters")
    return mixture.GaussianMixture, require("sklearn.exceptions", "scikit-learn", "clusters").ConvergenceWarning


def _one_blas_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - scikit-learn depends on threadpoolctl
        from contextlib import nullcontext

        return nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _k_seed(base: int, k: int) -> int:
    return int(np.random.SeedSequence([int(base), int(k)]).generate_state(1)[0] & 0x7FFFFFFF)


def gaussian_mixture_bic(
    points,
    *,
    seed=None,
    k_search: str = "golden",
    k_min: int = 1,
    k_max: int | None = None,
    n_init: int = 5,
    max_iter: int = 100,
    k_rtol: float = 0.0,
    k_patience: int = 3,
    search_sample: int | None = None,
    search_tol: float | None = None,
    criterion: str = "bic",
):
    r"""Gaussian mixture (full covariance) with the number of components chosen by minimum BIC.

    .. math:: \mathrm{BIC}(k) = -2 \ln \hat L_k + m_k \ln N, \qquad
              m_k = k d + k \tfrac{d(d+1)}{2} + (k - 1)

    scikit-learn's ``GaussianMixture.bic`` and its free-parameter count ``m_k`` for
    ``covariance_type="full"`` (means, covariances, weights). The paper's text writes
    ``k ln N``; we use scikit-learn's count, as the authors' scripts did.

    Each k is fitted once (``n_init=1``) with a seed derived from ``(seed, k)``, so
    BIC(k) is a fixed function that every search order sees alike; the chosen k is
    refit with ``n_init`` initialisations (the first is the search's own, so the refit
    is never worse) and its labels returned.

    Parameters
    ----------
    points : (N, d) array
    seed : None, int or Generator
    k_search : {"golden", "coarse-to-fine", "exhaustive"}
        See :func:`search_k`. The authors fitted every k (exhaustive).
    k_min, k_max : int
        Range of k (default k_max = min(N // 3, 1000), the authors' range).
    n_init : int
        Initialisations of the final refit.
    k_rtol : float, default 0
        Relative precision of the k search (``rtol`` of :func:`search_k`; 0: exact).
    max_iter : int
        EM iterations per fit (scikit-learn's default 100); fits that stop unconverged
        are kept and flagged.
    k_patience : int, default 3
        The ascending scan of the search stops after this many grid points in a row
        above the running minimum (``patience`` of :func:`search_k`). 1 saves the
        expensive overshoot fits at large k (on a 9k-particle gel the k = 710 and
        k = 1000 fits after a minimum near 300 cost 40 % of the search).
    search_sample : int, optional
        Fit the search's mixtures on a random subsample of this many points (drawn once
        from the seed) and compare
        :math:`\widehat{\mathrm{BIC}}(k) = -2 \tfrac{N}{n} \ln \hat L_{k,n} + m_k \ln N
        + (\tfrac{N}{n} - 1) m_k`: the subsample's log-likelihood scaled to the full N,
        plus the difference in optimism of an n-point and an N-point fit (a fit's own
        log-likelihood exceeds its expectation by about m_k / 2, Akaike). Comparing
        subsample BICs at equal n instead chooses about half the k on a 9k gel, and
        scoring the subsample fit on all N points about 0.7 k. Only the final refit
        uses all N points.
        None (default) or >= N: search on all points.
    search_tol : float, optional
        EM convergence threshold of the search fits (None: scikit-learn's 1e-3; the
        final refit always uses 1e-3).
    criterion : {"bic", "bic-k", "icl"}, default "bic"
        What is minimised over k. "bic": scikit-learn's BIC above. "bic-k": the
        paper's text, :math:`-2 \ln \hat L_k + k \ln N` (one parameter per
        component: a far weaker penalty). "icl": the integrated completed likelihood
        (Biernacki, Celeux & Govaert 2000), BIC plus twice the entropy of the
        posterior memberships, :math:`-2 \sum_i \sum_k t_{ik} \ln t_{ik}`, which
        penalises components that overlap (a blob cut in two by a mixture). The
        ``bic`` column of the table holds the criterion's value.

    Returns
    -------
    labels : (N,) int64
    k : int
    table : pandas.DataFrame with columns k, bic, converged (sorted by k)
    bic_refit : float
    n_unconverged : int

    Notes
    -----
    Cost per fit O(max_iter N k d^2); measured ~2 s at k = 50 on 16k points in 10-D.
    """
    import pandas as pd

    func = "gaussian_mixture_bic"
    X = check_array(points, "points", func, shape=(None, None))
    n = len(X)
    if n < 2 or X.shape[1] < 1:
        raise InvalidInputError(f"gaussian_mixture_bic needs at least 2 points of at least 1 dimension. Got points of "
                                f"shape {X.shape}.")
    check_choice(k_search, "k_search", func, _K_SEARCHES)
    k_min = check_int(k_min, "k_min", func, low=1, high=max(n, 1))
    if k_max is None:
        k_max = max(k_min, min(n // 3, 1000))
    k_max = check_int(k_max, "k_max", func, low=k_min, high=max(n, 1))
    n_init = check_int(n_init, "n_init", func, low=1)
    max_iter = check_int(max_iter, "max_iter", func, low=1)
    k_rtol = check_float(k_rtol, "k_rtol", func, low=0.0)
    k_patience = check_int(k_patience, "k_patience", func, low=1)
    search_sample = check_int(search_sample, "search_sample", func, low=2, allow_none=True)
    search_tol = check_float(search_tol, "search_tol", func, low=0.0, low_inclusive=False, allow_none=True)
    check_choice(criterion, "criterion", func, CRITERIA)
    rng = check_rng(seed, func)
    base = int(rng.integers(0, 2**31 - 1))
    GaussianMixture, ConvergenceWarning = _mixture()
    converged = {}
    S = X
    k_hi = k_max
    if search_sample is not None and search_sample < n:
        # one subsample for the whole search (sorted: same points, same order, for every k)
        S = X[np.sort(np.random.default_rng(_k_seed(base, 0)).choice(n, search_sample, replace=False))]
        k_hi = max(k_min, min(k_max, search_sample // 3))

    def fit(k, data, inits=1, tol=1e-3):
        gm = GaussianMixture(
            n_components=k, covariance_type="full", n_init=inits, max_iter=max_iter, tol=tol,
            random_state=_k_seed(base, k),
        )
        with warnings.catch_warnings(), np.errstate(under="ignore"):
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm.fit(data)
        return gm

    def bic(k):
        gm = fit(k, S, tol=1e-3 if search_tol is None else search_tol)
        converged[k] = bool(gm.converged_)
        d = X.shape[1]
        m = k * d + k * d * (d + 1) // 2 + k - 1
        with np.errstate(under="ignore"):
            # subsample log-likelihood scaled to N, and the optimism correction: a fit's own log-likelihood exceeds
            # its expectation by ~m/2 (Akaike), so the scaled n-point fit is optimistic by (N/n) m against m for a
            # fit to all N points (zero without a subsample)
            scale = n / len(S)
            v = -2.0 * gm.score(S) * n + (k if criterion == "bic-k" else m) * np.log(n) + (scale - 1.0) * m
            if criterion == "icl":
                t = gm.predict_proba(S)
                v += -2.0 * scale * float(np.sum(t * np.log(np.clip(t, 1e-300, None))))
            return v

    # 10x10 covariances: BLAS threads only add overhead (9x slower measured on a loaded 2-core machine)
    with _one_blas_thread():
        kbest, cache = search_k(bic, k_min, k_hi, k_search, rtol=k_rtol, patience=k_patience)
        gm = fit(kbest, X, n_init)
    ks = sorted(cache)
    table = pd.DataFrame({"k": ks, "bic": [cache[k] for k in ks], "converged": [converged[k] for k in ks]})
    n_bad = int((~table["converged"]).sum()) + (0 if gm.converged_ else 1)
    with np.errstate(under="ignore"):  # scikit-learn's log-sum-exp underflows harmlessly
        return gm.predict(X).astype(np.int64), kbest, table, float(gm.bic(X)), n_bad


# ----------------------------------------------------------------------------- validation
def _periodic_centroid(points_frac, periodic):
    """Centroid in fractional coordinates: circular mean on periodic axes (Bai & Breen 2008), plain mean otherwise."""
    c = np.empty(3)
    for k in range(3):
        s = points_frac[:, k]
        if periodic[k]:
            th = 2.0 * np.pi * s
            c[k] = np.arctan2(np.mean(np.sin(th)), np.mean(np.cos(th))) / (2.0 * np.pi)
        else:
            c[k] = np.mean(s)
    return c


def _relabel_by_size(labels):
    out = np.full(len(labels), -1, dtype=np.int64)
    inside = labels >= 0
    if not inside.any():
        return out
    uniq, first, inv, counts = np.unique(labels[inside], return_index=True, return_inverse=True, return_counts=True)
    order = np.lexsort((first, -counts))  # size desc, then smallest first member
    rank = np.empty(len(uniq), dtype=np.int64)
    rank[order] = np.arange(len(uniq))
    out[inside] = rank[inv]
    return out


def validate_clusters(
    network: ContactNetwork,
    labels,
    *,
    keep_fraction: float = 0.9,
    split_fraction: float = 0.1,
    relabel: bool = True,
    max_passes: int = 100,
):
    r"""Make every cluster connected in real space (the paper's step 4, periodic boundaries respected).

    For each cluster whose induced subgraph (its particles and the bonds between them,
    including bonds across periodic faces) has several connected pieces:

    * if the largest piece holds at least ``keep_fraction`` (90 %) of the cluster's
      particles, it keeps the label and every other piece is **reassigned**;
    * otherwise the cluster **splits**: every piece holding at least
      ``split_fraction`` (10 %) of it becomes a cluster (the largest keeps the label)
      and the smaller pieces are reassigned.

    A reassigned piece joins the neighbouring cluster it shares most bonds with. Ties
    go to the cluster whose centroid is nearest to the piece's centroid, by
    minimum-image distance; centroids are circular means of fractional coordinates on
    periodic axes (Bai & Breen 2008; well defined for clusters that wrap through the
    box) and plain means on open axes. Remaining ties (equal distances, or a network
    without a frame) go to the smallest label. A piece with no labelled neighbour becomes
    a cluster of its own. The boundaries are inclusive and exact: ``10 * largest >= 9 *
    size`` keeps, ``10 * piece >= size`` splits off (integer arithmetic for the default
    fractions). Clusters are processed in label order, pieces by decreasing size; passes
    repeat until every cluster is connected (one pass suffices: clusters only lose
    particles when they are processed and only gain pieces that touch them).

    Parameters
    ----------
    network : ContactNetwork
    labels : (n_particles,) int
        Cluster per particle; negative labels are left alone (outside the analysis).
    keep_fraction, split_fraction : float
        The 90 % and 10 % rules.
    relabel : bool, default True
        Return labels 0..k-1 ordered by decreasing size (ties: smallest member first).
    max_passes : int
        Safety bound; NotConvergedError past it.

    Returns
    -------
    labels : (n_particles,) int64
    report : ValidationReport

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> net = gelnet.topology.ContactNetwork.from_edges([0, 1, 2, 4], [1, 2, 3, 5])
    >>> lab, rep = validate_clusters(net, np.array([0, 0, 0, 1, 0, 0]))
    >>> lab, rep.n_new_clusters
    (array([0, 0, 0, 2, 1, 1]), 1)
    """
    import pandas as pd
    from scipy.sparse.csgraph import connected_components

    func = "validate_clusters"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    lab = check_array(labels, "labels", func, shape=(network.n_particles,), dtype=np.int64, copy=True)
    keep_fraction = check_float(keep_fraction, "keep_fraction", func, low=0.0, high=1.0)
    split_fraction = check_float(split_fraction, "split_fraction", func, low=0.0, high=1.0)
    max_passes = check_int(max_passes, "max_passes", func, low=1)
    adj = network.to_scipy()
    indptr, indices = network.indptr, network.indices
    frame = network.frame
    if frame is not None:
        frac = frame.box.fractional(frame.positions)
        periodic = frame.box.periodic

    def centroid(members):
        return _periodic_centroid(frac[members], periodic)

    def centroid_distance(ca, cb):
        d = frame.box.minimum_image((frame.box.cartesian(ca[None]) - frame.box.cartesian(cb[None])))
        return float(np.linalg.norm(d))

    def keeps(largest, size):
        if keep_fraction == 0.9:
            return 10 * largest >= 9 * size
        return largest >= keep_fraction * size

    def splits_off(piece, size):
        if split_fraction == 0.1:
            return 10 * piece >= size
        return piece >= split_fraction * size

    def pieces_of(c):
        members = np.flatnonzero(lab == c)
        if len(members) <= 1:
            return [members]
        ncomp, comp = connected_components(adj[members][:, members], directed=False)
        if ncomp == 1:
            return [members]
        out = [members[comp == t] for t in range(ncomp)]
        out.sort(key=lambda m: (-len(m), m[0]))
        return out

    def target_of(piece, own):
        nbr = np.concatenate([indices[indptr[v] : indptr[v + 1]] for v in piece])
        nl = lab[nbr]
        nl = nl[(nl >= 0) & (nl != own)]
        if len(nl) == 0:
            return None
        cand, cnt = np.unique(nl, return_counts=True)
        best = cand[cnt == cnt.max()]
        if len(best) == 1 or frame is None:
            return int(best[0])
        cp = centroid(piece)
        dist = np.array([centroid_distance(cp, centroid(np.flatnonzero(lab == c))) for c in best])
        return int(best[np.flatnonzero(dist == dist.min())[0]])

    events = []
    n_disc = n_moved = n_new = 0
    next_label = int(lab.max(initial=-1)) + 1
    for pass_ in range(1, max_passes + 1):
        changed = False
        for c in np.unique(lab[lab >= 0]):
            pieces = pieces_of(c)
            if len(pieces) == 1:
                continue
            changed = True
            n_disc += 1
            size = sum(len(m) for m in pieces)
            keep_only = keeps(len(pieces[0]), size)
            events.append((pass_, int(c), size, len(pieces[0]), "kept", int(c)))
            for m in pieces[1:]:
                if not keep_only and splits_off(len(m), size):
                    lab[m] = next_label
                    events.append((pass_, int(c), size, len(m), "split", next_label))
                    next_label += 1
                    n_new += 1
                    continue
                t = target_of(m, c)
                if t is None:
                    lab[m] = next_label
                    events.append((pass_, int(c), size, len(m), "split", next_label))
                    next_label += 1
                    n_new += 1
                    continue
                lab[m] = t
                n_moved += len(m)
                events.append((pass_, int(c), size, len(m), "reassigned", t))
        if not changed:
            break
    else:
        raise NotConvergedError(f"{func} did not make every cluster connected in {max_passes} passes.")
    table = pd.DataFrame(events, columns=["pass", "cluster", "cluster_size", "piece_size", "action", "target"])
    if relabel:
        new = _relabel_by_size(lab)
        if len(table):
            # translate targets and clusters to the final labels where they survive
            first = {}
            for old_l, new_l in zip(lab[lab >= 0], new[lab >= 0]):
                first.setdefault(int(old_l), int(new_l))
            table["target"] = table["target"].map(lambda x: first.get(int(x), -1)).astype(np.int64)
        lab = new
    report = ValidationReport(table, n_disc, n_moved, n_new, pass_)
    return lab, report


# ----------------------------------------------------------------------------- pipeline
def _resolve(preset, **given):
    out = dict(PRESETS[preset])
    for name, value in given.items():
        if value is not None:
            out[name] = value
    return out


def clusters(
    network: ContactNetwork,
    *,
    seed=None,
    preset: str = "paper",
    p: float = 1.0,
    q: float = 1.0,
    walks_per_node: int | None = None,
    walk_length: int | None = None,
    dimensions: int | None = None,
    window: int | None = None,
    epochs: int | None = None,
    umap_dims: int = 10,
    umap_neighbors: int | None = None,
    umap_min_dist: float | None = None,
    umap_epochs: int | None = None,
    umap_knn: str | None = None,
    k_search: str = "golden",
    k_max: int | None = None,
    k_rtol: float | None = None,
    n_init: int | None = None,
    k_patience: int | None = None,
    search_sample: int | None = None,
    search_tol: float | None = None,
    criterion: str | None = None,
    merge: bool | None = None,
    merge_resolution: float | None = None,
    merge_reference_bonds: float = MERGE_REFERENCE_BONDS,
    n_seeds: int = 1,
    n_jobs: int | None = 1,
    method: str = "gmm",
    resolution: float = 1.0,
    workers: int = 1,
    validate: bool = True,
    keep_embedding: bool = False,
    progress: bool = False,
) -> Clusters:
    r"""Topological clusters of the largest connected component (the paper's GMM method).

    1. node2vec: :func:`random_walks` (``walks_per_node`` x ``walk_length``, p, q) and
       skip-gram word2vec (:func:`node_embedding`) to ``dimensions`` per particle;
    2. UMAP (umap-learn, legacy 0.5 layout, ``random_state`` seeded) to ``umap_dims``;
    3. Gaussian mixtures with full covariance, k chosen by minimum BIC (scikit-learn's
       BIC and free-parameter count) with the ``k_search`` strategy over
       ``1..k_max``, the chosen k refit with ``n_init`` initialisations
       (:func:`gaussian_mixture_bic`);
    4. real-space validation (:func:`validate_clusters`): 90 % / 10 % rules, periodic.

    Parameters
    ----------
    network : ContactNetwork
    seed : None, int or numpy.random.Generator
        One seed makes the whole pipeline reproducible bit for bit on the same machine
        (with ``workers=1``): it is turned into the integer seeds of the walks, of
        word2vec, of UMAP and of the mixtures (recorded in ``params``).
    preset : {"paper", "fast", "calibrated"}
        Defaults of the settings left as None. "paper": 20 walks x 80 nodes, 128 dims,
        window 10, 5 word2vec epochs, UMAP n_neighbors 12 and min_dist 0 (the authors'
        scripts; umap-learn's default epochs), 5 refit inits (NN-descent kNN in UMAP above
        4,096 points; the k search on all points, patience 3). "fast": 10 walks x 40 nodes, 64 dims, 1 epoch, 200 UMAP
        epochs on exact kNN, 2 inits, k search with k_rtol 0.1, patience 1, on a
        4,000-point subsample (BIC scaled to N), EM tol 1e-2: ~30x cheaper in word2vec,
        47-49 s for 9,213 particles on 2 cores (ARI 0.83 between seeds).
        "calibrated": "fast" with UMAP n_neighbors 60 and the size-free modularity merge
        (``merge=True``, ``merge_reference_bonds``), calibrated on planted gels
        (:func:`planted_gel`). Cost,
        accuracy and stability of all three are measured in docs/clusters.md.
    p, q : float, default 1
        node2vec return / in-out parameters (1, 1: the paper's first-order walks).
    walks_per_node, walk_length, dimensions, window, epochs : int, optional
        node2vec and word2vec settings (None: the preset's).
    umap_dims, umap_neighbors, umap_min_dist, umap_epochs :
        UMAP's ``n_components`` (10), ``n_neighbors`` and ``min_dist`` (None: the
        preset's; "paper" 12 and 0, the authors' scripts; "fast" 15 and 0.1,
        umap-learn's defaults) and ``n_epochs`` (None: umap-learn's default, 500
        below 10,000 points and 200 above).
    umap_knn : {"umap", "exact"}, optional
        UMAP's neighbour graph (None: the preset's). "umap": umap-learn's own (exact
        below 4,096 points, NN-descent above; the paper's); "exact": exact Euclidean
        k nearest neighbours (scikit-learn, brute force) passed as ``precomputed_knn``,
        which skips NN-descent (measured 9,213 points: UMAP 26 s -> 6.5 s warm).
    k_search : {"golden", "coarse-to-fine", "exhaustive"}
        How k is searched (:func:`search_k`); "exhaustive" is the authors' sweep.
    k_max : int, optional
        Largest k (default ``min(n_lcc // 3, 1000)``, the authors' range).
    k_rtol : float, optional
        Relative precision of the k search (None: the preset's; "paper" 0 = exact
        integer minimum of the searched curve, "fast" 0.1).
    n_init : int, optional
        Initialisations of the final mixture refit (None: the preset's).
    k_patience, search_sample, search_tol : optional
        k-search speed settings of :func:`gaussian_mixture_bic` (None: the preset's;
        "paper": 3, all points, tol 1e-3; "fast": 1, a 4,000-point subsample with the
        BIC scaled to N, tol 1e-2).
    criterion : {"bic", "bic-k", "icl"}, optional
        Model selection over k (None: the preset's, "bic"); see
        :func:`gaussian_mixture_bic`.
    merge : bool, optional
        After validation, merge adjacent clusters greedily while it gains
        (:func:`merge_clusters`). None: the preset's (True for "calibrated" only). The
        mixture cuts compact blobs into pieces joined by many bonds; the merge joins them
        and leaves blobs joined by a few bonds apart.
    merge_resolution : float, optional
        None (default): the size-free criterion of ``merge_reference_bonds``. A number:
        plain modularity at this resolution instead (gelnet 0.1's merge used 0.5), whose
        clusters grow with the system (its threshold ``d_a d_b / 2m`` falls as the network
        grows: 95 particles per cluster at 2,000 particles, 200 at 9,213 on the same kind
        of gel).
    merge_reference_bonds : float, default 6000
        M: clusters a and b (``e_ab`` bonds between them, summed degrees ``d_a``, ``d_b``)
        merge while ``e_ab > d_a d_b / 2M`` -- modularity at resolution ``m / M``, the same
        threshold at every system size (clusters of 66-69 particles on gels of 2,000, 4,500
        and 9,213 particles). 6,000 was measured on the planted gels: blobs of 300
        particles stay whole (4,000 splits them), blobs of 50 joined by 4 bonds stay apart
        (10,000 joins some).
    n_seeds : int, default 1
        Run the whole pipeline with this many seeds (drawn from ``seed``; the first is
        the one-seed run's) and return the **consensus**: the seed's partition with the
        largest mean ARI to the others (a medoid, so it is itself a validated
        partition), with ``agreement`` per particle, ``bridge_agreement`` per bond and
        ``seed_ari`` (see :class:`Clusters`). Costs ``n_seeds`` times one run, divided
        by ``n_jobs``.
    n_jobs : int, default 1
        Run the seeds of ``n_seeds`` in this many worker processes at once (None: one
        per core, at most ``n_seeds``). Each seed's run is single-threaded and seeded, so
        the result is identical to ``n_jobs=1`` (tested); a worker costs about 2 s to
        start (imports). With ``n_seeds=1`` it changes nothing.
    method : {"gmm", "leiden", "louvain"}, default "gmm"
        "gmm": the paper's node2vec -> UMAP -> Gaussian mixtures. "leiden" / "louvain":
        an independent cross-check, communities of maximum modularity of the contact
        graph (:func:`modularity_communities`: leidenalg or networkx), then the same
        real-space validation; the embedding settings are ignored and the BIC table is
        empty. Bridges are defined the same way on either partition.
    resolution : float, default 1
        Modularity resolution of "leiden" / "louvain".
    workers : int, default 1
        word2vec threads. Only 1 is reproducible (gensim's lock-free threads); walks are
        parallel and reproducible regardless; UMAP with a seed is single-threaded.
    validate : bool, default True
        Apply real-space validation.
    keep_embedding : bool, default False
        Keep the UMAP coordinates in the result.
    progress : bool, default False
        Show a tqdm bar over the stages.

    Returns
    -------
    Clusters

    Notes
    -----
    Particles outside the largest connected component get label -1 (the paper's gels
    are one component; confocal or dilute samples need not be). When the component has
    fewer than ``max(20, 2 * umap_dims)`` particles the embedding is not attempted
    (UMAP and a k sweep are meaningless there): the whole component is one cluster,
    ``k_bic = 1``, the BIC table is empty and ``notes`` says so.

    Cost: word2vec dominates (O(n_lcc walks_per_node walk_length epochs window
    dimensions)), then the mixtures (O(N k d^2) per fit) and UMAP; measured stage
    times are in docs/clusters.md.

    Examples
    --------
    >>> import networkx as nx, numpy as np, gelnet
    >>> i, j = np.array(nx.barbell_graph(30, 0).edges()).T   # two 30-cliques, one bond between
    >>> net = gelnet.topology.ContactNetwork.from_edges(i, j)
    >>> res = gelnet.topology.clusters(net, seed=0)  # doctest: +SKIP
    >>> res.labels.shape, int(res.bic.bic.idxmin() >= 0), res.k >= 2  # doctest: +SKIP
    ((60,), 1, True)
    >>> bridge_classes = gelnet.topology.bridges(net, res)  # doctest: +SKIP
    """
    func = "clusters"
    t_all = time.perf_counter()
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    check_choice(preset, "preset", func, tuple(PRESETS))
    check_choice(k_search, "k_search", func, _K_SEARCHES)
    check_int(k_max, "k_max", func, low=1, allow_none=True)  # also where the mixtures never run (tiny components)
    settings = _validated_settings(
        preset, merge_resolution, merge_reference_bonds, walks_per_node=walks_per_node, walk_length=walk_length, dimensions=dimensions,
        window=window, epochs=epochs, umap_epochs=umap_epochs, umap_knn=umap_knn, n_init=n_init, k_rtol=k_rtol,
        k_patience=k_patience, search_sample=search_sample, search_tol=search_tol, umap_neighbors=umap_neighbors,
        umap_min_dist=umap_min_dist, criterion=criterion, merge=merge)
    p = check_float(p, "p", func, low=0.0, low_inclusive=False)
    q = check_float(q, "q", func, low=0.0, low_inclusive=False)
    umap_dims = check_int(umap_dims, "umap_dims", func, low=1)
    workers = check_int(workers, "workers", func, low=1)
    check_choice(method, "method", func, METHODS)
    resolution = check_float(resolution, "resolution", func, low=0.0, low_inclusive=False)
    n_seeds = check_int(n_seeds, "n_seeds", func, low=1)
    n_jobs = check_int((os.cpu_count() or 1) if n_jobs is None else n_jobs, "n_jobs", func, low=1)
    rng = check_rng(seed, func)
    run_seeds = [dict(zip(("embedding", "umap", "gmm"), (int(x) for x in rng.integers(0, 2**31 - 1, size=3))))
                 for _ in range(n_seeds)]
    params = dict(settings, p=p, q=q, umap_dims=umap_dims, k_search=k_search, preset=preset, workers=workers,
                  seeds=run_seeds[0], method=method, n_seeds=n_seeds)
    if method != "gmm":
        params = dict(p=p, q=q, preset=preset, method=method, resolution=resolution, n_seeds=n_seeds,
                      seeds=run_seeds[0])
    params["all_seeds"] = run_seeds

    comp = network.components()
    sizes = np.bincount(comp) if network.n_particles else np.zeros(0, np.int64)
    labels = np.full(network.n_particles, -1, dtype=np.int64)
    if network.n_particles == 0 or network.n_bonds == 0:
        nodes = np.zeros(0, np.int64)
    else:
        nodes = np.flatnonzero(comp == int(np.argmax(sizes)))
    n = len(nodes)
    min_nodes = max(MIN_NODES, 2 * umap_dims)
    empty_report = ValidationReport(_empty_events(), 0, 0, 0, 0)
    if n < min_nodes:
        import pandas as pd

        labels[nodes] = 0
        note = (f"The largest connected component has {n} particle(s), fewer than {min_nodes}: no embedding was "
                "attempted and the component is one cluster.")
        return Clusters(labels, int(n > 0), int(n > 0), pd.DataFrame({"k": [], "bic": [], "converged": []}),
                        float("nan"), nodes, None, empty_report, params, {}, (note,))
    if k_max is not None:
        k_max = check_int(k_max, "k_max", func, low=1, high=n)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=(4 if method == "gmm" else 2) * n_seeds, desc="clusters", unit="stage")
    if method == "gmm":
        jobs = [("gmm", network, nodes, (settings, seeds, p, q, umap_dims, k_search, k_max, workers, validate,
                                         keep_embedding and r == 0)) for r, seeds in enumerate(run_seeds)]
    else:
        jobs = [("community", network, nodes, (method, resolution, seeds, validate)) for seeds in run_seeds]
    if n_jobs > 1 and n_seeds > 1:
        runs = _parallel_runs(jobs, min(n_jobs, n_seeds), bar, 4 if method == "gmm" else 2)
    else:
        runs = [_run_seed(job, bar) for job in jobs]
    if bar is not None:
        bar.close()
    best, agreement, bridge_agreement, seed_ari = _consensus(network, nodes, [rn["labels"] for rn in runs])
    run = runs[best]
    timings = dict(run["timings"]) if n_seeds == 1 else {
        k: float(sum(rn["timings"].get(k, 0.0) for rn in runs)) for k in runs[0]["timings"]}
    timings["total"] = time.perf_counter() - t_all
    labels = run["labels"]
    k = int(labels.max(initial=-1) + 1)
    notes = list(run["notes"])
    if n_seeds > 1:
        params["seeds"] = run_seeds[best]
        params["consensus_run"] = best
        params["run_k"] = [int(rn["labels"].max(initial=-1) + 1) for rn in runs]
    embedding = runs[0]["embedding"] if keep_embedding else None
    return Clusters(labels, k, int(run["k_bic"]), run["table"], run["bic_refit"], nodes, embedding, run["report"],
                    params, timings, tuple(notes), agreement=agreement, bridge_agreement=bridge_agreement,
                    seed_ari=seed_ari, runs=np.stack([rn["labels"] for rn in runs]) if n_seeds > 1 else None)


def _run_seed(job, bar=None):
    """One seed's run of :func:`clusters` (module level, so that worker processes can run it)."""
    kind, network, nodes, rest = job
    if kind == "gmm":
        return _gmm_run(network, nodes, *rest, bar)
    return _community_run(network, nodes, *rest, bar)


def _embed_job(job):
    _, network, nodes, (settings, seeds, p, q, umap_dims, k_search, k_max, workers, validate, keep) = job
    return _embed_stage(network, nodes, settings, seeds, p, q, umap_dims, workers)


def _mixture_job(job, emb):
    _, network, nodes, (settings, seeds, p, q, umap_dims, k_search, k_max, workers, validate, keep) = job
    return _mixture_stage(network, nodes, settings, seeds, k_search, k_max, validate, keep, emb)


def _parallel_runs(jobs, n_jobs, bar, stages):
    """The seed runs of ``clusters(n_seeds=..., n_jobs=...)`` in ``n_jobs`` worker processes, in seed order.

    Workers start from the fork server (spawn where there is none; never fork: numba's and BLAS's threads) with one
    numba/BLAS thread each; each run is seeded and single-threaded, so the runs are those of the serial loop. A GMM
    seed is two tasks, its embedding (node2vec + UMAP) and then its mixtures: all embeddings are queued first and
    each seed's mixtures as soon as its embedding is back, so no worker idles while the last seeds embed (five seeds
    on two workers: the makespan of 2.5 runs instead of 3).
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from ..analysis._backends import _init_worker, _mp_context

    runs = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=n_jobs, mp_context=_mp_context("forkserver"), initializer=_init_worker,
                             initargs=(1,)) as ex:
        pending = {}
        for r, job in enumerate(jobs):
            if job[0] == "gmm":
                pending[ex.submit(_embed_job, job)] = (r, "embed")
            else:
                pending[ex.submit(_run_seed, job)] = (r, "run")
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                r, what = pending.pop(f)
                if what == "embed":
                    pending[ex.submit(_mixture_job, jobs[r], f.result())] = (r, "run")
                    if bar is not None:
                        bar.update(2)
                else:
                    runs[r] = f.result()
                    if bar is not None:
                        bar.update(stages - 2 if jobs[r][0] == "gmm" else stages)
    return runs


def _validated_settings(preset, merge_resolution, merge_reference_bonds, **overrides) -> dict:
    """The preset's settings with the caller's overrides (None: the preset's value), each checked (clusters' errors)."""
    func = "clusters"
    settings = _resolve(preset, **overrides)
    for name in ("walks_per_node", "walk_length", "dimensions", "window", "epochs", "n_init"):
        settings[name] = check_int(settings[name], name, func, low=1)
    settings["k_rtol"] = check_float(settings["k_rtol"], "k_rtol", func, low=0.0)
    check_choice(settings["umap_knn"], "umap_knn", func, ("umap", "exact"))
    settings["k_patience"] = check_int(settings["k_patience"], "k_patience", func, low=1)
    settings["search_sample"] = check_int(settings["search_sample"], "search_sample", func, low=2, allow_none=True)
    settings["search_tol"] = check_float(settings["search_tol"], "search_tol", func, low=0.0, low_inclusive=False,
                                         allow_none=True)
    settings["umap_epochs"] = check_int(settings["umap_epochs"], "umap_epochs", func, low=1, allow_none=True)
    settings["umap_neighbors"] = check_int(settings["umap_neighbors"], "umap_neighbors", func, low=2)
    settings["umap_min_dist"] = check_float(settings["umap_min_dist"], "umap_min_dist", func, low=0.0)
    check_choice(settings["criterion"], "criterion", func, CRITERIA)
    if not isinstance(settings["merge"], (bool, np.bool_)):
        raise InvalidInputError(f"The 'merge' parameter of {func} must be a bool. Got {settings['merge']!r} instead.")
    settings["merge_resolution"] = check_float(merge_resolution, "merge_resolution", func, low=0.0, low_inclusive=False,
                                               allow_none=True)
    settings["merge_reference_bonds"] = check_float(merge_reference_bonds, "merge_reference_bonds", func, low=0.0,
                                                    low_inclusive=False)
    return settings


def _stepper(timings, bar):
    def step(name, t0):
        timings[name] = time.perf_counter() - t0
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)
    return step


def _embed_stage(network, nodes, settings, seeds, p, q, umap_dims, workers, bar=None):
    """Stages 1-2 of one seed: node2vec (walks, word2vec) and UMAP. Returns the reduced coordinates, timings, notes."""
    from ._walks import random_walks

    timings, notes = {}, []
    step = _stepper(timings, bar)
    emb_rng = np.random.default_rng(seeds["embedding"])
    t0 = time.perf_counter()
    walks = random_walks(network, walks_per_node=settings["walks_per_node"], walk_length=settings["walk_length"],
                         p=p, q=q, nodes=nodes, seed=emb_rng)
    timings["walks"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    vectors = node_embedding(network, seed=emb_rng, dimensions=settings["dimensions"], window=settings["window"],
                             epochs=settings["epochs"], nodes=nodes, workers=workers, walks=walks)
    del walks
    step("word2vec", t0)
    t0 = time.perf_counter()
    reduced, umap_notes = _umap(vectors, umap_dims, settings["umap_neighbors"], settings["umap_epochs"], seeds["umap"],
                                settings["umap_knn"], settings["umap_min_dist"])
    notes.extend(umap_notes)
    step("umap", t0)
    return dict(reduced=reduced, timings=timings, notes=notes)


def _mixture_stage(network, nodes, settings, seeds, k_search, k_max, validate, keep, emb, bar=None):
    """Stages 3-4 of one seed on its embedding ``emb`` (from :func:`_embed_stage`): mixtures over k, validation,
    merge. Returns the run's dict."""
    timings, notes = dict(emb["timings"]), list(emb["notes"])
    step = _stepper(timings, bar)
    reduced = emb["reduced"]
    labels = np.full(network.n_particles, -1, dtype=np.int64)
    t0 = time.perf_counter()
    gm_labels, k_bic, table, bic_refit, n_bad = gaussian_mixture_bic(
        reduced, seed=seeds["gmm"], k_search=k_search, k_max=k_max, n_init=settings["n_init"], k_rtol=settings["k_rtol"],
        k_patience=settings["k_patience"], search_sample=settings["search_sample"], search_tol=settings["search_tol"],
        criterion=settings["criterion"],
    )
    if n_bad:
        notes.append(f"{n_bad} Gaussian-mixture fit(s) stopped at max_iter before converging (kept).")
    step("gmm", t0)
    t0 = time.perf_counter()
    labels[nodes] = gm_labels
    labels, report = _validated(network, labels, validate)
    if settings["merge"]:
        if settings["merge_resolution"] is None:
            labels = merge_clusters(network, labels, reference_bonds=settings["merge_reference_bonds"])
        else:
            labels = merge_clusters(network, labels, resolution=settings["merge_resolution"])
    step("validation", t0)
    return dict(labels=labels, k_bic=k_bic, table=table, bic_refit=bic_refit, report=report, timings=timings,
                notes=notes, embedding=reduced if keep else None)


def _gmm_run(network, nodes, settings, seeds, p, q, umap_dims, k_search, k_max, workers, validate, keep, bar):
    """One seed of the GMM pipeline on the component ``nodes``: embedding, then mixtures and validation."""
    emb = _embed_stage(network, nodes, settings, seeds, p, q, umap_dims, workers, bar)
    return _mixture_stage(network, nodes, settings, seeds, k_search, k_max, validate, keep, emb, bar)


def _validated(network, labels, validate):
    if validate:
        return validate_clusters(network, labels)
    return _relabel_by_size(labels), ValidationReport(_empty_events(), 0, 0, 0, 0)


def _community_run(network, nodes, method, resolution, seeds, validate, bar):
    """One seed of modularity communities (Leiden or Louvain) on the component ``nodes``."""
    import pandas as pd

    timings = {}
    labels = np.full(network.n_particles, -1, dtype=np.int64)
    t0 = time.perf_counter()
    inside = np.zeros(network.n_particles, bool)
    inside[nodes] = True
    sub = network if len(nodes) == network.n_particles else network.subnetwork(inside[network.i])  # the LCC's bonds
    labels[nodes] = modularity_communities(sub, method=method, resolution=resolution, seed=seeds["gmm"])[nodes]
    timings["communities"] = time.perf_counter() - t0
    if bar is not None:
        bar.update(1)
    t0 = time.perf_counter()
    labels, report = _validated(network, labels, validate)
    timings["validation"] = time.perf_counter() - t0
    if bar is not None:
        bar.update(1)
    k = int(labels.max(initial=-1) + 1)
    return dict(labels=labels, k_bic=k, table=pd.DataFrame({"k": [], "bic": [], "converged": []}),
                bic_refit=float("nan"), report=report, timings=timings, notes=[], embedding=None)


def modularity_communities(network: ContactNetwork, *, method: str = "leiden", resolution: float = 1.0, seed=0):
    r"""Communities of maximum modularity: Leiden (leidenalg + igraph) or Louvain (networkx).

    Maximises the Newman-Girvan modularity with resolution :math:`\gamma`,
    :math:`Q = \frac{1}{2m} \sum_{ij} (A_{ij} - \gamma k_i k_j / 2m)\,\delta(c_i, c_j)`, on the
    unweighted contact graph: ``"leiden"`` with ``leidenalg.RBConfigurationVertexPartition``
    (Traag, Waltman & van Eck 2019; iterated until no improvement, communities guaranteed
    connected), ``"louvain"`` with ``networkx.community.louvain_communities`` (Blondel et al.
    2008). Both are deterministic for a given integer ``seed``.

    Parameters
    ----------
    network : ContactNetwork
    method : {"leiden", "louvain"}
    resolution : float, default 1
        :math:`\gamma`; larger gives more, smaller communities.
    seed : None, int or Generator

    Returns
    -------
    (n_particles,) int64
        Community of each particle (isolated particles are their own community).

    Examples
    --------
    >>> import networkx as nx, numpy as np, gelnet
    >>> i, j = np.array(nx.barbell_graph(10, 0).edges()).T
    >>> net = gelnet.topology.ContactNetwork.from_edges(i, j)
    >>> lab = gelnet.topology.modularity_communities(net, method="louvain", seed=0)
    >>> len(set(lab[:10].tolist())), len(set(lab[10:].tolist())), bool(lab[0] != lab[10])
    (1, 1, True)
    """
    func = "modularity_communities"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    check_choice(method, "method", func, ("leiden", "louvain"))
    resolution = check_float(resolution, "resolution", func, low=0.0, low_inclusive=False)
    s = int(check_rng(seed, func).integers(0, 2**31 - 1)) if not isinstance(seed, (int, np.integer)) else int(seed)
    n = network.n_particles
    if method == "leiden":
        alt = "Or use method='louvain' (networkx)."
        igraph = require("igraph", "igraph", "method='leiden'", extra="clusters", hint=alt)
        leidenalg = require("leidenalg", "leidenalg", "method='leiden'", extra="clusters", hint=alt)
        g = igraph.Graph(n=n, edges=np.stack([network.i, network.j], 1).tolist())
        part = leidenalg.find_partition(g, leidenalg.RBConfigurationVertexPartition, resolution_parameter=resolution,
                                        n_iterations=-1, seed=s)
        return np.asarray(part.membership, dtype=np.int64)
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(zip(network.i.tolist(), network.j.tolist()))
    out = np.empty(n, dtype=np.int64)
    for c, members in enumerate(nx.community.louvain_communities(g, resolution=resolution, seed=s)):
        out[list(members)] = c
    return out


def merge_clusters(network: ContactNetwork, labels, *, resolution: float | None = None,
                   reference_bonds: float | None = None):
    r"""Merge adjacent clusters greedily while the modularity of the partition increases.

    Starting from ``labels`` (e.g. the Gaussian-mixture clusters), repeatedly merge the
    pair of clusters, joined by at least one bond, with the largest modularity gain

    .. math:: \Delta Q_{ab} = \frac{e_{ab}}{m} - \gamma \frac{d_a d_b}{2 m^2}

    (:math:`e_{ab}` bonds between the two, :math:`d_a` the summed degree of cluster a,
    m the bonds among labelled particles, :math:`\gamma` = ``resolution``) until no
    merge gains (Newman 2004's agglomeration, started from the given partition instead
    of single particles; ties: the smallest pair of labels). Two mixture components that
    cut one blob share many bonds and merge; two blobs joined by a few junction bonds
    (:math:`e_{ab} \ll d_a d_b / 2m`) do not. A union of connected clusters joined by a
    bond is connected, so validated partitions stay valid.

    Plain modularity has a resolution limit: its threshold :math:`d_a d_b / 2m` falls as
    the network grows, so the same two blobs merge in a large system and stay apart in a
    small one. ``reference_bonds`` = M removes it: :math:`\gamma = m / M`, i.e. merge
    while :math:`e_{ab} > d_a d_b / 2M`, a threshold that depends on the two clusters
    only (a degree-weighted constant Potts model; what :func:`clusters` uses).

    Parameters
    ----------
    network : ContactNetwork
    labels : (n_particles,) int
        Clusters; negative labels are left alone.
    resolution : float, optional
        Modularity resolution :math:`\gamma` (default 1 when ``reference_bonds`` is not
        given).
    reference_bonds : float, optional
        M: the size-free criterion above. Give one of the two.

    Returns
    -------
    (n_particles,) int64
        Labels 0..k-1 by decreasing size (ties: smallest member first).

    Examples
    --------
    >>> import numpy as np, networkx as nx, gelnet
    >>> i, j = np.array(nx.barbell_graph(10, 0).edges()).T   # two 10-cliques and one bond
    >>> net = gelnet.topology.ContactNetwork.from_edges(i, j)
    >>> lab = np.repeat([0, 1, 2, 3], 5)                       # each clique cut in two
    >>> merge_clusters(net, lab).tolist() == [0] * 10 + [1] * 10
    True
    """
    import heapq

    func = "merge_clusters"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    lab = check_array(labels, "labels", func, shape=(network.n_particles,), dtype=np.int64, copy=True)
    if resolution is not None and reference_bonds is not None:
        raise InvalidInputError(f"{func} takes either 'resolution' (modularity) or 'reference_bonds' (the size-free "
                                f"criterion), not both. Got resolution={resolution!r}, reference_bonds={reference_bonds!r}.")
    resolution = check_float(1.0 if resolution is None else resolution, "resolution", func, low=0.0,
                             low_inclusive=False)
    reference_bonds = check_float(reference_bonds, "reference_bonds", func, low=0.0, low_inclusive=False,
                                  allow_none=True)
    ci, cj = lab[network.i], lab[network.j]
    inside = (ci >= 0) & (cj >= 0)
    m = float(inside.sum())
    if m == 0:
        return _relabel_by_size(lab)
    if reference_bonds is not None:
        resolution = m / reference_bonds
    deg = {}
    for c, d in zip(*np.unique(np.concatenate([ci[inside], cj[inside]]), return_counts=True)):
        deg[int(c)] = float(d)
    cross = inside & (ci != cj)
    edges = {}
    if cross.any():
        pairs, counts = np.unique(np.stack([np.minimum(ci[cross], cj[cross]), np.maximum(ci[cross], cj[cross])], 1),
                                  axis=0, return_counts=True)
        for (a, b), e in zip(pairs.tolist(), counts.tolist()):
            edges.setdefault(a, {})[b] = float(e)
            edges.setdefault(b, {})[a] = float(e)

    def gain(a, b):
        return edges[a][b] / m - resolution * deg[a] * deg[b] / (2.0 * m * m)

    version = dict.fromkeys(deg, 0)
    heap = [(-gain(a, b), a, b, 0, 0) for a in edges for b in edges[a] if a < b]
    heapq.heapify(heap)
    parent = {}
    while heap:
        g, a, b, va, vb = heapq.heappop(heap)
        if a in parent or b in parent or va != version[a] or vb != version[b]:
            continue  # stale: one of the two changed since this entry was pushed
        if -g <= 0:
            break
        # merge b into a
        parent[b] = a
        version[a] += 1
        deg[a] += deg.pop(b)
        for c, e in edges.pop(b).items():
            del edges[c][b]
            if c == a:
                continue
            edges[a][c] = edges[a].get(c, 0.0) + e
            edges[c][a] = edges[a][c]
        for c in edges[a]:
            lo, hi = min(a, c), max(a, c)
            heapq.heappush(heap, (-gain(lo, hi), lo, hi, version[lo], version[hi]))

    def root(c):
        while c in parent:
            c = parent[c]
        return c

    if parent:
        uniq = np.unique(lab[lab >= 0])
        mapping = np.array([root(int(c)) for c in uniq])
        sel = lab >= 0
        lab[sel] = mapping[np.searchsorted(uniq, lab[sel])]
    return _relabel_by_size(lab)


def partition_agreement(reference, other) -> np.ndarray:
    r"""Per-particle agreement of two partitions: the Jaccard index of the particle's two clusters.

    For particle p in cluster A of ``reference`` and B of ``other``,
    :math:`|A \cap B| / |A \cup B|` (1 where the two clusters are the same set).
    Particles labelled -1 in either get NaN.

    Parameters
    ----------
    reference, other : (n,) int

    Returns
    -------
    (n,) float64

    Examples
    --------
    >>> import numpy as np
    >>> partition_agreement(np.array([0, 0, 1, 1]), np.array([0, 0, 0, 1])).tolist()
    [0.6666666666666666, 0.6666666666666666, 0.25, 0.5]
    """
    from scipy.sparse import coo_matrix

    a = check_array(reference, "reference", "partition_agreement", shape=(None,), dtype=np.int64)
    b = check_array(other, "other", "partition_agreement", shape=(len(a),), dtype=np.int64)
    out = np.full(len(a), np.nan)
    ok = (a >= 0) & (b >= 0)
    if not ok.any():
        return out
    aa, bb = a[ok], b[ok]
    C = coo_matrix((np.ones(len(aa)), (aa, bb))).tocsr()
    na = np.bincount(aa)
    nb = np.bincount(bb)
    inter = np.asarray(C[aa, bb]).ravel()
    out[ok] = inter / (na[aa] + nb[bb] - inter)
    return out


def _consensus(network, nodes, runs):
    """Medoid partition (largest mean ARI to the others; ties: first), per-particle and per-bond agreement."""
    from sklearn.metrics import adjusted_rand_score

    m = len(runs)
    if m == 1:
        return 0, None, None, None
    ari = np.eye(m)
    for a in range(m):
        for b in range(a + 1, m):
            ari[a, b] = ari[b, a] = adjusted_rand_score(runs[a][nodes], runs[b][nodes])
    best = int(np.argmax((ari.sum(1) - 1.0) / (m - 1)))
    ref = runs[best]
    others = [r for t, r in enumerate(runs) if t != best]
    agreement = np.full(len(ref), np.nan)
    agreement[nodes] = np.mean(np.stack([partition_agreement(ref[nodes], r[nodes]) for r in others]), axis=0)
    is_bridge = [(r[network.i] != r[network.j]) & (r[network.i] >= 0) & (r[network.j] >= 0) for r in runs]
    same = np.mean([is_bridge[t] == is_bridge[best] for t in range(m) if t != best], axis=0)
    inside = (ref[network.i] >= 0) & (ref[network.j] >= 0)
    bridge_agreement = np.where(inside, same, np.nan)
    return best, agreement, bridge_agreement, ari


def _empty_events():
    import pandas as pd

    return pd.DataFrame({"pass": [], "cluster": [], "cluster_size": [], "piece_size": [], "action": [], "target": []})


def _cache_umap_kernels(umap_module):
    """Turn on numba's disk cache for umap-learn / pynndescent kernels (once per process).

    umap-learn compiles its numba kernels without ``cache=True``, so every process paid
    ~30-60 s of compilation (measured, 2 loaded cores). ``Dispatcher.enable_caching``
    changes nothing in the results (checked bit for bit); kernels that numba cannot
    cache (NN-descent's, "dynamic globals") just keep compiling.
    """
    global _UMAP_CACHED
    if _UMAP_CACHED:
        return
    _UMAP_CACHED = True
    import sys

    try:
        from numba.core.caching import FunctionCache
        from numba.core.registry import CPUDispatcher
    except ImportError:  # pragma: no cover
        return
    for name in [m for m in list(sys.modules) if m.startswith(("umap", "pynndescent"))]:
        for obj in list(vars(sys.modules[name]).values()):
            if isinstance(obj, CPUDispatcher) and not isinstance(getattr(obj, "_cache", None), FunctionCache):
                try:
                    obj.enable_caching()
                except Exception:  # pragma: no cover - e.g. functions defined in a closure
                    pass


_UMAP_CACHED = False
#: UMAP/numba warnings about our own choices, not recorded in notes
_QUIET = ("Cannot cache", "knn_search_index")


def _exact_knn(vectors, k):
    """(indices, distances) of the k nearest neighbours (self first), exact Euclidean, brute force."""
    from sklearn.neighbors import NearestNeighbors

    with _one_blas_thread():
        dist, ind = NearestNeighbors(n_neighbors=k, algorithm="brute").fit(vectors).kneighbors(vectors)
    return ind.astype(np.int32), dist.astype(np.float32)


def _umap(vectors, dims, neighbors, epochs, seed, knn="umap", min_dist=0.1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImportWarning)  # "Tensorflow not installed; ParametricUMAP ..."
        umap = require("umap", "umap-learn", "clusters", extra="clusters")
    import inspect

    _cache_umap_kernels(umap)
    n = len(vectors)
    extra = {}
    nn = min(neighbors, n - 1)
    if knn == "exact" and n >= 4096:  # below 4,096 points umap-learn itself uses exact distances
        extra["precomputed_knn"] = (*_exact_knn(vectors, nn), None)
    if "compatibility_layout" in inspect.signature(umap.UMAP).parameters:
        extra["compatibility_layout"] = True  # umap-learn >= 0.6: keep the 0.5 pipeline the authors used
    reducer = umap.UMAP(
        n_components=dims,
        n_neighbors=nn,
        min_dist=min_dist,
        n_epochs=epochs,
        random_state=seed,
        transform_seed=seed,
        n_jobs=1,
        **extra,
    )
    with warnings.catch_warnings(record=True) as caught, np.errstate(under="ignore"), _one_blas_thread():
        warnings.simplefilter("always")
        out = reducer.fit_transform(vectors)
    notes = sorted({f"umap: {w.message}" for w in caught if not any(x in str(w.message) for x in _QUIET)})
    return np.asarray(out, dtype=np.float64), notes
