"""Typed errors and warnings of gelnet.

Every error gelnet raises is a :class:`GelnetError` and also an instance of the
builtin exception a user would catch anyway (``ValueError`` for bad values,
``ImportError`` for a missing optional package, ...), so that
``except ValueError`` keeps working in code that does not know gelnet.
"""

from __future__ import annotations

__all__ = [
    "GelnetError",
    "InvalidInputError",
    "BoxTooSmallError",
    "EmptyNetworkError",
    "UnknownFormatError",
    "MissingDependencyError",
    "CorruptFileError",
    "FrameIndexError",
    "NotConvergedError",
    "GelnetWarning",
    "OverlapWarning",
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


class FrameIndexError(GelnetError, IndexError):
    """A frame index is outside the trajectory (``traj[i]`` with i >= len(traj) or i < -len(traj))."""


class NotConvergedError(GelnetError, RuntimeError):
    """An iterative method (minimiser, linear solver) did not reach its tolerance."""


class GelnetWarning(UserWarning):
    """Base class of gelnet's warnings."""


class OverlapWarning(GelnetWarning):
    """Particles overlap by more than half their summed radii (h < -(a_i + a_j)/2)."""
