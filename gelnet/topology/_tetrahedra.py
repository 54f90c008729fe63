"""Rigid units of a contact network: tetrahedra (4-cliques) and pentagonal bipyramids."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import check_choice
from ..errors import InvalidInputError
from . import _tetrahedra_kernels as K
from ._network import ContactNetwork

__all__ = ["Tetrahedra", "Bipyramids", "tetrahedra", "bipyramids"]

_METHODS = ("auto", "numba", "python")

# bonds of a pentagonal bipyramid as index pairs into its (7,) member row:
# axis (0, 1); spokes from each apex to the 5 ring members; the 5 ring edges
_BIPYRAMID_PAIRS = np.array(
    [(0, 1)]
    + [(0, 2 + r) for r in range(5)]
    + [(1, 2 + r) for r in range(5)]
    + [(2 + r, 2 + (r + 1) % 5) for r in range(5)],
    dtype=np.int64,
)
_CLIQUE_PAIRS = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], dtype=np.int64)


def _ro(a):
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _check_network(network, func) -> ContactNetwork:
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(
            f"The 'network' parameter of {func} must be a gelnet.topology.ContactNetwork (see contact_network and "
            f"ContactNetwork.from_edges). Got {type(network).__name__} instead."
        )
    return network


def _membership(network: ContactNetwork, rows: np.ndarray, pairs: np.ndarray):
    """Bond ids (len(rows), len(pairs)) of each unit and the per-bond membership count."""
    if len(rows) == 0:
        return np.empty((0, len(pairs)), np.int64), np.zeros(network.n_bonds, np.int64)
    ids = network.bond_id(rows[:, pairs[:, 0]].ravel(), rows[:, pairs[:, 1]].ravel()).reshape(len(rows), len(pairs))
    if np.any(ids < 0):  # pragma: no cover - would be a kernel bug
        raise RuntimeError("internal error: a rigid unit uses a pair that is not a bond")
    return ids, np.bincount(ids.ravel(), minlength=network.n_bonds).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Tetrahedra:
    """The 4-cliques of a contact network and the bonds they use.

    Attributes
    ----------
    cliques : (T, 4) int64
        Particle indices of every 4-clique (maximal or not), each row ascending,
        rows in lexicographic order.
    bond_mask : (n_bonds,) bool
        True for bonds in at least one 4-clique ("rigid tetrahedral" bonds).
    bond_count : (n_bonds,) int64
        Number of 4-cliques each bond belongs to.
    particle_count : (n_particles,) int64
        Number of 4-cliques each particle belongs to.
    clique_bonds : (T, 6) int64
        Bond indices of each clique's six bonds, in the order
        (01, 02, 03, 12, 13, 23) of the row's members.
    """

    cliques: np.ndarray
    bond_mask: np.ndarray
    bond_count: np.ndarray
    particle_count: np.ndarray
    clique_bonds: np.ndarray

    @property
    def count(self) -> int:
        """Number of 4-cliques T."""
        return len(self.cliques)

    @property
    def n_bonds_in(self) -> int:
        """Number of bonds in at least one 4-clique."""
        return int(self.bond_mask.sum())

    def to_dataframe(self):
        """One row per clique: columns ``clique``, ``p0``..``p3`` (ascending particle indices)."""
        import pandas as pd

        data = {"clique": np.arange(self.count)}
        data.update({f"p{k}": self.cliques[:, k] for k in range(4)})
        return pd.DataFrame(data)

    def __repr__(self) -> str:
        return f"Tetrahedra(count={self.count}, bonds_in={self.n_bonds_in} of {len(self.bond_mask)})"


@dataclass(frozen=True, eq=False)
class Bipyramids:
    """Pentagonal bipyramids: an axis bond (a, b) and a 5-ring whose members all touch a and b.

    Attributes
    ----------
    members : (P, 7) int64
        Per bipyramid: the two apexes ``a < b`` (the axis bond) first, then the five
        ring particles in ring order, starting from the ring's smallest particle
        index and going towards the smaller of its two ring neighbours. Rows are
        in lexicographic order.
    bond_mask : (n_bonds,) bool
        True for bonds in at least one bipyramid.
    bond_count : (n_bonds,) int64
        Number of bipyramids each bond belongs to.
    particle_count : (n_particles,) int64
        Number of bipyramids each particle belongs to.
    unit_bonds : (P, 16) int64
        Bond indices of each bipyramid: axis, the 5 spokes from ``a``, the 5 from
        ``b``, then the 5 ring bonds (ring[k], ring[k+1]).
    induced : bool
        Whether the 7 particles were required to share exactly these 16 bonds.
    """

    members: np.ndarray
    bond_mask: np.ndarray
    bond_count: np.ndarray
    particle_count: np.ndarray
    unit_bonds: np.ndarray
    induced: bool = True

    @property
    def count(self) -> int:
        """Number of bipyramids P."""
        return len(self.members)

    @property
    def n_bonds_in(self) -> int:
        """Number of bonds in at least one bipyramid."""
        return int(self.bond_mask.sum())

    def to_dataframe(self):
        """One row per bipyramid: ``bipyramid``, ``apex0``, ``apex1``, ``ring0``..``ring4``."""
        import pandas as pd

        data = {"bipyramid": np.arange(self.count), "apex0": self.members[:, 0], "apex1": self.members[:, 1]}
        data.update({f"ring{k}": self.members[:, 2 + k] for k in range(5)})
        return pd.DataFrame(data)

    def __repr__(self) -> str:
        return f"Bipyramids(count={self.count}, bonds_in={self.n_bonds_in} of {len(self.bond_mask)}, induced={self.induced})"


def _lexsorted(rows: np.ndarray) -> np.ndarray:
    if len(rows) < 2:
        return rows
    order = np.lexsort(rows.T[::-1])
    return rows[order]


def tetrahedra(network: ContactNetwork, *, method: str = "auto") -> Tetrahedra:
    r"""Every 4-clique of the contact network (rigid tetrahedral units) and the bonds in them.

    A 4-clique is a set of four particles that are pairwise bonded (six bonds). All
    4-cliques are listed, maximal or not, so a 5-clique contributes its five
    4-subsets. A bond is *tetrahedral* when it belongs to at least one 4-clique.

    Parameters
    ----------
    network : ContactNetwork
    method : {"auto", "numba", "python"}
        "numba" (the default behind "auto") walks the sorted CSR adjacency: for each
        particle ``a`` and higher neighbour ``b`` it merges the two sorted neighbour
        lists to get the common neighbours ``c > b`` and tests each pair (c, d) by
        binary search, in parallel over ``a``. "python" is a set-based reference.

    Returns
    -------
    Tetrahedra
        ``.cliques`` (T, 4), ``.bond_mask`` (n_bonds,), ``.bond_count``, ``.count``.

    Notes
    -----
    Cost O(sum over bonds of |N(a) ∩ N(b)|^2 log z): linear in the number of bonds
    for gels (coordination z ≈ 6); 8-25 ms for a 16k-particle gel on 2
    shared cores, ≈ 90× faster than igraph's ``cliques(4, 4)`` (docs/topology.md).

    Examples
    --------
    >>> import gelnet
    >>> from gelnet.topology import ContactNetwork, tetrahedra
    >>> k4 = ContactNetwork.from_edges([0, 0, 0, 1, 1, 2], [1, 2, 3, 2, 3, 3])
    >>> t = tetrahedra(k4)
    >>> t.count, t.cliques.tolist(), int(t.bond_mask.sum())
    (1, [[0, 1, 2, 3]], 6)
    """
    func = "tetrahedra"
    network = _check_network(network, func)
    check_choice(method, "method", func, _METHODS)
    if method == "python":
        rows = _lexsorted(K.four_cliques_python(network.indptr, network.indices))
    else:
        rows = K.four_cliques_numba(network.indptr, network.indices)
    ids, count = _membership(network, rows, _CLIQUE_PAIRS)
    pcount = np.bincount(rows.ravel(), minlength=network.n_particles).astype(np.int64)
    return Tetrahedra(_ro(rows), _ro(count > 0), _ro(count), _ro(pcount), _ro(ids))


def bipyramids(network: ContactNetwork, *, induced: bool = True, method: str = "auto") -> Bipyramids:
    r"""Pentagonal bipyramids: 7 particles, 16 bonds, five tetrahedra sharing one axis bond.

    A bipyramid is an axis bond (a, b) and five particles r_0..r_4, each bonded to
    both a and b, that form a ring r_0 - r_1 - r_2 - r_3 - r_4 - r_0: 1 axis + 10
    spokes + 5 ring bonds = 16 bonds, i.e. five 4-cliques (a, b, r_k, r_{k+1}).

    Parameters
    ----------
    network : ContactNetwork
    induced : bool, default True
        True (the paper's "7 nodes, 16 edges"): the seven particles share exactly
        these 16 bonds and no others, i.e. the ring has no chords; each such 7-set
        is reported once. False: any 7 particles containing the structure count,
        and every distinct embedding (axis bond plus ring) is listed, so a 7-set
        with extra bonds can appear several times (once per axis/ring it holds).
        Apex-apex-ring bonds beyond the 16 are impossible (all are already bonds),
        so "extra bonds" are ring chords.
    method : {"auto", "numba", "python"}
        "numba" (behind "auto"): per bond, the common neighbours of its ends and a
        depth-5 search for rings among them, in parallel over bonds. "python":
        every 5-subset of the common neighbours against every Hamiltonian cycle.

    Returns
    -------
    Bipyramids
        ``.members`` (P, 7): apexes a < b first, then the ring in ring order
        (starting at the smallest ring particle, towards its smaller ring
        neighbour); ``.bond_mask``, ``.bond_count``, ``.count``.

    Notes
    -----
    Cost O(sum over bonds of m^5) in the worst case with m = |N(a) ∩ N(b)|, which
    is <= 6 or so in gels; in practice it is a few times the cost of
    :func:`tetrahedra`.

    Examples
    --------
    >>> from gelnet.topology import ContactNetwork, bipyramids
    >>> ring = [(2 + k, 2 + (k + 1) % 5) for k in range(5)]
    >>> spokes = [(a, 2 + k) for a in (0, 1) for k in range(5)]
    >>> i, j = zip(*([(0, 1)] + spokes + ring))
    >>> bp = bipyramids(ContactNetwork.from_edges(i, j))
    >>> bp.count, bp.members.tolist(), int(bp.bond_mask.sum())
    (1, [[0, 1, 2, 3, 4, 5, 6]], 16)
    """
    func = "bipyramids"
    network = _check_network(network, func)
    check_choice(method, "method", func, _METHODS)
    if not isinstance(induced, (bool, np.bool_)):
        raise InvalidInputError(f"The 'induced' parameter of {func} must be a bool. Got {induced!r} instead.")
    if method == "python":
        rows = K.bipyramids_python(network.indptr, network.indices, network.i, network.j, bool(induced))
    else:
        rows = K.bipyramids_numba(network.indptr, network.indices, network.i, network.j, bool(induced))
    rows = _lexsorted(rows)
    ids, count = _membership(network, rows, _BIPYRAMID_PAIRS)
    pcount = np.bincount(rows.ravel(), minlength=network.n_particles).astype(np.int64)
    return Bipyramids(_ro(rows), _ro(count > 0), _ro(count), _ro(pcount), _ro(ids), bool(induced))
