"""Low-level helpers shared by the algorithm subpackages (io, topology, mechanics, yielding, sim).

Imports point downwards only: the data model (box, frame, errors, _validation) <- lib <- algorithms <- analysis <-
report / cli. Nothing here imports an algorithm subpackage.
"""

from .parallel import numba_threads

__all__ = ["numba_threads"]
