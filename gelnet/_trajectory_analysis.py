"""Shared machinery of multi-frame analyses: frame sources, frame selection, id matching and backends.

Every multi-frame analysis of gelnet (gelnet.yielding, the CLI) goes through
:func:`map_frames`: it takes a *source* (a path, a :class:`gelnet.io.Trajectory` or
any sequence of :class:`~gelnet.Frame` objects), a selection of frame indices
(``start/stop/step`` or ``frames``, resolved by
:func:`gelnet._validation.check_frames_selection`), and a picklable per-frame
*worker* ``worker(frame, context, index) -> result`` (``index`` is the frame's index in the source), and runs it

- ``backend="serial"``: in this process, one frame at a time;
- ``backend="processes"``: in a :class:`concurrent.futures.ProcessPoolExecutor`
  with ``n_jobs`` workers (spawn start method). The context is sent once per worker
  (pool initialiser). A source that is a file (a path, or a Trajectory opened from
  a path by gelnet's GSD reader, whose options are known) is opened again by each
  worker; in-memory sources send the frames themselves, chunk by chunk;
- ``backend="dask"``: one ``dask.delayed`` task per chunk of frames, computed with
  ``dask.compute`` (the active distributed Client if there is one, else dask's
  default scheduler, or ``dask_scheduler=``). dask is optional
  (``pip install 'gelnet[dask]'``) and imported only here.

Results come back in the order of the selected frames. A tqdm progress bar is shown
with ``progress=True`` (updated per chunk in the parallel backends).

Particles are matched across frames by :attr:`Frame.ids`, never by their order in
the file: :func:`match_ids` returns, for each particle of a reference frame, its row
in another frame.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any, Callable

import numpy as np

from ._validation import check_choice, check_frames_selection, check_int
from .errors import InvalidInputError, MissingDependencyError
from .frame import Frame

__all__ = ["FrameSource", "as_source", "select_frames", "map_frames", "match_ids", "BACKENDS"]

BACKENDS = ("serial", "processes", "dask")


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
            from . import io as gio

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
        from .io import Trajectory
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


# ---------------------------------------------------------------------- execution

_WORKER_STATE: dict = {}


def _init_worker(worker, context, spec, threads):
    _WORKER_STATE.clear()
    _WORKER_STATE.update(worker=worker, context=context, spec=spec, traj=None)
    if threads is not None:
        # one process per core: keep numba's and BLAS's own threads from oversubscribing the cores
        try:
            import numba

            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
            pass
        try:
            from threadpoolctl import threadpool_limits

            _WORKER_STATE["limits"] = threadpool_limits(threads)
        except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
            pass


def _open_spec(spec):
    from . import io as gio

    path, fmt, options, indices = spec
    traj = gio.open(path, format=fmt, **options)
    if indices is not None:
        traj = traj[np.asarray(indices)]
    return traj


def _close_worker_file():
    traj = _WORKER_STATE.get("traj")
    if traj is not None:
        traj.close()
        _WORKER_STATE["traj"] = None


def _run_chunk(indices, frames):
    """Pool task: run the worker over a chunk (frames given, or read from the worker's own open file)."""
    worker = _WORKER_STATE["worker"]
    context = _WORKER_STATE["context"]
    if frames is None:
        if _WORKER_STATE["traj"] is None:
            import atexit

            _WORKER_STATE["traj"] = _open_spec(_WORKER_STATE["spec"])
            atexit.register(_close_worker_file)  # close before interpreter teardown (gsd handles, signal hooks)
        traj = _WORKER_STATE["traj"]
        frames = [traj[int(k)] for k in indices]
    return [worker(f, context, int(k)) for f, k in zip(frames, indices)]


def _run_chunk_standalone(worker, context, spec, indices, frames):
    """dask task: like :func:`_run_chunk` without pool state (opens the file per task)."""
    if frames is None:
        traj = _open_spec(spec)
        try:
            frames = [traj[int(k)] for k in indices]
        finally:
            traj.close()
    return [worker(f, context, int(k)) for f, k in zip(frames, indices)]


def _chunks(indices: np.ndarray, n_jobs: int, chunk_size: int | None) -> list[np.ndarray]:
    n = len(indices)
    if chunk_size is None:
        chunk_size = max(1, math.ceil(n / (8 * n_jobs)))
    return [indices[a : a + chunk_size] for a in range(0, n, chunk_size)]


def map_frames(
    worker: Callable[[Frame, Any, int], Any],
    source: FrameSource,
    indices: np.ndarray,
    context: Any = None,
    *,
    backend: str = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    desc: str | None = None,
    func: str = "map_frames",
    chunk_size: int | None = None,
    dask_scheduler: Any = None,
) -> list:
    """Apply ``worker(frame, context, index)`` to the selected frames of ``source``; results in selection order.

    Parameters
    ----------
    worker : callable
        A module-level (picklable) function of a Frame, the context and the frame's index in the source.
    source : FrameSource
    indices : (n,) int array
        Frame indices into ``source``.
    context : picklable object
        Data every call needs (reference arrays); sent once per worker process.
    backend : {"serial", "processes", "dask"}
    n_jobs : int, optional
        Worker processes for "processes" (default ``os.cpu_count()``).
    progress : bool
        Show a tqdm progress bar.
    chunk_size : int, optional
        Frames per task in the parallel backends (default: about 8 tasks per worker).
    dask_scheduler : optional
        Passed to ``dask.compute(scheduler=...)``.
    """
    check_choice(backend, "backend", func, BACKENDS)
    indices = np.asarray(indices, dtype=np.int64)
    if n_jobs is None:
        n_jobs = os.cpu_count() or 1
    n_jobs = check_int(n_jobs, "n_jobs", func, low=1)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(indices), desc=desc or func, unit="frame")
    try:
        if backend == "serial":
            out = []
            for k in indices:
                out.append(worker(source[k], context, int(k)))
                if bar is not None:
                    bar.update(1)
            return out
        chunks = _chunks(indices, n_jobs, chunk_size)
        spec = source.spec
        if backend == "processes":
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            threads = max(1, (os.cpu_count() or 1) // n_jobs)
            results: list = [None] * len(chunks)
            with ProcessPoolExecutor(
                max_workers=n_jobs,
                mp_context=mp.get_context("spawn"),
                initializer=_init_worker,
                initargs=(worker, context, spec, threads),
            ) as pool:
                futures = {}
                for c, chunk in enumerate(chunks):
                    frames = None if spec is not None else [source[k] for k in chunk]
                    futures[pool.submit(_run_chunk, chunk, frames)] = c
                from concurrent.futures import as_completed

                for fut in as_completed(futures):
                    c = futures[fut]
                    results[c] = fut.result()
                    if bar is not None:
                        bar.update(len(chunks[c]))
            return [r for chunk in results for r in chunk]
        # dask
        try:
            import dask
        except ImportError as exc:
            raise MissingDependencyError(
                f"The 'dask' backend of {func} needs the optional package 'dask', which could not be imported ({exc}). "
                "Install it with: pip install 'gelnet[dask]' (or pip install dask distributed), or use "
                "backend='processes'."
            ) from exc
        ctx = dask.delayed(context, traverse=False)
        tasks = []
        for chunk in chunks:
            frames = None if spec is not None else [source[k] for k in chunk]
            tasks.append(dask.delayed(_run_chunk_standalone, pure=False)(worker, ctx, spec, chunk, frames))
        kwargs = {} if dask_scheduler is None else {"scheduler": dask_scheduler}
        computed = dask.compute(*tasks, **kwargs)
        if bar is not None:
            bar.update(len(indices))
        return [r for chunk in computed for r in chunk]
    finally:
        if bar is not None:
            bar.close()
