r"""D²min (Falk & Langer 1998): per-particle residual of the best local affine map between two frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.base import FramePool, aligned, match_ids
from .._validation import check_choice, check_float, check_int
from ..errors import BoxTooSmallError, InvalidInputError
from ..frame import Frame, require_particles
from ..io import as_frame
from ..lib.neighbours import cell_list_contacts
from ._classes import particle_classes, resolve_classes
from ._kinematics import affine_map, pair_separations
from ._reference import ReferenceAnalysis

__all__ = ["D2minResult", "D2minSeries", "D2minSeriesAnalysis", "d2min", "d2min_series", "neighbor_pairs"]

_METHODS = ("numba", "numpy", "loop")


@dataclass(frozen=True, eq=False)
class D2minResult:
    """Per-particle D²min between two frames.

    Attributes
    ----------
    values : (N,) float64
        D²min in length² (NaN where ``valid`` is False).
    valid : (N,) bool
        False for particles with fewer than ``min_neighbors`` neighbours or a
        (near-)singular neighbour matrix (coplanar or collinear shells).
    n_neighbors : (N,) int64
        Neighbours within the cutoff in the reference frame.
    ids : (N,) int64
        Particle ids (the reference frame's order).
    cutoff : float
    """

    values: np.ndarray
    valid: np.ndarray
    n_neighbors: np.ndarray
    ids: np.ndarray
    cutoff: float

    def mean(self, mask=None) -> float:
        """Mean over valid particles (and ``mask``); NaN when none is valid."""
        m = self.valid if mask is None else self.valid & np.asarray(mask, dtype=bool)
        return float(self.values[m].mean()) if m.any() else float("nan")

    def to_dataframe(self):
        """One row per particle: id, d2min, valid, n_neighbors."""
        import pandas as pd

        return pd.DataFrame({"id": self.ids, "d2min": self.values, "valid": self.valid, "n_neighbors": self.n_neighbors})


def neighbor_pairs(frame: Frame, cutoff: float, func: str = "neighbor_pairs"):
    """Pairs i < j with minimum-image centre distance <= cutoff, and their separation vectors r_j - r_i."""
    box = frame.box
    widths = box.widths
    for k in range(3):
        if box.periodic[k] and widths[k] < 2.0 * cutoff:
            raise BoxTooSmallError(
                f"The box is too small for {func}: its width along axis {k} is {widths[k]:g} but must be at least "
                f"twice the cutoff {cutoff:g}."
            )
    s = box.fractional(frame.positions)
    radii = np.zeros(frame.n_particles)
    radii.setflags(write=False)  # same numba signature as contact_network's (read-only radii): no second compile
    i, j, vec, _ = cell_list_contacts(s, box.matrix, box.periodic, radii, cutoff, cutoff)
    order = np.lexsort((j, i))
    return i[order].astype(np.int64), j[order].astype(np.int64), np.ascontiguousarray(vec[order])


def _directed(i, j, d0):
    """Both directions of each pair: centre p, neighbour q, reference separation r_q - r_p."""
    return np.concatenate([i, j]), np.concatenate([j, i]), np.concatenate([d0, -d0])


def _d2min_numpy(p, q, d0, d, n, min_neighbors, max_condition):
    """Vectorised Falk-Langer residual from directed pairs (p centre, q neighbour)."""
    count = np.bincount(p, minlength=n)
    X = np.empty((n, 3, 3))
    Y = np.empty((n, 3, 3))
    for a in range(3):
        for b in range(3):
            X[:, a, b] = np.bincount(p, weights=d0[:, a] * d0[:, b], minlength=n)
            Y[:, a, b] = np.bincount(p, weights=d[:, a] * d0[:, b], minlength=n)
    ev = np.linalg.eigvalsh(X)
    lo, hi = ev[:, 0], ev[:, 2]
    valid = (count >= min_neighbors) & (lo > 0) & (hi > 0)
    cond = np.full(n, np.inf)
    cond[valid] = hi[valid] / lo[valid]
    valid &= cond <= max_condition
    J = np.zeros((n, 3, 3))
    if valid.any():
        J[valid] = Y[valid] @ np.linalg.inv(X[valid])
    r = d - np.einsum("pab,pb->pa", J[p], d0)
    vals = np.bincount(p, weights=np.einsum("pa,pa->p", r, r), minlength=n)
    vals[~valid] = np.nan
    return vals, valid, count


def _d2min_pairs(method, pos, i, j, d0, F, lat, n, min_neighbors, max_condition):
    """D²min from undirected reference pairs with the numba kernel or the vectorised numpy path."""
    if method == "numba":
        from ._d2min_kernels import d2min_frame

        return d2min_frame(pos, i, j, d0, F, lat, n, min_neighbors, max_condition)
    d = pair_separations(d0, pos[j] - pos[i], F, lat)
    p, q, dd0 = _directed(i, j, d0)
    return _d2min_numpy(p, q, dd0, np.concatenate([d, -d]), n, min_neighbors, max_condition)


def _d2min_loop(ref: Frame, pos_cur, lat_box, F, cutoff, min_neighbors, max_condition):
    """Plain per-particle reference: brute-force neighbours, least squares per particle."""
    n = ref.n_particles
    vals = np.full(n, np.nan)
    valid = np.zeros(n, dtype=bool)
    count = np.zeros(n, dtype=np.int64)
    for c in range(n):
        sep0 = ref.box.minimum_image(ref.positions - ref.positions[c])
        dist = np.sqrt(np.sum(sep0 * sep0, axis=1))
        nb = np.flatnonzero(dist <= cutoff)
        nb = nb[nb != c]
        count[c] = len(nb)
        if len(nb) < min_neighbors:
            continue
        D0 = sep0[nb]
        D = np.empty_like(D0)
        for k, q in enumerate(nb):
            D[k] = pair_separations(D0[k : k + 1], (pos_cur[q] - pos_cur[c])[None, :], F, lat_box)[0]
        if np.linalg.matrix_rank(D0) < 3 or np.linalg.cond(D0.T @ D0) > max_condition:
            continue
        JT, *_ = np.linalg.lstsq(D0, D, rcond=None)
        res = D - D0 @ JT
        vals[c] = float(np.sum(res * res))
        valid[c] = True
    return vals, valid, count


def _check_common(cutoff, min_neighbors, max_condition, method, func):
    cutoff = check_float(cutoff, "cutoff", func, low=0.0, low_inclusive=False)
    min_neighbors = check_int(min_neighbors, "min_neighbors", func, low=3)
    max_condition = check_float(max_condition, "max_condition", func, low=1.0)
    check_choice(method, "method", func, _METHODS)
    return cutoff, min_neighbors, max_condition


def d2min(
    reference,
    current,
    *,
    cutoff: float,
    strain_change: float | None = None,
    lattice: str = "box",
    method: str = "numba",
    min_neighbors: int = 3,
    max_condition: float = 1e8,
) -> D2minResult:
    r"""Falk-Langer non-affine squared displacement D²min of every particle between two frames.

    For particle i with reference neighbours j (centre distance <= ``cutoff`` in the
    reference frame), with separations ``d_j(0)`` (reference, minimum image) and
    ``d_j(t)`` (current, Lees-Edwards-unwrapped by :func:`pair_separations`),

    .. math:: D^2_{\min,i} = \min_J \sum_j \left| \mathbf d_j(t) - J\, \mathbf d_j(0) \right|^2,
              \qquad J = Y X^{-1},\ X = \sum_j \mathbf d_j(0) \mathbf d_j(0)^T,\ Y = \sum_j \mathbf d_j(t) \mathbf d_j(0)^T

    The sum is **not** divided by the number of neighbours (as OVITO's "Nonaffine
    squared displacement"), so D²min grows with the cutoff.

    Parameters
    ----------
    reference, current : Frame
        Particles are matched by :attr:`Frame.ids` (the current frame may hold them in
        any order, and more particles).
    cutoff : float
        Neighbour cutoff on the centre distance, length units (e.g. 2.5 a_S).
    strain_change : float, optional
        Accumulated strain of ``current`` minus ``reference``; default
        ``current.strain - reference.strain`` when either is non-zero, otherwise
        the plain tilt difference (no flips). Needed to undo tilt flips.
    lattice : {"box", "strain"}
        See :func:`affine_map`.
    method : {"numba", "numpy", "loop"}
        ``"numba"`` (default): a compiled two-pass kernel over the cell-list
        neighbour pairs; ``"numpy"``: the same normal equations vectorised with numpy;
        ``"loop"``: a plain per-particle loop with brute-force neighbours and
        ``numpy.linalg.lstsq`` (the reference; O(N²)).
    min_neighbors : int, default 3
    max_condition : float, default 1e8
        Particles whose X has a condition number above this are flagged invalid
        (coplanar shells make X singular).

    Returns
    -------
    D2minResult
        ``.values`` (N,) float64 (NaN where invalid), ``.valid`` (N,) bool.

    Notes
    -----
    Cost O(N z) for "numba" and "numpy" (z neighbours per particle); the numba
    kernel is ~5-10x faster than the numpy path at 16k particles (docs/yielding.md).

    References
    ----------
    M. L. Falk and J. S. Langer, Phys. Rev. E 57, 7192 (1998).

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> rng = np.random.default_rng(0)
    >>> ref = gelnet.Frame(rng.random((200, 3)) * 8 - 4, 0.5, gelnet.Box.cube(8))
    >>> F = np.array([[1, 0.3, 0], [0, 1, 0], [0, 0, 1]])
    >>> cur = ref.replace(positions=ref.positions @ F.T, box=ref.box.sheared(0.3))
    >>> res = d2min(ref, cur, cutoff=2.0)
    >>> bool(np.nanmax(res.values) < 1e-20)
    True
    """
    func = "d2min"
    cutoff, min_neighbors, max_condition = _check_common(cutoff, min_neighbors, max_condition, method, func)
    ref = as_frame(reference, func)
    cur = as_frame(current, func)
    require_particles(ref, func)
    strain_change = check_float(strain_change, "strain_change", func, allow_none=True)
    if strain_change is None and (ref.strain != 0 or cur.strain != 0):
        strain_change = cur.strain - ref.strain
    F, lat = affine_map(ref.box, cur.box, strain_change, lattice=lattice)
    pos, _ = aligned(cur, match_ids(ref.ids, cur, func))
    if method == "loop":
        vals, valid, count = _d2min_loop(ref, pos, lat, F, cutoff, min_neighbors, max_condition)
    else:
        i, j, d0 = neighbor_pairs(ref, cutoff, func)
        vals, valid, count = _d2min_pairs(method, pos, i, j, d0, F, lat, ref.n_particles, min_neighbors, max_condition)
    return D2minResult(vals, valid, count, np.array(ref.ids), cutoff)


# ---------------------------------------------------------------------- trajectories


@dataclass(frozen=True, eq=False)
class D2minSeries:
    """D²min of the selected frames against one reference frame, aggregated per particle class.

    Attributes
    ----------
    frames : (F,) int64
        Frame indices.
    strain : (F,) float64
        Accumulated strain of each frame minus that of the reference.
    table : pandas.DataFrame
        Tidy: frame, strain, class, n_particles, n_valid, mean, median (over the
        valid particles of the class; NaN when none is valid).
    values : (F, N) float64 or None
        Per-particle D²min (NaN where invalid) when ``keep_values=True``.
    valid : (F, N) bool or None
    ids : (N,) int64
    """

    frames: np.ndarray
    strain: np.ndarray
    table: object
    values: np.ndarray | None
    valid: np.ndarray | None
    ids: np.ndarray

    def to_dataframe(self):
        """The tidy per-class table (frame, strain, class, n_particles, n_valid, mean, median)."""
        return self.table.copy()


def _d2min_worker(frame: Frame, ctx: dict, k: int):
    pos, _ = aligned(frame, match_ids(ctx["ids"], frame, "d2min_series"))
    F, lat = affine_map(ctx["box"], frame.box, ctx["strain"][k], lattice=ctx["lattice"])
    vals, valid, _ = _d2min_pairs(ctx["method"], pos, ctx["i"], ctx["j"], ctx["d0"], F, lat, len(ctx["ids"]),
                                  ctx["min_neighbors"], ctx["max_condition"])
    rows = []
    for name, m in ctx["classes"].items():
        mv = m & valid
        v = vals[mv]
        rows.append((name, int(m.sum()), int(mv.sum()), float(v.mean()) if len(v) else np.nan, float(np.median(v)) if len(v) else np.nan))
    return rows, (vals if ctx["keep"] else None), (valid if ctx["keep"] else None)


class D2minSeriesAnalysis(ReferenceAnalysis):
    """:func:`d2min_series` as a :class:`gelnet.analysis.FrameAnalysis` (``results``: a :class:`D2minSeries`).

    The parameters of ``__init__`` are those of :func:`d2min_series` without the frame selection and
    backend (which go to :meth:`~gelnet.analysis.FrameAnalysis.run`).
    """

    func = "d2min_series"

    def __init__(self, trajectory, *, cutoff: float, min_neighbors: int = 3, max_condition: float = 1e8,
                 method: str = "numba", keep_values: bool = False, **params):
        func = self.func
        self.cutoff, self.min_neighbors, self.max_condition = _check_common(cutoff, min_neighbors, max_condition,
                                                                            method, func)
        if method == "loop":
            raise InvalidInputError(f"The 'method' parameter of {func} must be 'numba' or 'numpy'. Got 'loop' instead.")
        super().__init__(trajectory, **params)
        self.method = method
        self.keep_values = bool(keep_values)

    def _prepare(self, source, frames):
        func = self.func
        dgam = self._strain_change(source, frames)
        ref = source[self.reference]
        if self.classes is not None:
            network = self._reference_network(ref)
            part = particle_classes(resolve_classes(self.classes, network, func), network)
        else:
            part = {"all": np.ones(ref.n_particles, dtype=bool)}
        self.particle_classes = part
        self.ids = np.array(ref.ids)
        i, j, d0 = neighbor_pairs(ref, self.cutoff, func)
        return dict(
            ids=np.array(ref.ids), box=ref.box, strain=dgam, lattice=self.lattice, i=i, j=j, d0=d0,
            method=self.method, min_neighbors=self.min_neighbors, max_condition=self.max_condition, classes=part,
            keep=self.keep_values,
        )

    @staticmethod
    def _single_frame(frame: Frame, context: dict, index: int):
        return _d2min_worker(frame, context, index)

    def _conclude(self, out):
        import pandas as pd

        idx = self.frames
        strain_arr = self._strain_array()
        recs = []
        for k, g, (rows, _, _) in zip(idx, strain_arr, out):
            for name, npart, nvalid, mean, med in rows:
                recs.append((int(k), g, name, npart, nvalid, mean, med))
        table = pd.DataFrame(recs, columns=["frame", "strain", "class", "n_particles", "n_valid", "mean", "median"])
        table["class"] = pd.Categorical(table["class"], categories=list(self.particle_classes))
        values = np.stack([o[1] for o in out]) if self.keep_values else None
        valid = np.stack([o[2] for o in out]) if self.keep_values else None
        return D2minSeries(np.asarray(idx), strain_arr, table, values, valid, self.ids)


def d2min_series(
    trajectory,
    *,
    cutoff: float,
    reference: int = 0,
    classes=None,
    network=None,
    delta: float = 0.05,
    start=None,
    stop=None,
    step=None,
    frames=None,
    strain="auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    lattice: str = "box",
    min_neighbors: int = 3,
    max_condition: float = 1e8,
    method: str = "numba",
    keep_values: bool = False,
    backend: str | FramePool = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    open_options: dict | None = None,
) -> D2minSeries:
    r"""D²min of every selected frame against a reference frame, versus strain and per bond class (Fig. 4b).

    Each frame's D²min is :func:`d2min` against the reference (neighbours from the
    reference frame, found once). A particle belongs to a bond class when one of its
    reference bonds does; class means and medians are over the *valid* particles only
    (invalid ones never poison an aggregate).

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory or sequence of Frame
    cutoff : float
        Neighbour cutoff (centre distance), length units.
    reference : int
        Index of the reference (quiescent) frame.
    classes : bond table (DataFrame) or mapping name -> bool mask over the reference bonds, optional
        See :func:`resolve_classes`; "all" is always reported.
    network : ContactNetwork, optional
        The reference frame's contact network (built with ``delta`` if not given and
        ``classes`` is given).
    start, stop, step, frames :
        Frame selection (not both styles).
    strain, strain_key, shear_rate :
        Strain source (see :func:`displacements`).
    method : {"numba", "numpy"}
        Per-frame implementation (see :func:`d2min`).
    keep_values : bool
        Keep the (F, N) per-particle values.
    backend : {"serial", "processes", "dask"} or FramePool
        ``"processes"``: a fresh pool of ``n_jobs`` workers for this call; a
        :class:`FramePool`: its warm workers (reuse one across analyses). See
        :func:`gelnet.analysis.FrameAnalysis.run`.
    n_jobs, progress :
        Worker processes for "processes"; a tqdm progress bar.
    open_options : mapping, optional
        Reader options when ``trajectory`` is a path.

    Returns
    -------
    D2minSeries

    Notes
    -----
    Cost O(F N z); frames are independent, so the process backend scales with cores.
    """
    return D2minSeriesAnalysis(
        trajectory, cutoff=cutoff, reference=reference, classes=classes, network=network, delta=delta,
        strain=strain, strain_key=strain_key, shear_rate=shear_rate, lattice=lattice, min_neighbors=min_neighbors,
        max_condition=max_condition, method=method, keep_values=keep_values, open_options=open_options,
    ).run(start=start, stop=stop, step=step, frames=frames, backend=backend, n_jobs=n_jobs, progress=progress).results
