"""gelnet's analyses in one shape: multi-frame analyses, stages, the pipeline and the study of a gel.

- :mod:`gelnet.analysis.base` -- :class:`FrameAnalysis` (``run(start, stop, step, frames, backend,
  n_jobs, progress)`` written once), the frame sources and :class:`FramePool`; the bottom layer,
  on which :mod:`gelnet.yielding` builds its multi-frame analyses;
- :mod:`gelnet.analysis.stage` -- :class:`Stage`: one step of :func:`analyze` with its frozen
  parameters, requirements and cache arrays;
- :mod:`gelnet.analysis.pipeline` -- :class:`Pipeline`: runs stages with caching, timings, notes and
  progress in one place;
- :mod:`gelnet.analysis.study` -- :func:`analyze`, :func:`analyze_frames`, :func:`analyze_many` and
  :class:`Analysis` (with :meth:`Analysis.write` and :meth:`Analysis.read`: the output folder).

``base`` is imported with the package; the rest on first use (it imports the algorithm subpackages,
which import ``base``).
"""

from __future__ import annotations

import importlib

from .base import FrameAnalysis, FramePool, FrameSource

__all__ = ["FrameAnalysis", "FramePool", "FrameSource", "Stage", "Pipeline", "Context", "Analysis", "SavedAnalysis",
           "analyze", "analyze_frames", "analyze_many", "distributed_edge_betweenness", "stages_for"]

_LAZY = {"Stage": ".stage", "Pipeline": ".pipeline", "Context": ".pipeline", "Analysis": ".study",
         "SavedAnalysis": ".study", "analyze": ".study", "analyze_frames": ".study", "analyze_many": ".study",
         "distributed_edge_betweenness": ".study", "stages_for": ".study"}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gelnet.analysis' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
