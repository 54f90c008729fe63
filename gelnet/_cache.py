"""On-disk cache of the expensive analysis steps (EBC, clusters, modulus), keyed by input content and parameters.

A cache entry is one ``.npz`` file (``allow_pickle=False``: arrays of numbers, bools and
strings only, so that loading an entry never runs code) named by the SHA-256 of a
canonical JSON of

- the step name and gelnet's version (a new version never reads an old entry),
- the *input digest*: a hash of the frame's array bytes (positions, radii, type ids,
  box, periodicity), or for a whole trajectory file its absolute path, size and mtime,
- every parameter that changes the result (delta, seed, fraction, cluster options, ...).

Writes are atomic: the entry goes to a temporary file in the cache directory, then
``os.replace`` moves it into place, so concurrent writers (dask workers, several shells)
never leave a half-written entry and readers never see one.

Each entry stores the SHA-256 of its own content (``__sha256__``), checked on load. A damaged
entry (truncated or garbled file, content that does not match its digest, arrays that do not
fit the input) is a miss: one :class:`~gelnet.errors.CacheWarning` names the file, the step is
recomputed and the entry overwritten. A cache directory that cannot be written gives one
warning and the run goes on uncached.

The directory is, in order: the ``path`` given, ``$GELNET_CACHE_DIR``, or
``~/.cache/gelnet``. ``cache=False`` disables caching.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .errors import CacheWarning, InvalidInputError

__all__ = ["Cache", "default_cache_dir", "frame_digest", "file_digest", "resolve_cache", "content_digest"]


def default_cache_dir() -> Path:
    """``$GELNET_CACHE_DIR`` if set, else ``~/.cache/gelnet``."""
    env = os.environ.get("GELNET_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "gelnet"


def frame_digest(frame) -> str:
    """SHA-256 of a frame's content: positions, radii, type ids and names, box and periodicity (hex)."""
    h = hashlib.sha256()
    for arr in (frame.positions, frame.radii, frame.typeid):
        a = np.ascontiguousarray(arr)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps([list(map(str, frame.types)), list(frame.box.to_hoomd()), list(frame.box.periodic),
                         float(frame.strain)]).encode())
    return h.hexdigest()


def file_digest(path) -> str:
    """SHA-256 of a file's identity: absolute path, size and modification time (ns)."""
    p = Path(path).resolve()
    st = p.stat()
    return hashlib.sha256(json.dumps([str(p), st.st_size, st.st_mtime_ns]).encode()).hexdigest()


_DIGEST = "__sha256__"
_WARNED: set = set()


def _warn_once(what, message: str) -> None:
    key = str(what)
    if key in _WARNED:
        return
    _WARNED.add(key)
    warnings.warn(message, CacheWarning, stacklevel=3)


def content_digest(arrays: dict) -> str:
    """SHA-256 of a cache entry's content: every array's name, dtype, shape and bytes, in name order (hex)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(json.dumps([name, a.dtype.str, list(a.shape)]).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _canonical(obj: Any):
    """JSON-able, order-independent form of a parameter value."""
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return {"__array__": hashlib.sha256(np.ascontiguousarray(obj).tobytes()).hexdigest(), "shape": obj.shape,
                "dtype": str(obj.dtype)}
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    # potentials and other small objects: their class and public attributes
    attrs = {k: v for k, v in sorted(vars(obj).items()) if not k.startswith("_")} if hasattr(obj, "__dict__") else {}
    return {"__class__": f"{type(obj).__module__}.{type(obj).__qualname__}", **_canonical(attrs)}


class Cache:
    """A directory of cache entries (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike, optional
        Directory (created on first write). Default :func:`default_cache_dir`.
    enabled : bool
        A disabled cache misses every lookup and stores nothing.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> c = Cache(tempfile.mkdtemp())
    >>> key = c.key("demo", input="abc", params={"k": 1})
    >>> c.get(key) is None
    True
    >>> c.put(key, {"x": np.arange(3)})
    >>> c.get(key)["x"].tolist()
    [0, 1, 2]
    """

    def __init__(self, path=None, *, enabled: bool = True):
        self.path = Path(path).expanduser() if path is not None else default_cache_dir()
        self.enabled = bool(enabled)

    def __repr__(self) -> str:
        return f"Cache({str(self.path)!r}, enabled={self.enabled})"

    @staticmethod
    def key(step: str, *, input: str, params: dict | None = None) -> str:
        """Entry name: SHA-256 of (step, gelnet version, input digest, parameters)."""
        payload = json.dumps(
            {"step": step, "version": __version__, "input": input, "params": _canonical(params or {})},
            sort_keys=True,
        )
        return f"{step}-{hashlib.sha256(payload.encode()).hexdigest()[:40]}"

    def _file(self, key: str) -> Path:
        return self.path / f"{key}.npz"

    def get(self, key: str, *, check=None) -> dict | None:
        """The stored arrays of ``key`` (name -> ndarray), or None when absent, disabled or damaged.

        Parameters
        ----------
        key : str
            From :meth:`key`.
        check : callable, optional
            ``check(arrays) -> bool``: the caller's test that the entry fits its input (keys present, array
            lengths). An entry that fails it counts as damaged.

        Notes
        -----
        A damaged entry (unreadable, truncated or garbled ``.npz``, content that does not match its stored
        SHA-256 digest, an entry without a digest, or one that fails ``check``) is a miss: a
        :class:`~gelnet.errors.CacheWarning` naming the file is issued once per file and process, and the
        caller's :meth:`put` of the recomputed result overwrites it.
        """
        if not self.enabled:
            return None
        f = self._file(key)
        if not f.is_file():
            return None
        reason = None
        try:
            with open(f, "rb") as fh, np.load(fh, allow_pickle=False) as data:  # our handle: closed on any error
                arrays = {k: data[k] for k in data.files}
        except Exception as exc:  # noqa: BLE001 - zipfile, zlib, numpy and OS errors all mean "damaged"
            reason = f"unreadable ({type(exc).__name__}: {' '.join(str(exc).split())[:120]})"
        else:
            stored = arrays.pop(_DIGEST, None)
            if stored is None:
                reason = "it has no content digest"
            elif str(stored) != content_digest(arrays):
                reason = "its content does not match its digest"
            elif check is not None:
                try:
                    ok = bool(check(arrays))
                except (KeyError, IndexError, ValueError, TypeError):
                    ok = False
                if not ok:
                    reason = "its arrays do not fit the input (missing keys or wrong lengths)"
        if reason is None:
            return arrays
        _warn_once(f, f"The cache entry '{f}' is damaged ({reason}); it is recomputed and overwritten.")
        return None

    def put(self, key: str, arrays: dict) -> None:
        """Store name -> array (numbers, bools or strings) atomically under ``key``, with a content digest.

        A cache directory that cannot be created or written gives one
        :class:`~gelnet.errors.CacheWarning` and disables this cache (the run goes on uncached).
        """
        if not self.enabled:
            return
        from ._atomic import atomic_path

        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            with atomic_path(self._file(key), suffix=".tmp.npz") as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **arrays, **{_DIGEST: np.array(content_digest(arrays))})
        except OSError as exc:
            self.enabled = False
            _warn_once(self.path, f"The cache directory '{self.path}' cannot be written ({type(exc).__name__}: "
                                  f"{exc.strerror or exc}); running uncached. Pass --cache DIR (or cache=) with a "
                                  f"writable directory, or --no-cache.")

    def clear(self) -> int:
        """Remove every entry; returns how many were removed."""
        n = 0
        if self.path.is_dir():
            for f in self.path.glob("*.npz"):
                if not f.name.startswith("."):
                    f.unlink()
                    n += 1
        return n


def resolve_cache(cache, func: str) -> Cache:
    """``cache=True`` (default directory), ``False`` (disabled), a path, or a :class:`Cache`."""
    if isinstance(cache, Cache):
        return cache
    if cache is True:
        return Cache()
    if cache is False or cache is None:
        return Cache(enabled=False)
    if isinstance(cache, (str, os.PathLike)):
        return Cache(cache)
    raise InvalidInputError(
        f"The 'cache' parameter of {func} must be True, False, a directory path or a gelnet Cache. "
        f"Got {type(cache).__name__} instead."
    )
