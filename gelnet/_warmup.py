"""Compile gelnet's numba kernels (and umap-learn's) ahead of their first use, in a side process.

On a fresh machine the first analysis spends about as long compiling numba kernels (FIRE, contacts,
tetrahedra, edge betweenness, walks, umap-learn's nearest neighbours and layout) as computing. Every
kernel is compiled with ``cache=True``, so a compilation done in *another* process is loaded from disk
later. ``gelnet demo`` starts :func:`start` before its simulation, which runs on one core for the demo's
2,000 particles: the analysis kernels compile on the other core meanwhile (docs/performance.md has the
measured effect).

The warm-up analyses a small periodic fragment of the shipped demo gel (the same dtypes and code paths
as the real analysis, a fraction of the work) and writes nothing but numba's cache files. A failure
here only means the real run compiles for itself: :func:`start` never raises.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["fragment", "warm", "start"]


def fragment(frame, side: float = 25.0, gap: float = 4.2):
    """The particles of ``frame`` inside a corner cube, in a periodic box of side ``side``.

    Particles whose coordinates from the box corner are all below ``side - gap`` are kept, so across
    the new periodic faces no two particles come closer than ``gap`` (no overlaps, no spurious bonds
    for radii up to ``gap / 2``).
    """
    import numpy as np

    from .box import Box

    corner = frame.positions.min(axis=0)
    rel = frame.positions - corner
    keep = np.all(rel < side - gap, axis=1)
    box = Box(side, side, side)
    pos = rel[keep] - side / 2.0
    return frame.select(keep).replace(positions=pos, box=box)


def warm() -> None:
    """Run the demo's analysis on a fragment of the demo gel, so that every kernel it uses is compiled and cached."""
    import warnings

    from . import datasets
    from .analysis import analyze

    small = fragment(datasets.demo_gel())
    # few, short walks and a small k sweep: the kernels compiled are the same, the work is not
    cheap = {"walks_per_node": 2, "walk_length": 20, "epochs": 1, "k_max": 4, "n_init": 1, "umap_epochs": 20}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analyze(small, classes=("tetrahedra", "bipyramids", "ebc", "bridges"), mechanics=True, quench=True, seed=0,
                cache=False, progress=False, cluster_options=cheap)


def start() -> subprocess.Popen | None:
    """Start :func:`warm` in a low-priority background process; None if it could not start.

    The caller may ignore the process (it ends by itself) or :meth:`~subprocess.Popen.terminate` it.
    Set ``GELNET_NO_WARMUP=1`` to skip it.
    """
    if os.environ.get("GELNET_NO_WARMUP"):
        return None
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1")
    try:
        return subprocess.Popen([sys.executable, "-m", "gelnet._warmup"], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                                preexec_fn=_lower_priority if os.name == "posix" else None)
    except OSError:
        return None


def _lower_priority() -> None:  # pragma: no cover - runs in the child
    try:
        os.nice(10)
    except OSError:
        pass


if __name__ == "__main__":  # pragma: no cover - the side process
    try:
        warm()
    except BaseException:
        sys.exit(1)
