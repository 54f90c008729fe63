"""Uniform and node2vec (second-order) random walks over a contact network."""

from __future__ import annotations


import numpy as np

from .._validation import check_array, check_choice, check_float, check_int, check_rng
from ..errors import InvalidInputError
from ..lib import numba_threads
from . import _walk_kernels as K
from ._network import ContactNetwork

__all__ = ["random_walks"]

_METHODS = ("numba", "python")


def random_walks(
    network: ContactNetwork,
    *,
    walks_per_node: int = 20,
    walk_length: int = 80,
    p: float = 1.0,
    q: float = 1.0,
    nodes=None,
    seed=None,
    method: str = "numba",
    workers: int | None = None,
) -> np.ndarray:
    r"""Random walks over the bonds of a network: uniform (p = q = 1) or node2vec second-order.

    Each of ``walks_per_node`` rounds starts one walk at every node of ``nodes`` in a
    fresh random order (as node2vec does). A walk at ``v`` that came from ``t`` moves to
    a neighbour ``x`` of ``v`` with probability proportional to

    .. math:: \alpha_{pq}(t, x) = \begin{cases} 1/p & d_{tx} = 0 \\ 1 & d_{tx} = 1 \\
              1/q & d_{tx} = 2 \end{cases}

    (Grover & Leskovec 2016). With ``p == q == 1`` every neighbour is equally likely and
    the walk is first order: no neighbourhood tests are made. Otherwise the rule is
    sampled exactly by rejection (propose a uniform neighbour, accept with probability
    :math:`\alpha_{pq}/\max(1/p, 1, 1/q)`), which needs no per-edge alias tables: memory
    is O(n_bonds), the expected cost per step is at most ``max(1/p,1,1/q) / min(1/p,1,1/q)``
    proposals.

    Parameters
    ----------
    network : ContactNetwork
        Its CSR adjacency (``indptr``, ``indices``) is walked.
    walks_per_node : int, default 20
        Walks started at each node.
    walk_length : int, default 80
        Nodes per walk, the start node included (node2vec's convention).
    p, q : float, default 1
        Return and in-out parameters of node2vec (> 0).
    nodes : array-like of int, optional
        Start nodes (default: every particle with at least one bond, in index order).
    seed : None, int or numpy.random.Generator
        Controls the order of start nodes in each round and a 64-bit key from which
        the stream of walk ``w`` is derived (``key XOR w * const``, SplitMix64), so the
        walks are identical for any number of threads and for both methods.
    method : {"numba", "python"}
        Parallel numba kernel or the pure-Python reference (same output bit for bit).
    workers : int, optional
        numba threads for this call (default: numba's current setting).

    Returns
    -------
    walks : (walks_per_node * len(nodes), walk_length) int64
        Row ``r * len(nodes) + s`` is the ``s``-th walk of round ``r``. A walk that
        reaches a node without bonds (only possible at its start) is padded with -1.

    Notes
    -----
    Cost O(walks_per_node * n_nodes * walk_length) steps (times the mean number of
    proposals for second-order walks, each with an O(log z) membership test).

    Examples
    --------
    >>> import gelnet
    >>> net = gelnet.topology.ContactNetwork.from_edges([0, 1, 2], [1, 2, 3])
    >>> w = gelnet.topology.random_walks(net, walks_per_node=2, walk_length=5, seed=1)
    >>> w.shape
    (8, 5)
    >>> bool(((abs(w[:, 1:] - w[:, :-1])) == 1).all())
    True
    """
    func = "random_walks"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    walks_per_node = check_int(walks_per_node, "walks_per_node", func, low=1)
    walk_length = check_int(walk_length, "walk_length", func, low=1)
    p = check_float(p, "p", func, low=0.0, low_inclusive=False)
    q = check_float(q, "q", func, low=0.0, low_inclusive=False)
    check_choice(method, "method", func, _METHODS)
    workers = check_int(workers, "workers", func, low=1, allow_none=True)
    rng = check_rng(seed, func)
    if nodes is None:
        nodes = np.flatnonzero(network.degree > 0)
    else:
        nodes = check_array(nodes, "nodes", func, shape=(None,), dtype=np.int64)
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= network.n_particles):
            raise InvalidInputError(
                f"The 'nodes' parameter of {func} must index particles 0..{network.n_particles - 1}. "
                "Got indices outside that range."
            )
    starts = np.concatenate([rng.permutation(nodes) for _ in range(walks_per_node)]) if len(nodes) else np.zeros(0, np.int64)
    key = int(rng.integers(0, 2**63, dtype=np.int64)) * 2 + int(rng.integers(0, 2))
    second = not (p == 1.0 and q == 1.0)
    args = (network.indptr, network.indices, starts.astype(np.int64), walk_length, key, 1.0 / p, 1.0 / q, second)
    if method == "python":
        return K.walks_python(*args)
    with numba_threads(workers):
        return K.walks_numba(*args)
