"""The reader registry: a decorator, entry points, and format detection."""

from __future__ import annotations

import builtins
import os
import warnings
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import GelnetWarning, InvalidInputError, MissingFileError, NotAFileError, UnknownFormatError
from ..lib.optional import require  # io's name for it (readers import it from here)

__all__ = ["register_reader", "known_formats", "detect_format", "get_reader", "ReaderSpec", "require", "check_input_file"]

ENTRY_POINT_GROUP = "gelnet.readers"
_SNIFF_BYTES = 4096


@dataclass(frozen=True)
class ReaderSpec:
    """One registered reader.

    Attributes
    ----------
    name : str
        The format name users pass as ``format=``.
    opener : callable
        ``opener(source, **options)`` returning a reader object with ``__len__``,
        ``read_frame(index) -> Frame`` and ``close()`` (optionally ``read_log(indices)``
        and ``frame_log(index)``).
    extensions : tuple of str
        Lower-case file suffixes without the dot (``"gsd"``, ``"tar.gz"``).
    sniff : callable or None
        ``sniff(head: bytes) -> bool`` on the first 4096 bytes of the file.
    """

    name: str
    opener: Callable[..., Any]
    extensions: tuple = ()
    sniff: Callable[[bytes], bool] | None = None


_READERS: dict[str, ReaderSpec] = {}
_ALIASES: dict[str, str] = {}
_entry_points_loaded = False


def register_reader(name: str, *, extensions=(), sniff: Callable[[bytes], bool] | None = None, aliases=()):
    """Register a reader under a format name (decorator).

    Parameters
    ----------
    name : str
        Format name, used by ``gelnet.io.open(path, format=name)``.
    extensions : sequence of str, keyword-only
        File suffixes (without the dot, case-insensitive) this reader claims. The first
        reader registered for a suffix wins; ``format=`` overrides.
    sniff : callable, keyword-only
        ``sniff(head: bytes) -> bool``, shown the first 4096 bytes of the file. Content
        sniffing is tried before extensions, so make it strict (magic bytes).
    aliases : sequence of str, keyword-only
        Other names accepted by ``format=``.

    Returns
    -------
    decorator
        Registers and returns the decorated opener unchanged. The opener is called as
        ``opener(source, **options)`` and returns a reader with ``__len__``,
        ``read_frame(index) -> Frame`` and ``close()``.

    Notes
    -----
    Third-party packages register readers through the entry-point group
    ``gelnet.readers``: ``myformat = mypkg.reader:open_myformat``. Entry points are loaded
    on the first call of :func:`gelnet.io.open` (not on import); loading imports the
    module, so ``@register_reader`` decorators in it run, and an entry point whose
    object is not registered by then is registered under the entry-point name
    (usable with ``format=``).

    Examples
    --------
    >>> from gelnet.io import register_reader
    >>> @register_reader("myxyz", extensions=("myxyz",))  # doctest: +SKIP
    ... def open_myxyz(path, **options):
    ...     return MyReader(path, **options)
    """
    if not isinstance(name, str) or not name:
        raise InvalidInputError(f"The 'name' parameter of register_reader must be a non-empty str. Got {name!r} instead.")
    if sniff is not None and not callable(sniff):
        raise InvalidInputError(f"The 'sniff' parameter of register_reader must be callable or None. Got {sniff!r} instead.")
    if isinstance(extensions, str):
        extensions = (extensions,)
    exts = tuple(str(e).lower().lstrip(".") for e in extensions)

    def decorator(opener):
        if not callable(opener):
            raise InvalidInputError(
                f"register_reader({name!r}) must decorate a callable opener(source, **options). Got {opener!r}."
            )
        _READERS[name.lower()] = ReaderSpec(name.lower(), opener, exts, sniff)
        for alias in aliases:
            _ALIASES[str(alias).lower()] = name.lower()
        return opener

    return decorator


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name.lower() in _READERS:
            continue
        try:
            obj = ep.load()
        except Exception as exc:  # a broken plugin must not break the built-in readers
            warnings.warn(
                f"The gelnet reader plugin {ep.name!r} ({ep.value}) failed to load: {exc!r}. It is skipped.",
                GelnetWarning,
                stacklevel=3,
            )
            continue
        registered = any(spec.opener is obj for spec in _READERS.values())
        if not registered and callable(obj):
            register_reader(ep.name, extensions=getattr(obj, "extensions", ()), sniff=getattr(obj, "sniff", None))(obj)


def known_formats() -> list[str]:
    """Sorted names of every registered format (built-in readers and ``gelnet.readers`` plugins)."""
    _load_entry_points()
    return sorted(_READERS)


def _unknown(what: str) -> UnknownFormatError:
    listed = ", ".join(known_formats())
    return UnknownFormatError(f"{what} Known formats: {listed}. Pass format= with one of them.")


def get_reader(fmt: str) -> ReaderSpec:
    """The :class:`ReaderSpec` for a format name or alias; UnknownFormatError listing the known ones."""
    _load_entry_points()
    if not isinstance(fmt, str):
        raise _unknown(f"The 'format' parameter of gelnet.io.open must be a str. Got {fmt!r} instead.")
    key = fmt.lower()
    key = _ALIASES.get(key, key)
    if key not in _READERS:
        raise _unknown(f"No gelnet reader is registered for format {fmt!r}.")
    return _READERS[key]


def _suffixes(path: str) -> list[str]:
    base = os.path.basename(path).lower()
    parts = base.split(".")[1:]
    # longest compound suffix first: "a.tar.gz" -> ["tar.gz", "gz"]
    return [".".join(parts[k:]) for k in range(len(parts))]


def detect_format(path) -> str:
    """Detect the format of a file: sniff its content first, then its extension.

    Raises FileNotFoundError when the path does not exist and UnknownFormatError when
    no reader claims the file.
    """
    _load_entry_points()
    path = os.fspath(path)
    check_input_file(path)
    head = b""
    if os.path.isfile(path):
        with builtins.open(path, "rb") as fh:
            head = fh.read(_SNIFF_BYTES)
    for spec in _READERS.values():
        if spec.sniff is None or not head:
            continue
        try:
            if spec.sniff(head):
                return spec.name
        except Exception:  # a sniffer that chokes on foreign bytes just does not claim the file
            continue
    for suffix in _suffixes(path):
        for spec in _READERS.values():
            if suffix in spec.extensions:
                return spec.name
    raise _unknown(f"Cannot tell the format of {path!r} from its content or its extension.")


def check_input_file(path) -> None:
    """MissingFileError when ``path`` does not exist, NotAFileError when it is a directory."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise MissingFileError(f"No such file: {path!r}. Check the path (a relative path starts in the working directory).")
    if os.path.isdir(path):
        raise NotAFileError(
            f"{path!r} is a directory, not a trajectory or table file: give a file inside it (e.g. its .gsd)."
        )
