"""Bond classes of the reference network: from a bond table (DataFrame) or a mapping name -> bool mask."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..classes import ALL, COLUMNS, OTHER, REGISTRY, table_masks
from ..errors import InvalidInputError

__all__ = ["resolve_classes", "particle_classes", "TABLE_CLASSES"]

#: Boolean bond-table columns and the class names they become (from :mod:`gelnet.classes`).
TABLE_CLASSES = {c.column: c.name for c in REGISTRY if c.value is None}


def resolve_classes(classes, network, func: str) -> dict[str, np.ndarray]:
    """Bond classes as an ordered dict name -> (n_bonds,) bool mask over ``network``'s bonds.

    ``"all"`` (every bond) always comes first. ``classes`` may be

    - None: only ``"all"``;
    - a mapping name -> (n_bonds,) bool mask (or index array) over the network's bonds;
    - a pandas DataFrame with columns ``i``, ``j`` (particle indices of the reference
      frame, e.g. ``gelnet.topology.bond_table``): its boolean columns ``high_ebc``,
      ``in_tetrahedron``, ``in_bipyramid`` become the classes ``"high_ebc"``,
      ``"tetrahedra"``, ``"bipyramids"``; the ``bridge`` column's "SB" and "MB" become
      classes ``"SB"`` and ``"MB"``; any other boolean column becomes a class of its
      own name; ``"other"`` collects the bonds in none of the registered classes
      (the paper's grey class; :mod:`gelnet.classes`, the same meaning everywhere). Rows are matched to the network's bonds by (i, j); bonds missing from
      the table are in no class but "all".
    """
    nb = network.n_bonds
    out: dict[str, np.ndarray] = {"all": np.ones(nb, dtype=bool)}
    if classes is None:
        return out
    if type(classes).__module__.startswith("pandas"):
        table = classes
        if "i" not in table.columns or "j" not in table.columns:
            raise InvalidInputError(
                f"The 'classes' parameter of {func} must be a bond table with columns 'i' and 'j' (particle indices of "
                f"the reference frame). Got columns {list(table.columns)}."
            )
        bid = network.bond_id(table["i"].to_numpy(np.int64), table["j"].to_numpy(np.int64))
        if np.any(bid < 0):
            bad = int(np.flatnonzero(bid < 0)[0])
            raise InvalidInputError(
                f"The bond table given to {func} has {int((bid < 0).sum())} row(s) that are not bonds of the reference "
                f"network (first: i={int(table['i'].iloc[bad])}, j={int(table['j'].iloc[bad])}). Build the table from "
                "the reference frame's network (same delta), or pass network=."
            )
        in_table = np.zeros(nb, dtype=bool)
        in_table[bid] = True
        # the registry's classes ("bridges" is reported by its parts SB and MB here)
        for name, mrow in table_masks(table, unions=False).items():
            if name == ALL:
                continue
            m = np.zeros(nb, dtype=bool)
            m[bid] = mrow
            out[name] = m & in_table
        # any other boolean column is a class of its own name (it does not change "other")
        for col in table.columns:
            if col not in ("i", "j") and col not in COLUMNS and table[col].dtype == bool:
                m = np.zeros(nb, dtype=bool)
                m[bid] = table[col].to_numpy(dtype=bool)
                out[str(col)] = m
        if OTHER in out:  # move "other" last
            out[OTHER] = out.pop(OTHER)
        return out
    if isinstance(classes, Mapping):
        for name, mask in classes.items():
            name = str(name)
            if name == "all":
                raise InvalidInputError(f"The class name 'all' is reserved in {func} (it is always reported).")
            m = np.asarray(mask)
            if m.dtype != bool:
                if m.ndim != 1 or (m.size and m.dtype.kind not in "iu"):
                    raise InvalidInputError(
                        f"The 'classes' parameter of {func} maps {name!r} to something that is neither a bool mask "
                        f"nor an index array over the {nb} reference bonds."
                    )
                if m.size == nb and nb > 2 and np.isin(m, (0, 1)).all():
                    raise InvalidInputError(
                        f"The 'classes' parameter of {func} maps {name!r} to {nb} integers that are all 0 or 1: a 0/1 "
                        f"mask or the indices 0 and 1? Pass a bool mask (mask.astype(bool)) or an index array."
                    )
                if m.size and (m.min() < -nb or m.max() >= nb):
                    raise InvalidInputError(
                        f"The 'classes' parameter of {func} maps {name!r} to bond indices up to {int(m.max())}; the "
                        f"reference network has {nb} bonds (indices 0 .. {nb - 1})."
                    )
                b = np.zeros(nb, dtype=bool)
                b[m.astype(np.int64)] = True
                m = b
            if m.shape != (nb,):
                raise InvalidInputError(
                    f"The 'classes' parameter of {func} maps {name!r} to a mask of shape {m.shape}; the reference "
                    f"network has {nb} bonds, so it must have shape ({nb},)."
                )
            out[name] = m.copy()
        return out
    raise InvalidInputError(
        f"The 'classes' parameter of {func} must be None, a bond table (pandas DataFrame with i, j and class columns) "
        f"or a mapping name -> bool mask over the reference bonds. Got {type(classes).__name__} instead."
    )


def particle_classes(bond_classes: dict[str, np.ndarray], network) -> dict[str, np.ndarray]:
    """Per-particle membership: a particle belongs to a class when one of its bonds does.

    ``"all"`` is every particle (bonded or not).
    """
    n = network.n_particles
    out = {}
    for name, m in bond_classes.items():
        if name == "all":
            out[name] = np.ones(n, dtype=bool)
            continue
        p = np.zeros(n, dtype=bool)
        p[network.i[m]] = True
        p[network.j[m]] = True
        out[name] = p
    return out
