"""Multi-frame analyses in one shape: :class:`FrameAnalysis`, and the frame sources it runs over.

A multi-frame analysis of gelnet (the D²min series, bond survival, fabric and bond strain of
:mod:`gelnet.yielding`, :func:`gelnet.analyze_frames`) is a subclass of :class:`FrameAnalysis`
in the style of MDAnalysis' ``AnalysisBase``:

- ``__init__`` takes the trajectory and the analysis's parameters (validated there);
- :meth:`FrameAnalysis.run` (written once, here) opens the source, resolves the frame selection
  (``start/stop/step`` or ``frames``, :func:`gelnet._validation.check_frames_selection`), calls
  ``_prepare`` for the reference data every frame needs (the *context*), maps the per-frame
  function ``_single_frame(frame, context, index)`` over the selected frames on a backend
  (:func:`gelnet.analysis._backends.map_frames`: serial, processes, a warm :class:`FramePool`,
  or dask), closes the source and hands the per-frame results to ``_conclude``, which sets
  ``results``.

``_single_frame`` is a static method so that it pickles by name: the context is pickled once per
worker process, never with each frame.

A *source* is a path, a :class:`gelnet.io.Trajectory` or any sequence of :class:`~gelnet.Frame`
objects (:class:`FrameSource`). Particles are matched across frames by :attr:`Frame.ids`, never by
their order in the file: :func:`match_ids` returns, for each particle of a reference frame, its row
in another frame.

This module imports only the data model and (lazily) :mod:`gelnet.io`: the algorithm subpackages
build their multi-frame analyses on it (docs/design.md, "Analysis").
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._validation import check_frames_selection
from ..errors import InvalidInputError
from ..frame import Frame
from ._backends import BACKENDS, FramePool, map_frames

__all__ = ["FrameAnalysis", "FrameSource", "FramePool", "as_source", "select_frames", "map_frames", "match_ids",
           "aligned", "BACKENDS"]


class FrameSource:
    """A uniform, indexable view of the ways a trajectory can be given.

    Parameters
    ----------
    trajectory : str, os.PathLike, gelnet.io.Trajectory, or sequence of Frame
    func : str
        Name of the calling function, for messages.
    open_options : mapping, optional
        Reader options used when ``trajectory`` is a path (``gelnet.io.open(path, **open_options)``).

    Attributes
    ----------
    spec : tuple or None
        ``(path, format, options, indices)`` that lets a worker process open the same
        frames itself, or None for in-memory sources (whose frames are then pickled).
    """

    def __init__(self, trajectory: Any, func: str, *, open_options: dict | None = None):
        self.func = func
        self._owns = False
        self.spec = None
        if isinstance(trajectory, (str, os.PathLike)):
            from .. import io as gio

            opts = dict(open_options or {})
            self._traj = gio.open(trajectory, **opts)
            self._owns = True
            fmt = opts.pop("format", None) or self._traj.format
            self.spec = (os.fspath(trajectory), fmt, opts, None)
            self.kind = "file"
        elif isinstance(trajectory, Frame):
            self._traj = [trajectory]
            self.kind = "frames"
        elif _is_gelnet_trajectory(trajectory):
            self._traj = trajectory
            self.kind = "trajectory"
            options = getattr(trajectory, "options", None)
            if trajectory.path is not None and options is not None:
                self.spec = (trajectory.path, trajectory.format, dict(options), np.asarray(trajectory.indices))
        elif isinstance(trajectory, Sequence) and not isinstance(trajectory, (str, bytes)):
            for k, f in enumerate(trajectory):
                if not isinstance(f, Frame):
                    raise InvalidInputError(
                        f"The 'trajectory' parameter of {func} must be a path, a gelnet.io.Trajectory or a sequence of "
                        f"gelnet.Frame objects. Item {k} is {type(f).__name__}."
                    )
            self._traj = trajectory
            self.kind = "frames"
        else:
            raise InvalidInputError(
                f"The 'trajectory' parameter of {func} must be a path, a gelnet.io.Trajectory or a sequence of "
                f"gelnet.Frame objects. Got {type(trajectory).__name__} instead."
            )

    def __len__(self) -> int:
        return len(self._traj)

    def __getitem__(self, k: int) -> Frame:
        return self._traj[int(k)]

    def read_log(self):
        """The trajectory's per-frame log (pandas DataFrame) when the source has one, else None."""
        if hasattr(self._traj, "read_log"):
            return self._traj.read_log()
        return None

    def read_log_full(self):
        """Like :meth:`read_log` with non-scalar quantities (e.g. the pressure tensor), or None."""
        if hasattr(self._traj, "read_log"):
            return self._traj.read_log(scalar_only=False)
        return None

    def close(self) -> None:
        if self._owns:
            self._traj.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _is_gelnet_trajectory(obj) -> bool:
    try:
        from ..io import Trajectory
    except ImportError:  # pragma: no cover - io is part of the package
        return False
    return isinstance(obj, Trajectory)


def as_source(trajectory, func: str, *, open_options: dict | None = None) -> FrameSource:
    """Wrap ``trajectory`` into a :class:`FrameSource` (a FrameSource passes through)."""
    if isinstance(trajectory, FrameSource):
        return trajectory
    return FrameSource(trajectory, func, open_options=open_options)


def select_frames(n_frames: int, func: str, *, start=None, stop=None, step=None, frames=None) -> np.ndarray:
    """Frame indices from ``start/stop/step`` or ``frames`` (not both); raises InvalidInputError if none remain."""
    idx = check_frames_selection(n_frames, func, start=start, stop=stop, step=step, frames=frames)
    if len(idx) == 0:
        raise InvalidInputError(
            f"The frame selection of {func} is empty (start={start!r}, stop={stop!r}, step={step!r}, "
            f"frames={'None' if frames is None else 'given'}) for a trajectory of {n_frames} frames."
        )
    return idx


def match_ids(reference_ids: np.ndarray, frame: Frame, func: str) -> np.ndarray | None:
    """Rows of ``frame`` holding the particles ``reference_ids``, in that order; None when already aligned.

    Raises InvalidInputError when some reference particle is missing from the frame.
    """
    ids = frame.ids
    if len(ids) == len(reference_ids) and np.array_equal(ids, reference_ids):
        return None
    order = np.argsort(ids, kind="stable")
    pos = np.searchsorted(ids, reference_ids, sorter=order)
    pos = np.minimum(pos, max(len(ids) - 1, 0))
    rows = order[pos] if len(ids) else np.zeros(len(reference_ids), np.int64)
    found = (len(ids) > 0) & (ids[rows] == reference_ids) if len(ids) else np.zeros(len(reference_ids), bool)
    if not np.all(found):
        missing = reference_ids[~found]
        raise InvalidInputError(
            f"{func} matches particles across frames by their ids, but {len(missing)} particle(s) of the reference "
            f"frame are missing from frame (step {frame.step}); first missing id: {int(missing[0])}. Give frames that "
            f"hold every reference particle (readers keep ids stable when solvent is dropped)."
        )
    return rows


def aligned(frame: Frame, rows: np.ndarray | None):
    """Positions and box of ``frame`` with rows reordered to the reference order."""
    if rows is None:
        return frame.positions, frame.images
    return frame.positions[rows], (None if frame.images is None else frame.images[rows])



# ---------------------------------------------------------------------- the analysis shape
class FrameAnalysis:
    """Base class of gelnet's multi-frame analyses (MDAnalysis ``AnalysisBase`` style).

    Subclasses set :attr:`func` (the public name, used in messages), take their parameters in
    ``__init__`` (validating them there) and implement

    - ``_setup(source)``: checks that need the number of frames but come before the frame
      selection (e.g. the reference index); optional;
    - ``_prepare(source, frames) -> context``: the picklable data every frame needs;
    - ``_single_frame(frame, context, index)`` (a ``staticmethod``): one frame's result;
    - ``_conclude(per_frame) -> results``: the results from the per-frame list (selection order).

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory, FrameSource or sequence of Frame
    open_options : mapping, optional
        Reader options when ``trajectory`` is a path.

    Attributes
    ----------
    frames : (F,) int64
        The selected frame indices (after :meth:`run`).
    results :
        What ``_conclude`` returned (after :meth:`run`); None before.
    """

    #: Name of the public function or class, in messages.
    func: str = "FrameAnalysis"
    #: Whether the selected frames must be strictly increasing (analyses that follow bonds in time).
    increasing: bool = False
    #: Frames per task in the parallel backends (None: about 4 contiguous blocks per worker).
    chunk_size: int | None = None

    def __init__(self, trajectory: Any, *, open_options: dict | None = None):
        self._trajectory = trajectory
        self._open_options = open_options
        self.frames = None
        self.results = None

    # hooks -------------------------------------------------------------------------------
    def _setup(self, source: FrameSource) -> None:
        """Checks before the frame selection (default: none)."""

    def _default_start(self):
        """First frame of the default selection (None: the first of the trajectory)."""
        return None

    def _check_selection(self, idx) -> None:
        """Refuse a selection this analysis cannot use (after :meth:`_setup`)."""

    def _prepare(self, source: FrameSource, frames: np.ndarray) -> Any:
        """The context of every frame (default None)."""
        return None

    @staticmethod
    def _single_frame(frame: Frame, context: Any, index: int) -> Any:
        raise NotImplementedError

    def _conclude(self, per_frame: list) -> Any:
        """The results from the per-frame results (default: the list itself)."""
        return per_frame

    # the loop, written once --------------------------------------------------------------
    def run(
        self,
        *,
        start=None,
        stop=None,
        step=None,
        frames=None,
        backend: str | FramePool = "serial",
        n_jobs: int | None = None,
        progress: bool = False,
        dask_scheduler: Any = None,
    ) -> "FrameAnalysis":
        """Run the analysis over the selected frames; returns ``self`` (results in :attr:`results`).

        Parameters
        ----------
        start, stop, step, frames :
            Frame selection (``start/stop/step`` or ``frames``, not both; default every frame).
        backend : {"serial", "processes", "dask"} or FramePool
            ``"processes"``: a fresh pool of ``n_jobs`` workers for this call; a :class:`FramePool`:
            its warm workers (reuse one across analyses); ``"dask"``: tasks on the active
            ``dask.distributed`` Client (or ``dask_scheduler``).
        n_jobs : int, optional
            Worker processes for "processes" (default ``os.cpu_count()``).
        progress : bool
            A tqdm progress bar over the frames.
        dask_scheduler : optional
            Passed to ``dask.compute(scheduler=...)``.
        """
        func = self.func
        src = as_source(self._trajectory, func, open_options=self._open_options)
        try:
            self._setup(src)
            if start is None and frames is None:
                start = self._default_start()
            idx = select_frames(len(src), func, start=start, stop=stop, step=step, frames=frames)
            if self.increasing and len(idx) > 1 and np.any(np.diff(idx) <= 0):
                raise InvalidInputError(f"{func} follows bonds in time: the selected frames must be strictly increasing.")
            self._check_selection(idx)
            self.frames = idx
            context = self._prepare(src, idx)
            per_frame = map_frames(type(self)._single_frame, src, idx, context, backend=backend, n_jobs=n_jobs,
                                   progress=progress, desc=func, func=func, chunk_size=self.chunk_size,
                                   dask_scheduler=dask_scheduler)
        finally:
            src.close()
        self.results = self._conclude(per_frame)
        return self
