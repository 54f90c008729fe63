"""A stage of :func:`gelnet.analyze`: one step, its frozen parameters, its requirements and its cache arrays.

A :class:`Stage` reads what earlier stages left in the :class:`~gelnet.analysis.pipeline.Context` and
writes its own results there (bond-table columns, summaries, notes). A cached stage describes its cache
entry -- the input digest and the parameters of its key, the check that a stored entry fits, and the
conversion of its value to and from a dict of numpy arrays -- and :meth:`Stage.run` does the look-up,
the computation on a miss and the store, the same way for every stage. The
:class:`~gelnet.analysis.pipeline.Pipeline` times the stages, records their cached flags and drives
the progress bar.

To add a stage: subclass :class:`Stage` with a ``name`` (its key in ``Analysis.timings``), a frozen
``Params`` dataclass, ``requires`` (names of the stages whose results it reads) and either ``run`` (an
uncached step) or ``compute`` / ``apply`` (with ``cache_key`` / ``valid`` / ``to_arrays`` /
``from_arrays`` for a cached one); then put it in the list :func:`gelnet.analysis.study.stages_for` builds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:  # annotations only
    from .pipeline import Context

__all__ = ["Stage", "NoParams", "df_to_arrays", "arrays_to_df"]


@dataclass(frozen=True)
class NoParams:
    """Parameters of a stage that has none of its own."""


class Stage:
    """One step of an analysis (see the module docstring).

    Parameters
    ----------
    params : frozen dataclass, optional
        The stage's parameters (default ``self.Params()``).

    Attributes
    ----------
    name : str
        Key in ``Analysis.timings`` and ``Analysis.cached``; the cache namespace of a cached stage.
    provides : str or None
        The name other stages' ``requires`` use for this one (default ``name``; set it where ``name``
        depends on the parameters).
    requires : tuple of str
        Names (``provides``) of the stages that must run before this one.
    cached : bool
        Whether the stage uses the cache (then its cached flag is recorded).
    """

    name: ClassVar[str] = "stage"
    provides: ClassVar[str | None] = None
    requires: ClassVar[tuple[str, ...]] = ()
    cached: ClassVar[bool] = False
    Params: ClassVar[type] = NoParams

    def __init__(self, params: Any = None):
        self.params = self.Params() if params is None else params

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    # an uncached stage overrides run; a cached one the methods below ----------------------
    def run(self, ctx: "Context") -> bool | None:
        """Run the stage on ``ctx``; returns whether its value came from the cache (None: not a cached stage)."""
        plan = self.plan(ctx)
        value, hit = self.cached_value(ctx, plan)
        self.apply(ctx, value, plan)
        return hit

    def plan(self, ctx: "Context") -> Any:
        """What the key and the computation both need (validated inputs); default None."""
        return None

    def cache_key(self, ctx: "Context", plan: Any) -> tuple[str, dict] | None:
        """``(input digest, key parameters)`` of the cache entry, or None when this value is not cached."""
        return None

    def valid(self, arrays: dict, ctx: "Context", plan: Any) -> bool:
        """Whether a stored entry fits this input (shapes, fields)."""
        return True

    def compute(self, ctx: "Context", plan: Any) -> Any:
        raise NotImplementedError

    def to_arrays(self, value: Any) -> dict:
        raise NotImplementedError

    def from_arrays(self, arrays: dict, ctx: "Context", plan: Any) -> Any:
        raise NotImplementedError

    def apply(self, ctx: "Context", value: Any, plan: Any) -> None:
        """Write the value into the context."""

    def cached_value(self, ctx: "Context", plan: Any) -> tuple[Any, bool]:
        """(value, whether it came from the cache): look up, else compute and store."""
        spec = self.cache_key(ctx, plan)
        store = ctx.cache
        key = None if spec is None else store.key(self.name, input=spec[0], params=spec[1])
        hit = None if key is None else store.get(key, check=lambda a: self.valid(a, ctx, plan))
        if hit is not None:
            return self.from_arrays(hit, ctx, plan), True
        value = self.compute(ctx, plan)
        if key is not None:
            store.put(key, self.to_arrays(value))
        return value, False


# ---------------------------------------------------------------------------- tables <-> cache arrays
def df_to_arrays(df, prefix: str) -> dict:
    """A DataFrame as cache arrays ``prefix:n:col`` (numbers), ``prefix:s:col`` (text) and ``prefix:__order__``."""
    out = {}
    for c in df.columns:
        s = df[c]
        if str(s.dtype) in ("category", "object", "string", "str"):
            out[f"{prefix}:s:{c}"] = s.astype(str).to_numpy().astype(str)
        else:
            out[f"{prefix}:n:{c}"] = s.to_numpy()
    out[f"{prefix}:__order__"] = np.array([str(c) for c in df.columns])
    return out


def arrays_to_df(arrays: dict, prefix: str):
    """The DataFrame :func:`df_to_arrays` stored under ``prefix`` (text columns as object dtype)."""
    import pandas as pd

    order = [str(c) for c in arrays[f"{prefix}:__order__"]]
    cols = {}
    for c in order:
        if f"{prefix}:s:{c}" in arrays:
            cols[c] = arrays[f"{prefix}:s:{c}"].astype(object)
        else:
            cols[c] = arrays[f"{prefix}:n:{c}"]
    return pd.DataFrame(cols, columns=order)
