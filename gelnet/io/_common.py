"""Helpers shared by the readers: radius= and box= options, type tables."""

from __future__ import annotations

import numbers
from collections.abc import Mapping

import numpy as np

from .._validation import check_array, check_float
from ..box import Box
from ..errors import InvalidInputError

DEFAULT_SOLVENT = ("W", "solvent", "Solvent", "DPD")


def resolve_radius(radius, type_names: np.ndarray, func: str) -> np.ndarray | None:
    """Per-particle radii from ``radius=``: None, a float, a mapping type name -> radius, or an (N,) array.

    Returns None when ``radius`` is None.
    """
    if radius is None:
        return None
    n = len(type_names)
    if isinstance(radius, Mapping):
        names = np.asarray(type_names).astype(str)
        missing = sorted(set(np.unique(names)) - {str(k) for k in radius})
        if missing:
            raise InvalidInputError(
                f"The 'radius' parameter of {func} maps type names to radii but has no entry for the types "
                f"{missing}. Got keys {sorted(str(k) for k in radius)}."
            )
        table = {str(k): check_float(v, f"radius[{k!r}]", func, low=0.0, low_inclusive=False) for k, v in radius.items()}
        return np.array([table[t] for t in names], dtype=np.float64) if n else np.zeros(0)
    if isinstance(radius, numbers.Real) and not isinstance(radius, bool):
        return np.full(n, check_float(radius, "radius", func, low=0.0, low_inclusive=False))
    arr = check_array(radius, "radius", func, shape=(n,))
    return arr


def resolve_box(box, func: str) -> Box | None:
    """``box=`` as a Box: a Box, HOOMD's six numbers (or three lengths), or a 3x3 matrix (columns = box vectors)."""
    if box is None or isinstance(box, Box):
        return box
    try:
        arr = np.asarray(box, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape == (3,):
        return Box(*arr)
    if arr.shape == (6,):
        return Box(*arr)
    if arr.shape == (3, 3):
        return Box.from_matrix(arr)
    raise InvalidInputError(
        f"The 'box' parameter of {func} must be a gelnet.Box, three lengths, six numbers "
        f"[Lx, Ly, Lz, xy, xz, yz] or a 3x3 matrix. Got {box!r} instead."
    )


def type_table(names) -> tuple[np.ndarray, tuple]:
    """typeid and types from per-particle names, types in order of first appearance."""
    names = np.asarray(names).astype(str)
    if len(names) == 0:
        return np.zeros(0, dtype=np.int64), ("A",)
    uniq, first, inverse = np.unique(names, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[inverse].astype(np.int64), tuple(uniq[order].tolist())


def solvent_names(solvent, keep_solvent: bool, func: str) -> frozenset:
    if keep_solvent:
        return frozenset()
    if solvent is None:
        return frozenset()
    if isinstance(solvent, str):
        return frozenset({solvent})
    try:
        return frozenset(str(s) for s in solvent)
    except TypeError:
        raise InvalidInputError(
            f"The 'solvent' parameter of {func} must be a type name or a sequence of type names. Got {solvent!r} instead."
        ) from None
