"""gelnet: structure and mechanics of colloidal gels.

From particle coordinates gelnet builds the contact network of a gel, sorts its
bonds into classes (rigid tetrahedra, inter-cluster bridges, high edge-betweenness
bonds) and measures what each class does for the shear modulus and for yielding.

Subpackages (imported on first use, so ``import gelnet`` is cheap):

- :mod:`gelnet.io` -- readers for GSD, MDAnalysis, mdtraj and tables; GSD writer
- :mod:`gelnet.topology` -- contact networks and bond classes
- :mod:`gelnet.mechanics` -- potentials, Born and non-affine moduli, minimisation
- :mod:`gelnet.yielding` -- bond survival, D2min, fabric tensor, stress-strain
- :mod:`gelnet.analysis` -- multi-frame analyses (FrameAnalysis), the stages and pipeline of :func:`analyze`
- :mod:`gelnet.sim` -- reference CM-DPD simulation runner
- :mod:`gelnet.datasets` -- the demo gel, shipped
"""

from __future__ import annotations

import importlib

from . import errors
from ._version import __version__
from .box import Box
from .frame import Frame

__all__ = ["Box", "Frame", "errors", "__version__", "io", "topology", "mechanics", "yielding", "analysis", "sim",
           "datasets", "analyze", "analyze_frames", "analyze_many", "Analysis", "distributed_edge_betweenness"]

_SUBPACKAGES = {"io", "topology", "mechanics", "yielding", "analysis", "sim", "cli", "datasets"}


_LAZY = {"analyze": ".analysis", "analyze_frames": ".analysis", "analyze_many": ".analysis", "Analysis": ".analysis",
         "distributed_edge_betweenness": ".analysis"}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    if name in _SUBPACKAGES:
        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    raise AttributeError(f"module 'gelnet' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | _SUBPACKAGES | set(_LAZY))
