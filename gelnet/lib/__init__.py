"""Low-level helpers shared by the algorithm subpackages (io, topology, mechanics, yielding, sim).

Imports point downwards only: the data model (box, frame, errors, _validation) <- lib <- algorithms <- analysis <-
report / cli. Nothing here imports an algorithm subpackage.

- :mod:`gelnet.lib.neighbours`: the one cell list (binning, counting sort, 27-cell stencil), contact and gap pair
  lists, and the pair CSR of the deterministic parallel force kernels.
- :mod:`gelnet.lib.pbc`: the minimum image of kernels and references.
- :mod:`gelnet.lib.parallel`: :func:`numba_threads`.
- :mod:`gelnet.lib.optional`: ``require`` for optional dependencies.

The submodules are imported on use (``neighbours`` and ``pbc`` import numba).
"""

from .parallel import numba_threads

__all__ = ["numba_threads"]
