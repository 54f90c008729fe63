"""Warm-up imported by the process backend's fork server (never by ``import gelnet``).

The fork server (:class:`gelnet.yielding.FramePool`, start method "forkserver") imports
this module once; it loads the D²min kernel from numba's disk cache (compiling it once
if the cache is cold) on a tiny input, so that every worker forked from the server
starts with numba imported and LLVM set up instead of paying ~0.4 s of CPU for that on
its first frame. Forking after compilation is safe: numba's threading layer (the part
that is not fork-safe) is only started by parallel kernels, which the server never runs.
A failure here only costs the workers their warm start.
"""

from __future__ import annotations


def _warm() -> None:
    try:
        import numpy as np

        from ..box import Box
        from ._d2min_kernels import d2min_frame

        pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        i = np.zeros(3, dtype=np.int64)
        j = np.arange(1, 4, dtype=np.int64)
        d2min_frame(pos, i, j, pos[1:] - pos[0], np.eye(3), Box.cube(10.0), 4, 3, 1e8)
    except Exception:  # pragma: no cover - a warm start is an optimisation only
        pass


_warm()
