"""Small example data shipped with gelnet.

:func:`demo_gel` is the gel the README's demo makes: the last frame of ``gelnet simulate --scene demo``
(1769 small + 221 large colloids, a_S = 1, a_L = 2, bimodal at φ = 0.2 in a periodic cube L = 42, implicit
solvent, D0 = 12 kT, κ a_S = 60, t = 300). It lets a notebook, a test or a first try of ``gelnet analyze`` start
from a real simulated gel without spending the ~2.5 minutes of simulation. The file was made by
``tools/make_demo_gel.py``; :func:`demo_gel_info` says how, when and from which scene.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from .frame import Frame

__all__ = ["demo_gel", "demo_gel_info"]


def _path(name: str) -> Path:
    return Path(str(resources.files("gelnet") / "data" / name))


def demo_gel(*, as_path: bool = False) -> Frame | Path:
    """The demo gel: the last frame of ``gelnet simulate --scene demo``.

    Parameters
    ----------
    as_path : bool
        Return the path of the shipped single-frame GSD file (HOOMD schema: types S and L, diameters,
        float32 positions and velocities, images, the frame's log) instead of a :class:`~gelnet.Frame`,
        e.g. to pass it to ``gelnet.analyze`` or the ``gelnet analyze`` command line.

    Returns
    -------
    Frame or pathlib.Path
        1990 particles (radii 1 and 2), periodic cubic box of side 42, strain 0.

    Examples
    --------
    >>> import gelnet.datasets
    >>> frame = gelnet.datasets.demo_gel()
    >>> frame.n_particles, sorted(set(frame.radii.tolist()))
    (1990, [1.0, 2.0])
    """
    path = _path("demo_gel.gsd")
    if as_path:
        return path
    from .io import read_frame

    return read_frame(path)


def demo_gel_info() -> dict:
    """Provenance of :func:`demo_gel`: run id and scene, step, engine, gelnet version and commit, date."""
    return json.loads(_path("demo_gel.json").read_text())
