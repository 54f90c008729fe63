"""Figures of the paper and an HTML page from ``gelnet analyze`` output directories.

Each ``plot_*`` function takes one or more loaded runs (:func:`load_run`, or directories)
and returns a :class:`Figure`: the matplotlib figure and the tidy table drawn in it (with
a ``system`` column), so that what a figure shows can be checked as data.
:func:`render` draws every figure the data allows and writes PNGs and ``index.html``, with the
findings table (:func:`findings`: each quantitative statement of the paper beside gelnet's value) on top;
several runs give side-by-side comparisons. matplotlib is used through its object API
(``matplotlib.figure.Figure``, Agg canvas): no pyplot state, no display needed.
"""

from ._findings import FINDINGS, Finding, finding_values, findings, is_bimodal
from ._figures import (
    Figure,
    ReportResult,
    Run,
    load_run,
    plot_clusters,
    plot_composition,
    plot_ebc_ccdf,
    plot_fabric,
    plot_moduli,
    plot_overlaps,
    plot_yielding,
    render,
)

__all__ = [
    "FINDINGS",
    "Finding",
    "finding_values",
    "is_bimodal",
    "findings",
    "Figure",
    "ReportResult",
    "Run",
    "load_run",
    "plot_clusters",
    "plot_composition",
    "plot_ebc_ccdf",
    "plot_fabric",
    "plot_moduli",
    "plot_overlaps",
    "plot_yielding",
    "render",
]
