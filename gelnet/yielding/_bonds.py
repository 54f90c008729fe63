r"""Reference bonds through a shear run: survival per class, fabric tensor and bond strain versus strain."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..analysis.base import FramePool, aligned, match_ids
from .._validation import check_array, check_choice, check_float
from ..errors import EmptyNetworkError, GelnetWarning, InvalidInputError
from ..frame import Frame
from ._classes import resolve_classes
from ._kinematics import affine_map, pair_separations
from ._reference import ReferenceAnalysis, check_bonded

__all__ = [
    "fabric_tensor",
    "fabric_deviator",
    "shear_plane_angle",
    "BondBreaks",
    "BondBreaksAnalysis",
    "BondOrientationAnalysis",
    "BondStrainAnalysis",
    "bond_breaks",
    "bond_survival",
    "bond_orientation",
    "bond_strain",
]


# ---------------------------------------------------------------------- fabric tensor


def fabric_tensor(network, *, mask=None) -> np.ndarray:
    r"""Fabric tensor :math:`\phi_{ab} = \langle n_a n_b \rangle` over bonds (unit vectors n = r_ij / |r_ij|).

    Parameters
    ----------
    network : ContactNetwork or (M, 3) array_like
        A network (its minimum-image bond vectors) or bond vectors directly.
    mask : (M,) bool, optional
        Bonds to average over (e.g. one class).

    Returns
    -------
    (3, 3) float64
        Symmetric, trace 1. Isotropic bonds give I/3; bonds all along x give diag(1, 0, 0).

    Raises
    ------
    EmptyNetworkError
        When no bond is selected.

    Examples
    --------
    >>> fabric_tensor([[1.0, 0, 0], [-2.0, 0, 0]])
    array([[1., 0., 0.],
           [0., 0., 0.],
           [0., 0., 0.]])
    """
    func = "fabric_tensor"
    vec = network.vectors if hasattr(network, "vectors") else network
    vec = check_array(vec, "network", func, shape=(None, 3))
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (len(vec),):
            raise InvalidInputError(f"The 'mask' parameter of {func} must have shape ({len(vec)},). Got shape {m.shape} instead.")
        vec = vec[m]
    if len(vec) == 0:
        raise EmptyNetworkError(f"{func} needs at least one bond; the selection is empty.")
    return _fabric(vec)


def _fabric(vec: np.ndarray) -> np.ndarray:
    r = np.sqrt(np.einsum("ma,ma->m", vec, vec))
    if np.any(r == 0):
        raise InvalidInputError("fabric_tensor got a bond vector of zero length (coincident particles).")
    n = vec / r[:, None]
    return n.T @ n / len(n)


def fabric_deviator(phi) -> np.ndarray:
    r"""Deviatoric fabric :math:`a = \tfrac{15}{2}(\phi - I/3)`.

    With this prefactor the bond-orientation density is, to second order,
    :math:`P(\mathbf n) = \frac{1}{4\pi}(1 + a_{ab} n_a n_b)` (Rothenburg & Bathurst
    1989), since :math:`\langle n_a n_b\rangle = \delta_{ab}/3 + \tfrac{2}{15} a_{ab}` for
    traceless a. (In 2D the prefactor is 4 and the identity I/2.)
    """
    phi = check_array(phi, "phi", "fabric_deviator", shape=(3, 3))
    return 7.5 * (phi - np.eye(3) / 3.0)


def shear_plane_angle(phi) -> float:
    r"""Principal bond direction in the shear (xy) plane, degrees from x: :math:`\tfrac12 \operatorname{atan2}(2\phi_{xy}, \phi_{xx} - \phi_{yy})`.

    45° for bonds stretched along the extensional axis of simple shear (x = flow, y = gradient).
    """
    phi = check_array(phi, "phi", "shear_plane_angle", shape=(3, 3))
    return float(np.degrees(0.5 * np.arctan2(2.0 * phi[0, 1], phi[0, 0] - phi[1, 1])))


# ---------------------------------------------------------------------- shared bond tracking


class _BondAnalysis(ReferenceAnalysis):
    """The reference network's bonds followed through the selected frames (the context every bond analysis shares).

    Subclasses add to the context in ``_bond_context`` what their per-frame step needs (``want``: the
    quantities :func:`_bond_worker` computes per frame) and turn the per-frame results into their table.
    """

    def _prepare(self, source, frames):
        func = self.func
        ref = source[self.reference]
        network = self._reference_network(ref)
        check_bonded(network, func)
        cls = resolve_classes(self.classes, network, func)
        dgam = self._strain_change(source, frames)
        bi, bj = np.asarray(network.i), np.asarray(network.j)
        d0 = ref.box.minimum_image(ref.positions[bj] - ref.positions[bi])
        ctx = dict(
            ids=np.array(ref.ids), box=ref.box, strain=dgam, bi=bi, bj=bj, d0=d0,
            rsum=ref.radii[bi] + ref.radii[bj], r0=np.sqrt(np.einsum("ma,ma->m", d0, d0)), classes=cls,
        )
        self.bond_classes = cls
        ctx.update(func=func, lattice=self.lattice, **self._bond_context(network))
        return ctx

    def _bond_context(self, network) -> dict:
        raise NotImplementedError

    @staticmethod
    def _single_frame(frame: Frame, context: dict, index: int):
        return _bond_worker(frame, context, index)

    def _class_table(self, recs, columns):
        import pandas as pd

        df = pd.DataFrame(recs, columns=columns)
        df["class"] = pd.Categorical(df["class"], categories=list(self.bond_classes))
        return df


def _bond_worker(frame: Frame, ctx: dict, k: int):
    pos, _ = aligned(frame, match_ids(ctx["ids"], frame, ctx["func"]))
    F, lat = affine_map(ctx["box"], frame.box, ctx["strain"][k], lattice=ctx["lattice"])
    bi, bj = ctx["bi"], ctx["bj"]
    d = pair_separations(ctx["d0"], pos[bj] - pos[bi], F, lat)
    r = np.sqrt(np.einsum("ma,ma->m", d, d))
    h = r - ctx["rsum"]
    out = {}
    want = ctx["want"]
    if "breaks" in want:
        out["above"] = np.packbits(h > ctx["break_at"])
        if ctx["reform_at"] is not None:
            out["below"] = np.packbits(h <= ctx["reform_at"])
    if "fabric" in want:
        sel = h <= ctx["threshold"] if ctx["intact_only"] else None
        rows = []
        for name, m in ctx["classes"].items():
            mm = m if sel is None else m & sel
            nb = int(mm.sum())
            rows.append((name, nb, _fabric(d[mm]) if nb else np.full((3, 3), np.nan)))
        out["fabric"] = rows
    if "strain" in want:
        eps = (r - ctx["r0"]) / ctx["r0"]
        rows = []
        for name, m in ctx["classes"].items():
            e = eps[m]
            rows.append((name, int(m.sum()), float(e.mean()) if len(e) else np.nan, float(np.median(e)) if len(e) else np.nan))
        out["strain"] = rows
    return out


def _threshold(threshold, network, delta, func):
    if threshold is None:
        threshold = network.delta if np.isfinite(network.delta) else delta
    thr = check_float(threshold, "threshold", func, low=0.0)
    h = getattr(network, "h", None)
    if h is not None and len(h):
        over = int(np.count_nonzero(np.asarray(h) > thr))
        if over:
            warnings.warn(
                f"{func}: {over} of the {len(h)} reference bonds already have a gap above the break threshold "
                f"{thr:g} in the reference frame (the network was built with delta = {network.delta:g}), so they count "
                f"as broken at zero strain. Use a threshold >= delta, or build the network with delta <= threshold.",
                GelnetWarning, stacklevel=4,
            )
    return thr


# ---------------------------------------------------------------------- bond survival


@dataclass(frozen=True, eq=False)
class BondBreaks:
    """When each reference bond broke (and re-formed) over the selected frames.

    Attributes
    ----------
    i, j : (n_bonds,) int64
        Bond ends (particle indices of the reference frame).
    break_frame : (n_bonds,) int64
        Frame index of the first break, -1 if the bond never broke.
    break_strain : (n_bonds,) float64
        Strain (relative to the reference) at the first break, NaN if never.
    broken : (F, n_bonds) bool
        Bonds broken at least once by each selected frame (cumulative).
    state_broken : (F, n_bonds) bool
        Bonds in the broken state at each frame (equals ``broken`` without re-formation tracking).
    n_reformations : (n_bonds,) int64
        Times each bond re-formed (0 without tracking).
    frames : (F,) int64
    strain : (F,) float64
    classes : dict name -> (n_bonds,) bool
    threshold, hysteresis : float
    """

    i: np.ndarray
    j: np.ndarray
    break_frame: np.ndarray
    break_strain: np.ndarray
    broken: np.ndarray
    state_broken: np.ndarray
    n_reformations: np.ndarray
    frames: np.ndarray
    strain: np.ndarray
    classes: dict
    threshold: float
    hysteresis: float

    def to_dataframe(self):
        """One row per reference bond: i, j, break_frame, break_strain, n_reformations, and a bool column per class."""
        import pandas as pd

        df = pd.DataFrame(
            {"i": self.i, "j": self.j, "break_frame": self.break_frame, "break_strain": self.break_strain,
             "n_reformations": self.n_reformations}
        )
        for name, m in self.classes.items():
            if name != "all":
                df[f"class_{name}"] = m
        return df

    def survival(self, *, track_reformation: bool = False):
        """The tidy survival table (see :func:`bond_survival`)."""
        import pandas as pd

        # per class, counts over all frames at once (columns of the (F, n_bonds) histories)
        counts = {name: np.count_nonzero(self.broken[:, m], axis=1) for name, m in self.classes.items()}
        if track_reformation:
            now = {name: np.count_nonzero(self.state_broken[:, m], axis=1) for name, m in self.classes.items()}
        sizes = {name: int(np.count_nonzero(m)) for name, m in self.classes.items()}
        recs = []
        for f in range(len(self.frames)):
            for name in self.classes:
                nb = sizes[name]
                nbroken = int(counts[name][f])
                row = [int(self.frames[f]), float(self.strain[f]), name, nb, nbroken, nbroken / nb if nb else np.nan]
                if track_reformation:
                    nstate = int(now[name][f])
                    nref = nbroken - nstate
                    row += [nstate / nb if nb else np.nan, nref, nref / nb if nb else np.nan]
                recs.append(row)
        cols = ["frame", "strain", "class", "n_bonds", "n_broken", "fraction_broken"]
        if track_reformation:
            cols += ["fraction_broken_now", "n_reformed", "fraction_reformed"]
        df = pd.DataFrame(recs, columns=cols)
        df["class"] = pd.Categorical(df["class"], categories=list(self.classes))
        return df


class BondBreaksAnalysis(_BondAnalysis):
    """:func:`bond_breaks` as a :class:`gelnet.analysis.FrameAnalysis`: ``BondBreaksAnalysis(traj, ...).run(...)``.

    The parameters of ``__init__`` are those of :func:`bond_breaks` without the frame selection and
    backend (which go to :meth:`~gelnet.analysis.FrameAnalysis.run`); ``results`` is a :class:`BondBreaks`.
    """

    func = "bond_breaks"
    increasing = True

    def __init__(self, trajectory, *, threshold: float | None = None, hysteresis: float | None = None,
                 track_reformation: bool = False, **params):
        super().__init__(trajectory, **params)
        self.threshold = threshold
        self.hysteresis = hysteresis
        self.track_reformation = track_reformation

    def _bond_context(self, network):
        func = self.func
        self._thr = _threshold(self.threshold, network, self.delta, func)
        self._eta = 0.0 if self.hysteresis is None else check_float(self.hysteresis, "hysteresis", func, low=0.0)
        return dict(want={"breaks"}, break_at=self._thr + self._eta,
                    reform_at=self._thr if self.track_reformation else None)

    def _conclude(self, out):
        idx = self.frames
        network = self.network
        nb = network.n_bonds
        packed = np.stack([o["above"] for o in out])  # (F, ceil(nb / 8)) uint8: the cumulative OR runs on packed bits
        broken = np.unpackbits(np.bitwise_or.accumulate(packed, axis=0), axis=1, count=nb).view(bool)
        nref = np.zeros(nb, dtype=np.int64)
        if self.track_reformation:
            above = np.unpackbits(packed, axis=1, count=nb).view(bool)
            below = np.unpackbits(np.stack([o["below"] for o in out]), axis=1, count=nb).view(bool)
            state = np.zeros_like(above)
            cur = np.zeros(nb, dtype=bool)
            for f in range(len(idx)):
                reform = cur & below[f]
                nref += reform
                cur = (cur & ~below[f]) | above[f]
                state[f] = cur
        else:
            state = broken
        n_broken = np.count_nonzero(broken, axis=0)  # broken is monotone in time: it starts at frame F - n_broken
        first = np.where(n_broken > 0, len(idx) - n_broken, -1)
        strain_arr = self._strain_array()
        bframe = np.where(first >= 0, idx[np.maximum(first, 0)], -1)
        bstrain = np.where(first >= 0, strain_arr[np.maximum(first, 0)], np.nan)
        return BondBreaks(np.array(network.i), np.array(network.j), bframe, bstrain, broken, state, nref,
                          np.asarray(idx), strain_arr, self.bond_classes, self._thr, self._eta)


class BondOrientationAnalysis(_BondAnalysis):
    """:func:`bond_orientation` as a :class:`gelnet.analysis.FrameAnalysis` (``results``: the tidy fabric table)."""

    func = "bond_orientation"

    def __init__(self, trajectory, *, bonds: str = "all", threshold: float | None = None, **params):
        check_choice(bonds, "bonds", self.func, ("all", "intact"))
        super().__init__(trajectory, **params)
        self.bonds = bonds
        self.threshold = threshold

    def _bond_context(self, network):
        return dict(want={"fabric"}, intact_only=self.bonds == "intact",
                    threshold=_threshold(self.threshold, network, self.delta, self.func))

    def _conclude(self, out):
        dgam = self.strain_change
        recs = []
        for k, o in zip(self.frames, out):
            for name, nb, phi in o["fabric"]:
                ang = shear_plane_angle(phi) if nb else np.nan
                recs.append((int(k), dgam[int(k)], name, nb, phi[0, 0], phi[1, 1], phi[2, 2], phi[0, 1], phi[0, 2],
                             phi[1, 2], 7.5 * phi[0, 1], ang))
        return self._class_table(recs, ["frame", "strain", "class", "n_bonds", "phi_xx", "phi_yy", "phi_zz", "phi_xy",
                                        "phi_xz", "phi_yz", "a_xy", "angle"])


class BondStrainAnalysis(_BondAnalysis):
    """:func:`bond_strain` as a :class:`gelnet.analysis.FrameAnalysis` (``results``: the tidy bond-strain table)."""

    func = "bond_strain"

    def _bond_context(self, network):
        return dict(want={"strain"})

    def _conclude(self, out):
        dgam = self.strain_change
        recs = [(int(k), dgam[int(k)], name, nb, mean, med)
                for k, o in zip(self.frames, out) for name, nb, mean, med in o["strain"]]
        return self._class_table(recs, ["frame", "strain", "class", "n_bonds", "mean_bond_strain",
                                        "median_bond_strain"])


def bond_breaks(
    trajectory,
    *,
    reference: int = 0,
    threshold: float | None = None,
    classes=None,
    network=None,
    delta: float = 0.05,
    hysteresis: float | None = None,
    track_reformation: bool = False,
    start=None,
    stop=None,
    step=None,
    frames=None,
    strain="auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    lattice: str = "box",
    backend: str | FramePool = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    open_options: dict | None = None,
) -> BondBreaks:
    r"""Per-bond break (and re-formation) history of the reference network's bonds.

    A reference bond ij is **broken** at the first selected frame where its surface
    gap (Lees-Edwards-correct, particles matched by id)

    .. math:: h_{ij}(t) = |\mathbf d_{ij}(t)| - (a_i + a_j) > \Delta_b + \eta

    with :math:`\Delta_b` = ``threshold`` (default: the reference network's contact
    Δ) and :math:`\eta` = ``hysteresis`` (default 0). With ``track_reformation`` a
    broken bond **re-forms** when :math:`h \le \Delta_b` (a Schmitt trigger: the band
    :math:`(\Delta_b, \Delta_b + \eta]` keeps the current state, so thermal jitter at
    the threshold is not counted as breaking and re-forming), and may break again.
    The cumulative ``broken`` never un-breaks.

    Parameters are those of :func:`bond_survival`.

    Returns
    -------
    BondBreaks
    """
    return BondBreaksAnalysis(
        trajectory, reference=reference, threshold=threshold, classes=classes, network=network, delta=delta,
        hysteresis=hysteresis, track_reformation=track_reformation, strain=strain, strain_key=strain_key,
        shear_rate=shear_rate, lattice=lattice, open_options=open_options,
    ).run(start=start, stop=stop, step=step, frames=frames, backend=backend, n_jobs=n_jobs, progress=progress).results


def bond_survival(
    trajectory,
    *,
    reference: int = 0,
    threshold: float | None = None,
    classes=None,
    network=None,
    delta: float = 0.05,
    hysteresis: float | None = None,
    track_reformation: bool = False,
    start=None,
    stop=None,
    step=None,
    frames=None,
    strain="auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    lattice: str = "box",
    backend: str | FramePool = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    open_options: dict | None = None,
):
    r"""Cumulative fraction of the reference (quiescent) bonds broken, per class, versus strain (Fig. 4a).

    The bonds of the reference frame (its contact network, or ``network=``) are
    followed through the selected frames; a bond is broken at the first frame its gap
    exceeds the threshold (see :func:`bond_breaks` for the exact rule, the hysteresis
    and re-formation).

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory or sequence of Frame
    reference : int
        Index of the reference (quiescent) frame; default 0.
    threshold : float, optional
        Break threshold on the surface gap, length units; default the contact Δ of
        the reference network (``network.delta``, else ``delta``).
    classes : bond table (DataFrame) or mapping name -> bool mask, optional
        Bond classes over the reference network's bonds (see
        :func:`gelnet.yielding.resolve_classes`); "all" is always reported.
    network : ContactNetwork, optional
        The reference network (default ``contact_network(reference frame, delta=delta)``).
    delta : float
        Contact Δ for building the reference network.
    hysteresis : float, optional
        Extra gap η a bond must open beyond the threshold to count as broken.
    track_reformation : bool
        Also follow re-formation (adds ``fraction_broken_now``, ``n_reformed``,
        ``fraction_reformed``: bonds that broke and are bonded again at that frame).
    start, stop, step, frames :
        Frame selection (strictly increasing).
    strain : {"auto", "log", "tilt", "rate"} or (n_frames,) array
        Strain source; the reported strain is relative to the reference frame.
    strain_key, shear_rate, lattice :
        See :func:`gelnet.yielding.displacements`.
    backend : {"serial", "processes", "dask"} or FramePool
        ``"processes"``: a fresh pool of ``n_jobs`` workers for this call; a
        :class:`~gelnet.yielding.FramePool`: its warm workers (reuse one across
        analyses). See :func:`gelnet.analysis.FrameAnalysis.run`.
    n_jobs, progress, open_options :
        Worker processes for "processes"; a tqdm progress bar; reader options when
        ``trajectory`` is a path.

    Returns
    -------
    pandas.DataFrame
        Tidy, one row per (frame, class): frame, strain, class, n_bonds, n_broken,
        fraction_broken (cumulative).

    Notes
    -----
    Cost O(F M) for F frames and M reference bonds; frames are independent until the
    cheap cumulative pass, so the process backend scales with cores.

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> box = gelnet.Box.cube(20)
    >>> f0 = gelnet.Frame([[0, 0, 0], [2.0, 0, 0]], 1.0, box)
    >>> f1 = f0.replace(positions=[[0, 0, 0], [2.5, 0, 0]])
    >>> df = bond_survival([f0, f1])
    >>> df["fraction_broken"].tolist()
    [0.0, 1.0]
    """
    res = bond_breaks(
        trajectory, reference=reference, threshold=threshold, classes=classes, network=network, delta=delta,
        hysteresis=hysteresis, track_reformation=track_reformation, start=start, stop=stop, step=step, frames=frames,
        strain=strain, strain_key=strain_key, shear_rate=shear_rate, lattice=lattice, backend=backend, n_jobs=n_jobs,
        progress=progress, open_options=open_options,
    )
    return res.survival(track_reformation=track_reformation)


def bond_orientation(
    trajectory,
    *,
    reference: int = 0,
    classes=None,
    network=None,
    delta: float = 0.05,
    bonds: str = "all",
    threshold: float | None = None,
    start=None,
    stop=None,
    step=None,
    frames=None,
    strain="auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    lattice: str = "box",
    backend: str | FramePool = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    open_options: dict | None = None,
):
    r"""Fabric tensor of the reference bonds per class versus strain (Fig. S1a).

    At each frame the reference bonds' current (Lees-Edwards-correct) vectors give
    :math:`\phi = \langle \mathbf n \mathbf n \rangle` per class (:func:`fabric_tensor`).

    Parameters
    ----------
    bonds : {"all", "intact"}
        Average over every reference bond of the class (default), or only over those
        whose current gap is within ``threshold`` (default the network's Δ).
    Other parameters as for :func:`bond_survival`.

    Returns
    -------
    pandas.DataFrame
        Tidy, one row per (frame, class): frame, strain, class, n_bonds, phi_xx,
        phi_yy, phi_zz, phi_xy, phi_xz, phi_yz, a_xy = (15/2) phi_xy (the shear
        component of the deviatoric fabric), angle (principal bond direction in the
        shear plane, degrees from the flow direction x; :func:`shear_plane_angle`).
    """
    return BondOrientationAnalysis(
        trajectory, reference=reference, classes=classes, network=network, delta=delta, bonds=bonds,
        threshold=threshold, strain=strain, strain_key=strain_key, shear_rate=shear_rate, lattice=lattice,
        open_options=open_options,
    ).run(start=start, stop=stop, step=step, frames=frames, backend=backend, n_jobs=n_jobs, progress=progress).results


def bond_strain(
    trajectory,
    *,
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
    backend: str | FramePool = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    open_options: dict | None = None,
):
    r"""Strain per reference bond :math:`\varepsilon_{ij} = (r_{ij} - r^0_{ij}) / r^0_{ij}`, mean per class versus strain (Fig. S1b).

    ``r`` is the current Lees-Edwards-correct centre distance of the pair that
    formed the reference bond and ``r0`` its reference distance. Each frame's value
    is cumulative (relative to the reference frame), over every reference bond of the
    class whether or not it has broken since.

    Returns
    -------
    pandas.DataFrame
        Tidy, one row per (frame, class): frame, strain, class, n_bonds,
        mean_bond_strain, median_bond_strain.
    """
    return BondStrainAnalysis(
        trajectory, reference=reference, classes=classes, network=network, delta=delta, strain=strain,
        strain_key=strain_key, shear_rate=shear_rate, lattice=lattice, open_options=open_options,
    ).run(start=start, stop=stop, step=step, frames=frames, backend=backend, n_jobs=n_jobs, progress=progress).results
