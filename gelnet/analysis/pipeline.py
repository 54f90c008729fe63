"""Run :class:`~gelnet.analysis.stage.Stage` objects in order: caching, timings, notes and progress in one place."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from .._cache import Cache
from ..errors import InvalidInputError
from .stage import Stage

__all__ = ["Context", "Pipeline"]


@dataclass(eq=False)
class Context:
    """What the stages of one analysis share: the input, the cache, and the results so far.

    The input fields are set by the caller (:func:`gelnet.analyze`); each stage fills in its results.

    Attributes
    ----------
    source : the ``source`` given to analyze (a path, Trajectory, Frame or sequence)
    src : FrameSource or None
        The opened source (None for a single Frame, whose list is ``frames``).
    frames : list of Frame or None
    description : str
        How the source is named in outputs.
    file_digest : str or None
        Identity of the trajectory file (path, size, mtime) for the yielding cache.
    n_frames, index : int
        Frames in the source; the frame analysed (the reference frame with yielding).
    cache : gelnet._cache.Cache
    delta, seed, progress :
        Shared options (contact Δ, the random seed, progress bars inside stages).
    frame, network, digest, table :
        The analysed frame, its contact network, its content digest and the bond table (set by the stages).
    notes : list of str
        Warnings and remarks recorded by the stages (in stage order).
    unavailable : dict
        Result name -> why it could not be given.
    results : dict
        Other stage results by name ("age", "clusters", "modulus", "modulus_by_class", "yielding",
        "overshoot", "yield_threshold").
    timings, cached : dict
        Seconds per stage, and whether a cached stage's value came from the cache (set by the pipeline).
    """

    source: Any
    src: Any
    frames: list | None
    description: str
    file_digest: str | None
    n_frames: int
    index: int
    cache: Cache
    delta: float = 0.05
    seed: Any = None
    progress: bool = False
    frame: Any = None
    network: Any = None
    digest: str | None = None
    table: Any = None
    notes: list = field(default_factory=list)
    unavailable: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    cached: dict = field(default_factory=dict)


class Pipeline:
    """Stages run in order on one :class:`Context`.

    Parameters
    ----------
    stages : sequence of Stage
        Each stage's ``requires`` must name stages earlier in the list.
    progress : bool
        A tqdm bar over the stages (its postfix names the stage just done).
    desc : str
        The bar's label.

    Raises
    ------
    InvalidInputError
        A stage requires one that is not before it.
    """

    def __init__(self, stages, *, progress: bool = False, desc: str = "analyze"):
        self.stages: list[Stage] = list(stages)
        seen: set[str] = set()
        for s in self.stages:
            missing = [r for r in s.requires if r not in seen]
            if missing:
                raise InvalidInputError(
                    f"The stage {s.name!r} of {desc} needs the stage(s) {', '.join(map(repr, missing))} before it; "
                    f"the pipeline runs {[t.name for t in self.stages]}. Put them first."
                )
            seen.add(s.provides or s.name)
        self.progress = bool(progress)
        self.desc = desc

    def run(self, ctx: Context, cache: Cache | None = None) -> Context:
        """Run every stage on ``ctx`` (with ``cache``, default ``ctx.cache``); returns ``ctx``.

        ``ctx.timings[name]`` is each stage's wall time (near 0 for a cache hit) and ``ctx.cached[name]``
        whether a cached stage's value came from the cache.
        """
        if cache is not None:
            ctx.cache = cache
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(self.stages), desc=self.desc, unit="step")
        try:
            for stage in self.stages:
                t0 = time.perf_counter()
                hit = stage.run(ctx)
                ctx.timings[stage.name] = time.perf_counter() - t0
                if hit is not None:
                    ctx.cached[stage.name] = bool(hit)
                if bar is not None:
                    bar.set_postfix_str(stage.name)
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        return ctx
