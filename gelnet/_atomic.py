"""Atomic output: every file and output directory gelnet writes goes through this module.

- A **file** is written to a temporary file in the same folder (created with the permissions a plain
  ``open()`` would give, 0666 less the umask), then renamed over the target with ``os.replace``: an
  interrupted run leaves the old file or the new one, never half of one (:func:`atomic_path`,
  :func:`write_text`, :func:`write_table`; :func:`gelnet.io.write_gsd` and the cache use it too).
- An **output directory** (``gelnet analyze --out``, ``gelnet report --out``) is written into a hidden sibling
  temporary directory, which replaces the destination only once every file is in it
  (:func:`atomic_directory`): an interrupted run leaves the earlier output untouched (or no output), never a
  partial directory or a mix of two runs. The last file written is ``manifest.json`` (name, size and SHA-256
  of every file), which readers such as ``gelnet report`` check (:func:`check_manifest`).
- Destinations are checked before any work (:func:`check_output_file`, :func:`check_output_dir`), so that a
  long analysis never fails at its last step because ``--out`` names a file.

Tests interrupt the writers through the private ``_fault_hook`` (a callable taking a short description of the
point reached, which may raise); it is ``None`` in normal use.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import CorruptFileError, OutputError

__all__ = [
    "atomic_path",
    "atomic_directory",
    "write_text",
    "write_table",
    "check_output_file",
    "check_output_dir",
    "check_manifest",
    "MANIFEST",
    "TABLE_SUFFIXES",
]

MANIFEST = "manifest.json"
#: Suffixes :func:`write_table` writes (anything else is refused, never silently written as CSV).
TABLE_SUFFIXES = (".csv", ".tsv", ".parquet")

#: Private test hook: called as ``_fault_hook(point)`` at every write step; may raise (KeyboardInterrupt).
_fault_hook = None


def _fault_point(point: str) -> None:
    if _fault_hook is not None:
        _fault_hook(point)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _temp_beside(path: Path, suffix: str = ".tmp") -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    # mkstemp creates the file 0600; give it the permissions a plain open() would (0666 less the umask), so
    # results written atomically are as readable as any other output (shared group folders on clusters).
    os.fchmod(fd, 0o666 & ~_umask())
    os.close(fd)
    return tmp


@contextmanager
def atomic_path(path, *, suffix: str = ".tmp"):
    """Context manager yielding a temporary path beside ``path``; on success it is renamed over ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        The destination file. Its folder is created if needed.
    suffix : str
        Suffix of the temporary name (some writers need the real one, e.g. ``".npz"``).

    Yields
    ------
    pathlib.Path
        An existing empty file with the permissions of a plain ``open()``; write the content there. On any
        exception (KeyboardInterrupt included) it is removed and ``path`` is left as it was.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "x.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("hello")
    >>> target.read_text()
    'hello'
    """
    path = Path(path)
    tmp = _temp_beside(path, suffix)
    try:
        yield Path(tmp)
        _fault_point(f"replace {path.name}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write(text)


def write_table(df, path) -> None:
    """Write a DataFrame atomically: parquet for ``.parquet``, tab-separated for ``.tsv``, CSV for ``.csv``.

    Raises
    ------
    OutputError
        Any other suffix (``.xlsx`` is not silently written as CSV).
    """
    path = Path(path)
    _table_suffix(path)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".parquet":
            df.to_parquet(tmp, index=False)
        else:
            df.to_csv(tmp, index=False, sep="\t" if path.suffix.lower() == ".tsv" else ",")


def _table_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise OutputError(
            f"Cannot write a table to '{path}': gelnet writes {', '.join(TABLE_SUFFIXES)} tables, not "
            f"{suffix or 'files without a suffix'}. Name the output with one of those suffixes."
        )
    return suffix


def _writable_ancestor(path: Path, what: str) -> None:
    """OutputError unless the nearest existing ancestor of ``path`` is a writable directory."""
    p = path.absolute().parent
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise OutputError(f"Cannot write {what} '{path}': '{p}' is a file, not a directory. Choose another path.")
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(f"Cannot write {what} '{path}': the directory '{p}' is not writable. Choose another path.")


def check_output_file(path, *, table: bool = False) -> Path:
    """Check a destination file before any work: not a directory, in a writable place, a known table suffix.

    Raises
    ------
    OutputError
        With a message naming the fix.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"The output '{path}' is a directory; give a file name (e.g. '{path / 'bonds.csv'}').")
    if table:
        _table_suffix(path)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"The output file '{path}' exists and is not writable. Choose another path.")
    _writable_ancestor(path, "the file")
    return path


def check_output_dir(path, *, owned: tuple = (), owned_suffixes: tuple = ()) -> Path:
    """Check an output directory before any work.

    The destination may be absent, an empty directory, or an earlier output of the same writer (a directory
    holding its ``manifest.json`` and only files that manifest lists, each an ``owned`` name or with one of
    ``owned_suffixes``), which is replaced as a whole. Anything else is refused, so that no user file is ever
    deleted (a user's own .png or .csv in a directory without a manifest included).

    Raises
    ------
    OutputError
        The path is a file, holds files gelnet did not write, or is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(
            f"The output '{path}' is an existing file, but an output directory is needed. Remove it or give "
            f"another --out."
        )
    if path.is_dir():
        entries = list(path.iterdir())
        listed_files = _manifest_files(path) if entries else set()
        foreign = sorted(
            e.name for e in entries
            if not (e.is_file() and (e.name == MANIFEST or (
                e.name in listed_files and (e.name in owned or e.name.endswith(tuple(owned_suffixes)))))))
        if foreign:
            listed = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            why = ("" if (path / MANIFEST).is_file() else
                   f" (it has no {MANIFEST}, so it is no earlier gelnet output of this kind)")
            raise OutputError(
                f"The output directory '{path}' holds files gelnet did not write ({listed}){why}; it is replaced as a "
                f"whole, so give an empty or new directory as --out."
            )
    _writable_ancestor(path / "x", "the directory")
    return path


def _manifest_files(directory: Path) -> set:
    """Names listed in a directory's manifest.json (empty when it has none or it is not a gelnet manifest)."""
    try:
        return set(dict(json.loads((directory / MANIFEST).read_text())["files"]))
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return set()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_manifest(directory: Path, writer: str) -> None:
    from ._version import __version__

    files = {}
    for f in sorted(directory.iterdir()):
        if f.is_file() and f.name != MANIFEST:
            files[f.name] = {"bytes": f.stat().st_size, "sha256": _sha256(f)}
    write_text(directory / MANIFEST, json.dumps({"writer": writer, "gelnet": __version__, "files": files}, indent=1))


def check_manifest(directory, *, required: bool = False) -> dict | None:
    """Check the ``manifest.json`` of an output directory: every file listed is there, with its size and digest.

    Returns the manifest (None when there is none and ``required`` is False: outputs of gelnet < 0.9).

    Raises
    ------
    CorruptFileError
        A listed file is missing or differs, or the manifest itself is damaged.
    """
    directory = Path(directory)
    f = directory / MANIFEST
    if not f.is_file():
        if required:
            raise CorruptFileError(f"'{directory}' has no {MANIFEST}: it is incomplete. Write it again.")
        return None
    try:
        manifest = json.loads(f.read_text())
        files = dict(manifest["files"])
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise CorruptFileError(f"'{f}' is damaged (not a gelnet manifest). Write the directory again.") from None
    for name, meta in files.items():
        p = directory / name
        if not p.is_file() or p.stat().st_size != meta.get("bytes") or _sha256(p) != meta.get("sha256"):
            raise CorruptFileError(
                f"'{p}' is missing or differs from the {MANIFEST} of '{directory}': the directory was modified or "
                f"is incomplete. Write it again (e.g. rerun gelnet analyze with the same --out)."
            )
    return manifest


@contextmanager
def atomic_directory(path, *, writer: str = "gelnet"):
    """Context manager yielding a hidden temporary sibling of ``path``; on success it replaces ``path``.

    Write every output file into the yielded directory. On success a ``manifest.json`` is written last and the
    directory is moved into place (an earlier ``path`` is moved aside first, then deleted); on any exception
    (KeyboardInterrupt included) the temporary directory is deleted and ``path`` is left as it was. Check the
    destination first with :func:`check_output_dir`.

    Yields
    ------
    pathlib.Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    os.chmod(tmp, 0o777 & ~_umask())
    old = None
    try:
        yield tmp
        _fault_point("manifest")
        _write_manifest(tmp, writer)
        _fault_point("swap")
        if path.is_dir():
            try:
                os.rmdir(path)  # empty: nothing to keep
            except OSError:
                old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".old"))
                os.replace(path, old / "d")
        elif path.exists():
            raise OutputError(f"The output '{path}' became a file while gelnet was writing; nothing was replaced.")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            if not path.exists() and (old / "d").exists():
                os.replace(old / "d", path)  # the swap failed half-way: put the earlier output back
            shutil.rmtree(old, ignore_errors=True)
