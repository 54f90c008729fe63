r"""Shear kinematics: accumulated strain, the affine map between frames, Lees-Edwards-correct separations.

Conventions (HOOMD-blue's box): the box vectors are the columns of
``M = [[Lx, xy Ly, xz Lz], [0, Ly, yz Lz], [0, 0, Lz]]``. Simple shear in the xy
plane with strain gamma tilts the box, ``xy = xy_0 + gamma``; HOOMD-style shear
"flips" the tilt when it passes 1/2 by the lattice-equivalent jump
``xy -> xy - Lx/Ly`` (``a2 -> a2 - a1``: the same periodic lattice, a less skewed
cell), so the accumulated strain is carried apart from the tilt.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..analysis.base import FrameSource, aligned, as_source, match_ids, select_frames
from .._validation import check_array, check_choice, check_float, check_int
from ..box import Box
from ..errors import GelnetWarning, InvalidInputError

__all__ = [
    "unwrap_tilt",
    "accumulated_strain",
    "affine_map",
    "pair_separations",
    "displacements",
    "STRAIN_SOURCES",
]

STRAIN_SOURCES = ("auto", "log", "tilt", "rate")
_LOG_STRAIN_KEYS = ("gelnet/strain", "strain", "shear_strain", "gamma")
_LATTICES = ("box", "strain")


def unwrap_tilt(xy, *, ratio=1.0) -> np.ndarray:
    r"""Accumulated strain from a series of tilt factors with HOOMD's flips undone.

    Between consecutive entries the tilt changes by the true strain increment plus
    an integer number of flips, each of size ``Lx / Ly`` (one for cubic boxes):

    .. math:: \gamma_k = xy_0 + \sum_{m=1}^{k} \left[\Delta xy_m - \mathrm{round}(\Delta xy_m / \rho_m)\,\rho_m\right],
              \qquad \rho_m = (L_x / L_y)_m

    Parameters
    ----------
    xy : (n,) array_like
        Tilt factor per frame, in time order.
    ratio : float or (n,) array_like
        ``Lx / Ly`` per frame (the flip size).

    Returns
    -------
    (n,) float64
        The unwrapped tilt, i.e. the accumulated strain (starting at ``xy_0``).

    Notes
    -----
    Exact as long as the strain between consecutive entries is below half a flip
    (``|d gamma| < Lx / (2 Ly)``); choose the frame stride accordingly.

    Examples
    --------
    >>> unwrap_tilt([0.0, 0.3, -0.4, -0.1, 0.2, -0.5])
    array([0. , 0.3, 0.6, 0.9, 1.2, 1.5])
    """
    xy = check_array(xy, "xy", "unwrap_tilt", shape=(None,))
    rho = np.broadcast_to(check_array(ratio, "ratio", "unwrap_tilt"), xy.shape)
    if len(xy) == 0:
        return xy.copy()
    d = np.diff(xy)
    r = rho[1:]
    d = d - np.rint(d / r) * r
    return np.concatenate([[xy[0]], xy[0] + np.cumsum(d)])


def _frame_log_strain(source: FrameSource, idx: np.ndarray, key: str | None, func: str):
    log = source.read_log()
    if log is not None:
        if key is not None:
            if key not in log.columns:
                raise InvalidInputError(
                    f"The 'strain_key' parameter of {func} names the log quantity {key!r}, which the trajectory does "
                    f"not log. Logged scalars: {sorted(c for c in log.columns if c not in ('frame',))}."
                )
            return log[key].to_numpy(dtype=np.float64)[idx]
        for k in _LOG_STRAIN_KEYS:
            if k in log.columns:
                return log[k].to_numpy(dtype=np.float64)[idx]
    elif key is not None:
        raise InvalidInputError(
            f"The 'strain_key' parameter of {func} needs a trajectory with a log (a GSD file); a sequence of Frames "
            "carries its strain in Frame.strain: leave strain_key=None."
        )
    return None


def accumulated_strain(
    trajectory,
    *,
    source: str = "auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    start=None,
    stop=None,
    step=None,
    frames=None,
) -> np.ndarray:
    r"""Accumulated shear strain of the selected frames.

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory or sequence of Frame
    source : {"auto", "log", "tilt", "rate"}
        ``"log"``: a logged quantity (``strain_key``, a GSD ``log/<key>`` without the
        prefix; default the first of ``gelnet/strain``, ``strain``, ``shear_strain``,
        ``gamma``), or :attr:`Frame.strain` (which readers fill from that log) for
        sources without a log. ``"tilt"``: the box tilt ``xy`` with its flips undone
        (:func:`unwrap_tilt`, over the selected frames in order). ``"rate"``:
        ``shear_rate * (t - t_0)`` with ``t`` the frame time and ``t_0`` the time of
        the first selected frame. ``"auto"``: the log when it holds a strain key (or
        when any Frame.strain is non-zero), otherwise the tilt.
    strain_key : str, optional
    shear_rate : float, optional
        Required for ``source="rate"``.
    start, stop, step, frames :
        Frame selection (``frames`` or ``start/stop/step``, not both).

    Returns
    -------
    (n_selected,) float64

    Examples
    --------
    >>> import gelnet
    >>> box = gelnet.Box.cube(10)
    >>> fr = [gelnet.Frame([[0, 0, 0]], 0.5, box.sheared(xy)) for xy in (0.0, 0.4, -0.3)]
    >>> accumulated_strain(fr, source="tilt")
    array([0. , 0.4, 0.7])
    """
    func = "accumulated_strain"
    check_choice(source, "source", func, STRAIN_SOURCES)
    src = as_source(trajectory, func)
    idx = select_frames(len(src), func, start=start, stop=stop, step=step, frames=frames)
    return _strain_of(src, idx, source, strain_key, shear_rate, func)


def _strain_of(src: FrameSource, idx, source, strain_key, shear_rate, func):
    if source == "rate":
        rate = check_float(shear_rate, "shear_rate", func)
        log = src.read_log()
        if log is not None and "time" in log.columns and np.any(log["time"].to_numpy(dtype=float) != 0):
            t = log["time"].to_numpy(dtype=np.float64)[idx]
        else:
            t = np.array([src[k].time for k in idx], dtype=np.float64)
        return rate * (t - t[0])
    if shear_rate is not None:
        raise InvalidInputError(f"The 'shear_rate' parameter of {func} is used only with strain source 'rate'. Got source={source!r}.")
    if source in ("log", "auto"):
        values = _frame_log_strain(src, idx, strain_key, func)
        if values is not None:
            return values
        if source == "log" or src.kind == "frames":
            values = np.array([src[k].strain for k in idx], dtype=np.float64)
            if source == "log" or np.any(values != 0):
                return values
    boxes = [src[k].box for k in idx]
    xy = np.array([b.xy for b in boxes])
    ratio = np.array([b.Lx / b.Ly for b in boxes])
    return unwrap_tilt(xy, ratio=ratio)


def affine_map(reference_box: Box, current_box: Box, strain_change: float | None = None, *, lattice: str = "box"):
    r"""The affine map F between two boxes, and the box whose lattice the current frame lives in.

    ``F = M_cur^u M_ref^{-1}`` where ``M_cur^u`` is the current box matrix with its
    tilt *unwrapped*: ``xy_u = xy_ref + strain_change`` snapped onto the current
    tilt modulo flips, ``xy_u = xy_cur + round((xy_ref + dgamma - xy_cur) / rho) rho``
    (``rho = Lx/Ly``). Without ``strain_change`` no flip is assumed (``xy_u = xy_cur``).
    F also carries any change of Lx, Ly, Lz, xz, yz between the boxes.

    Parameters
    ----------
    reference_box, current_box : Box
    strain_change : float, optional
        Accumulated strain of the current frame minus that of the reference frame.
    lattice : {"box", "strain"}
        ``"box"`` (HOOMD, LAMMPS: the box tilt carries the shear): the current
        periodic lattice is the current box. ``"strain"`` (codes that store an
        orthorhombic box and shift images by the Lees-Edwards offset): the lattice is
        the reference box sheared by ``strain_change`` (wrapped to ``|xy| <= rho/2``).

    Returns
    -------
    F : (3, 3) float64
    lattice_box : Box
        The box to take minimum images in at the current frame.
    """
    func = "affine_map"
    check_choice(lattice, "lattice", func, _LATTICES)
    cur = current_box
    if lattice == "strain":
        if strain_change is None:
            raise InvalidInputError(f"The 'strain' lattice of {func} needs the strain change between the frames.")
        rho = cur.Lx / cur.Ly
        xy_u = reference_box.xy + float(strain_change)
        wrapped = xy_u - np.rint(xy_u / rho) * rho
        cur = cur.sheared(wrapped)
    elif strain_change is None:
        xy_u = cur.xy
    else:
        rho = cur.Lx / cur.Ly
        xy_u = cur.xy + np.rint((reference_box.xy + float(strain_change) - cur.xy) / rho) * rho
        miss = abs(reference_box.xy + float(strain_change) - xy_u)
        if cur.periodic[0] and cur.periodic[1] and miss > 2e-3:
            warnings.warn(
                f"{func}: the strain change {float(strain_change):g} does not match the box tilt (xy {reference_box.xy:g}"
                f" -> {cur.xy:g}, off by {miss:.3g} after flips): the strain source (strain=, shear_rate=) and the box "
                f"disagree, so bonds and D2min are measured against the wrong affine map. Check the strain source, or "
                f"pass lattice='strain' for boxes that stay orthorhombic (Lees-Edwards offsets).",
                GelnetWarning, stacklevel=3,
            )
    mu = np.array(cur.matrix)
    mu[0, 1] = xy_u * cur.Ly
    return mu @ reference_box.inverse, cur


def pair_separations(d0: np.ndarray, raw: np.ndarray, F: np.ndarray, lattice_box: Box) -> np.ndarray:
    r"""Lees-Edwards-correct current separations of pairs whose reference separations are ``d0``.

    .. math:: \mathbf d(t) = F \mathbf d_0 + \mathrm{mi}_t\!\left(\mathbf r_j(t) - \mathbf r_i(t) - F \mathbf d_0\right)

    with ``mi_t`` the minimum image in the current lattice. The affine part
    ``F d0`` follows the image the pair had in the reference frame through the shear
    (a pair across the y faces moves apart by ``d gamma Ly`` in x, as Lees-Edwards
    boundaries require), so only the non-affine relative motion is minimum-imaged:
    exact while that is below half the smallest box width, at any strain and across
    any number of tilt flips.

    Parameters
    ----------
    d0 : (M, 3) reference separations (minimum image in the reference box)
    raw : (M, 3) ``r_j(t) - r_i(t)`` from the current (wrapped) positions
    F : (3, 3) affine map from :func:`affine_map`
    lattice_box : Box

    Returns
    -------
    (M, 3) float64
    """
    pred = d0 @ F.T
    return pred + lattice_box.minimum_image(raw - pred)


def displacements(
    trajectory,
    *,
    reference: int = 0,
    target: int = -1,
    strain="auto",
    strain_key: str | None = None,
    shear_rate: float | None = None,
    use_images: str | bool = "auto",
    lattice: str = "box",
) -> np.ndarray:
    r"""Lees-Edwards-correct displacement of every reference particle from frame ``reference`` to ``target``.

    The continuous (unwrapped) positions ``R`` are tracked through **every** frame
    between the two, starting from the reference positions:

    .. math:: \mathbf R_{k+1} = F_k \mathbf R_k + \mathrm{mi}_{k+1}\!\left(\mathbf r_{k+1} - F_k \mathbf R_k\right),
              \qquad F_k = M^u_{k+1} (M^u_k)^{-1}

    (the affine part moves ``R`` with the box, including the image cells, as
    Lees-Edwards boundaries do; only the per-step non-affine motion is minimum-imaged).
    When both frames of a step store images and the tilt did not flip in between,
    the step is taken exactly from the image-unwrapped positions ``U = r + M n``
    instead, ``R_{k+1} = U_{k+1} + F_k (R_k - U_k)`` (``R - U`` is a lattice vector,
    carried by the flow), which stays right even when a particle moves more than half
    a box between stored frames.

    The displacement is that of the image the particle has at its *wrapped*
    reference position: in a sheared periodic system different images of a particle
    move apart with the flow (by ``d gamma Ly`` in x per image cell in y).

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory or sequence of Frame
    reference, target : int
        Frame indices (negative counts from the end); ``target`` may precede ``reference``.
    strain : {"auto", "log", "tilt", "rate"} or (n_frames,) array
        Where the accumulated strain comes from (see :func:`accumulated_strain`), or
        the strain of every frame of the trajectory.
    strain_key, shear_rate : optional
        As for :func:`accumulated_strain`.
    use_images : {"auto", True, False}
        ``"auto"`` uses images when the frames have them.
    lattice : {"box", "strain"}
        See :func:`affine_map`.

    Returns
    -------
    (N, 3) float64
        ``R_target - r_reference`` in the reference frame's particle order.

    Notes
    -----
    Cost O(N |target - reference|): every frame in between is read.
    """
    func = "displacements"
    src = as_source(trajectory, func)
    n = len(src)
    ref = check_int(reference, "reference", func, low=-n, high=n - 1) % n
    tgt = check_int(target, "target", func, low=-n, high=n - 1) % n
    sgn = 1 if tgt >= ref else -1
    path = np.arange(ref, tgt + sgn, sgn)
    gam = resolve_strain(src, path, strain, strain_key, shear_rate, func)
    if use_images not in ("auto", True, False):
        raise InvalidInputError(f"The 'use_images' parameter of {func} must be 'auto', True or False. Got {use_images!r} instead.")
    f0 = src[ref]
    ids = f0.ids
    R = np.array(f0.positions)
    prev, prev_img = R, f0.images
    prev_box = f0.box
    for s in range(1, len(path)):
        fr = src[path[s]]
        pos, img = aligned(fr, match_ids(ids, fr, func))
        dg = gam[s] - gam[s - 1]
        F, lat = affine_map(prev_box, fr.box, dg, lattice=lattice)
        rho = fr.box.Lx / fr.box.Ly
        flip_free = lattice == "box" and np.rint((prev_box.xy + dg - fr.box.xy) / rho) == 0
        if use_images is not False and img is not None and prev_img is not None and flip_free:
            u_prev = prev_box.unwrap(prev, prev_img)
            R = fr.box.unwrap(pos, img) + (R - u_prev) @ F.T
        else:
            if use_images is True and (img is None or prev_img is None):
                raise InvalidInputError(f"The frames given to {func} store no images; use use_images='auto' or False.")
            pred = R @ F.T
            R = pred + lat.minimum_image(pos - pred)
        prev, prev_img, prev_box = pos, img, fr.box
    return R - f0.positions


def resolve_strain(src: FrameSource, idx: np.ndarray, strain, strain_key, shear_rate, func: str) -> np.ndarray:
    """Strain of frames ``idx`` of ``src`` from a source name or a per-frame array over the whole trajectory.

    For the "tilt" source the frames are unwrapped in increasing index order over the
    sorted union of ``idx``, so the result does not depend on the order of ``idx``.
    """
    if isinstance(strain, str):
        check_choice(strain, "strain", func, STRAIN_SOURCES)
        order = np.unique(idx)
        values = _strain_of(src, order, strain, strain_key, shear_rate, func)
        return values[np.searchsorted(order, idx)]
    arr = check_array(strain, "strain", func, shape=(len(src),))
    return arr[idx]
