"""Typed errors and warnings of gelnet.

Every error gelnet raises is a :class:`GelnetError` and also an instance of the
builtin exception a user would catch anyway (``ValueError`` for bad values,
``ImportError`` for a missing optional package, ...), so that
``except ValueError`` keeps working in code that does not know gelnet.
"""

from __future__ import annotations

__all__ = [
    "is_interrupt",
    "GelnetError",
    "InvalidInputError",
    "BoxTooSmallError",
    "EmptyNetworkError",
    "UnknownFormatError",
    "MissingDependencyError",
    "CorruptFileError",
    "MissingFileError",
    "NotAFileError",
    "OutputError",
    "FrameIndexError",
    "NotConvergedError",
    "GelnetWarning",
    "OverlapWarning",
    "CacheWarning",
    "ForceBalanceWarning",
]


class GelnetError(Exception):
    """Base class of every error raised by gelnet."""


class InvalidInputError(GelnetError, ValueError):
    """An argument has the wrong shape, type or value (NaN coordinates, negative radii, ...)."""


class BoxTooSmallError(InvalidInputError):
    """A periodic box is narrower than twice the interaction range, so minimum images are ambiguous."""


class EmptyNetworkError(InvalidInputError):
    """A network or frame has no particles or no bonds where some are needed."""


class UnknownFormatError(GelnetError, ValueError):
    """No reader is registered for the requested or detected file format."""


class MissingDependencyError(GelnetError, ImportError):
    """An optional package needed for this feature is not installed."""


class CorruptFileError(GelnetError, OSError):
    """A file exists but cannot be read: truncated, corrupt or not of the stated format."""


class MissingFileError(GelnetError, FileNotFoundError):
    """An input path does not exist."""


class NotAFileError(GelnetError, IsADirectoryError):
    """An input path is a directory where a file is needed."""


class OutputError(GelnetError, OSError):
    """An output destination cannot take the result: a file where a directory is needed (or the reverse), a
    suffix gelnet cannot write, a folder that cannot be created or written. Raised before any work is done."""


class FrameIndexError(GelnetError, IndexError):
    """A frame index is outside the trajectory (``traj[i]`` with i >= len(traj) or i < -len(traj))."""


class NotConvergedError(GelnetError, RuntimeError):
    """An iterative method (minimiser, linear solver) did not reach its tolerance."""


class GelnetWarning(UserWarning):
    """Base class of gelnet's warnings."""


class OverlapWarning(GelnetWarning):
    """Particles overlap by more than half their summed radii (h < -(a_i + a_j)/2)."""


class CacheWarning(GelnetWarning):
    """A cache entry was damaged (and is recomputed) or the cache directory cannot be written (the run goes on uncached)."""


class ForceBalanceWarning(GelnetWarning):
    """A frame is far from force balance, so a modulus computed on it as it is is not the athermal modulus."""


def is_interrupt(exc) -> bool:
    """Whether ``exc`` is, or was caused by, a KeyboardInterrupt (numba wraps one in a SystemError)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
