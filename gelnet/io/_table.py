"""Table reader for confocal microscopy: CSV/TSV/whitespace/parquet files and pandas DataFrames.

trackpy output (x, y, z, frame, particle, size, ...) and TrackMate spot tables
(POSITION_X/Y/Z, FRAME, TRACK_ID, RADIUS) are recognised without configuration.
"""

from __future__ import annotations

import numbers
import os
import warnings
from collections.abc import Mapping

import numpy as np

from .._validation import check_float
from ..box import Box
from ..errors import CorruptFileError, EmptyNetworkError, GelnetWarning, InvalidInputError
from ..frame import Frame
from ._common import resolve_box, resolve_radius, type_table
from ._registry import register_reader, require

__all__ = ["frames_from_dataframe", "TableReader", "read_table", "COLUMN_CANDIDATES"]

#: Column names recognised automatically (compared case-insensitively), in order of preference.
COLUMN_CANDIDATES = {
    "x": ("x", "position_x", "pos_x", "x_um"),
    "y": ("y", "position_y", "pos_y", "y_um"),
    "z": ("z", "position_z", "pos_z", "z_um"),
    "frame": ("frame", "frame_id", "t_index"),
    "id": ("particle", "track_id", "id", "particle_id"),
    "radius": ("radius", "r", "rad"),
    "type": ("type", "species", "typeid", "label_type"),
    "time": ("time", "position_t"),
}
FIELDS = ("x", "y", "z", "frame", "id", "radius", "type")
_PARQUET_MAGIC = b"PAR1"


def _sniff_parquet(head: bytes) -> bool:
    return head[:4] == _PARQUET_MAGIC


def _leading_comments(path: str, limit: int = 10_000) -> int:
    """Number of lines at the top of a text file that start with ``#`` (comment lines before the header)."""
    n = 0
    with __import__("builtins").open(path, "rb") as fh:
        for line in fh:
            if n >= limit or not line.lstrip().startswith(b"#"):
                break
            n += 1
    return n


def read_table(path, *, sep=None, **read_kwargs):
    """Read a CSV (``,``), TSV (tab), whitespace-separated or parquet file into a DataFrame.

    The separator follows the suffix (.csv: comma, .tsv/.tab: tab, .txt/.dat: runs of
    whitespace, anything else: sniffed by pandas) unless ``sep=`` is given; parquet
    needs pyarrow. Lines starting with ``#`` before the header are skipped (comment
    blocks written by microscope software).

    Raises
    ------
    EmptyNetworkError
        The file is empty (0 bytes, or comments only).
    CorruptFileError
        The file cannot be parsed as a table (ragged rows, binary data, a truncated
        parquet file).
    """
    import pandas as pd

    path = os.fspath(path)
    with __import__("builtins").open(path, "rb") as fh:
        head = fh.read(4)
    suffix = path.rsplit(".", 1)[-1].lower() if "." in os.path.basename(path) else ""
    if head == _PARQUET_MAGIC or suffix in ("parquet", "pq"):
        require("pyarrow", "pyarrow", "Reading parquet tables")
        if not head:
            raise EmptyNetworkError(f"The table file {path!r} is empty (0 bytes); it holds no frames. Re-export it.")
        try:
            return pd.read_parquet(path, **read_kwargs)
        except (OSError, ValueError, TypeError) as exc:
            raise CorruptFileError(
                f"Could not read {path!r} as a parquet table ({type(exc).__name__}: {_first_line(exc)}): the file is "
                f"truncated or not parquet. Re-export it, or pass format= if it is another format."
            ) from None
    if not head:
        raise EmptyNetworkError(f"The table file {path!r} is empty (0 bytes); it holds no frames. Re-export it.")
    kwargs = dict(read_kwargs)
    if "skiprows" not in kwargs and "comment" not in kwargs:
        n_comments = _leading_comments(path)
        if n_comments:
            kwargs["skiprows"] = n_comments
    if sep is None:
        sep = {"csv": ",", "tsv": "\t", "tab": "\t", "txt": r"\s+", "dat": r"\s+"}.get(suffix)
    try:
        if sep is None:
            return pd.read_csv(path, sep=None, engine="python", **kwargs)
        return pd.read_csv(path, sep=sep, **kwargs)
    except pd.errors.EmptyDataError:
        raise EmptyNetworkError(
            f"The table file {path!r} has no header and no rows (only blank or '#' comment lines); it holds no frames."
        ) from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError, _csv_error()) as exc:
        raise CorruptFileError(
            f"Could not parse {path!r} as a {'table' if sep is None else repr(sep) + '-separated table'} "
            f"({type(exc).__name__}: {_first_line(exc)}). Check the separator (pass sep=) or that the file is "
            f"a text table at all."
        ) from None


def _csv_error():
    import csv

    return csv.Error


def _first_line(exc) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else ""


def _find_columns(df, columns) -> dict[str, str]:
    found = [str(c) for c in df.columns]
    mapping: dict[str, str] = {}
    if columns is not None:
        if not isinstance(columns, Mapping):
            raise InvalidInputError(
                f"The 'columns' parameter of the table reader must be a mapping field -> column name with fields "
                f"{list(FIELDS)}. Got {columns!r} instead."
            )
        unknown = sorted(set(columns) - set(FIELDS) - {"time"})
        if unknown:
            raise InvalidInputError(
                f"The 'columns' parameter of the table reader has unknown fields {unknown}; the fields are "
                f"{list(FIELDS) + ['time']}."
            )
        missing = sorted(str(v) for v in columns.values() if str(v) not in found)
        if missing:
            raise InvalidInputError(
                f"The table has no columns {missing} (named in columns=). Columns found: {found}."
            )
        mapping.update({k: str(v) for k, v in columns.items()})
    lower = {c.lower(): c for c in reversed(found)}  # first occurrence wins
    for field, candidates in COLUMN_CANDIDATES.items():
        if field in mapping:
            continue
        for cand in candidates:
            if cand in lower and lower[cand] not in mapping.values():
                mapping[field] = lower[cand]
                break
    missing = [f for f in ("x", "y", "z") if f not in mapping]
    if missing:
        hint = ""
        if len(found) == 1 and any(ch in found[0] for ch in ",;\t "):
            hint = " The single column name suggests a wrong separator: pass sep= (e.g. sep=',')."
        raise InvalidInputError(
            f"The table lacks the position columns {missing}. Columns found: {found}. Name them with "
            f"columns={{'x': ..., 'y': ..., 'z': ...}} (recognised automatically: x/y/z, POSITION_X/Y/Z).{hint}"
        )
    return mapping


#: Bounds of ``scale=`` and ``radius_scale=``: voxel sizes from fm to Pm in any unit are plausible; values outside
#: are typos (1e300) that would overflow or underflow the positions.
SCALE_RANGE = (1e-15, 1e15)


def _scale(scale, name: str = "scale") -> np.ndarray:
    lo, hi = SCALE_RANGE
    if scale is None:
        return np.ones(3)
    if isinstance(scale, numbers.Real) and not isinstance(scale, bool):
        return np.full(3, check_float(scale, name, "the table reader", low=lo, high=hi))
    try:
        arr = np.asarray(scale, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.full(1, np.nan)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < lo) or np.any(arr > hi):
        raise InvalidInputError(
            f"The {name!r} parameter of the table reader must be a float or three floats in [{lo:g}, {hi:g}] (voxel "
            f"size along x, y, z). Got {scale!r} instead."
        )
    return arr


def _scaled(values: np.ndarray, factor, what: str) -> np.ndarray:
    """``values * factor`` or InvalidInputError when the product overflows or underflows."""
    with np.errstate(over="ignore", under="ignore"):
        out = values * factor
    if not np.all(np.isfinite(out)):
        raise InvalidInputError(
            f"Multiplying the table's {what} by the scale overflows float64 (largest |value| "
            f"{np.abs(values).max():.3g}, scale {np.max(factor):.3g}). Check scale= and the file's units."
        )
    nonzero = values != 0
    if np.any(nonzero & (out == 0)):
        raise InvalidInputError(
            f"Multiplying the table's {what} by the scale underflows float64 to 0 (smallest |value| "
            f"{np.abs(values[nonzero]).min():.3g}, scale {np.min(factor):.3g}). Check scale= and the file's units."
        )
    return out


_NUMERIC_KINDS = "iuf"


def _check_dtype(df, column: str, field: str) -> None:
    """Refuse columns whose dtype pandas would silently turn into numbers (dates, bools, complex, categories)."""
    dtype = df[column].dtype
    kind = getattr(dtype, "kind", "O")
    if kind in _NUMERIC_KINDS or kind in "OSU" or str(dtype) in ("string", "str"):
        return
    raise InvalidInputError(
        f"The table column {column!r} ({field}) has dtype {dtype}, not numbers: gelnet will not convert "
        f"{'dates' if kind in 'mM' else 'booleans' if kind == 'b' else str(dtype)} into {field} values. Pick the "
        f"right column with columns={{{field!r}: ...}} or convert it to numbers first."
    )


class _Table:
    """A table prepared once; frames are built on demand."""

    def __init__(self, df, *, radius=None, columns=None, scale=None, box=None, radius_scale: float = 1.0):
        import pandas as pd

        if len(df) == 0:
            raise EmptyNetworkError(f"The table has no rows, so it holds no frames. Columns found: {[str(c) for c in df.columns]}.")
        cols = _find_columns(df, columns)
        self.columns = cols
        for field in ("x", "y", "z", "frame", "id", "radius", "time"):
            if field in cols and not (field == "radius" and radius is not None):
                _check_dtype(df, cols[field], field)
        # TrackMate CSV exports repeat the header as 3 extra rows (names, short names, units): drop
        # leading rows whose positions are not numbers
        xyz = np.stack([pd.to_numeric(df[cols[a]], errors="coerce").to_numpy(dtype=np.float64) for a in "xyz"], axis=1)
        lead = 0
        while lead < min(3, len(df)) and np.all(np.isnan(xyz[lead])) and any(
            isinstance(df[cols[a]].iloc[lead], str) for a in "xyz"
        ):
            lead += 1
        if lead:
            df = df.iloc[lead:]
            xyz = xyz[lead:]
            if len(df) == 0:
                raise EmptyNetworkError("The table has only header rows, so it holds no frames.")
        bad = np.flatnonzero(~np.all(np.isfinite(xyz), axis=1))
        if bad.size:
            rows = df.index[bad[:5]].tolist()
            raise InvalidInputError(
                f"The table has {bad.size} rows with NaN, infinite or non-numeric coordinates in columns "
                f"{[cols[a] for a in 'xyz']} (first rows: {rows}). Drop or repair them before reading."
            )
        self.positions = _scaled(xyz, _scale(scale), "positions")

        def numeric(field, dtype=np.float64):
            values = pd.to_numeric(df[cols[field]], errors="coerce").to_numpy(dtype=np.float64)
            nbad = np.flatnonzero(~np.isfinite(values))
            if nbad.size:
                raise InvalidInputError(
                    f"The table column {cols[field]!r} ({field}) has {nbad.size} missing or non-numeric values "
                    f"(first rows: {df.index[nbad[:5]].tolist()}). Drop those rows or pick another column with columns=."
                )
            if dtype is not np.float64:
                frac = np.flatnonzero(values != np.round(values))
                if frac.size:
                    raise InvalidInputError(
                        f"The table column {cols[field]!r} ({field}) must hold integers, but {frac.size} values are not "
                        f"(first: {float(values[frac[0]])!r} in row {df.index[frac[0]]!r}); rounding them would silently merge "
                        f"{'frames' if field == 'frame' else 'particles'}. Pick the right column with columns=."
                    )
                if np.any(np.abs(values) > 2.0**53):
                    raise InvalidInputError(
                        f"The table column {cols[field]!r} ({field}) has values beyond 2**53, which float64 cannot "
                        f"hold as exact integers. Pick the right column with columns=."
                    )
                return values.astype(dtype)
            return values

        n = len(df)
        self.frame_values = numeric("frame", np.int64) if "frame" in cols else np.zeros(n, dtype=np.int64)
        self.ids = numeric("id", np.int64) if "id" in cols else None
        self.time = numeric("time") if "time" in cols else None
        if "type" in cols:
            self.typeid, self.types = type_table(df[cols["type"]].astype(str).to_numpy())
        else:
            self.typeid, self.types = np.zeros(n, dtype=np.int64), ("A",)
        names = np.asarray(self.types, dtype=object)[self.typeid].astype(str)
        radii = resolve_radius(radius, names, "the table reader")
        if radii is None:
            if "radius" not in cols:
                hint = (
                    " trackpy's 'size' column is a radius of gyration of the brightness, not the particle radius; "
                    "use columns={'radius': 'size'} only if you know it is."
                    if any(str(c).lower() == "size" for c in df.columns)
                    else ""
                )
                raise InvalidInputError(
                    f"The table has no radius column (recognised: radius, RADIUS, r). Columns found: "
                    f"{[str(c) for c in df.columns]}. Pass radius= (a float, or a mapping type name -> radius) or "
                    f"columns={{'radius': ...}}.{hint}"
                )
            radii = _scaled(numeric("radius"), _scale(radius_scale, "radius_scale")[0], "radii")
        self.radii = radii
        self.box = resolve_box(box, "the table reader")
        if self.box is None:
            self.box = Box.bounding(self.positions)
        self.frame_numbers = np.unique(self.frame_values)
        self._read = set()  # frames read so far: particle matching by row order is warned about at the second
        order = np.argsort(self.frame_values, kind="stable")
        starts = np.searchsorted(self.frame_values[order], self.frame_numbers)
        self._groups = np.split(order, starts[1:])
        for k, rows in enumerate(self._groups):
            if self.ids is not None:
                ids = np.sort(self.ids[rows])
                if np.any(ids[1:] == ids[:-1]):
                    raise InvalidInputError(
                        f"The table's id column {cols['id']!r} repeats ids within frame {self.frame_numbers[k]}; ids "
                        f"must identify one particle per frame (TrackMate spots outside tracks have no TRACK_ID: "
                        f"drop them or use columns={{'id': 'ID'}})."
                    )

    def __len__(self) -> int:
        return len(self.frame_numbers)

    def frame(self, k: int) -> Frame:
        rows = self._groups[k]
        if self.ids is None and k not in self._read and len(self._read) == 1:
            warnings.warn(
                f"This table has {len(self.frame_numbers)} frames and no particle id column (recognised, any case: "
                f"particle, track_id, id, particle_id): gelnet matches particles between frames by their order within each frame. "
                f"That is right for a simulation dump listing every particle in the same order, and wrong for tracked "
                f"or unsorted spots (bond survival, D2min and --reference would pair different particles). Pass "
                f"columns={{'id': <column>}} to name the id column.",
                GelnetWarning, stacklevel=3,
            )
        self._read.add(k)
        # sort particles by id so that index i is the same particle in every frame when ids are given
        if self.ids is not None:
            rows = rows[np.argsort(self.ids[rows], kind="stable")]
        time = float(self.time[rows[0]]) if self.time is not None and len(rows) else 0.0
        return Frame(
            self.positions[rows],
            self.radii[rows],
            self.box,
            typeid=self.typeid[rows],
            types=self.types,
            ids=None if self.ids is None else self.ids[rows],
            step=int(self.frame_numbers[k]),
            time=time,
        )


def frames_from_dataframe(df, radius=None, *, columns=None, scale=None, box=None, radius_scale: float = 1.0) -> list[Frame]:
    """Convert a particle table (one row per particle and frame) into a list of Frames.

    Parameters
    ----------
    df : pandas.DataFrame
        Columns for x, y, z (required), and optionally frame, id, radius, type, time.
        trackpy (x, y, z, frame, particle) and TrackMate (POSITION_X/Y/Z, FRAME,
        TRACK_ID, RADIUS, POSITION_T) names are recognised case-insensitively.
    radius : float, mapping type name -> float, or None
        Radii instead of a radius column (overrides the column).
    columns : mapping, keyword-only
        Field -> column name for any of x, y, z, frame, id, radius, type, time.
    scale : float or (3,) floats, keyword-only
        Voxel size per axis; positions are multiplied by it (z often differs).
    box : Box or six numbers, keyword-only
        A periodic box. Default: open boundaries, one bounding box
        (:meth:`Box.bounding`) of all positions of all frames, so nothing wraps.
    radius_scale : float, keyword-only
        Factor applied to a radius column (e.g. pixels -> um); ``scale`` applies to
        positions only.

    Returns
    -------
    list of Frame
        One per distinct frame number, in increasing order; ``step`` is the frame
        number. With an id column, particles are sorted by id in every frame and
        ``Frame.ids`` holds the ids, so frames can be matched particle by particle.

    Raises
    ------
    InvalidInputError
        Missing position/radius columns (the message lists the columns found), NaN
        coordinates, repeated ids within a frame.
    EmptyNetworkError
        An empty table.
    """
    table = _Table(df, radius=radius, columns=columns, scale=scale, box=box, radius_scale=radius_scale)
    return [table.frame(k) for k in range(len(table))]


@register_reader("table", extensions=("csv", "tsv", "tab", "txt", "parquet", "pq"), sniff=_sniff_parquet,
                 aliases=("csv", "tsv", "parquet", "trackpy", "trackmate"))
class TableReader:
    """Reader of particle tables (files or DataFrames); options as :func:`frames_from_dataframe`, plus ``sep=``
    and other keywords passed to ``pandas.read_csv`` / ``read_parquet``."""

    def __init__(self, source, *, radius=None, columns=None, scale=None, box=None, radius_scale: float = 1.0, sep=None,
                 **read_kwargs):
        if type(source).__module__.startswith("pandas"):
            extra = sorted(read_kwargs) + (["sep"] if sep is not None else [])
            if extra:
                raise InvalidInputError(
                    f"The table reader of a DataFrame takes no option {', '.join(map(repr, extra))} (file-reading "
                    f"keywords of pandas.read_csv do not apply). Its options: radius, columns, scale, box, radius_scale."
                )
            self.path = None
            df = source
        else:
            self.path = os.fspath(source)
            try:
                df = read_table(self.path, sep=sep, **read_kwargs)
            except TypeError as exc:
                if "unexpected keyword" not in str(exc):
                    raise
                raise InvalidInputError(
                    f"The table reader takes radius, columns, scale, box, radius_scale, sep and the keywords of "
                    f"pandas.read_csv / read_parquet; {exc}."
                ) from None
        self._table = _Table(df, radius=radius, columns=columns, scale=scale, box=box, radius_scale=radius_scale)
        self.closed = False

    def __len__(self) -> int:
        return len(self._table)

    def read_frame(self, index: int) -> Frame:
        return self._table.frame(index)

    def read_log(self, indices, *, scalar_only: bool = True) -> dict:
        t = self._table
        return {
            "frame": [int(k) for k in indices],
            "step": [int(t.frame_numbers[k]) for k in indices],
            "n_particles": [len(t._groups[k]) for k in indices],
        }

    def close(self) -> None:
        self.closed = True
