"""The bond classes of the paper: one registry of class names, bond-table columns, masks and "other".

Every part of gelnet that turns a bond table into per-class masks (the summaries and figures of
:mod:`gelnet.topology`, ``ShearModulus.by_class``, the yielding functions) goes through
:func:`table_masks`, so a class means the same everywhere, and **"other"** — the paper's grey class —
is always *the bonds in none of the registered classes present in the table*.

To add a bond class: one :class:`BondClass` line in :data:`REGISTRY`; a class that follows from the
contact network alone gives ``derive`` and :func:`gelnet.topology.bond_table` adds its column (an
expensive class computes its column in ``bond_table`` instead, behind a ``classes=`` name). Add its name
to :data:`FIGURE_CLASSES` if the per-class figures should show it (docs/design.md shows a worked example).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import InvalidInputError

__all__ = ["BondClass", "REGISTRY", "UNIONS", "FIGURE_CLASSES", "ALL", "OTHER", "class_names", "figure_columns",
           "table_masks"]

#: Name of the class holding every bond (always reported first).
ALL = "all"
#: Name of the class holding the bonds in no registered class.
OTHER = "other"


@dataclass(frozen=True)
class BondClass:
    """One bond class: its name and how a bond table marks it.

    Attributes
    ----------
    name : str
        Class name in every table, figure and summary.
    column : str
        Bond-table column that marks it.
    value : str or None
        None: ``column`` is boolean and True marks the class; else the value of ``column``
        that marks it (the ``bridge`` column holds "none", "SB" or "MB").
    label : str
        Human-readable name for figures.
    derive : callable, optional
        ``derive(network) -> (n_bonds,) bool`` for a class that follows from the
        :class:`~gelnet.topology.ContactNetwork` alone (cheap: every bond table gets its column).
        None: the column is computed by :func:`gelnet.topology.bond_table` when asked for.
    """

    name: str
    column: str
    value: str | None = None
    label: str = ""
    derive: Callable | None = None

    def mask(self, table, rows=None) -> np.ndarray:
        """(n,) bool mask of the table's rows (or of ``table.iloc[rows]``) in this class."""
        col = table[self.column]
        if self.value is None:
            if col.dtype != bool and not (col.dtype.kind in "iu" and col.isin((0, 1)).all()):
                raise InvalidInputError(
                    f"The bond table's column {self.column!r} ({self.label or self.name}) must be bool (or 0/1), but it "
                    f"holds {col.dtype} values (first: {col.iloc[0]!r}): strings like 'False' and NaN would all read "
                    f"as True. Convert it, e.g. table[{self.column!r}] == 'True'."
                )
            m = col.to_numpy(dtype=bool)
        else:
            m = col.astype(str).to_numpy() == self.value
        return m if rows is None else m[rows]


#: The registered classes, in reporting order.
REGISTRY: tuple[BondClass, ...] = (
    BondClass("tetrahedra", "in_tetrahedron", None, "rigid tetrahedra"),
    BondClass("bipyramids", "in_bipyramid", None, "pentagonal bipyramids"),
    BondClass("high_ebc", "high_ebc", None, "high edge betweenness (top 10 %)"),
    BondClass("SB", "bridge", "SB", "singly connected bridges"),
    BondClass("MB", "bridge", "MB", "multiply connected bridges"),
)

#: Unions reported beside their parts (name -> registered class names).
UNIONS: dict[str, tuple[str, ...]] = {"bridges": ("SB", "MB")}

#: The classes of the paper's per-class figures and tables (Figs. 1f, 3, 4 and S1): the rows of the modulus split,
#: the classes the yielding tables follow, the EBC CCDF and the report's curves ("all" and "other" beside them).
FIGURE_CLASSES: tuple[str, ...] = ("tetrahedra", "high_ebc", "SB", "MB")

_BY_NAME = {c.name: c for c in REGISTRY}
#: bond-table columns of the registry (a column may mark several classes)
COLUMNS = tuple(dict.fromkeys(c.column for c in REGISTRY))


def figure_columns() -> tuple[str, ...]:
    """The bond-table columns that mark :data:`FIGURE_CLASSES`."""
    return tuple(dict.fromkeys(_BY_NAME[n].column for n in FIGURE_CLASSES))


def class_names(*, unions: bool = True) -> tuple[str, ...]:
    """Every class name :func:`table_masks` can report, in order ("all" first, "other" last)."""
    names = [ALL] + [c.name for c in REGISTRY]
    if unions:
        names += list(UNIONS)
    return tuple(names + [OTHER])


def table_masks(table, *, rows=None, names=None, unions: bool = True) -> dict[str, np.ndarray]:
    """The registered classes present in a bond table, as an ordered dict name -> bool mask.

    Parameters
    ----------
    table : pandas.DataFrame
        A bond table (:func:`gelnet.topology.bond_table`): any of the columns ``in_tetrahedron``,
        ``in_bipyramid``, ``high_ebc``, ``bridge``.
    rows : (n,) int array, optional
        Take the masks of ``table``'s rows in this order (a table matched to another bond order).
    names : iterable of str, optional
        Report only these classes ("all", "other" and unions included when named). "other" is
        computed from every registered class present whatever ``names`` is.
    unions : bool
        Report the unions of :data:`UNIONS` ("bridges" = SB or MB).

    Returns
    -------
    dict
        "all" first; each registered class whose column is present; the unions; "other" (bonds in
        none of the registered classes present) whenever at least one is present.
    """
    n = len(table) if rows is None else len(rows)
    masks = {ALL: np.ones(n, dtype=bool)}
    present = [c for c in REGISTRY if c.column in table]
    for c in present:
        masks[c.name] = c.mask(table, rows)
    if unions:
        for name, parts in UNIONS.items():
            if all(p in masks for p in parts):
                masks[name] = np.logical_or.reduce([masks[p] for p in parts])
    if present:
        masks[OTHER] = ~np.logical_or.reduce([masks[c.name] for c in present])
    if names is not None:
        keep = set(names)
        masks = {k: v for k, v in masks.items() if k in keep}
    return masks
