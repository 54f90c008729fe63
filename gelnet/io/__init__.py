"""Readers and writers: GSD (native), anything MDAnalysis or mdtraj reads, particle tables; a GSD writer.

``gelnet.io.open(path)`` picks a reader by the file's content (magic bytes), then its
extension; ``format=`` overrides. Optional packages (MDAnalysis, mdtraj, pyarrow) are
imported only when their reader runs. Third-party readers register with
:func:`register_reader` or the entry-point group ``gelnet.readers``.

Note that :func:`open` shadows the builtin inside this package; the package code uses
``builtins.open`` for plain files.
"""

from ._coerce import as_frame
from ._registry import known_formats, register_reader
from ._trajectory import Trajectory, open, read_frame
from ._write import write_gsd

# built-in readers register themselves (cheap: no optional package is imported here)
from . import _gsd, _mdanalysis, _mdtraj, _table  # noqa: E402,F401  isort: skip

__all__ = ["open", "read_frame", "write_gsd", "register_reader", "known_formats", "Trajectory", "as_frame"]
