"""One way in for systems: :func:`as_frame` coerces the ways a system can be given into a :class:`~gelnet.Frame`.

It lives in :mod:`gelnet.io` (not beside ``Frame``) because it uses the readers' converters: the data model
imports nothing of io (docs/design.md, package map). The converters import their third-party readers (gsd,
MDAnalysis, pandas) only when called.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..box import Box
from ..errors import GelnetWarning, InvalidInputError
from ..frame import Frame
from ._gsd import frame_from_gsd
from ._mdanalysis import frame_from_atomgroup
from ._table import frames_from_dataframe

__all__ = ["as_frame"]


def as_frame(system: Any, func: str = "this function", *, radius=None) -> Frame:
    """Coerce the ways a system is given into a :class:`Frame`.

    Accepts a Frame; a tuple ``(box, positions, radii)``; a ``gsd.hoomd.Frame``; an
    MDAnalysis ``AtomGroup`` or ``Universe`` (its current timestep; radii from
    ``radius=`` or the topology's ``radii``); or a pandas DataFrame with columns x, y,
    z and radius (open boundaries unless ``box`` is given via a tuple).
    """
    if isinstance(system, Frame):
        return system
    if isinstance(system, tuple) and len(system) == 3:
        box, positions, radii = system
        if not isinstance(box, Box):
            box = Box(*np.asarray(box, dtype=float).ravel()[:6]) if np.size(box) in (3, 6) else Box.from_matrix(box)
        return Frame(positions, radii, box)
    mod = type(system).__module__
    if mod.startswith("gsd"):
        return frame_from_gsd(system, radius=radius)
    if mod.startswith("MDAnalysis"):
        return frame_from_atomgroup(getattr(system, "atoms", system), radius=radius)
    if mod.startswith("pandas"):
        with warnings.catch_warnings():  # one frame is wanted: how several would be matched does not matter
            warnings.filterwarnings("ignore", message="This table has .* frames and no particle id column",
                                    category=GelnetWarning)
            frames = frames_from_dataframe(system, radius=radius)
        if len(frames) != 1:
            raise InvalidInputError(
                f"{func} needs one frame but the DataFrame holds {len(frames)}; select one frame first."
            )
        return frames[0]
    raise InvalidInputError(
        f"{func} takes a gelnet.Frame, a (box, positions, radii) tuple, a gsd frame, an MDAnalysis AtomGroup or a "
        f"pandas DataFrame. Got {type(system).__name__} instead."
    )
