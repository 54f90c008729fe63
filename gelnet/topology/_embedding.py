"""node2vec node embedding: random walks fed to gensim's skip-gram word2vec."""

from __future__ import annotations

import numpy as np

from .._validation import check_array, check_int, check_rng
from ..errors import EmptyNetworkError, InvalidInputError
from ..lib.optional import require
from ._network import ContactNetwork
from ._walks import random_walks

__all__ = ["node_embedding"]


class _WalkCorpus:
    """A restartable stream of walks for gensim: one list of int tokens per walk.

    gensim iterates the corpus once to build the vocabulary and once per epoch; each
    walk is converted to a short Python list only when it is consumed, so memory stays
    O(walks array) instead of O(tokens) Python objects (the node2vec package's list of
    strings costs ~1.8 GB at 16k nodes). Node ids are used directly as (hashable int)
    tokens.
    """

    def __init__(self, walks: np.ndarray):
        self.walks = walks

    def __iter__(self):
        for row in self.walks:
            if row[-1] < 0:
                row = row[row >= 0]
            yield row.tolist()


def _word2vec():
    return require("gensim.models", "gensim", "node_embedding (word2vec)").Word2Vec


def node_embedding(
    network: ContactNetwork,
    *,
    seed=None,
    p: float = 1.0,
    q: float = 1.0,
    walks_per_node: int = 20,
    walk_length: int = 80,
    dimensions: int = 128,
    window: int = 10,
    epochs: int = 5,
    negative: int = 5,
    nodes=None,
    workers: int = 1,
    walks: np.ndarray | None = None,
) -> np.ndarray:
    r"""node2vec embedding of particles: skip-gram word2vec (negative sampling) over random walks.

    Walks from :func:`random_walks` are the sentences and particle indices the words of
    gensim's ``Word2Vec(sg=1, hs=0, negative=negative, window=window,
    vector_size=dimensions, min_count=1, epochs=epochs, seed=..., workers=workers)``,
    which maximises :math:`\sum_u \sum_{v \in N_S(u)} \log\sigma(f_u\cdot f'_v) +
    \sum_{\text{neg}} \log\sigma(-f_u\cdot f'_n)` (Grover & Leskovec 2016; Mikolov et al.
    2013). ``min_count=1`` keeps every node (gensim's default 5 would drop rare ones and
    its default CBOW is not node2vec); other word2vec settings are gensim's defaults
    (learning rate 0.025 -> 1e-4, ``sample=1e-3``, ``ns_exponent=0.75``), as in the
    node2vec package used by the paper's authors.

    Parameters
    ----------
    network : ContactNetwork
    seed : None, int or numpy.random.Generator
        Seeds the walks and gensim (vector initialisation, negative sampling, window
        shrinking). With ``workers=1`` the result is identical bit for bit for the same
        seed on the same machine.
    p, q, walks_per_node, walk_length :
        Passed to :func:`random_walks`.
    dimensions : int, default 128
        Embedding size.
    window : int, default 10
        Maximum skip-gram context distance (gensim shrinks it at random per token).
    epochs : int, default 5
        Passes of SGD over the walks (gensim's default, as in the node2vec package).
    negative : int, default 5
        Negative samples per positive pair.
    nodes : array-like of int, optional
        Nodes to embed (walk start points); default every particle with a bond. Each
        must have a bond. Walks may visit nodes outside ``nodes`` (they stay in the
        components of ``nodes``), which then also shape the training.
    workers : int, default 1
        gensim threads. Only ``workers=1`` is reproducible: gensim's worker threads
        update shared vectors without locks (Hogwild), so more threads are faster
        (about 1.8x with 2) but change the result from run to run. The walks themselves
        are parallel and reproducible whatever ``workers`` is.
    walks : (n_walks, L) int array, optional
        Precomputed walks (then ``p``, ``q``, ``walks_per_node``, ``walk_length`` are
        ignored); -1 entries are padding.

    Returns
    -------
    (len(nodes), dimensions) float64
        Row ``r`` is the vector of ``nodes[r]`` (node index order by default).

    Notes
    -----
    Cost: O(tokens * window * negative * dimensions) for word2vec, tokens =
    len(nodes) * walks_per_node * walk_length * epochs. Measured on 2 cores (no GPU),
    gensim processes ~1e5 tokens/s/thread at window 10, 128 dims: the word2vec step
    dominates the clustering pipeline (docs/clusters.md).

    Examples
    --------
    >>> import gelnet
    >>> net = gelnet.topology.ContactNetwork.from_edges([0, 1, 2, 3], [1, 2, 3, 0])
    >>> node_embedding(net, seed=0, walks_per_node=2, walk_length=5, dimensions=8).shape
    (4, 8)
    """
    func = "node_embedding"
    if not isinstance(network, ContactNetwork):
        raise InvalidInputError(f"The 'network' parameter of {func} must be a ContactNetwork. Got {type(network).__name__} instead.")
    dimensions = check_int(dimensions, "dimensions", func, low=1)
    window = check_int(window, "window", func, low=1)
    epochs = check_int(epochs, "epochs", func, low=1)
    negative = check_int(negative, "negative", func, low=1)
    workers = check_int(workers, "workers", func, low=1)
    rng = check_rng(seed, func)
    deg = network.degree
    if nodes is None:
        nodes = np.flatnonzero(deg > 0)
    else:
        nodes = check_array(nodes, "nodes", func, shape=(None,), dtype=np.int64)
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= network.n_particles):
            raise InvalidInputError(
                f"The 'nodes' parameter of {func} must index particles 0..{network.n_particles - 1}. Got indices outside that range."
            )
        if np.any(deg[nodes] == 0):
            raise InvalidInputError(
                f"The 'nodes' parameter of {func} contains {int(np.sum(deg[nodes] == 0))} particle(s) without bonds; "
                "random walks cannot embed them. Pass only bonded particles (e.g. the largest connected component)."
            )
    if len(nodes) == 0:
        raise EmptyNetworkError(f"{func} needs at least one bonded particle; the network has {network.n_bonds} bonds.")
    Word2Vec = _word2vec()
    if walks is None:
        walks = random_walks(network, walks_per_node=walks_per_node, walk_length=walk_length, p=p, q=q, nodes=nodes, seed=rng)
    else:
        walks = check_array(walks, "walks", func, shape=(None, None), dtype=np.int64)
    w2v_seed = int(rng.integers(0, 2**31 - 1))
    with np.errstate(under="ignore"):
        model = Word2Vec(
            _WalkCorpus(walks),
            vector_size=dimensions,
            window=window,
            min_count=1,
            sg=1,
            hs=0,
            negative=negative,
            epochs=epochs,
            seed=w2v_seed,
            workers=workers,
        )
    kv = model.wv
    missing = [int(n) for n in nodes if n not in kv.key_to_index]
    if missing:
        raise InvalidInputError(
            f"{func}: {len(missing)} requested node(s) never appear in the walks (first: {missing[0]}); "
            "pass walks that start at every node."
        )
    rows = np.fromiter((kv.key_to_index[int(n)] for n in nodes), dtype=np.int64, count=len(nodes))
    return np.asarray(kv.vectors[rows], dtype=np.float64)
