"""Simulation of colloidal gels: scenes, placement and the engines (embedded CM-DPD, LAMMPS, HOOMD-blue).

A :class:`Scene` (:mod:`.scene`) describes a run (system, interactions, protocol, output, engine, fidelity);
:mod:`.protocol` derives what every engine needs from it (stages, particles, pair table, the seeded start);
:func:`run` dispatches it to an engine of the registry (:mod:`.engines`), which writes the run directory
(:mod:`.rundir`: scene.toml, HOOMD-schema GSD files that :mod:`gelnet.io` reads back, run.json, checkpoints).
``main_simulate`` is the ``gelnet simulate`` command line.

Nothing here imports numba, LAMMPS or HOOMD-blue until a run starts.
"""

from ._cli import main_simulate
from ._placement import PlacementError, random_placement
from .engines.base import run
from .protocol import Stage, contact_stability, stages
from .rundir import SimulationError, SimulationResult
from .scene import (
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
