"""The parameter block shared by the multi-frame analyses against one reference frame.

:class:`ReferenceAnalysis` is the :class:`gelnet.analysis.FrameAnalysis` of :func:`bond_breaks`,
:func:`bond_survival`, :func:`bond_orientation`, :func:`bond_strain` and :func:`d2min_series`: it parses the
reference index, the strain source (``strain``, ``strain_key``, ``shear_rate``), the lattice convention, the
bond classes and the reference network once, for all of them.
"""

from __future__ import annotations

import numpy as np

from ..analysis.base import FrameAnalysis, FrameSource
from .._validation import check_int
from ..errors import EmptyNetworkError, InvalidInputError
from ..frame import Frame
from ._kinematics import resolve_strain

__all__ = ["ReferenceAnalysis", "check_network"]


class ReferenceAnalysis(FrameAnalysis):
    """A multi-frame analysis of the selected frames against one reference (quiescent) frame.

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory or sequence of Frame
    reference : int
        Index of the reference frame (negative counts from the end).
    classes : bond table (DataFrame) or mapping name -> bool mask, optional
        Bond classes over the reference network's bonds (:func:`gelnet.yielding.resolve_classes`).
    network : ContactNetwork, optional
        The reference frame's contact network (default built with ``delta``).
    delta : float
        Contact Δ for building the reference network.
    strain, strain_key, shear_rate, lattice :
        Strain source and lattice convention (:func:`gelnet.yielding.displacements`).
    open_options : mapping, optional
        Reader options when ``trajectory`` is a path.

    Attributes (after ``_setup`` / ``_prepare``)
    --------------------------------------------
    reference : int
        The reference index, in 0..n_frames-1.
    strain_change : dict frame -> float
        Accumulated strain of each selected frame minus that of the reference.
    """

    def __init__(self, trajectory, *, reference: int = 0, classes=None, network=None, delta: float = 0.05,
                 strain="auto", strain_key: str | None = None, shear_rate: float | None = None, lattice: str = "box",
                 open_options: dict | None = None):
        super().__init__(trajectory, open_options=open_options)
        self._reference = reference
        self.classes = classes
        self.network = network
        self.delta = delta
        self.strain = strain
        self.strain_key = strain_key
        self.shear_rate = shear_rate
        self.lattice = lattice

    def _setup(self, source: FrameSource) -> None:
        n = len(source)
        self.reference = check_int(self._reference, "reference", self.func, low=-n, high=n - 1) % n

    def _default_start(self):
        # bonds are followed in time from the reference on: frames before it are not "after the reference"
        return self.reference if self.increasing else None

    def _check_selection(self, idx) -> None:
        if self.increasing and len(idx) and int(np.min(idx)) < self.reference:
            raise InvalidInputError(
                f"{self.func} follows the reference frame's bonds forward in time, but the selection starts at frame "
                f"{int(np.min(idx))}, before the reference {self.reference}: a bond not yet formed there would count "
                f"as broken. Select frames from the reference on (start={self.reference}, the default)."
            )

    def _strain_change(self, source: FrameSource, frames: np.ndarray) -> dict:
        """Frame index -> accumulated strain minus the reference's (``self.strain_change``)."""
        gam = resolve_strain(source, np.concatenate([[self.reference], frames]), self.strain, self.strain_key,
                             self.shear_rate, self.func)
        self.strain_change = {int(k): float(g - gam[0]) for k, g in zip(frames, gam[1:])}
        return self.strain_change

    def _reference_network(self, ref: Frame):
        """``self.network`` (checked against the reference frame), built with ``delta`` when not given."""
        if self.network is None:  # built here from the reference itself: nothing to check
            from ..topology import contact_network

            self.network = contact_network(ref, delta=self.delta)
        else:
            check_network(self.network, ref, self.func)
        return self.network

    def _strain_array(self) -> np.ndarray:
        """The strain change of the selected frames, in selection order."""
        return np.array([self.strain_change[int(k)] for k in self.frames])


def check_network(network, ref: Frame, func: str):
    """Raise InvalidInputError unless ``network`` is a ContactNetwork of ``ref``'s particles."""
    if not hasattr(network, "n_bonds") or not hasattr(network, "bond_id"):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a gelnet.topology.ContactNetwork. Got {type(network).__name__}.")
    if network.n_particles != ref.n_particles:
        raise InvalidInputError(
            f"The 'network' given to {func} has {network.n_particles} particles but the reference frame has "
            f"{ref.n_particles}; build it from the reference frame."
        )
    h_net = getattr(network, "h", None)
    if h_net is not None and network.n_bonds and len(h_net) == network.n_bonds:
        i, j = np.asarray(network.i), np.asarray(network.j)
        d = ref.box.minimum_image(ref.positions[j] - ref.positions[i])
        h_ref = np.sqrt(np.einsum("ma,ma->m", d, d)) - ref.radii[i] - ref.radii[j]
        off = np.abs(h_ref - np.asarray(h_net, dtype=np.float64))
        tol = 1e-6 * max(1.0, float(np.max(ref.radii)))
        if np.nanmax(off) > tol:
            raise InvalidInputError(
                f"The 'network' given to {func} does not belong to the reference frame: the gaps of {int((off > tol).sum())}"
                f" of its {network.n_bonds} bonds differ there (by up to {float(np.nanmax(off)):.3g}). Build it from the "
                f"reference frame (contact_network(trajectory[reference]))."
            )


def check_bonded(network, func: str):
    """Raise EmptyNetworkError when the reference network has no bonds."""
    if network.n_bonds == 0:
        raise EmptyNetworkError(f"The reference network of {func} has no bonds.")
