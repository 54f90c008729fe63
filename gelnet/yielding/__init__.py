"""Yielding under shear: bond survival per class, D²min, fabric tensor, bond strain, stress-strain and overshoot.

Every function over a trajectory takes a path, a :class:`gelnet.io.Trajectory` or a
sequence of :class:`~gelnet.Frame` objects; a frame selection (``start/stop/step`` or
``frames``); ``backend="serial" | "processes" | "dask"`` with ``n_jobs``, or a reusable
:class:`FramePool` of warm worker processes (``backend=pool``); and
``progress=True`` for a progress bar. Each is a thin wrapper over a
:class:`gelnet.analysis.FrameAnalysis` subclass (``BondBreaksAnalysis``, ``BondOrientationAnalysis``,
``BondStrainAnalysis``, ``D2minSeriesAnalysis``: parameters to the constructor, the frame selection and
backend to ``run``, the result in ``results``). Particles are matched across frames by id, and
displacements and separations are Lees-Edwards-correct through any number of tilt flips.
See docs/yielding.md.
"""

from ._bonds import (
    BondBreaks,
    BondBreaksAnalysis,
    BondOrientationAnalysis,
    BondStrainAnalysis,
    bond_breaks,
    bond_orientation,
    bond_strain,
    bond_survival,
    fabric_deviator,
    fabric_tensor,
    shear_plane_angle,
)
from ..analysis.base import FramePool
from ._classes import particle_classes, resolve_classes
from ._d2min import D2minResult, D2minSeries, D2minSeriesAnalysis, d2min, d2min_series
from ._kinematics import accumulated_strain, affine_map, displacements, pair_separations, unwrap_tilt
from ._stress import Overshoot, mark_overshoot, overshoot_strain, shear_stress, stress_overshoot

__all__ = [
    "BondBreaks",
    "BondBreaksAnalysis",
    "BondOrientationAnalysis",
    "BondStrainAnalysis",
    "D2minResult",
    "D2minSeries",
    "D2minSeriesAnalysis",
    "FramePool",
    "Overshoot",
    "accumulated_strain",
    "affine_map",
    "bond_breaks",
    "bond_orientation",
    "bond_strain",
    "bond_survival",
    "d2min",
    "d2min_series",
    "displacements",
    "fabric_deviator",
    "fabric_tensor",
    "mark_overshoot",
    "overshoot_strain",
    "pair_separations",
    "particle_classes",
    "resolve_classes",
    "shear_plane_angle",
    "shear_stress",
    "stress_overshoot",
    "unwrap_tilt",
]
