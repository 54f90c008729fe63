"""Optional dependencies: import one, or raise a MissingDependencyError that names the pip package."""

from __future__ import annotations

import importlib

from ..errors import MissingDependencyError

__all__ = ["require"]


def require(module: str, package: str, feature: str, *, extra: str | None = None, hint: str = ""):
    """Import an optional module, or raise MissingDependencyError naming the pip package.

    Parameters
    ----------
    module : str
        The module to import (``"gsd.hoomd"``).
    package : str
        The pip package that provides it (``"gsd"``).
    feature : str
        What needs it, the start of the message (``"Reading GSD files"``).
    extra : str, optional
        gelnet's extra that installs it (``"dask"`` -> ``pip install 'gelnet[dask]'``); default ``gelnet[all]``.
    hint : str
        A sentence appended to the message (an alternative that needs nothing more).

    Examples
    --------
    >>> require("json", "json", "Reading JSON").__name__
    'json'
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{feature} needs the optional package {package!r}, which could not be imported ({exc}). "
            f"Install it with: pip install {package}  (or pip install 'gelnet[{extra or 'all'}]')."
            + (f" {hint}" if hint else "")
        ) from exc
