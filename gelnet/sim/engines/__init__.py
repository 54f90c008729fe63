"""The simulation engines: one registry, one :class:`~gelnet.sim.engines.base.Engine` protocol.

``ENGINES`` is the one list of engine names: the scene's ``engine`` field, ``gelnet.sim.run(engine=)``,
``gelnet simulate --engine``, ``gelnet selftest --engine`` and ``gelnet reproduce --engine`` read it.
:func:`get_engine` imports an engine's module on first use (importing this package imports no engine).

Modules: ``base`` (the protocol, the shared run state and stage loop, ``run``), ``embedded`` (gelnet's numba
engine), ``lammps`` with ``lammps_script`` (the pure LAMMPS translation), ``hoomd`` with ``hoomd_plan`` (the pure
HOOMD-blue translation).
"""

from __future__ import annotations

import importlib

from ..._validation import check_choice

__all__ = ["ENGINES", "get_engine"]

#: engine name -> (module of this package, class)
_REGISTRY = {
    "embedded": ("embedded", "EmbeddedEngine"),
    "lammps": ("lammps", "LammpsEngine"),
    "hoomd": ("hoomd", "HoomdEngine"),
}
ENGINES = tuple(_REGISTRY)


def get_engine(name: str):
    """The engine registered as ``name`` (an instance of its :class:`~gelnet.sim.engines.base.Engine` class)."""
    check_choice(name, "engine", "gelnet.sim.engines.get_engine", ENGINES)
    module, cls = _REGISTRY[name]
    return getattr(importlib.import_module(f"{__name__}.{module}"), cls)()
