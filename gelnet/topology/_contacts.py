"""Contact networks from particle coordinates."""

from __future__ import annotations

import warnings

import numpy as np

from .._validation import check_choice, check_float
from ..errors import BoxTooSmallError, InvalidInputError, OverlapWarning
from ..frame import require_particles
from ..io import as_frame
from ..lib.neighbours import cell_list_contacts
from . import _contact_kernels as K
from ._network import ContactNetwork, bond_kinds, particle_labels

__all__ = ["contact_network"]

_METHODS = ("auto", "cell", "kdtree", "brute")


def _check_resolution(positions, delta: float, a_min: float, func: str) -> None:
    """InvalidInputError when float64 cannot resolve gaps of ``delta`` at the frame's largest coordinate.

    A separation computed from coordinates of magnitude X carries an error of a few ulp(X); it must stay far
    below the threshold scale (delta, or the smallest radius for delta = 0), else bonds are silently wrong.
    """
    if not len(positions):
        return
    big = float(np.abs(positions).max())
    error = 16.0 * float(np.spacing(big))
    scale = delta if delta > 0 else a_min
    if error > 1e-3 * scale:
        raise InvalidInputError(
            f"The coordinates of the frame reach |x| = {big:.3g}, where float64 resolves distances only to about "
            f"{error:.2g}, too coarse for the contact threshold of {func} (delta = {delta:g}, smallest radius "
            f"{a_min:g}). Shift the positions near the origin (positions - positions.mean(axis=0)) or wrap them "
            f"into the box (box.wrap) first."
        )


def contact_network(frame, *, delta: float = 0.05, method: str = "auto", kinds: str = "auto") -> ContactNetwork:
    r"""The contact network of a frame: every pair with surface gap ``h_ij <= delta``.

    .. math:: h_{ij} = |\mathbf r_{ij}| - (a_i + a_j) \le \Delta

    with the minimum-image separation in periodic (orthorhombic, triclinic or
    sheared) boxes and the plain separation in open ones (confocal data). Bonds
    across periodic faces are kept.

    Parameters
    ----------
    frame : Frame or anything :func:`gelnet.io.as_frame` accepts
    delta : float, default 0.05
        Contact threshold Delta on the surface gap, in length units (the paper:
        3/kappa with kappa a_S = 60, i.e. 0.05 a_S).
    method : {"auto", "cell", "kdtree", "brute"}
        Candidate search. "cell" is gelnet's numba cell list (any box, parallel);
        "kdtree" is scipy's cKDTree (orthorhombic periodic or open boxes only);
        "brute" is the O(N^2) numpy reference. "auto" is "cell" (fastest measured,
        docs/performance.md). Every method computes distances in float64 and gives
        identical bonds.
    kinds : {"auto", "size", "type"}
        How bonds are labelled: by size class ("SS", "SL", "LL"; auto when there are
        exactly two radii) or by type-name pair.

    Returns
    -------
    ContactNetwork

    Raises
    ------
    BoxTooSmallError
        A periodic box narrower than twice the largest contact range 2 a_max + delta.
    EmptyNetworkError
        A frame without particles.
    InvalidInputError
        Coordinates so large that float64 cannot resolve the threshold (16 ulp(max |x|) > 1e-3 delta;
        e.g. a gel shifted by 1e17): shift or wrap the positions first.

    Warns
    -----
    OverlapWarning
        When pairs overlap by more than half their summed radii; they are kept and counted.

    Notes
    -----
    Cost O(N) with the cell list (cells at least ``2 a_max + delta`` thick, so very
    polydisperse systems scan more candidates per particle).

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> frame = gelnet.Frame([[0, 0, 0], [2.03, 0, 0], [5, 5, 5]], 1.0, gelnet.Box.cube(20))
    >>> net = contact_network(frame, delta=0.05)
    >>> net.i, net.j, np.round(net.h, 3)
    (array([0]), array([1]), array([0.03]))
    """
    func = "contact_network"
    frame = as_frame(frame, func)
    require_particles(frame, func)
    delta = check_float(delta, "delta", func, low=0.0)
    check_choice(method, "method", func, _METHODS)
    box = frame.box
    radii = frame.radii
    rcut = 2.0 * float(radii.max()) + delta
    widths = box.widths
    for k in range(3):
        if box.periodic[k] and widths[k] < 2.0 * rcut:
            raise BoxTooSmallError(
                f"The box is too small for contact_network: its perpendicular width along axis {k} is "
                f"{widths[k]:g} but must be at least twice the contact range 2*a_max + delta = {rcut:g}. "
                "Use a larger box (or replicate the system), a smaller delta, or open boundaries."
            )
    _check_resolution(frame.positions, delta, float(radii.min()), func)
    if method == "auto":
        method = "cell"
    if method == "kdtree" and box.is_periodic and (not box.is_orthorhombic or not all(box.periodic)):
        raise InvalidInputError(
            "The 'kdtree' method of contact_network supports orthorhombic fully periodic or open boxes only. "
            f"Got {box!r}; use method='cell'."
        )
    if method == "kdtree":
        i, j, vec, h = K.kdtree_contacts(frame.positions, box, radii, delta, rcut)
    else:
        s = box.fractional(frame.positions)
        if method == "brute":
            i, j, vec, h = K.brute_force_contacts(s, box.matrix, box.periodic, radii, delta)
        else:
            i, j, vec, h = cell_list_contacts(s, box.matrix, box.periodic, radii, delta, rcut)
    deep = h < -(radii[i] + radii[j]) / 2
    if np.any(deep):
        n_deep = int(deep.sum())
        warnings.warn(
            f"{n_deep} pair(s) overlap by more than half their summed radii (h < -(a_i + a_j)/2; deepest "
            f"h = {h[deep].min():g}). They are kept as bonds; check the radii (diameter vs radius?) and units.",
            OverlapWarning,
            stacklevel=2,
        )
    kind = bond_kinds(particle_labels(frame, kinds), i, j)
    return ContactNetwork(i, j, h, vec, kind, frame.n_particles, delta, frame=frame)
