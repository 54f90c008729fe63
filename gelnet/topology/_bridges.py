"""Bridges between clusters: single (SB) and multiple (MB) bridging bonds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import check_array
from ..errors import InvalidInputError
from ._network import ContactNetwork

__all__ = ["Bridges", "bridge_table", "bridges", "BRIDGE_CLASSES"]

#: Categories of the per-bond bridge class, in this order.
BRIDGE_CLASSES = ("none", "SB", "MB")


@dataclass(frozen=True, eq=False)
class Bridges:
    """Bridging bonds of a clustered network.

    Attributes
    ----------
    bond_class : pandas.Categorical, (n_bonds,)
        "none", "SB" or "MB" per bond (categories in that order).
    cluster_i, cluster_j : (n_bonds,) int64
        Cluster of each end of every bond (-1 outside the clustered component).
    pairs : pandas.DataFrame
        One row per pair of clusters joined by at least one bond: ``cluster_a <
        cluster_b``, ``n_bonds`` and ``bridge`` ("SB" if one bond, else "MB"), sorted.
    """

    bond_class: object
    cluster_i: np.ndarray
    cluster_j: np.ndarray
    pairs: object

    @property
    def n_pairs(self) -> int:
        """Cluster pairs joined by at least one bond."""
        return len(self.pairs)

    @property
    def n_single(self) -> int:
        """Cluster pairs joined by exactly one bond."""
        return int((self.pairs["n_bonds"] == 1).sum())

    @property
    def fraction_single(self) -> float:
        """Fraction of connected cluster pairs that are singly connected (NaN without pairs)."""
        return self.n_single / self.n_pairs if self.n_pairs else float("nan")

    @property
    def counts(self) -> dict:
        """Number of bonds per class."""
        return {c: int((np.asarray(self.bond_class) == c).sum()) for c in BRIDGE_CLASSES}

    def to_dataframe(self):
        """One row per bond: ``bond``, ``cluster_i``, ``cluster_j``, ``bridge``."""
        import pandas as pd

        return pd.DataFrame(
            {
                "bond": np.arange(len(self.cluster_i)),
                "cluster_i": self.cluster_i,
                "cluster_j": self.cluster_j,
                "bridge": self.bond_class,
            }
        )


def _labels_of(labels, network, func):
    labels = getattr(labels, "labels", labels)  # a Clusters result works too
    return check_array(labels, "labels", func, shape=(network.n_particles,), dtype=np.int64)


def bridge_table(network: ContactNetwork, labels) -> Bridges:
    """Classify bonds between clusters and tabulate cluster pairs.

    A bond whose two ends lie in different clusters (both labels >= 0) is a bridge. Its
    cluster pair is **SB** (single bridge) if that pair shares exactly one bond and
    **MB** (multiple bridges) if it shares more; every other bond (inside a cluster, or
    touching a particle labelled -1) is "none".

    Parameters
    ----------
    network : ContactNetwork
    labels : (n_particles,) int, or a :class:`Clusters` result

    Returns
    -------
    Bridges

    Notes
    -----
    Cost O(n_bonds log n_bonds).

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> net = gelnet.topology.ContactNetwork.from_edges([0, 1, 2, 3, 2], [1, 2, 3, 4, 4])
    >>> b = bridge_table(net, np.array([0, 0, 1, 1, 2]))
    >>> list(b.bond_class), b.fraction_single
    (['none', 'SB', 'none', 'MB', 'MB'], 0.5)
    """
    import pandas as pd

    func = "bridge_table"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    lab = _labels_of(labels, network, func)
    ci, cj = lab[network.i], lab[network.j]
    inter = (ci >= 0) & (cj >= 0) & (ci != cj)
    a = np.minimum(ci, cj)[inter]
    b = np.maximum(ci, cj)[inter]
    cls = np.zeros(network.n_bonds, dtype=np.int8)
    if len(a):
        key = np.stack([a, b], axis=1)
        uniq, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv = inv.reshape(-1)
        cls[inter] = np.where(counts[inv] == 1, 1, 2)
        pairs = pd.DataFrame(
            {
                "cluster_a": uniq[:, 0].astype(np.int64),
                "cluster_b": uniq[:, 1].astype(np.int64),
                "n_bonds": counts.astype(np.int64),
                "bridge": pd.Categorical(np.where(counts == 1, "SB", "MB"), categories=["SB", "MB"]),
            }
        )
    else:
        pairs = pd.DataFrame(
            {
                "cluster_a": np.zeros(0, np.int64),
                "cluster_b": np.zeros(0, np.int64),
                "n_bonds": np.zeros(0, np.int64),
                "bridge": pd.Categorical([], categories=["SB", "MB"]),
            }
        )
    bond_class = pd.Categorical.from_codes(cls, categories=list(BRIDGE_CLASSES))
    ci = ci.copy()
    cj = cj.copy()
    ci.setflags(write=False)
    cj.setflags(write=False)
    return Bridges(bond_class, ci, cj, pairs)


def bridges(network: ContactNetwork, labels):
    """Bridge class of every bond: a (n_bonds,) ``pandas.Categorical`` of "none" | "SB" | "MB".

    Shorthand for ``bridge_table(network, labels).bond_class``; see :func:`bridge_table`
    for the definitions, the per-cluster-pair table and the fraction of singly connected
    pairs.

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> net = gelnet.topology.ContactNetwork.from_edges([0, 1, 0], [1, 2, 2])
    >>> list(bridges(net, np.array([0, 0, 1])))
    ['none', 'MB', 'MB']
    """
    return bridge_table(network, labels).bond_class
