"""One table of bond classes per frame, and the paper's summaries of it (Fig. 1e, Fig. 2)."""

from __future__ import annotations

import numpy as np

from .. import classes as _registry
from ..classes import table_masks
from .._validation import check_choice, check_float
from ..errors import InvalidInputError
from . import _bridges, _clusters
from ._centrality import edge_betweenness, top_fraction
from ._contacts import contact_network
from ._network import ContactNetwork
from ._tetrahedra import bipyramids, tetrahedra

__all__ = ["bond_table", "class_masks", "class_overlaps", "class_composition"]

CLASSES = ("tetrahedra", "bipyramids", "ebc", "bridges")


def bond_table(
    frame_or_network=None,
    *,
    classes=("tetrahedra", "bipyramids", "ebc"),
    network: ContactNetwork | None = None,
    delta: float = 0.05,
    fraction: float = 0.1,
    seed=None,
    ebc_k: int | None = None,
    ebc_normalized: str = "bonds",
    induced: bool = True,
    labels=None,
    cluster_options: dict | None = None,
    n_jobs: int | None = None,
):
    r"""One row per bond with its classes: the frame's bond table.

    Parameters
    ----------
    frame_or_network : Frame, ContactNetwork, or anything contact_network accepts
        The system. A :class:`ContactNetwork` (here or via ``network=``) is used as is.
    classes : sequence of {"tetrahedra", "bipyramids", "ebc", "bridges"}
        Which classes to compute; only these columns are added (and paid for):

        - "tetrahedra": ``in_tetrahedron`` (bool), bond in any 4-clique (:func:`tetrahedra`).
        - "bipyramids": ``in_bipyramid`` (bool), bond in a pentagonal bipyramid
          (:func:`bipyramids`, ``induced=`` as there).
        - "ebc": ``ebc`` (float, :func:`edge_betweenness` with ``ebc_normalized``) and
          ``high_ebc`` (bool, :func:`top_fraction` with ``fraction``).
        - "bridges": ``cluster_i``, ``cluster_j`` (int, -1 outside the largest component)
          and ``bridge`` (categorical "none" | "SB" | "MB"), from
          ``gelnet.topology.clusters(network, seed=seed, **cluster_options)`` (or the given
          ``labels``) and ``gelnet.topology.bridges(network, labels)``, and
          ``bridge_confidence`` (float): the fraction of the other seeds' partitions that
          agree on whether the bond is a bridge (``Clusters.bridge_agreement``; pass
          ``cluster_options={"n_seeds": 5}``, or a multi-seed :class:`Clusters` as
          ``labels``), NaN with a single seed or plain labels.
    network : ContactNetwork, optional
        A prebuilt network (then ``frame_or_network`` may be omitted).
    delta : float
        Contact threshold when the network is built here.
    fraction : float
        Top fraction of EBC flagged as ``high_ebc`` (0.1, the paper's top 10 %).
    seed : None, int or Generator
        Seeds the EBC source sampling (only with ``ebc_k``) and the clustering.
    ebc_k : int, optional
        Sampled sources for EBC (default exact).
    ebc_normalized : {"none", "bonds", "pairs"}
        Normalisation of the ``ebc`` column; default "bonds" (÷ n_bonds, the paper's
        figures). The ranking and ``high_ebc`` do not depend on it.
    labels : (n_particles,) int or Clusters, optional
        Cluster labels (or a :func:`clusters` result, whose ``bridge_agreement`` then
        fills ``bridge_confidence``) to use for "bridges" instead of running the
        clustering.
    n_jobs : int, optional
        Threads for EBC.

    Returns
    -------
    pandas.DataFrame
        Columns ``i``, ``j``, ``kind`` (categorical), ``h``, then the class columns in
        the order above. ``DataFrame.attrs`` records ``n_particles``, ``delta``,
        ``step``, ``strain`` (when the network has a frame), ``fraction``,
        ``ebc_normalized`` and ``ebc_k``.

    Examples
    --------
    >>> from gelnet.topology import ContactNetwork, bond_table
    >>> k4 = ContactNetwork.from_edges([0, 0, 0, 1, 1, 2, 3], [1, 2, 3, 2, 3, 3, 4])
    >>> t = bond_table(k4, classes=("tetrahedra", "ebc"))
    >>> t[["i", "j", "in_tetrahedron", "high_ebc"]].values.tolist()[-2:]
    [[2, 3, True, False], [3, 4, False, True]]
    """
    import pandas as pd

    func = "bond_table"
    if isinstance(classes, str):
        classes = (classes,)
    classes = tuple(classes)
    for c in classes:
        check_choice(c, "classes", func, CLASSES)
    fraction = check_float(fraction, "fraction", func, low=0.0, high=1.0)
    if network is None:
        if isinstance(frame_or_network, ContactNetwork):
            network = frame_or_network
        elif frame_or_network is None:
            raise InvalidInputError(f"{func} needs a frame or a network (network=). Got neither.")
        else:
            network = contact_network(frame_or_network, delta=delta)
    elif not isinstance(network, ContactNetwork):
        raise InvalidInputError(
            f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead."
        )
    elif frame_or_network is not None and frame_or_network is not network:
        raise InvalidInputError(f"{func} takes a frame or network=, not both.")

    cols = {
        "i": network.i,
        "j": network.j,
        "kind": pd.Categorical(network.kind),
        "h": network.h,
    }
    if "tetrahedra" in classes:
        cols["in_tetrahedron"] = np.array(tetrahedra(network).bond_mask)
    if "bipyramids" in classes:
        cols["in_bipyramid"] = np.array(bipyramids(network, induced=induced).bond_mask)
    if "ebc" in classes:
        b = edge_betweenness(network, normalized=ebc_normalized, k=ebc_k, seed=seed, n_jobs=n_jobs)
        cols["ebc"] = b
        cols["high_ebc"] = top_fraction(b, fraction)
    if "bridges" in classes:
        if labels is None:
            labels = _clusters.clusters(network, seed=seed, **(cluster_options or {}))
        confidence = getattr(labels, "bridge_agreement", None)
        labels = np.asarray(getattr(labels, "labels", labels))
        if labels.shape != (network.n_particles,):
            raise InvalidInputError(
                f"The 'labels' parameter of {func} must have shape ({network.n_particles},). Got shape {labels.shape}."
            )
        cols["cluster_i"] = labels[network.i]
        cols["cluster_j"] = labels[network.j]
        cols["bridge"] = pd.Categorical(np.asarray(_bridges.bridges(network, labels)), categories=["none", "SB", "MB"])
        cols["bridge_confidence"] = (np.full(network.n_bonds, np.nan) if confidence is None
                                     else np.asarray(confidence, dtype=np.float64))
    for c in _registry.REGISTRY:
        # classes that follow from the network alone (gelnet/classes.py): cheap, so every table has them
        if c.derive is not None and c.column not in cols:
            cols[c.column] = np.asarray(c.derive(network), dtype=bool)
    table = pd.DataFrame(cols)
    table.attrs.update(
        {
            "n_particles": network.n_particles,
            "delta": network.delta,
            "fraction": fraction,
            "ebc_normalized": ebc_normalized if "ebc" in classes else None,
            "ebc_k": ebc_k,
        }
    )
    if network.frame is not None:
        table.attrs.update({"step": network.frame.step, "strain": network.frame.strain})
    return table


def class_masks(table) -> dict:
    """The bond classes present in a bond table, as name -> (n_bonds,) bool mask.

    "all"; "tetrahedra" (``in_tetrahedron``); "bipyramids" (``in_bipyramid``);
    "high_ebc"; "SB", "MB" and "bridges" (SB or MB) from ``bridge``; "other": bonds in
    none of the registered classes (the grey class of Figs. 1f, 3, 4), given whenever at
    least one class column exists. One definition for all of gelnet: :mod:`gelnet.classes`.
    """
    return table_masks(table)


def _masks(table, classes):
    masks = class_masks(table) if classes is None else dict(classes)
    for name, m in masks.items():
        m = np.asarray(m)
        if m.shape != (len(table),) or m.dtype != bool:
            raise InvalidInputError(
                f"The 'classes' parameter must map names to bool masks of shape ({len(table)},). Got {m.dtype} "
                f"of shape {m.shape} for {name!r}."
            )
    return masks


def class_overlaps(table, classes=None):
    r"""Fraction of each bond class that lies in each other class (Fig. 1e), both directions.

    For every ordered pair of classes (A, B), ``fraction`` = |A ∩ B| / |A|: "the
    fraction of A bonds that are also B bonds". Fig. 1e's left panel is
    (A ∈ {high_ebc, MB, SB}, B = tetrahedra), its right panel (A ∈ {tetrahedra, MB,
    SB}, B = high_ebc); both are rows of this table.

    Parameters
    ----------
    table : pandas.DataFrame
        A :func:`bond_table`.
    classes : mapping name -> bool mask, optional
        Default :func:`class_masks` of the table.

    Returns
    -------
    pandas.DataFrame
        Columns ``of`` (A), ``in`` (B), ``n_of`` = |A|, ``n_both`` = |A ∩ B|,
        ``fraction`` (NaN when A is empty). Pairs with A = B are included (1.0).
    """
    import pandas as pd

    masks = _masks(table, classes)
    rows = []
    for a, ma in masks.items():
        na = int(ma.sum())
        for b, mb in masks.items():
            nboth = int((ma & mb).sum())
            rows.append({"of": a, "in": b, "n_of": na, "n_both": nboth, "fraction": nboth / na if na else np.nan})
    return pd.DataFrame(rows)


def class_composition(table, classes=None):
    r"""Composition of each bond class by bond kind (SS / SL / LL), Fig. 2.

    Returns
    -------
    pandas.DataFrame
        Columns ``class``, ``kind``, ``count``, ``fraction`` (of the class; NaN for an
        empty class), one row per class and kind (every kind present in the table,
        zero counts included), kinds in sorted order.
    """
    import pandas as pd

    masks = _masks(table, classes)
    kinds = table["kind"].astype(str).to_numpy()
    uniq = sorted(set(kinds.tolist()))
    rows = []
    for name, m in masks.items():
        total = int(m.sum())
        for k in uniq:
            c = int((m & (kinds == k)).sum())
            rows.append({"class": name, "kind": k, "count": c, "fraction": c / total if total else np.nan})
    return pd.DataFrame(rows)
