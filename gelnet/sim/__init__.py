"""Simulation of colloidal gels: scenes, placement and the embedded CM-DPD engine.

A :class:`Scene` describes a run (system, interactions, protocol, output, engine, fidelity);
:func:`run` executes it with the embedded numba engine and writes HOOMD-schema GSD files that
:mod:`gelnet.io` reads back. ``main_simulate`` is the ``gelnet simulate`` command line.

Nothing here imports numba until a run starts.
"""

from ._cli import main_simulate
from ._engine import SimulationError, SimulationResult, Stage, contact_stability, run, stages
from ._placement import PlacementError, random_placement
from ._scene import (
    Interactions,
    Output,
    Protocol,
    Quench,
    Scene,
    Shear,
    System,
    list_scenes,
    load_scene,
    mason_to_shear_rate,
    shear_rate_to_mason,
)
from ._analysis import GelSummary, gel_summary
from ._selftest import SelftestResult, selftest

__all__ = [
    "GelSummary",
    "Interactions",
    "Output",
    "PlacementError",
    "Protocol",
    "Quench",
    "Scene",
    "Shear",
    "SimulationError",
    "SelftestResult",
    "SimulationResult",
    "Stage",
    "System",
    "contact_stability",
    "gel_summary",
    "list_scenes",
    "load_scene",
    "main_simulate",
    "mason_to_shear_rate",
    "random_placement",
    "run",
    "selftest",
    "shear_rate_to_mason",
    "stages",
]
