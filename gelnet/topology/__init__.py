"""Contact networks and the classification of their bonds.

Public functions take a :class:`~gelnet.Frame` (or a prebuilt
:class:`ContactNetwork` via ``network=``) and return arrays or frozen results.
"""

from ._contacts import contact_network
from ._network import ContactNetwork

__all__ = ["ContactNetwork", "contact_network"]
