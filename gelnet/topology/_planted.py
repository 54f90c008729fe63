"""Planted gels: blobs of known membership joined by known junction bonds, to calibrate cluster methods."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validation import check_choice, check_float, check_int, check_rng
from ..box import Box
from ..datasets import demo_gel
from ..errors import InvalidInputError, NotConvergedError
from ..frame import Frame
from ._bridges import bridges
from ._contacts import contact_network

__all__ = ["PlantedGel", "planted_gel", "score_partition", "BLOB_KINDS"]

#: Kinds of planted blobs.
BLOB_KINDS = ("fcc", "rcp", "gel")


@dataclass(frozen=True, eq=False)
class PlantedGel:
    """A planted gel made by :func:`planted_gel`.

    Attributes
    ----------
    frame : Frame
        Positions (wrapped into a periodic cubic box), radii (1 and 2 for a bimodal gel, 1 otherwise), types S/L.
    labels : (n_particles,) int64
        The blob of each particle, 0..n_blobs-1.
    junctions : pandas.DataFrame
        One row per planted junction bond: ``i < j`` (particles), ``blob_a < blob_b``, ``n_bonds`` (bonds the two
        blobs share) and ``bridge`` ("SB" if ``n_bonds == 1``, else "MB"). By construction these are exactly the
        contacts (gap <= ``delta``) between particles of different blobs.
    kind : str
        Blob kind ("fcc", "rcp", "gel").
    delta : float
        Contact threshold the junctions were built for.
    params : dict
        The generator's settings and integer seed.
    """

    frame: object
    labels: np.ndarray
    junctions: object
    kind: str
    delta: float
    params: dict = field(default_factory=dict)

    @property
    def n_blobs(self) -> int:
        return int(self.labels.max(initial=-1) + 1)

    @property
    def sizes(self) -> np.ndarray:
        """(n_blobs,) particles per blob."""
        return np.bincount(self.labels, minlength=self.n_blobs)

    def network(self):
        """The contact network of the frame at the planted ``delta``."""

        return contact_network(self.frame, delta=self.delta)

    def bridge_truth(self, network) -> np.ndarray:
        """(n_bonds,) planted bridge class of every bond of ``network`` ("none", "SB", "MB")."""
        out = np.full(network.n_bonds, "none", dtype=object)
        if len(self.junctions):
            idx = network.bond_id(self.junctions["i"].to_numpy(), self.junctions["j"].to_numpy())
            if (np.asarray(idx) < 0).any():
                raise InvalidInputError("A planted junction bond is missing from the given network.")
            out[idx] = self.junctions["bridge"].astype(str).to_numpy()
        return out

    def __repr__(self) -> str:
        return (f"PlantedGel(kind={self.kind!r}, n_particles={len(self.labels)}, n_blobs={self.n_blobs}, "
                f"n_junction_bonds={len(self.junctions)})")


# ----------------------------------------------------------------------------- blobs
def _fcc_blob(n, radius, rng):
    """n sites of a touching FCC lattice nearest a random point (a ball), randomly rotated."""
    from scipy.spatial.transform import Rotation

    a = 2.0 * np.sqrt(2.0) * radius  # nearest-neighbour distance a/sqrt(2) = 2 r
    m = int(np.ceil((n / 4.0) ** (1.0 / 3.0))) + 3
    g = np.arange(-m, m + 1)
    cells = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    pts = (cells[:, None, :] + basis[None]).reshape(-1, 3) * a
    centre = rng.random(3) * a
    d = np.linalg.norm(pts - centre, axis=1)
    pts = pts[np.argsort(d, kind="stable")[:n]] - centre
    pts = Rotation.random(random_state=int(rng.integers(2**31))).apply(pts)
    return pts, np.full(n, radius)


def _bfs_first(adj_indptr, adj_indices, start, n):
    """The first n nodes of a breadth-first search from ``start`` (connected by construction)."""
    seen = {start}
    order = [start]
    head = 0
    while head < len(order) and len(order) < n:
        v = order[head]
        head += 1
        for w in adj_indices[adj_indptr[v] : adj_indptr[v + 1]]:
            w = int(w)
            if w not in seen:
                seen.add(w)
                order.append(w)
                if len(order) == n:
                    break
    return np.array(order, dtype=np.int64)


def _contact_csr(pos, rad, delta):
    from scipy.sparse import csr_matrix
    from scipy.spatial import cKDTree

    pairs = cKDTree(pos).query_pairs(2.0 * rad.max() + delta, output_type="ndarray")
    if len(pairs):
        gap = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1) - rad[pairs[:, 0]] - rad[pairs[:, 1]]
        pairs = pairs[gap <= delta]
    n = len(pos)
    A = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    A = (A + A.T).tocsr()
    A.sort_indices()
    return A


def _rcp_blob(n, bimodal, rng, delta):
    """A dense amorphous packing: soft spheres relaxed under a central pull, cut to n by a BFS from the centre."""
    from scipy.spatial import cKDTree

    m = int(1.3 * n) + 10
    rad = np.where(rng.random(m) < (0.15 if bimodal else 0.0), 2.0, 1.0)
    vol = (4.0 / 3.0) * np.pi * (rad**3).sum()
    R = (vol / 0.3 / (4.0 / 3.0 * np.pi)) ** (1.0 / 3.0)
    d = rng.normal(size=(m, 3))
    pos = d / np.linalg.norm(d, axis=1)[:, None] * (R * rng.random(m) ** (1.0 / 3.0))[:, None]
    cut = 2.0 * rad.max()
    for it in range(600):
        pull = 0.02 if it < 450 else 0.0  # relax the last steps without the pull: overlaps shrink below delta
        force = -pull * pos / np.maximum(np.linalg.norm(pos, axis=1), 1e-12)[:, None]
        pairs = cKDTree(pos).query_pairs(cut, output_type="ndarray")
        if len(pairs):
            v = pos[pairs[:, 0]] - pos[pairs[:, 1]]
            r = np.linalg.norm(v, axis=1)
            ov = rad[pairs[:, 0]] + rad[pairs[:, 1]] - r
            on = ov > 0
            f = (0.5 * ov[on] / np.maximum(r[on], 1e-12))[:, None] * v[on]
            np.add.at(force, pairs[on, 0], f)
            np.add.at(force, pairs[on, 1], -f)
        pos = pos + force
    A = _contact_csr(pos, rad, delta)
    start = int(np.argmin(np.linalg.norm(pos - pos.mean(0), axis=1)))
    keep = _bfs_first(A.indptr, A.indices, start, n)
    if len(keep) < n:
        raise NotConvergedError(f"planted_gel could not pack a connected rcp blob of {n} particles.")
    p = pos[keep]
    return p - p.mean(0), rad[keep]


def _gel_source(source, delta):
    frame = demo_gel() if source is None else source
    net = contact_network(frame, delta=delta)
    return frame, net


def _dense_first(indptr, indices, start, n, rng):
    """Grow a piece from ``start``: add, each step, the outside particle with the most bonds into the piece (ties at
    random). Connected by construction, and compact: it takes whole junctions before it follows a strand out."""
    import heapq

    inside = {start}
    order = [start]
    count = {}
    heap = []
    tie = rng.random

    def push(v):
        for w in indices[indptr[v] : indptr[v + 1]]:
            w = int(w)
            if w not in inside:
                count[w] = count.get(w, 0) + 1
                heapq.heappush(heap, (-count[w], tie(), w))

    push(start)
    while heap and len(order) < n:
        c, _, w = heapq.heappop(heap)
        if w in inside or -c != count[w]:
            continue  # stale entry
        inside.add(w)
        order.append(w)
        push(w)
    return np.array(order, dtype=np.int64)


#: Modularity resolution at which ``gel_cut="community"`` partitions the source gel (Louvain, networkx). On the demo
#: gel (4,908 bonds) resolution 1 is the merge threshold d_a d_b / 2m of M = 4,908 bonds, finer than the calibrated
#: preset's M = 6,000, so the pieces hold no internal cut its merge is meant to keep (docs/clusters.md).
_COMMUNITY_RESOLUTION = 1.0


def _gel_communities(net, lo, hi, rng):
    """Connected Louvain communities of the source gel with lo..hi particles (resolution _COMMUNITY_RESOLUTION)."""
    import networkx as nx

    g = net.to_networkx()
    out = [np.array(sorted(c), dtype=np.int64)
           for c in nx.community.louvain_communities(g, resolution=_COMMUNITY_RESOLUTION, seed=int(rng.integers(2**31)))
           if lo <= len(c) <= hi and nx.is_connected(g.subgraph(c))]
    if not out:
        raise InvalidInputError(f"planted_gel(gel_cut='community'): the source gel has no connected community of "
                                f"{lo}-{hi} particles (Louvain, resolution {_COMMUNITY_RESOLUTION}). Widen 'sizes'.")
    return out


def _bfs_within(indptr, indices, members):
    """``members`` in breadth-first order from its first particle, through bonds among members only."""
    inside = set(members.tolist())
    order, seen, head = [int(members[0])], {int(members[0])}, 0
    while head < len(order):
        v = order[head]
        head += 1
        for w in indices[indptr[v] : indptr[v + 1]]:
            w = int(w)
            if w in inside and w not in seen:
                seen.add(w)
                order.append(w)
    return np.array(order, dtype=np.int64)


def _gel_blob(n, source, rng, cut="dense", communities=None):
    """A connected piece of n particles cut from a gel frame (dense growth or BFS in its contact network; or one of
    ``communities`` at random, whatever its size), unwrapped."""
    frame, net = source
    if cut == "community":
        keep = _bfs_within(net.indptr, net.indices, communities[int(rng.integers(len(communities)))])
        n = len(keep)
    else:
        comp = net.components()
        big = np.flatnonzero(comp == np.argmax(np.bincount(comp)))
        for _ in range(50):
            start = int(rng.choice(big))
            if cut == "dense":
                keep = _dense_first(net.indptr, net.indices, start, n, rng)
            else:
                keep = _bfs_first(net.indptr, net.indices, start, n)
            if len(keep) == n:
                break
        else:  # pragma: no cover - source gel smaller than the blob
            raise InvalidInputError(f"The source gel has no connected piece of {n} particles.")
    # unwrap along the BFS tree: each particle next to an already placed neighbour, by minimum image
    pos = np.empty((n, 3))
    where = {int(v): t for t, v in enumerate(keep)}
    pos[0] = frame.positions[keep[0]]
    done = np.zeros(n, bool)
    done[0] = True
    for t in range(1, n):
        v = keep[t]
        nb = [where[int(w)] for w in net.indices[net.indptr[v] : net.indptr[v + 1]] if int(w) in where and done[where[int(w)]]]
        u = nb[0]
        pos[t] = pos[u] + frame.box.minimum_image(frame.positions[v] - frame.positions[keep[u]])
        done[t] = True
    from scipy.spatial.transform import Rotation

    pos = Rotation.random(random_state=int(rng.integers(2**31))).apply(pos - pos.mean(0))
    return pos, frame.radii[keep].astype(np.float64)


# ----------------------------------------------------------------------------- assembly
def _entering(A, ra, B, rb, u, delta):
    """For B translated by t*u, the t at which each A-B pair enters (gap = delta) and leaves contact."""
    d0 = B[None, :, :] - A[:, None, :]  # a -> b
    s = ra[:, None] + rb[None, :] + delta
    du = d0 @ u  # moving B by t u: d(t) = d0 + t u; |d(t)|^2 = s^2
    disc = du**2 - (np.einsum("abk,abk->ab", d0, d0) - s**2)
    ok = disc > 0
    root = np.sqrt(np.where(ok, disc, 0.0))
    t_in = np.where(ok, -du - root, np.inf)
    t_out = np.where(ok, -du + root, -np.inf)
    return t_in.ravel(), t_out.ravel()


def planted_gel(
    kind: str = "fcc",
    *,
    n_blobs: int = 8,
    sizes=(50, 150),
    bonds=(1, 4),
    bimodal: bool = False,
    topology: str = "chain",
    packing: float = 0.05,
    delta: float = 0.05,
    margin: float = 0.01,
    source=None,
    gel_cut: str = "dense",
    seed=None,
) -> PlantedGel:
    r"""A planted gel: compact blobs of known membership joined by a known number of contact bonds.

    Each blob is built on its own:

    * ``"fcc"``: the sites of a touching FCC lattice (nearest neighbours in contact, z = 12 inside) nearest a random
      point, randomly rotated; in a bimodal gel every blob is all-small (a = 1) or all-large (a = 2) at random;
    * ``"rcp"``: a dense amorphous packing (random close packing): soft spheres relaxed under a central pull and then
      without it, z ≈ 6-8 inside at ``delta``; bimodal: 15 % of the particles large;
    * ``"gel"``: a connected piece cut from a gel's contact network (strands and junctions of the gel itself),
      unwrapped and randomly rotated; ``source`` (default :func:`gelnet.datasets.demo_gel`, bimodal, z ≈ 5) gives
      the gel. ``gel_cut="dense"`` grows the piece from a random particle by adding, each step, the outside
      particle with the most bonds into it (a compact blob, z ≈ 5 inside); ``"bfs"`` takes the first n particles
      of a breadth-first search (follows strands out: pieces with internal bottlenecks as narrow as a junction);
      ``"community"`` takes a whole connected modularity community of the gel (Louvain at resolution 1, one drawn
      at random among those with a size in ``sizes``: the blob sizes are the communities', not drawn): pieces
      whose boundaries are the gel's own mesoscale cuts, so the planted partition is one a partition method can
      find (the other cuts leave bottlenecks inside a piece as narrow as its junctions).

    Blob sizes are drawn uniformly in ``sizes`` (inclusive). Blobs are joined in a ``"chain"`` (blob b to b + 1) or a random ``"tree"`` (each blob to a
    random earlier one); each joined pair shares a number of bonds drawn uniformly in ``bonds``. A blob joins its partner(s)
    by a rigid translation along a random direction, set analytically so that exactly ``m`` particle pairs between
    the two are in contact (gap within ``delta - margin``) and every other pair of the two blobs, and every pair
    with the rest of the system, is at least ``delta + margin`` apart (directions are redrawn until this holds).
    Finally the system is
    shifted at random and wrapped into a periodic cubic box of solid volume fraction ``packing``, so that blobs
    and junctions cross the periodic faces.

    Parameters
    ----------
    kind : {"fcc", "rcp", "gel"}
    n_blobs : int, default 8
    sizes : (int, int), default (50, 150)
        Smallest and largest blob (particles).
    bonds : (int, int), default (1, 4)
        Fewest and most bonds per joined pair of blobs (1: an SB junction, more: MB).
    bimodal : bool, default False
        Radii 1 and 2 (the paper's a_S, a_L) instead of all 1. "gel" blobs keep the source gel's radii.
    topology : {"chain", "tree"}
    packing : float, default 0.05
        Solid volume fraction of the periodic box.
    delta : float, default 0.05
        Contact threshold (gap) the junctions are built for (gelnet's default).
    margin : float, default 0.01
        Every non-bonded pair between blobs is at least ``delta + margin`` apart, every junction pair at most
        ``delta - margin``: contacts are unambiguous in floating point.
    source : Frame, optional
        Gel to cut "gel" blobs from (default the demo gel).
    gel_cut : {"dense", "bfs", "community"}, default "dense"
        How "gel" blobs are cut (above).
    seed : None, int or numpy.random.Generator
        Controls every random choice (sizes, blobs, directions, bond counts, shift).

    Returns
    -------
    PlantedGel

    Notes
    -----
    Contacts inside a blob are those of its own construction (FCC lattice, packing, or the source gel), so the
    contact network of the frame is the blobs' networks plus exactly the planted junction bonds; the tests check
    this against a brute-force distance computation. Junction pairs may overlap by up to a quarter of their summed radii
    (rigid blobs pushed into contact until the m-th pair touches; deeper placements are redrawn). Cost: O(n_blobs^2 n_max^2), well under a second
    for 8 blobs of 150 particles.

    Examples
    --------
    >>> import gelnet
    >>> g = gelnet.topology.planted_gel("fcc", n_blobs=4, sizes=(40, 60), seed=1)
    >>> net = g.network()
    >>> int(((g.labels[net.i] != g.labels[net.j])).sum()) == len(g.junctions)
    True
    """
    func = "planted_gel"
    n_blobs, (lo, hi), (blo, bhi), packing, delta, margin = _planted_options(
        func, kind, topology, gel_cut, n_blobs, sizes, bonds, packing, delta, margin
    )
    rng = check_rng(seed, func)
    int_seed = int(rng.integers(0, 2**31 - 1))
    rng = np.random.default_rng(int_seed)
    src = _gel_source(source, delta - margin) if kind == "gel" else None

    blob_sizes = rng.integers(lo, hi + 1, n_blobs)
    comms = _gel_communities(src[1], lo, hi, rng) if kind == "gel" and gel_cut == "community" else None
    blobs = []
    for n in blob_sizes:
        if kind == "fcc":
            blobs.append(_fcc_blob(int(n), 2.0 if bimodal and rng.random() < 0.5 else 1.0, rng))
        elif kind == "rcp":
            blobs.append(_rcp_blob(int(n), bimodal, rng, delta - margin))
        else:
            blobs.append(_gel_blob(int(n), src, rng, gel_cut, comms))
    all_rad = np.concatenate([b[1] for b in blobs])
    L = float(((4.0 / 3.0) * np.pi * (all_rad**3).sum() / packing) ** (1.0 / 3.0))
    if topology == "chain":
        pairs = [(b - 1, b) for b in range(1, n_blobs)]
    else:
        pairs = [(int(rng.integers(0, b)), b) for b in range(1, n_blobs)]
    n_of = {tuple(sorted(p)): int(rng.integers(blo, bhi + 1)) for p in pairs}
    placed = _place_blobs(blobs, pairs, n_of, topology, L, float(all_rad.max()), delta, margin, rng, func)

    labels = np.concatenate([np.full(len(blobs[b][0]), b, dtype=np.int64) for b in range(n_blobs)])
    pos = np.concatenate([placed[b][0] for b in range(n_blobs)])
    rad = np.concatenate([placed[b][1] for b in range(n_blobs)])
    pos = pos + rng.random(3) * L
    box = Box.cube(L)
    pos = box.wrap(pos)
    typeid = (rad > 1.5).astype(np.int64)
    frame = Frame(pos, rad, box, typeid=typeid, types=("S", "L"))
    junctions = _junction_table(frame, labels, n_of, float(all_rad.max()), delta, func)
    params = dict(kind=kind, gel_cut=gel_cut, n_blobs=n_blobs, sizes=(lo, hi), bonds=(blo, bhi), bimodal=bimodal, topology=topology,
                  packing=packing, delta=delta, margin=margin, seed=int_seed)
    return PlantedGel(frame, labels, junctions, kind, delta, params)


def _planted_options(func, kind, topology, gel_cut, n_blobs, sizes, bonds, packing, delta, margin):
    """Validated options of :func:`planted_gel`: n_blobs, (lo, hi), (blo, bhi), packing, delta, margin."""
    check_choice(kind, "kind", func, BLOB_KINDS)
    check_choice(topology, "topology", func, ("chain", "tree"))
    check_choice(gel_cut, "gel_cut", func, ("dense", "bfs", "community"))
    n_blobs = check_int(n_blobs, "n_blobs", func, low=1)
    try:
        lo, hi = (int(x) for x in sizes)
        blo, bhi = (int(x) for x in bonds)
    except (TypeError, ValueError):
        raise InvalidInputError(f"The 'sizes' and 'bonds' parameters of {func} must be pairs of ints. "
                                f"Got {sizes!r} and {bonds!r} instead.") from None
    if not 4 <= lo <= hi:
        raise InvalidInputError(f"The 'sizes' parameter of {func} must be (lo, hi) with 4 <= lo <= hi. Got {sizes!r} instead.")
    if not 1 <= blo <= bhi <= 8:
        raise InvalidInputError(f"The 'bonds' parameter of {func} must be (lo, hi) with 1 <= lo <= hi <= 8. Got {bonds!r} instead.")
    packing = check_float(packing, "packing", func, low=0.0, high=0.3, low_inclusive=False)
    delta = check_float(delta, "delta", func, low=0.0, low_inclusive=False)
    margin = check_float(margin, "margin", func, low=0.0, high=delta, low_inclusive=False, high_inclusive=False)
    return n_blobs, (lo, hi), (blo, bhi), packing, delta, margin


def _place_blobs(blobs, pairs, n_of, topology, L, rmax, delta, margin, rng, func):
    """Blob b of each joined pair translated next to its partner (``pairs`` and ``n_of`` updated when a tree blob
    attaches elsewhere); returns {blob: (positions, radii)}."""

    def clear(Q, rq, b, partner):
        """Exactly the planted bonds with the partner, none with any other placed blob, margins clear (periodic)."""
        for c, (Y, ry) in placed.items():
            dv = Q[:, None, :] - Y[None, :, :]
            dv -= L * np.rint(dv / L)
            g = np.linalg.norm(dv, axis=-1) - rq[:, None] - ry[None, :]
            if ((g > delta - margin) & (g < delta + margin)).any() or (g < -0.25 * (rq[:, None] + ry[None, :])).any():
                return False  # an ambiguous gap, or a junction pair pushed deeper than a quarter of its radii
            if int((g <= delta).sum()) != (n_of[tuple(sorted((b, c)))] if c == partner else 0):
                return False
        return True

    def place(b, partner, attempts=200):
        """Blob b translated rigidly along a random direction until exactly m pairs with the partner touch."""
        P, rb = blobs[b]
        m = n_of[tuple(sorted((partner, b)))]
        A, ra = placed[partner]
        ca = A.mean(0)
        reach = np.linalg.norm(A - ca, axis=1).max() + np.linalg.norm(P, axis=1).max() + 4.0 * rmax + 2.0
        for _ in range(attempts):
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            c0 = ca + reach * u  # B starts well clear of A along +u and moves by t along -u
            t_in = np.sort(_entering(A, ra, P + c0, rb, -u, delta)[0])
            if m < len(t_in) and not np.isfinite(t_in[m - 1]):
                continue
            lo_t, hi_t = t_in[m - 1], (t_in[m] if m < len(t_in) else np.inf)
            if not hi_t - lo_t > 6.0 * margin:  # the m-th pair must be well inside before the next one enters
                continue
            # the gap falls at most as fast as t grows: 3 margins past the m-th entry (a quarter of the window more)
            t = lo_t + min(0.5 * (hi_t - lo_t), 3.0 * margin + 0.25 * (hi_t - lo_t))
            Q = P + c0 - t * u
            if clear(Q, rb, b, partner):
                return Q
        return None

    placed = {0: (blobs[0][0] - blobs[0][0].mean(0), blobs[0][1])}
    for t, (partner, b) in enumerate(pairs):
        Q = place(b, partner)
        for _ in range(10 if topology == "tree" else 0):
            if Q is not None:
                break
            # a tree's parent can be boxed in by its other children: attach to another placed blob instead
            m = n_of.pop(tuple(sorted((partner, b))))
            partner = int(rng.integers(0, b))
            n_of[tuple(sorted((partner, b)))] = m
            pairs[t] = (partner, b)
            Q = place(b, partner)
        if Q is None:
            raise NotConvergedError(f"{func} could not place blob {b}; try another seed or a lower packing.")
        placed[b] = (Q, blobs[b][1])
    return placed


def _junction_table(frame, labels, n_of, rmax, delta, func):
    """The junction table from the construction: pairs of different blobs within delta (minimum image)."""
    import pandas as pd
    from scipy.spatial import cKDTree

    pos, rad, box = frame.positions, frame.radii, frame.box
    L = box.Lx
    tree = cKDTree(np.mod(pos + L / 2.0, L), boxsize=L)
    cand = tree.query_pairs(2.0 * rmax + delta, output_type="ndarray")
    cand = cand[labels[cand[:, 0]] != labels[cand[:, 1]]]
    dv = box.minimum_image(pos[cand[:, 1]] - pos[cand[:, 0]])
    g = np.linalg.norm(dv, axis=1) - rad[cand[:, 0]] - rad[cand[:, 1]]
    cand = np.sort(cand[g <= delta], axis=1)
    cand = cand[np.lexsort((cand[:, 1], cand[:, 0]))]
    la, lb = labels[cand[:, 0]], labels[cand[:, 1]]
    ba, bb = np.minimum(la, lb), np.maximum(la, lb)
    nb = np.array([n_of[(int(x), int(y))] for x, y in zip(ba, bb)], dtype=np.int64)
    junctions = pd.DataFrame({"i": cand[:, 0].astype(np.int64), "j": cand[:, 1].astype(np.int64),
                              "blob_a": ba.astype(np.int64), "blob_b": bb.astype(np.int64), "n_bonds": nb,
                              "bridge": pd.Categorical(np.where(nb == 1, "SB", "MB"), categories=["SB", "MB"])})
    counts = junctions.groupby(["blob_a", "blob_b"]).size().to_dict() if len(junctions) else {}
    if counts != n_of:  # pragma: no cover - guarded by the placement checks
        raise NotConvergedError(f"{func}: junction bonds {counts} differ from the planted {n_of}.")
    return junctions


def score_partition(planted: PlantedGel, labels, network=None) -> dict:
    """Score a partition against a planted gel.

    Parameters
    ----------
    planted : PlantedGel
    labels : (n_particles,) int, or a :class:`Clusters` result
        The partition to score (-1: not clustered).
    network : ContactNetwork, optional
        The planted frame's contact network (built at the planted ``delta`` if omitted).

    Returns
    -------
    dict
        ``ari``: adjusted Rand index (scikit-learn) against the planted blobs over the clustered particles;
        ``k``: clusters found; ``junctions_right``: fraction of planted junction bonds whose bridge class (SB/MB,
        :func:`bridges` of ``labels``) equals the planted one; ``junctions_found``: fraction labelled a bridge of
        either class; ``spurious_per_1000``: bonds labelled SB or MB that are not planted junctions, per 1,000
        bonds; ``bridge_fraction``: fraction of bonds labelled SB or MB.

    Examples
    --------
    >>> import gelnet
    >>> g = gelnet.topology.planted_gel("fcc", n_blobs=3, sizes=(30, 40), seed=0)
    >>> s = gelnet.topology.score_partition(g, g.labels)
    >>> s["ari"], s["junctions_right"], s["spurious_per_1000"]
    (1.0, 1.0, 0.0)
    """
    from sklearn.metrics import adjusted_rand_score


    func = "score_partition"
    if not isinstance(planted, PlantedGel):
        raise InvalidInputError(f"The 'planted' parameter of {func} must be a PlantedGel. Got {type(planted).__name__} instead.")
    net = planted.network() if network is None else network
    lab = np.asarray(getattr(labels, "labels", labels), dtype=np.int64)
    if lab.shape != planted.labels.shape or net.n_particles != len(lab):
        raise InvalidInputError(f"The 'labels' parameter of {func} must have shape {planted.labels.shape}. Got {lab.shape}.")
    inside = lab >= 0
    pred = np.asarray(bridges(net, lab)).astype(str)
    truth = planted.bridge_truth(net)
    junction = truth != "none"
    n_j = int(junction.sum())
    spurious = int(((pred != "none") & ~junction).sum())
    return {
        "ari": float(adjusted_rand_score(planted.labels[inside], lab[inside])) if inside.any() else float("nan"),
        "k": int(len(np.unique(lab[inside]))),
        "junctions_right": float((pred[junction] == truth[junction]).mean()) if n_j else float("nan"),
        "junctions_found": float((pred[junction] != "none").mean()) if n_j else float("nan"),
        "spurious_per_1000": 1000.0 * spurious / max(net.n_bonds, 1),
        "bridge_fraction": float((pred != "none").mean()) if net.n_bonds else float("nan"),
    }
