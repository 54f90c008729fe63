"""The contact network: sorted bond arrays, per-bond data and CSR adjacency."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validation import check_array, check_int
from ..errors import InvalidInputError
from ..frame import Frame

__all__ = ["ContactNetwork", "bond_kinds"]


def _ro(a):
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def particle_labels(frame: Frame, kinds: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Per-particle labels used to name bond kinds, and their rank for ordering within a pair.

    ``"size"``: "S"/"L" by radius (needs at most two distinct radii; one radius gives "S").
    ``"type"``: the type names, ranked by type id. ``"auto"``: "size" when there are
    exactly two distinct radii (bimodal gels, the paper's SS/SL/LL), otherwise the type
    names.
    """
    radii = frame.radii
    uniq = np.unique(radii)
    if kinds == "auto":
        kinds = "size" if len(uniq) == 2 else "type"
    if kinds == "size":
        if len(uniq) > 2:
            raise InvalidInputError(
                f"The 'kinds' parameter of contact_network can be 'size' only for at most two distinct radii. "
                f"Found {len(uniq)}; use kinds='type'."
            )
        large = radii > uniq[0] if len(uniq) == 2 else np.zeros(len(radii), bool)
        return np.where(large, "L", "S"), large.astype(np.int64)
    if kinds == "type":
        return frame.type_names, frame.typeid
    raise InvalidInputError(
        f"The 'kinds' parameter of contact_network must be one of 'auto', 'size', 'type'. Got {kinds!r} instead."
    )


def bond_kinds(labels: tuple[np.ndarray, np.ndarray], i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Bond kind per bond: the two particle labels in rank order, joined ("SL"; "small-large" for longer names)."""
    names, rank = labels
    first = rank[i] <= rank[j]
    lo = np.where(first, names[i], names[j])
    hi = np.where(first, names[j], names[i])
    sep = "" if all(len(x) == 1 for x in np.unique(names)) else "-"
    return np.char.add(np.char.add(lo.astype(str), sep), hi.astype(str))


@dataclass(frozen=True, eq=False)
class ContactNetwork:
    """Bonds of a particle system as sorted arrays plus CSR adjacency.

    Attributes
    ----------
    i, j : (n_bonds,) int64
        Bond end points with ``i < j``, sorted by (i, j).
    h : (n_bonds,) float64
        Surface gap ``|r_ij| - (a_i + a_j)``; NaN for networks made from bare edges.
    vectors : (n_bonds, 3) float64
        Minimum-image separation ``r_j - r_i``; NaN for networks made from bare edges.
    kind : (n_bonds,) str
        Bond kind: "SS", "SL", "LL" (bimodal by radius) or the pair of type names.
    n_particles : int
        Number of nodes, including particles without bonds.
    delta : float
        Contact threshold used (NaN when built from edges).
    indptr, indices, bond_index :
        CSR adjacency (symmetric): the neighbours of particle p are
        ``indices[indptr[p]:indptr[p+1]]`` (sorted) and the bonds joining them are
        ``bond_index[indptr[p]:indptr[p+1]]``.
    frame : Frame or None
        The frame the network was built from (not copied).
    """

    i: np.ndarray
    j: np.ndarray
    h: np.ndarray
    vectors: np.ndarray
    kind: np.ndarray
    n_particles: int
    delta: float = float("nan")
    frame: Frame | None = field(default=None, repr=False)
    indptr: np.ndarray = field(init=False, repr=False)
    indices: np.ndarray = field(init=False, repr=False)
    bond_index: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        i = np.asarray(self.i, dtype=np.int64)
        j = np.asarray(self.j, dtype=np.int64)
        n = int(self.n_particles)
        nb = len(i)
        key = i * max(n, 1) + j
        if nb and np.any(np.diff(key) <= 0):
            order = np.argsort(key, kind="stable")
            i, j = i[order], j[order]
            h = np.asarray(self.h)[order]
            vec = np.asarray(self.vectors)[order]
            kind = np.asarray(self.kind)[order]
        else:
            h, vec, kind = np.asarray(self.h), np.asarray(self.vectors), np.asarray(self.kind)
        # CSR over both directions, neighbours sorted
        src = np.concatenate([i, j])
        dst = np.concatenate([j, i])
        bid = np.concatenate([np.arange(nb), np.arange(nb)])
        o = np.argsort(src * max(n, 1) + dst, kind="stable")
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.add.at(indptr, src + 1, 1)
        np.cumsum(indptr, out=indptr)
        for name, value in (
            ("i", i),
            ("j", j),
            ("h", h.astype(np.float64)),
            ("vectors", vec.astype(np.float64).reshape(nb, 3)),
            ("kind", kind.astype(str)),
            ("indptr", indptr),
            ("indices", dst[o].astype(np.int64)),
            ("bond_index", bid[o].astype(np.int64)),
        ):
            object.__setattr__(self, name, _ro(value))
        object.__setattr__(self, "n_particles", n)
        object.__setattr__(self, "delta", float(self.delta))

    # ------------------------------------------------------------------
    @classmethod
    def from_edges(cls, i, j, *, frame: Frame | None = None, n_particles: int | None = None, kind=None) -> "ContactNetwork":
        """A network from given bonds (any order, either orientation; duplicates and self-loops are errors).

        With a ``frame`` the separation vectors, gaps and kinds are computed from it;
        otherwise they are NaN / "" and ``n_particles`` defaults to ``max(i, j) + 1``.
        """
        f = "ContactNetwork.from_edges"
        i = check_array(i, "i", f, shape=(None,), dtype=np.int64)
        j = check_array(j, "j", f, shape=(len(i),), dtype=np.int64)
        if frame is not None:
            n = frame.n_particles
        elif n_particles is not None:
            n = check_int(n_particles, "n_particles", f, low=0)
        else:
            n = int(max(i.max(initial=-1), j.max(initial=-1)) + 1)
        if len(i) and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= n):
            raise InvalidInputError(f"The bonds given to {f} must index particles 0..{n - 1}. Got indices outside that range.")
        if np.any(i == j):
            raise InvalidInputError(f"The bonds given to {f} contain self-loops (i == j); remove them.")
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        key = lo * max(n, 1) + hi
        if len(np.unique(key)) != len(key):
            raise InvalidInputError(f"The bonds given to {f} contain duplicated pairs; give each bond once.")
        if frame is not None:
            vec = frame.box.minimum_image(frame.positions[hi] - frame.positions[lo])
            h = np.linalg.norm(vec, axis=1) - frame.radii[lo] - frame.radii[hi]
            kinds = bond_kinds(particle_labels(frame), lo, hi) if kind is None else np.asarray(kind)
        else:
            vec = np.full((len(lo), 3), np.nan)
            h = np.full(len(lo), np.nan)
            kinds = np.full(len(lo), "") if kind is None else np.asarray(kind)
        return cls(lo, hi, h, vec, kinds, n, frame=frame)

    @property
    def n_bonds(self) -> int:
        """Number of bonds."""
        return len(self.i)

    @property
    def degree(self) -> np.ndarray:
        """(n_particles,) number of bonds per particle (coordination number z)."""
        return np.diff(self.indptr)

    @property
    def distance(self) -> np.ndarray:
        """(n_bonds,) centre-to-centre distance |r_ij|."""
        return np.linalg.norm(self.vectors, axis=1)

    def neighbors(self, p: int) -> np.ndarray:
        """Sorted neighbours of particle ``p``."""
        if isinstance(p, (bool, np.bool_)) or not isinstance(p, (int, np.integer)) or not 0 <= p < self.n_particles:
            raise InvalidInputError(f"The 'p' parameter of ContactNetwork.neighbors must be a particle index in 0 .. "
                                    f"{self.n_particles - 1}. Got {p!r} instead.")
        return self.indices[self.indptr[p] : self.indptr[p + 1]]

    def bond_id(self, a, b) -> np.ndarray:
        """Index of bond (a, b) in the bond arrays, -1 where there is none (vectorised)."""
        a = np.atleast_1d(np.asarray(a, dtype=np.int64))
        b = np.atleast_1d(np.asarray(b, dtype=np.int64))
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = self.i * self.n_particles + self.j
        q = lo * self.n_particles + hi
        pos = np.searchsorted(key, q)
        pos = np.minimum(pos, max(len(key) - 1, 0))
        found = (len(key) > 0) & (key[pos] == q) if len(key) else np.zeros(len(q), bool)
        return np.where(found, pos, -1)

    def to_networkx(self):
        """An undirected ``networkx.Graph`` with every particle as a node and bond data as edge attributes."""
        import networkx as nx

        g = nx.Graph()
        g.add_nodes_from(range(self.n_particles))
        g.add_edges_from(
            (int(a), int(b), {"h": float(h), "kind": str(k), "bond": int(e)})
            for e, (a, b, h, k) in enumerate(zip(self.i, self.j, self.h, self.kind))
        )
        return g

    def to_scipy(self):
        """The symmetric adjacency as a ``scipy.sparse.csr_array`` of ones."""
        from scipy.sparse import csr_array

        data = np.ones(len(self.indices))
        return csr_array((data, self.indices, self.indptr), shape=(self.n_particles, self.n_particles))

    def to_dataframe(self):
        """One row per bond: i, j, kind, h, r, and the vector components."""
        import pandas as pd

        return pd.DataFrame(
            {
                "i": self.i,
                "j": self.j,
                "kind": pd.Categorical(self.kind),
                "h": self.h,
                "r": self.distance,
                "dx": self.vectors[:, 0],
                "dy": self.vectors[:, 1],
                "dz": self.vectors[:, 2],
            }
        )

    def components(self) -> np.ndarray:
        """(n_particles,) connected-component label per particle (scipy.sparse.csgraph)."""
        from scipy.sparse.csgraph import connected_components

        return connected_components(self.to_scipy(), directed=False)[1]

    def subnetwork(self, bond_mask) -> "ContactNetwork":
        """The network with only the bonds where ``bond_mask`` holds (all particles kept)."""
        m = np.asarray(bond_mask, dtype=bool)
        if m.shape != (self.n_bonds,):
            raise InvalidInputError(
                f"The 'bond_mask' parameter of ContactNetwork.subnetwork must have shape ({self.n_bonds},). Got {m.shape}."
            )
        return ContactNetwork(
            self.i[m], self.j[m], self.h[m], self.vectors[m], self.kind[m], self.n_particles, self.delta, frame=self.frame
        )

    def __repr__(self) -> str:
        z = 2 * self.n_bonds / self.n_particles if self.n_particles else 0.0
        return f"ContactNetwork(n_particles={self.n_particles}, n_bonds={self.n_bonds}, delta={self.delta:g}, mean_z={z:.3f})"
