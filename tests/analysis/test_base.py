"""FrameAnalysis (run written once), the Pipeline and the output folder of Analysis (gelnet.analysis)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.analysis import Context, FrameAnalysis, Pipeline, Stage, stages_for
from gelnet.errors import InvalidInputError
from gelnet.yielding import (BondBreaksAnalysis, BondOrientationAnalysis, BondStrainAnalysis, D2minSeriesAnalysis,
                             bond_breaks, bond_orientation, bond_strain, d2min_series)


def _frames(rng, k=4):
    """A simple cubic lattice (gaps 0.1) under growing shear with small random displacements."""
    box = gelnet.Box.cube(8.0)
    g = np.arange(5) * 1.6 - 4.0
    lattice = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    f0 = gelnet.Frame(lattice + rng.normal(scale=0.005, size=lattice.shape), 0.75, box)
    n = f0.n_particles
    out = [f0]
    for g in np.linspace(0.05, 0.2, k - 1):
        pos = f0.positions.copy()
        pos[:, 0] += g * pos[:, 1] + rng.normal(scale=0.01, size=n)
        nb = gelnet.Box(8.0, 8.0, 8.0, xy=g)
        out.append(f0.replace(positions=nb.wrap(pos), box=nb, strain=g))
    return out


class _Count(FrameAnalysis):
    func = "count"

    def _prepare(self, source, frames):
        return {"offset": 10}

    @staticmethod
    def _single_frame(frame, context, index):
        return context["offset"] + index + frame.n_particles

    def _conclude(self, per_frame):
        return np.array(per_frame)


def test_frame_analysis_runs_the_selection_in_order(rng):
    frames = _frames(rng)
    a = _Count(frames).run(frames=[3, 1])
    assert a.frames.tolist() == [3, 1]
    assert a.results.tolist() == [10 + 3 + 125, 10 + 1 + 125]
    assert _Count(frames).run(step=2).results.tolist() == [135, 137]
    with pytest.raises(InvalidInputError):
        _Count(frames).run(start=0, frames=[1])


def test_frame_analysis_processes_backend_pickles_the_static_step(rng):
    frames = _frames(rng)
    assert _Count(frames).run(backend="processes", n_jobs=2).results.tolist() == [135, 136, 137, 138]


def test_wrappers_equal_their_analysis_classes(rng):
    frames = _frames(rng)
    br = bond_breaks(frames, delta=0.3)
    cls = BondBreaksAnalysis(frames, delta=0.3).run().results
    np.testing.assert_array_equal(br.broken, cls.broken)
    np.testing.assert_array_equal(br.break_strain, cls.break_strain)
    pd.testing.assert_frame_equal(bond_orientation(frames, delta=0.3, step=2),
                                  BondOrientationAnalysis(frames, delta=0.3).run(step=2).results)
    pd.testing.assert_frame_equal(bond_strain(frames, delta=0.3), BondStrainAnalysis(frames, delta=0.3).run().results)
    d = D2minSeriesAnalysis(frames, cutoff=2.0).run(frames=[1, 2]).results
    pd.testing.assert_frame_equal(d.table, d2min_series(frames, cutoff=2.0, frames=[1, 2]).table)


def test_bond_breaks_analysis_needs_increasing_frames(rng):
    with pytest.raises(InvalidInputError, match="strictly increasing"):
        BondBreaksAnalysis(_frames(rng), delta=0.3).run(frames=[2, 1])


class _A(Stage):
    name = "a"

    def run(self, ctx):
        ctx.results["a"] = 1


class _B(Stage):
    name = "b"
    requires = ("a",)

    def run(self, ctx):
        ctx.results["b"] = ctx.results["a"] + 1


def _ctx():
    from gelnet._cache import resolve_cache

    return Context(source=None, src=None, frames=[], description="", file_digest=None, n_frames=0, index=0,
                   cache=resolve_cache(False, "test"))


def test_pipeline_checks_requirements_and_times_stages():
    with pytest.raises(InvalidInputError, match="needs the stage"):
        Pipeline([_B(), _A()])
    ctx = Pipeline([_A(), _B()]).run(_ctx())
    assert ctx.results == {"a": 1, "b": 2}
    assert list(ctx.timings) == ["a", "b"] and ctx.cached == {}


def test_stages_for_lists_what_analyze_runs():
    names = [s.name for s in stages_for(("tetrahedra", "ebc"), mechanics=False)]
    assert names == ["read", "contacts", "tetrahedra", "ebc"]
    names = [s.name for s in stages_for((), mechanics=True, quench=True, yielding=True)]
    assert names == ["read", "quench", "contacts", "table", "modulus", "yielding"]


def test_analysis_write_then_read_round_trip(tmp_path):
    a = gelnet.analyze(gelnet.datasets.demo_gel(), classes=("tetrahedra",), mechanics=False, cache=False)
    a.write(tmp_path / "out", gsd=False, parquet=False)
    saved = gelnet.Analysis.read(tmp_path / "out")
    assert saved.summary["bonds"] == a.network.n_bonds
    assert set(saved.tables) == set(a.tables())
    assert len(saved.tables["bonds"]) == len(a.bond_table)
    with pytest.raises(FileNotFoundError):
        gelnet.Analysis.read(tmp_path / "missing")
