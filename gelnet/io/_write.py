"""GSD writer: frames plus per-particle and per-bond properties, viewable in OVITO."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from .._atomic import _fault_point, atomic_path
from .._validation import check_choice
from .._version import __version__
from ..errors import InvalidInputError
from ..frame import Frame
from ._registry import require

__all__ = ["write_gsd"]


def _strings_chunk(names) -> np.ndarray:
    names = [str(n) for n in names]
    wid = max(len(n.encode("utf-8")) for n in names) + 1
    b = np.array([n.encode("utf-8") for n in names], dtype=np.dtype((bytes, wid)))
    return b.view(dtype=np.int8).reshape(len(b), wid)


def _as_frames(frames) -> list[Frame]:
    if isinstance(frames, Frame):
        return [frames]
    try:
        out = list(frames)
    except TypeError:
        raise InvalidInputError(
            f"The 'frames' parameter of write_gsd must be a Frame or an iterable of Frames. Got {type(frames).__name__} instead."
        ) from None
    for k, f in enumerate(out):
        if not isinstance(f, Frame):
            raise InvalidInputError(
                f"The 'frames' parameter of write_gsd must hold gelnet.Frame objects. Item {k} is {type(f).__name__}."
            )
    if not out:
        raise InvalidInputError("The 'frames' parameter of write_gsd is empty: there is nothing to write.")
    return out


def _per_frame(value, n_frames: int, name: str) -> list:
    """Normalise a per-frame option: None, one mapping/DataFrame/network (one frame), or a sequence of them."""
    if value is None:
        return [None] * n_frames
    is_table = isinstance(value, Mapping) or type(value).__module__.startswith("pandas")
    is_single = is_table or hasattr(value, "n_bonds")
    if is_single:
        if n_frames == 1:
            return [value]
        if hasattr(value, "n_bonds") or type(value).__module__.startswith("pandas"):
            raise InvalidInputError(
                f"The '{name}' parameter of write_gsd must be a sequence with one entry per frame when writing "
                f"{n_frames} frames. Got a single {type(value).__name__}."
            )
        # a mapping of name -> per-frame sequences
        split: list[dict] = [dict() for _ in range(n_frames)]
        for key, seq in value.items():
            if len(seq) != n_frames:
                raise InvalidInputError(
                    f"The '{name}' parameter of write_gsd maps {key!r} to {len(seq)} entries, but {n_frames} frames are "
                    f"written: give one array per frame (or one mapping per frame)."
                )
            for k in range(n_frames):
                split[k][key] = seq[k]
        return split
    if isinstance(value, Sequence) and len(value) == n_frames:
        return list(value)
    raise InvalidInputError(
        f"The '{name}' parameter of write_gsd must be a mapping (or DataFrame), or a sequence of {n_frames} of them. "
        f"Got {type(value).__name__} instead."
    )


def _columns(table) -> dict[str, np.ndarray]:
    if table is None:
        return {}
    if type(table).__module__.startswith("pandas"):
        return {str(c): table[c] for c in table.columns}  # Series keep categorical codes and their order
    return {str(k): v for k, v in table.items()}


def _encode(name: str, values, length: int, what: str, k: int) -> tuple[np.ndarray, list | None]:
    """Numeric array for a gsd chunk, and the category names for strings/categoricals."""
    cats = None
    if type(values).__module__.startswith("pandas") and str(getattr(values, "dtype", "")) == "category":
        cats = [str(c) for c in values.cat.categories]
        arr = np.asarray(values.cat.codes, dtype=np.int32)
    else:
        arr = np.asarray(values)
        if arr.dtype.kind in "OUST":
            uniq, inv = np.unique(arr.astype(str), return_inverse=True)
            cats = uniq.tolist()
            arr = inv.astype(np.int32)
        elif arr.dtype.kind == "b":
            arr = arr.astype(np.uint8)
        elif arr.dtype.kind not in "iuf":
            raise InvalidInputError(
                f"The {what} {name!r} of frame {k} has dtype {arr.dtype}, which GSD cannot store (numbers, bools and "
                f"strings only)."
            )
    if arr.ndim == 0 or len(arr) != length:
        raise InvalidInputError(
            f"The {what} {name!r} of frame {k} must have length {length}. Got shape {np.shape(arr)} instead."
        )
    if arr.dtype == np.float16:
        arr = arr.astype(np.float32)
    return np.ascontiguousarray(arr), cats


def write_gsd(
    path,
    frames,
    *,
    particle_properties=None,
    bond_properties=None,
    network=None,
    log=None,
    bond_types: str | None = None,
    precision: str = "double",
) -> None:
    """Write frames to a HOOMD-schema GSD file, with per-particle and per-bond data for OVITO.

    Parameters
    ----------
    path : str or os.PathLike
        Output file. Written atomically: to a temporary file in the same directory,
        then moved over ``path`` with ``os.replace`` (:func:`gelnet._atomic.atomic_path`, the
        writer of every gelnet output), so a crash never leaves a half-written file under
        that name; the file gets the permissions of a plain ``open()`` (0666 less the umask).
    frames : Frame or iterable of Frame
    particle_properties : mapping name -> (N, ...) array, DataFrame, or a sequence of them (one per frame), keyword-only
        Written as ``log/particles/<name>`` (OVITO shows them as particle properties).
        For several frames a mapping may also map each name to a sequence of per-frame
        arrays. Strings and categoricals are stored as int32 codes (sorted names).
    bond_properties : mapping name -> (M, ...) array, DataFrame, or a sequence of them, keyword-only
        Written as ``log/bonds/<name>``. A table with columns ``i`` and ``j`` (e.g.
        ``gelnet.topology.bond_table``) defines the bonds when ``network`` is not given.
    network : ContactNetwork or sequence of them, keyword-only
        Bonds written as ``bonds/N``, ``bonds/group`` (M, 2) and bond types.
    log : mapping name -> scalar or array, or a sequence of them, keyword-only
        Extra ``log/<name>`` quantities per frame (e.g. stress).
    bond_types : str, keyword-only
        Name of the per-bond category that gives the bond types (``bonds/types``,
        ``bonds/typeid``). Default: the network's ``kind`` (SS/SL/LL), else a ``kind``
        column of ``bond_properties``, else one type ``"bond"``.
    precision : {"double", "single"}, keyword-only
        Float precision of positions, diameters, velocities and box. ``"double"``
        (default) makes write -> read lossless; ``"single"`` halves the file as
        HOOMD-blue writes it.

    Notes
    -----
    Every chunk is written in every frame (gsd's reader substitutes frame 0's data for
    chunks a frame lacks, which would be wrong for bonds, images and properties that
    change). Each frame stores: ``configuration/step``, ``dimensions``, ``box``
    (Lx, Ly, Lz, xy, xz, yz); ``particles/N``, ``types``, ``typeid``, ``diameter``
    (= 2 radius, always written so that readers never see gsd's default 1.0),
    ``position``, ``image`` and ``velocity`` when the frame has them;
    ``log/particles/id`` (the frame's ids); ``log/gelnet/strain``,
    ``log/gelnet/time``, ``log/gelnet/box_periodic`` (3 uint8) and ``log/gelnet/box_origin``
    (3 float64): HOOMD boxes are periodic and centred at 0, so an open (confocal) box and its
    origin are kept there and restored by the reader. Cost O(frames * (N + M)).

    Examples
    --------
    >>> import gelnet, gelnet.io  # doctest: +SKIP
    >>> frame = gelnet.io.read_frame("gel.gsd")  # doctest: +SKIP
    >>> net = gelnet.topology.contact_network(frame)  # doctest: +SKIP
    >>> gelnet.io.write_gsd("gel_bonds.gsd", frame, network=net, bond_properties={"h": net.h})  # doctest: +SKIP
    """
    fl = require("gsd.fl", "gsd", "Writing GSD files")
    version = require("gsd.version", "gsd", "Writing GSD files")
    check_choice(precision, "precision", "write_gsd", ("double", "single"))
    ftype = np.float64 if precision == "double" else np.float32
    frames = _as_frames(frames)
    nf = len(frames)
    pprops = _per_frame(particle_properties, nf, "particle_properties")
    bprops = _per_frame(bond_properties, nf, "bond_properties")
    nets = _per_frame(network, nf, "network")
    logs = _per_frame(log, nf, "log")
    any_images = any(f.images is not None for f in frames)
    any_vel = any(f.velocities is not None for f in frames)

    with atomic_path(os.fspath(path)) as tmp:
        with fl.open(
            name=os.fspath(tmp),
            mode="w",
            application=f"gelnet {__version__} (gsd {version.version})",
            schema="hoomd",
            # HOOMD-blue writes schema 1.4 (single precision); gsd reserves double precision for schema 2.0
            schema_version=[2, 0] if precision == "double" else [1, 4],
        ) as out:
            for k, frame in enumerate(frames):
                _fault_point(f"gsd frame {k}")
                _write_frame(out, k, frame, pprops[k], bprops[k], nets[k], logs[k], bond_types, ftype, any_images, any_vel)


def _write_frame(out, k, frame: Frame, pprops, bprops, net, log, bond_types, ftype, any_images, any_vel):
    n = frame.n_particles
    out.write_chunk("configuration/step", np.array([frame.step], dtype=np.uint64))
    out.write_chunk("configuration/dimensions", np.array([3], dtype=np.uint8))
    out.write_chunk("configuration/box", np.array(frame.box.to_hoomd(), dtype=ftype))
    out.write_chunk("particles/N", np.array([n], dtype=np.uint32))
    out.write_chunk("particles/types", _strings_chunk(frame.types))
    if n:
        out.write_chunk("particles/typeid", frame.typeid.astype(np.uint32))
        out.write_chunk("particles/diameter", (2.0 * frame.radii).astype(ftype))
        out.write_chunk("particles/position", np.ascontiguousarray(frame.positions, dtype=ftype))
        if any_images:
            img = frame.images if frame.images is not None else np.zeros((n, 3), dtype=np.int64)
            out.write_chunk("particles/image", img.astype(np.int32))
        if any_vel:
            vel = frame.velocities if frame.velocities is not None else np.zeros((n, 3))
            out.write_chunk("particles/velocity", np.ascontiguousarray(vel, dtype=ftype))
        out.write_chunk("log/particles/id", frame.ids.astype(np.int64))
    out.write_chunk("log/gelnet/strain", np.array([frame.strain], dtype=np.float64))
    out.write_chunk("log/gelnet/time", np.array([frame.time], dtype=np.float64))
    # what the HOOMD box cannot say: open axes (confocal data) and a box not centred at 0 (read back by read_gsd)
    out.write_chunk("log/gelnet/box_periodic", np.array(frame.box.periodic, dtype=np.uint8))
    out.write_chunk("log/gelnet/box_origin", np.asarray(frame.box.origin, dtype=np.float64))

    for name, values in _columns(pprops).items():
        arr, _ = _encode(name, values, n, "particle property", k)
        out.write_chunk(f"log/particles/{name}", arr)

    # ---- bonds
    bcols = _columns(bprops)
    i = j = kind = None
    if net is not None:
        i, j = np.asarray(net.i, dtype=np.int64), np.asarray(net.j, dtype=np.int64)
        kind = np.asarray(net.kind) if getattr(net, "kind", None) is not None else None
        if getattr(net, "n_particles", n) != n:
            raise InvalidInputError(
                f"The 'network' of frame {k} has {net.n_particles} particles but the frame has {n}: pass the network "
                f"built from this frame."
            )
    if "i" in bcols and "j" in bcols:
        bi, bj = np.asarray(bcols.pop("i"), dtype=np.int64), np.asarray(bcols.pop("j"), dtype=np.int64)
        if i is None:
            i, j = bi, bj
        elif not (np.array_equal(bi, i) and np.array_equal(bj, j)):
            raise InvalidInputError(
                f"The 'bond_properties' of frame {k} list bonds (i, j) that differ from the network's bonds; "
                f"give per-bond values in the network's order."
            )
    if i is None:
        if bcols:
            raise InvalidInputError(
                f"The 'bond_properties' of frame {k} need bonds: pass network= or a table with columns 'i' and 'j'."
            )
        out.write_chunk("bonds/N", np.array([0], dtype=np.uint32))
    else:
        m = len(i)
        if n and m and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= n):
            raise InvalidInputError(f"The bonds of frame {k} reference particles outside 0 .. {n - 1}.")
        if bond_types is not None:
            if bond_types not in bcols:
                raise InvalidInputError(
                    f"The 'bond_types' parameter of write_gsd names {bond_types!r}, which is not among the bond "
                    f"properties {sorted(bcols)} of frame {k}."
                )
            cat_source = bcols[bond_types]
        elif kind is not None:
            cat_source = kind
        elif "kind" in bcols:
            cat_source = bcols["kind"]
        else:
            cat_source = np.full(m, "bond")
        codes, names = _encode("bond type", cat_source, m, "bond property", k)
        if names is None:  # numeric categories
            uniq, codes = np.unique(codes, return_inverse=True)
            names = [str(u) for u in uniq]
        out.write_chunk("bonds/N", np.array([m], dtype=np.uint32))
        out.write_chunk("bonds/types", _strings_chunk(names if names else ["bond"]))
        if m:
            out.write_chunk("bonds/typeid", np.asarray(codes, dtype=np.uint32))
            out.write_chunk("bonds/group", np.stack([i, j], axis=1).astype(np.uint32))
        for name, values in bcols.items():
            arr, _ = _encode(name, values, m, "bond property", k)
            if m:
                out.write_chunk(f"log/bonds/{name}", arr)

    for name, value in _columns(log).items():
        arr = np.atleast_1d(np.asarray(value))
        if arr.dtype.kind == "b":
            arr = arr.astype(np.uint8)
        if arr.dtype.kind not in "iuf":
            raise InvalidInputError(f"The log quantity {name!r} of frame {k} must be numeric. Got dtype {arr.dtype}.")
        out.write_chunk(f"log/{name}", np.ascontiguousarray(arr))
    out.end_frame()
