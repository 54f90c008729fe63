"""Quick gel diagnostics for runs: coordination, largest cluster, percolation across periodic faces."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io import as_frame

__all__ = ["GelSummary", "gel_summary"]


@dataclass(frozen=True)
class GelSummary:
    """Diagnostics of one frame.

    Attributes
    ----------
    n_particles, n_bonds : int
    mean_coordination : float
        2 n_bonds / N.
    largest_cluster_fraction : float
        Share of particles in the largest connected component.
    percolation_dimension : int
        Rank (0-3) of the lattice vectors by which the largest cluster wraps onto itself: 3 means it
        spans the periodic box in every direction (a space-spanning gel).
    """

    n_particles: int
    n_bonds: int
    mean_coordination: float
    largest_cluster_fraction: float
    percolation_dimension: int

    @property
    def percolates(self) -> bool:
        """True when the largest cluster spans the box in all three directions."""
        return self.percolation_dimension == 3

    def to_dataframe(self):
        import pandas as pd

        d = dict(self.__dict__)
        d["percolates"] = self.percolates
        return pd.DataFrame([d])


def gel_summary(frame, *, delta: float = 0.05) -> GelSummary:
    r"""Mean coordination and percolation of the contact network ``h_ij <= delta`` of a frame.

    Percolation: :func:`gelnet.topology.percolation_dimension` of the largest cluster.

    Cost O(N + n_bonds) after the contact search.

    Examples
    --------
    >>> import gelnet
    >>> # a straight chain through a periodic box of 10 spheres of radius 1 percolates along x only
    >>> pos = [[-9 + 2 * k, 0, 0] for k in range(10)]
    >>> s = gel_summary(gelnet.Frame(pos, 1.0, gelnet.Box(20, 20, 20)), delta=0.01)
    >>> s.mean_coordination, s.percolation_dimension
    (2.0, 1)
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..topology import contact_network, percolation_dimension

    frame = as_frame(frame, "gel_summary")
    net = contact_network(frame, delta=delta)
    n = frame.n_particles
    nb = net.n_bonds
    if nb == 0:
        return GelSummary(n, 0, 0.0, 1.0 / max(n, 1), 0)
    A = coo_matrix((np.ones(nb), (net.i, net.j)), shape=(n, n))
    sizes = np.bincount(connected_components(A, directed=False)[1])
    return GelSummary(n, nb, 2.0 * nb / n, float(sizes.max()) / n, percolation_dimension(net))
