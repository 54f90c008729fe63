"""Contact networks and the classification of their bonds.

Public functions take a :class:`~gelnet.Frame` (or a prebuilt
:class:`ContactNetwork` via ``network=``) and return arrays or frozen results.
"""

from ._centrality import ccdf, edge_betweenness, sampling_for_overlap, top_fraction
from ._classify import bond_table, class_composition, class_masks, class_overlaps
from ._contacts import contact_network
from ._bridges import Bridges, bridge_table, bridges
from ._clusters import (
    Clusters,
    ValidationReport,
    clusters,
    gaussian_mixture_bic,
    merge_clusters,
    modularity_communities,
    partition_agreement,
    validate_clusters,
)
from ._embedding import node_embedding
from ._walks import random_walks
from ._network import ContactNetwork
from ._percolation import Percolation, percolation_dimension, percolation_time
from ._planted import PlantedGel, planted_gel, score_partition
from ._tetrahedra import Bipyramids, Tetrahedra, bipyramids, tetrahedra

__all__ = [
    "Bridges",
    "Clusters",
    "ValidationReport",
    "bridge_table",
    "bridges",
    "clusters",
    "gaussian_mixture_bic",
    "merge_clusters",
    "modularity_communities",
    "partition_agreement",
    "node_embedding",
    "random_walks",
    "validate_clusters",
    "ContactNetwork",
    "Percolation",
    "percolation_dimension",
    "percolation_time",
    "PlantedGel",
    "planted_gel",
    "score_partition",
    "contact_network",
    "Bipyramids",
    "Tetrahedra",
    "bipyramids",
    "bond_table",
    "ccdf",
    "class_composition",
    "class_masks",
    "class_overlaps",
    "edge_betweenness",
    "sampling_for_overlap",
    "tetrahedra",
    "top_fraction",
]
