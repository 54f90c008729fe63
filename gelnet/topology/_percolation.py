r"""Percolation of a contact network across periodic faces, and the percolation time of a gelling trajectory."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import check_float
from ..errors import InvalidInputError
from ._contacts import contact_network
from ._network import ContactNetwork

__all__ = ["Percolation", "percolation_dimension", "percolation_time"]


def percolation_dimension(network: ContactNetwork) -> int:
    r"""Number of independent directions (0-3) in which the largest cluster wraps onto itself.

    The largest connected component is unwrapped along a breadth-first spanning tree, following
    the minimum-image bond vectors; every bond outside the tree then closes a loop whose
    positions disagree by a lattice vector :math:`n = \mathrm{round}(M^{-1}(u_j - u_i - r_{ij}))`.
    The rank of those vectors is the dimension: 3 means a space-spanning network (a gel), 1 a
    strand that wraps along one axis. Open boundaries (confocal data) give 0.

    Cost O(N + n_bonds).

    Parameters
    ----------
    network : ContactNetwork
        Built with a frame (the box is needed).

    Returns
    -------
    int

    Examples
    --------
    >>> import gelnet
    >>> from gelnet.topology import contact_network
    >>> pos = [[-9 + 2 * k, 0, 0] for k in range(10)]       # a straight chain across a periodic box
    >>> net = contact_network(gelnet.Frame(pos, 1.0, gelnet.Box(20, 20, 20)), delta=0.01)
    >>> percolation_dimension(net)
    1
    """
    if not isinstance(network, ContactNetwork) or network.frame is None:
        raise InvalidInputError(
            "percolation_dimension needs a ContactNetwork built from a frame (contact_network(frame)): whether a "
            "cluster wraps through the box depends on the bond vectors across periodic faces. Got "
            + (f"a network without a frame." if isinstance(network, ContactNetwork) else f"{type(network).__name__}.")
        )
    return _percolation(network)[0]


def _percolation(network: ContactNetwork) -> tuple[int, float]:
    """(percolation dimension, largest-cluster fraction) from one connected-components pass."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    n = network.n_particles
    i, j, vec = network.i, network.j, network.vectors
    if len(i) == 0:
        return 0, (1.0 / n if n else 0.0)
    A = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    A = A + A.T
    _, lab = connected_components(A, directed=False)
    sizes = np.bincount(lab)
    big = int(np.argmax(sizes))
    fraction = float(sizes[big]) / n
    if network.frame is None:
        return 0, fraction
    root = int(np.flatnonzero(lab == big)[0])
    order, pred = breadth_first_order(A, root, directed=False, return_predecessors=True)
    # the tree bond of each reached node p: (pred[p], p) is stored as (i, j) or as (j, i)
    key = i.astype(np.int64) * n + j
    sort = np.argsort(key)
    p = order[1:]
    q = pred[p]
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    b = sort[np.searchsorted(key[sort], lo.astype(np.int64) * n + hi)]
    step = np.where((i[b] == q)[:, None], vec[b], -vec[b])
    u = np.zeros((n, 3))
    where = np.empty(n, dtype=np.int64)
    where[p] = np.arange(len(p))
    ul = u.tolist()
    sl = step.tolist()
    for node, parent in zip(p.tolist(), q.tolist()):  # parents come first in breadth-first order
        a, s = ul[parent], sl[where[node]]
        ul[node] = [a[0] + s[0], a[1] + s[1], a[2] + s[2]]
    u = np.asarray(ul)
    inb = lab[i] == big
    mism = (u[j[inb]] - u[i[inb]] - vec[inb]) @ network.frame.box.inverse.T
    nvec = np.rint(mism)
    nvec = nvec[np.any(nvec != 0, axis=1)]
    return (int(np.linalg.matrix_rank(nvec)) if len(nvec) else 0), fraction


@dataclass(frozen=True, eq=False)
class Percolation:
    """When a gelling trajectory first spans its periodic box, and from when it stays spanning.

    Attributes
    ----------
    time : float
        Time (from ``origin``) of the first frame whose largest cluster spans the box in 3-D
        (NaN if none does). The resolution is the frame spacing: the true crossing lies
        between this frame and the one before.
    stable_time : float
        Time (from ``origin``) from which every later frame of the selection spans in 3-D
        (NaN if the last frame does not).
    origin : float
        Time zero (the start of gelation when known, else the first frame's time).
    table : pandas.DataFrame
        One row per frame: ``frame``, ``time`` (absolute), ``dimension``, ``largest_fraction``,
        ``mean_coordination``.
    """

    time: float
    stable_time: float
    origin: float
    table: object

    @property
    def found(self) -> bool:
        """True when some frame spans the box in 3-D."""
        return bool(np.isfinite(self.time))

    def age(self, time: float) -> float:
        """``(time - origin) / self.time``: an age in units of the percolation time (NaN if not found)."""
        return float((time - self.origin) / self.time) if self.found and self.time > 0 else float("nan")

    def to_dataframe(self):
        return self.table.copy()


def percolation_time(trajectory, *, delta: float = 0.05, origin: float | None = None, start=None, stop=None,
                     step=None, frames=None, progress: bool = False) -> Percolation:
    r"""Percolation time of a gelling trajectory: the first frame whose largest cluster spans the box in 3-D.

    Each selected frame's contact network (:math:`h_{ij} \le \Delta`) is tested with
    :func:`percolation_dimension`.

    Parameters
    ----------
    trajectory : path, gelnet.io.Trajectory or sequence of Frame
    delta : float
        Contact threshold on the surface gap.
    origin : float, optional
        Time zero, e.g. the end of the equilibration before the attraction is switched on
        (``scene.protocol.equilibrate`` for gelnet's scenes). Default: the first selected frame's time.
    start, stop, step, frames :
        Frame selection (not both kinds).
    progress : bool
        A tqdm bar over the frames.

    Returns
    -------
    Percolation

    Notes
    -----
    Cost: one contact search and one O(N + n_bonds) traversal per frame.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    # the analysis layer sits above topology (it imports it): imported at call time, not at import
    from ..analysis.base import as_source, select_frames

    func = "percolation_time"
    delta = check_float(delta, "delta", func, low=0.0, low_inclusive=False)
    src = as_source(trajectory, func)
    try:
        idx = select_frames(len(src), func, start=start, stop=stop, step=step, frames=frames)
        rows = []
        for k in tqdm(idx, desc=func, disable=not progress, unit="frame"):
            f = src[int(k)]
            net = contact_network(f, delta=delta)
            dim, largest = _percolation(net)
            rows.append({"frame": int(k), "time": float(f.time), "dimension": dim, "largest_fraction": largest,
                         "mean_coordination": 2.0 * net.n_bonds / max(net.n_particles, 1)})
    finally:
        if src is not trajectory:  # close only what was opened here
            src.close()
    table = pd.DataFrame(rows)
    t = table["time"].to_numpy()
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        bad = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise InvalidInputError(
            f"{func} needs frames in time order with increasing times, but frame {int(table['frame'].iloc[bad + 1])} "
            f"has time {t[bad + 1]:g} after {t[bad]:g}. Select the frames in increasing order; a trajectory without "
            f"logged times (all 0) needs them, e.g. gelnet.io.open(path, dt=...) for GSD."
        )
    t0 = float(t[0]) if origin is None else check_float(origin, "origin", func)
    spans = table["dimension"].to_numpy() == 3
    first = float(t[np.argmax(spans)] - t0) if spans.any() else float("nan")
    if spans[-1]:
        last_gap = np.flatnonzero(~spans)
        stable = float(t[last_gap[-1] + 1] - t0) if len(last_gap) else float(t[0] - t0)
    else:
        stable = float("nan")
    return Percolation(first, stable, t0, table)

