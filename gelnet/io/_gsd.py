"""GSD reader (native, through the ``gsd`` package; never through MDAnalysis)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..box import Box
from ..errors import CorruptFileError, EmptyNetworkError, InvalidInputError
from ..frame import Frame
from ._common import DEFAULT_SOLVENT, resolve_box, resolve_radius, solvent_names
from ._registry import register_reader, require

__all__ = ["frame_from_gsd", "GSDReader", "GSD_MAGIC"]

#: First 8 bytes of every GSD file (uint64 0x65DF65DF65DF65DF, little endian).
GSD_MAGIC = bytes.fromhex("df65df65df65df65")
STRAIN_KEYS = ("gelnet/strain", "strain", "shear_strain", "gamma")
TIME_KEYS = ("gelnet/time", "time")


def _check_header(path: str) -> None:
    """CorruptFileError when the GSD header places its index or name list beyond the end of the file.

    gsd's C layer trusts these counts: a flipped bit there makes it allocate (and touch) tens of GB, or crash,
    before any Python error can be raised. A valid file (gsd file layer 2.x) holds its whole allocated index
    (32 bytes an entry) and name list (64 bytes an entry)."""
    import struct

    try:
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return  # gsd's own open reports it
    if len(head) < 256 or head[:8] != GSD_MAGIC:
        return  # gsd's own open refuses it cleanly
    _, index_at, index_n, names_at, names_n = struct.unpack_from("<5Q", head, 0)
    (version,) = struct.unpack_from("<I", head, 44)
    entry = 64 if version >> 16 >= 2 else 0
    if index_at + 32 * index_n > size or (entry and names_at + entry * names_n > size):
        raise CorruptFileError(
            f"The GSD header of {path!r} places its index or name list beyond the end of the {size}-byte file: the "
            f"file is truncated or corrupt. Restore it, or re-write it."
        )


def _sniff_gsd(head: bytes) -> bool:
    return head[:8] == GSD_MAGIC


def _gsd_hoomd():
    return require("gsd.hoomd", "gsd", "Reading GSD files")


def _log_value(log: dict, key: str | None, candidates, what: str, func: str):
    if key is not None:
        if key not in log:
            raise InvalidInputError(
                f"The '{what}_key' parameter of {func} names the log quantity {key!r}, which this GSD frame does not "
                f"have. Logged quantities: {sorted(log) or 'none'}."
            )
        return _number(log[key], key, what)
    for k in candidates:
        if k in log and np.size(log[k]) == 1:
            return _number(log[k], k, what)
    return None


def _number(value, key: str, what: str) -> float:
    arr = np.asarray(value).ravel()
    try:
        if arr.dtype.kind not in "iufb" or arr.size == 0:
            raise ValueError
        return float(arr[0])
    except (ValueError, TypeError):
        raise CorruptFileError(
            f"The GSD log quantity {key!r} ({what}) holds {arr[:3].tolist()!r} of dtype {arr.dtype}, not a number: the "
            f"file is corrupt, or pass {what}_key= naming the right quantity."
        ) from None


def _keep_mask(types, typeid, solvent: frozenset) -> np.ndarray:
    if not solvent:
        return np.ones(len(typeid), dtype=bool)
    drop = np.array([t in solvent for t in types], dtype=bool)
    if len(drop) == 0:
        return np.ones(len(typeid), dtype=bool)
    return ~drop[typeid]


_PER_PARTICLE = {"position": 3, "typeid": 1, "diameter": 1, "image": 3, "velocity": 3}


def _sized(p, n: int) -> None:
    """CorruptFileError when a per-particle chunk does not hold N (or 3N) values (garbled sizes or N)."""
    for name, width in _PER_PARTICLE.items():
        arr = getattr(p, name, None)
        if arr is not None and np.size(arr) != width * n:
            raise CorruptFileError(
                f"GSD frame has particles/N = {n} but particles/{name} holds {np.size(arr)} values ({width * n} "
                f"expected): the file is corrupt. Restore it or re-write it."
            )


def frame_from_gsd(
    gsd_frame: Any,
    radius=None,
    *,
    solvent=DEFAULT_SOLVENT,
    keep_solvent: bool = False,
    strain_key: str | None = None,
    time_key: str | None = None,
    id_key: str = "id",
    dt: float | None = None,
    box=None,
    has_diameter: bool | None = None,
) -> Frame:
    """Convert a ``gsd.hoomd.Frame`` into a :class:`~gelnet.Frame`.

    Parameters
    ----------
    gsd_frame : gsd.hoomd.Frame
    radius : float, mapping type name -> float, (N,) array, or None
        Radii to use instead of the file's ``diameter / 2`` (same length unit as the
        positions). Required when the file has no ``particles/diameter`` chunk.
    solvent : sequence of str, keyword-only
        Type names dropped from the frame (default ``("W", "solvent", "Solvent", "DPD")``).
    keep_solvent : bool, keyword-only
        Keep solvent particles.
    strain_key, time_key : str, keyword-only
        Log quantities (``log/<key>`` without the prefix) holding the accumulated
        shear strain and the time. Default: the first of ``gelnet/strain``, ``strain``,
        ``shear_strain``, ``gamma`` (resp. ``gelnet/time``, ``time``) present, else 0.
    id_key : str, keyword-only
        Per-particle log quantity ``log/particles/<id_key>`` with stable particle ids;
        default ``"id"``; without it the particle's index in the file is its id.
    dt : float, keyword-only
        Timestep; when given, ``time = step * dt``.
    box : Box or six numbers, keyword-only
        Override the file's box.
    has_diameter : bool, keyword-only
        Whether the file stores ``particles/diameter`` (readers pass this; gsd fills a
        missing chunk with its default 1.0). Default: ``diameter is not None``.

    Returns
    -------
    Frame
        float64 positions and radii; ``ids`` are the particles' indices in the file
        (or ``log/particles/<id_key>``) so they stay stable after solvent is dropped.
    """
    func = "frame_from_gsd"
    p = gsd_frame.particles
    c = gsd_frame.configuration
    n = int(np.asarray(p.N if p.N is not None else 0).ravel()[0]) if np.size(p.N if p.N is not None else 0) else 0
    _sized(p, n)
    if c.box is not None and np.size(c.box) not in (3, 6):
        raise CorruptFileError(f"GSD frame has a box chunk of {np.size(c.box)} values (6 expected): the file is corrupt.")
    if c.dimensions is not None and np.size(c.dimensions) != 1:
        raise CorruptFileError("GSD frame has a malformed configuration/dimensions chunk: the file is corrupt.")
    types = tuple(p.types) if p.types is not None else ("A",)
    typeid = np.zeros(n, dtype=np.int64) if p.typeid is None else np.asarray(p.typeid, dtype=np.int64).reshape(n)
    if n and typeid.max() >= len(types):
        raise CorruptFileError(
            f"GSD frame has typeid up to {typeid.max()} but only {len(types)} type names {list(types)}: the file is corrupt."
        )
    keep = _keep_mask(types, typeid, solvent_names(solvent, keep_solvent, func))
    if n and not keep.any():
        raise EmptyNetworkError(
            f"All {n} particles of this GSD frame have solvent types ({sorted(set(types))}); nothing is left. "
            f"Pass keep_solvent=True, or solvent= with the type names that really are solvent."
        )
    log = dict(gsd_frame.log or {})
    if box is not None:
        gbox = resolve_box(box, func)
    else:
        raw = np.asarray(c.box if c.box is not None else [1, 1, 1, 0, 0, 0], dtype=np.float64).ravel()
        if len(raw) == 3:
            raw = np.concatenate([raw, np.zeros(3)])
        if raw[2] == 0 or (c.dimensions is not None and int(c.dimensions) == 2):
            raise InvalidInputError(
                f"This GSD frame is two-dimensional (box {raw.tolist()}); gelnet analyses 3-D systems. "
                f"Pass box= with a 3-D box to treat it as a slab."
            )
        gbox = Box(*raw, **_gelnet_box_extras(log))
    pos = np.zeros((n, 3)) if p.position is None else np.asarray(p.position, dtype=np.float64).reshape(n, 3)
    ids_raw = log.get(f"particles/{id_key}")
    if ids_raw is not None and np.size(ids_raw) != n:
        raise CorruptFileError(
            f"GSD frame has particles/N = {n} but log/particles/{id_key} holds {np.size(ids_raw)} ids: the file is "
            f"corrupt. Restore it, or pass id_key= naming another per-particle log quantity."
        )
    ids = np.arange(n, dtype=np.int64) if ids_raw is None else np.asarray(ids_raw, dtype=np.int64).reshape(n)
    if has_diameter is None:
        has_diameter = p.diameter is not None
    if radius is None:
        radii = None
    else:
        kept_types = np.asarray(types, dtype=str)[typeid[keep]] if n else np.zeros(0, dtype=str)
        radii = resolve_radius(radius, kept_types, func)
    if radii is None:
        if not has_diameter:
            raise InvalidInputError(
                "This GSD file has no 'particles/diameter' chunk, so gsd reports its default diameter 1.0 for every "
                "particle. Pass radius= (a float, or a mapping type name -> radius); radius=0.5 accepts gsd's default."
            )
        radii = np.asarray(p.diameter, dtype=np.float64).reshape(n)[keep] / 2.0
    images = None if p.image is None else np.asarray(p.image, dtype=np.int64).reshape(n, 3)[keep]
    vel = None if p.velocity is None else np.asarray(p.velocity, dtype=np.float64).reshape(n, 3)[keep]
    if c.step is not None and np.size(c.step) != 1:
        raise CorruptFileError(f"GSD frame has a configuration/step chunk of {np.size(c.step)} values: the file is corrupt.")
    step = int(np.asarray(c.step).ravel()[0]) if c.step is not None else 0
    strain = _log_value(log, strain_key, STRAIN_KEYS, "strain", func)
    time = _log_value(log, time_key, TIME_KEYS, "time", func)
    if dt is not None:
        time = step * float(dt)
    return Frame(
        pos[keep],
        radii,
        gbox,
        typeid=typeid[keep],
        types=types,
        ids=ids[keep],
        step=step,
        time=0.0 if time is None else time,
        strain=0.0 if strain is None else strain,
        images=images,
        velocities=vel,
    )


def _gelnet_box_extras(log: dict) -> dict:
    """Box(periodic=, origin=) from gelnet's ``log/gelnet/box_periodic`` and ``box_origin`` (written by write_gsd)."""
    out = {}
    per = log.get("gelnet/box_periodic")
    if per is not None:
        per = np.asarray(per).ravel()
        if per.size != 3 or not np.isin(per, (0, 1)).all():
            raise CorruptFileError(f"GSD log/gelnet/box_periodic holds {per.tolist()!r} (3 values 0/1 expected): "
                                   f"the file is corrupt.")
        out["periodic"] = tuple(bool(v) for v in per)
    origin = log.get("gelnet/box_origin")
    if origin is not None:
        origin = np.asarray(origin, dtype=np.float64).ravel()
        if origin.size != 3 or not np.isfinite(origin).all():
            raise CorruptFileError(f"GSD log/gelnet/box_origin holds {origin.tolist()!r} (3 finite values "
                                   f"expected): the file is corrupt.")
        out["origin"] = origin
    return out


#: How far (in box lengths, along each periodic box vector) a GSD position may lie outside the box. HOOMD keeps
#: positions inside the box (images count the crossings); unwrapped writers stray a few boxes; a garbled file
#: gives |x| ~ 1e34.
MAX_BOXES_OUTSIDE = 100.0


def _check_inside_box(frame: Frame, where: str) -> None:
    """CorruptFileError when positions lie absurdly far outside a periodic box (garbled positions or box)."""
    if not frame.n_particles or not any(frame.box.periodic):
        return
    with np.errstate(all="ignore"):
        s = np.abs(frame.box.fractional(frame.positions))[:, list(np.flatnonzero(frame.box.periodic))]
    worst = float(np.max(s)) if s.size else 0.0
    if not np.isfinite(worst) or worst > MAX_BOXES_OUTSIDE + 0.5:
        k = int(np.argmax(np.max(s, axis=1))) if np.isfinite(worst) else int(np.flatnonzero(~np.all(np.isfinite(s), axis=1))[0])
        raise CorruptFileError(
            f"{where} has particles far outside its box (particle {k} at {frame.positions[k].tolist()}, "
            f"{worst:.3g} box lengths from the centre; box {frame.box.to_hoomd()}): the positions or the box are "
            f"garbled. Restore the file, or pass box= with the right box."
        )


@register_reader("gsd", extensions=("gsd",), sniff=_sniff_gsd)
class GSDReader:
    """Reader of HOOMD-schema GSD files (``gelnet.io.open(path, format="gsd")``).

    Options (keyword-only): ``radius``, ``solvent``, ``keep_solvent``, ``strain_key``,
    ``time_key``, ``id_key``, ``dt``, ``box`` -- see :func:`frame_from_gsd`.
    Optional chunks (image, velocity) are taken only when the file stores them.
    """

    def __init__(
        self,
        source,
        *,
        radius=None,
        solvent=DEFAULT_SOLVENT,
        keep_solvent: bool = False,
        strain_key: str | None = None,
        time_key: str | None = None,
        id_key: str = "id",
        dt: float | None = None,
        box=None,
    ):
        hoomd = _gsd_hoomd()
        self._options = dict(
            radius=radius,
            solvent=solvent,
            keep_solvent=keep_solvent,
            strain_key=strain_key,
            time_key=time_key,
            id_key=id_key,
            dt=dt,
            box=box,
        )
        solvent_names(solvent, keep_solvent, "gelnet.io.open")  # validate early
        if isinstance(source, (str, os.PathLike)):
            self.path = os.fspath(source)
            _check_header(self.path)
            try:
                self._traj = hoomd.open(self.path, mode="r")
            except (RuntimeError, ValueError, OSError) as exc:
                if isinstance(exc, (FileNotFoundError, PermissionError)):
                    raise
                raise CorruptFileError(
                    f"Could not open {self.path!r} as a GSD file: {exc}. The file is truncated, corrupt or not GSD "
                    f"(a run killed mid-write can leave a truncated file; re-run or restore it from a checkpoint)."
                ) from exc
            self._owns = True
        elif hasattr(source, "file") and hasattr(source, "__getitem__"):
            self.path = getattr(source.file, "name", None)
            self._traj = source
            self._owns = False
        else:
            raise InvalidInputError(
                f"The GSD reader takes a path or an open gsd.hoomd.HOOMDTrajectory. Got {type(source).__name__} instead."
            )
        self.closed = False

    def __len__(self) -> int:
        return len(self._traj)

    def _has(self, index: int, name: str) -> bool:
        f = self._traj.file
        return bool(f.chunk_exists(frame=index, name=name) or f.chunk_exists(frame=0, name=name))

    def _read_gsd(self, index: int):
        n = len(self._traj)
        if not -n <= index < n:
            raise IndexError(f"frame {index} is outside the {n} frames of {self.path!r}")
        self._check_counts(index % n)
        try:
            return self._traj[index]
        except (RuntimeError, ValueError, OSError, TypeError, KeyError, IndexError, UnicodeError) as exc:
            # gsd's reader trips over garbled chunks in many ways (sizes that are not integers, names it
            # cannot decode, chunks shorter than N): all mean the file is corrupt
            raise CorruptFileError(
                f"Frame {index} of GSD file {self.path!r} could not be read ({type(exc).__name__}: "
                f"{' '.join(str(exc).split())}): the file is corrupt. Restore it or re-write it."
            ) from exc
        except MemoryError:  # a garbled index entry claims a chunk of billions of rows
            raise CorruptFileError(
                f"Frame {index} of GSD file {self.path!r} could not be read: a chunk claims more rows than fit in "
                f"memory (a garbled index). The file is corrupt; restore it or re-write it."
            ) from None

    _COUNTS = ("particles/N", "bonds/N", "angles/N", "dihedrals/N", "impropers/N", "constraints/N", "pairs/N")

    def _check_counts(self, index: int) -> None:
        """CorruptFileError when a garbled ``*/N`` claims more elements than the file can hold.

        gsd.hoomd allocates and fills defaults of N rows for every chunk a frame lacks, so a flipped bit in N
        (2**32 + 12 particles) would exhaust memory before any check could run. Real files store at least
        the positions (4 bytes per particle and coordinate), so N <= file size / 4."""
        f = self._traj.file
        try:
            size = os.path.getsize(self.path) if self.path else None
        except OSError:
            size = None
        if size is None:
            return
        for name in self._COUNTS:
            src = index if f.chunk_exists(frame=index, name=name) else 0
            if not f.chunk_exists(frame=src, name=name):
                continue
            try:
                value = np.asarray(f.read_chunk(frame=src, name=name)).ravel()
            except (RuntimeError, ValueError, OSError, MemoryError) as exc:
                raise CorruptFileError(f"GSD file {self.path!r}: {name} of frame {index} is unreadable ({exc}).") from None
            if value.size != 1 or value.dtype.kind not in "iu" or int(value[0]) > size // 4:
                raise CorruptFileError(
                    f"Frame {index} of GSD file {self.path!r} claims {name} = {value[:2].tolist()}, more than a "
                    f"{size}-byte file can hold: the file is corrupt (garbled counts). Restore it or re-write it."
                )

    def _n(self, index: int) -> int:
        f = self._traj.file
        src = index if f.chunk_exists(frame=index, name="particles/N") else 0
        if not f.chunk_exists(frame=src, name="particles/N"):
            return 0
        return int(np.asarray(f.read_chunk(frame=src, name="particles/N")).ravel()[0])

    def _stored(self, index: int, name: str) -> str:
        """Where frame ``index`` gets chunk ``name``: "own", "frame 0" (gsd's substitution, valid for the same
        particle count), "default" (gsd's default because frame 0 has another count) or "absent"."""
        f = self._traj.file
        if f.chunk_exists(frame=index, name=name):
            return "own"
        if not f.chunk_exists(frame=0, name=name):
            return "absent"
        return "frame 0" if index == 0 or self._n(index) == self._n(0) else "default"

    def read_frame(self, index: int) -> Frame:
        g = self._read_gsd(index)
        index = index % max(len(self), 1)
        # gsd fills absent chunks with defaults (or frame 0's data); look at the file to know what is really there
        # (positions and type ids absent from a frame are gsd's defaults, zeros, as gsd.hoomd writes them: gsd
        # omits a chunk equal to its default; only radii are never taken from a default)
        where = {name: self._stored(index, f"particles/{name}") for name in ("diameter", "image", "velocity")}
        n, n0 = self._n(index), self._n(0)
        if where["diameter"] == "default" and self._options["radius"] is None:
            raise InvalidInputError(
                f"Frame {index} of GSD file {self.path!r} has {n} particles (frame 0: {n0}) and no diameters of its own; "
                f"frame 0's diameters do not apply and gsd would report its default 1.0, but gelnet never guesses "
                f"radii. Pass radius= (a float, or a mapping type name -> radius), or re-write the file with "
                f"particles/diameter in every frame."
            )
        if where["image"] in ("default", "absent"):
            g.particles.image = None
        if where["velocity"] in ("default", "absent"):
            g.particles.velocity = None
        frame = frame_from_gsd(g, has_diameter=where["diameter"] in ("own", "frame 0"), **self._options)
        if self._options["box"] is None:
            _check_inside_box(frame, f"Frame {index} of GSD file {self.path!r}")
        return frame

    def frame_log(self, index: int) -> dict:
        g = self._read_gsd(index)
        p = g.particles
        typeid = np.asarray(p.typeid, dtype=np.int64)
        keep = _keep_mask(tuple(p.types), typeid, solvent_names(self._options["solvent"], self._options["keep_solvent"], "frame_log"))
        out = {}
        for key, value in (g.log or {}).items():
            arr = np.asarray(value)
            if key.startswith("particles/") and arr.ndim >= 1 and len(arr) == len(keep):
                arr = arr[keep]
            out[key] = arr
        return out

    def read_log(self, indices, *, scalar_only: bool = True) -> dict:
        f = self._traj.file
        per_particle = ("log/particles/", "log/bonds/")
        # per-particle and per-bond logs are never scalar: with scalar_only they are not even read
        names = [k for k in f.find_matching_chunk_names("log/") if not (scalar_only and k.startswith(per_particle))]
        data: dict[str, list] = {"frame": [], "step": []}
        for k in indices:
            k = int(k)
            data["frame"].append(k)
            step_frame = k if f.chunk_exists(frame=k, name="configuration/step") else 0
            step = f.read_chunk(frame=step_frame, name="configuration/step") if f.chunk_exists(frame=step_frame, name="configuration/step") else [0]
            data["step"].append(int(np.asarray(step).ravel()[0]))
            for name in names:
                src = k if f.chunk_exists(frame=k, name=name) else 0
                if not f.chunk_exists(frame=src, name=name):
                    value = np.nan
                else:
                    arr = np.asarray(f.read_chunk(frame=src, name=name))
                    if arr.size == 1 and not name.startswith(per_particle):
                        value = arr.ravel()[0].item() if arr.dtype.kind != "U" else str(arr.ravel()[0])
                    elif scalar_only:
                        continue
                    else:
                        value = arr
                data.setdefault(name[len("log/"):], []).append(value)
        n = len(data["frame"])
        return {k: v for k, v in data.items() if len(v) == n}

    def close(self) -> None:
        if not self.closed and self._owns:
            self._traj.close()
        self.closed = True
