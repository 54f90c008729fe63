"""Trajectory: a lazy, indexable view of the frames a reader provides, and the open/read_frame entry points."""

from __future__ import annotations

import numbers
import os
from typing import Any, Iterator

import numpy as np

from ..errors import FrameIndexError, InvalidInputError
from ..frame import Frame
from ._registry import _unknown, check_input_file, detect_format, get_reader

__all__ = ["Trajectory", "open", "read_frame"]


class Trajectory:
    """Frames of a file (or table), read lazily.

    Returned by :func:`gelnet.io.open`. ``len(traj)`` is the number of frames;
    ``traj[i]`` reads one :class:`~gelnet.Frame` (negative ``i`` counts from the end);
    ``traj[a:b:c]`` or ``traj[[0, 5, 9]]`` returns another Trajectory over the same
    reader without reading anything; iteration reads frames one at a time. Use it as a
    context manager or call :meth:`close`. Views share their parent's reader: closing
    any of them closes the file for all.

    Attributes
    ----------
    path : str or None
        The file read (None for in-memory sources such as DataFrames).
    format : str
        The reader's format name.
    indices : (n,) int64
        Indices of the frames of this view in the underlying file.
    options : dict
        The reader options the file was opened with, so that another process can
        reopen it identically (``gelnet.io.open(traj.path, traj.format, **traj.options)``).
    """

    def __init__(self, reader: Any, *, path=None, format: str = "?", indices=None, options=None):
        self._reader = reader
        self.options = dict(options or {})
        self.path = None if path is None else os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
        self.format = format
        n = len(reader)
        idx = np.arange(n, dtype=np.int64) if indices is None else np.asarray(indices, dtype=np.int64)
        idx.setflags(write=False)
        self.indices = idx

    # ------------------------------------------------------------------ sequence protocol
    def __len__(self) -> int:
        return len(self.indices)

    def _resolve(self, index: int) -> int:
        n = len(self.indices)
        k = int(index)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise FrameIndexError(
                f"Frame index {int(index)} is out of range for a trajectory of {n} frames "
                f"(valid: {-n} .. {n - 1})." if n else f"Frame index {int(index)} is out of range: the trajectory is empty."
            )
        return int(self.indices[k])

    def __getitem__(self, index):
        if isinstance(index, (numbers.Integral, np.integer)) and not isinstance(index, bool):
            self._check_open()
            return self._reader.read_frame(self._resolve(index))
        if isinstance(index, slice):
            if index.step == 0:
                raise InvalidInputError("A trajectory slice step cannot be zero. Use traj[::k] with k != 0.")
            return Trajectory(self._reader, path=self.path, format=self.format, options=self.options, indices=self.indices[index])
        arr = np.asarray(index)
        if arr.ndim == 1 and (arr.dtype.kind in "iu" or arr.size == 0):
            n = len(self.indices)
            bad = arr[(arr < -n) | (arr >= n)]
            if bad.size:
                raise FrameIndexError(
                    f"Frame index {int(bad[0])} is out of range for a trajectory of {n} frames (valid: {-n} .. {n - 1})."
                )
            return Trajectory(self._reader, path=self.path, format=self.format, options=self.options, indices=self.indices[arr.astype(np.int64)])
        if arr.ndim == 1 and arr.dtype == bool:
            if arr.shape != self.indices.shape:
                raise InvalidInputError(
                    f"A boolean frame mask must have shape ({len(self)},). Got shape {arr.shape} instead."
                )
            return Trajectory(self._reader, path=self.path, format=self.format, options=self.options, indices=self.indices[arr])
        raise InvalidInputError(
            f"Trajectory indices must be an int, a slice, or a 1-D array of ints or bools. Got {index!r} instead."
        )

    def __iter__(self) -> Iterator[Frame]:
        for k in range(len(self.indices)):
            self._check_open()
            yield self._reader.read_frame(int(self.indices[k]))

    # ------------------------------------------------------------------ logs
    def read_log(self, *, scalar_only: bool = True):
        """Per-frame logged quantities as a pandas DataFrame, one row per frame of this view.

        Columns: ``frame`` (index in the file), ``step``, then the file's logged
        quantities (GSD ``log/*`` chunks, named without the ``log/`` prefix). With
        ``scalar_only=False`` non-scalar quantities are included as object columns
        holding arrays. Readers without a log give ``frame``, ``step``, ``time`` and
        ``strain`` (this reads every frame: O(frames)).
        """
        import pandas as pd

        self._check_open()
        if hasattr(self._reader, "read_log"):
            data = self._reader.read_log(self.indices, scalar_only=scalar_only)
            return pd.DataFrame(data)
        rows = []
        for k in self.indices:
            f = self._reader.read_frame(int(k))
            rows.append({"frame": int(k), "step": f.step, "time": f.time, "strain": f.strain})
        return pd.DataFrame(rows, columns=["frame", "step", "time", "strain"])

    def frame_log(self, index: int) -> dict:
        """All logged quantities of one frame as a dict name -> array (per-particle ones filtered like the frame)."""
        self._check_open()
        k = self._resolve(index)
        if hasattr(self._reader, "frame_log"):
            return self._reader.frame_log(k)
        return {}

    # ------------------------------------------------------------------ resource handling
    def _check_open(self):
        if getattr(self._reader, "closed", False):
            raise InvalidInputError(f"The trajectory {self.path or ''!r} is closed; open it again with gelnet.io.open.")

    def close(self) -> None:
        """Close the underlying file (idempotent)."""
        close = getattr(self._reader, "close", None)
        if close is not None:
            close()

    @property
    def closed(self) -> bool:
        return bool(getattr(self._reader, "closed", False))

    def __enter__(self) -> "Trajectory":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        where = f"{self.path!r}, " if self.path else ""
        return f"Trajectory({where}format={self.format!r}, n_frames={len(self)})"


def _check_options(spec, options) -> None:
    """InvalidInputError naming the reader's options when ``options`` has a keyword its opener does not take."""
    import inspect

    try:
        params = inspect.signature(spec.opener).parameters
    except (TypeError, ValueError):  # a builtin or C opener: let it check its own keywords
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    takes = [n for n, p in params.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)][1:]
    unknown = sorted(set(options) - set(takes))
    if unknown:
        raise InvalidInputError(f"The {spec.name!r} reader takes no option {', '.join(map(repr, unknown))}. Its "
                                f"options: {', '.join(takes) or 'none'} (docs/io.md).")


def open(path, format: str | None = None, **options) -> Trajectory:  # noqa: A001 - the public name is fixed by DESIGN.md
    """Open a trajectory file (or a table) as a lazy :class:`Trajectory` of Frames.

    Parameters
    ----------
    path : str, os.PathLike, or object
        A file name, or an in-memory source a reader accepts: a pandas DataFrame
        (table reader), an open ``gsd.hoomd.HOOMDTrajectory``, an MDAnalysis
        ``Universe``, or an ``mdtraj.Trajectory``.
    format : str, optional
        A name from :func:`known_formats` (``"gsd"``, ``"mdanalysis"``, ``"mdtraj"``,
        ``"table"``, or a plugin's). Default: sniff the file's content (magic bytes),
        then its extension.
    **options
        Reader options, e.g. ``radius=`` (float or mapping type name -> radius),
        ``box=`` (a :class:`~gelnet.Box` or HOOMD's six numbers), ``solvent=`` /
        ``keep_solvent=`` (GSD), ``topology=`` (MDAnalysis, mdtraj), ``columns=`` and
        ``scale=`` (tables). See docs/io.md for each reader's options.

    Returns
    -------
    Trajectory

    Raises
    ------
    UnknownFormatError
        When no reader claims the file or ``format`` is not registered (the message
        lists the known formats).
    MissingDependencyError
        When the reader needs an optional package that is not installed.
    CorruptFileError
        When the file is truncated or not of the stated format.

    Examples
    --------
    >>> import gelnet.io  # doctest: +SKIP
    >>> with gelnet.io.open("gel.gsd") as traj:  # doctest: +SKIP
    ...     last = traj[-1]
    ...     every_tenth = traj[::10]
    """
    fmt, source = _resolve_source(path, format)
    spec = get_reader(fmt)
    _check_options(spec, options)
    reader = spec.opener(source, **options)
    return Trajectory(
        reader, path=source if isinstance(source, (str, os.PathLike)) else None, format=spec.name, options=options
    )


def read_frame(path, index: int = -1, format: str | None = None, **options) -> Frame:
    """Read one frame (default: the last) of a file; shorthand for ``open(...)[index]``.

    Parameters
    ----------
    path, format, **options
        As for :func:`open`.
    index : int
        Frame index; negative values count from the end.

    Returns
    -------
    Frame
    """
    with open(path, format, **options) as traj:
        return traj[index]


def _resolve_source(path, format):
    if isinstance(path, (str, os.PathLike)):
        source = os.fspath(path)
        check_input_file(source)
        fmt = format if format is not None else detect_format(source)
        return fmt, source
    mod = type(path).__module__ or ""
    if format is None:
        if mod.startswith("pandas"):
            format = "table"
        elif mod.startswith("gsd"):
            format = "gsd"
        elif mod.startswith("MDAnalysis"):
            format = "mdanalysis"
        elif mod.startswith("mdtraj"):
            format = "mdtraj"
        else:
            raise _unknown(
                f"gelnet.io.open takes a path or an in-memory source (DataFrame, gsd trajectory, MDAnalysis Universe, "
                f"mdtraj Trajectory). Got {type(path).__name__}."
            )
    return format, path
