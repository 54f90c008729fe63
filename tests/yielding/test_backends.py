"""Process backend (fresh pools and a reused FramePool) equals the serial backend exactly.

Reference: the serial backend itself (one frame at a time in this process); every
comparison is exact (array_equal / assert_frame_equal without tolerance), since the
workers run the same code on the same data. Trajectories are sheared across tilt
flips with accumulated noise and particles reordered between frames, both as GSD
files (the workers read them) and as frame lists (the frames are pickled).
"""

import os
import warnings

import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.errors import InvalidInputError
from gelnet.yielding import FramePool, bond_breaks, bond_orientation, bond_strain, bond_survival, d2min_series


@pytest.fixture(scope="module")
def pool():
    with FramePool(2) as p:
        yield p


def _trajectory(rng, shear_tools, tmp_path, *, n=300, k=11):
    box = gelnet.Box.cube(12.0)
    ref = gelnet.Frame(box.cartesian(rng.random((n, 3)) - 0.5), np.where(rng.random(n) < 0.5, 0.5, 1.0), box,
                       ids=rng.permutation(10 * n)[:n])
    gam = np.linspace(0.0, 1.6, k)  # three tilt flips
    w = np.cumsum(rng.normal(0, 0.04, size=(k, n, 3)), axis=0)
    w[0] = 0
    frames, _ = shear_tools["sheared_frames"](ref, gam, nonaffine=w)
    for f in range(1, k, 2):
        frames[f] = shear_tools["shuffled"](frames[f], rng)  # particles matched by id, not by row
    path = tmp_path / "shear.gsd"
    gelnet.io.write_gsd(path, frames)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gelnet.errors.OverlapWarning)  # random points overlap
        net = gelnet.topology.contact_network(ref, delta=0.3)
    cls = {"even": np.arange(net.n_bonds) % 2 == 0, "long": net.vectors[:, 0] ** 2 > 1.0}
    return ref, frames, str(path), net, cls


def _same_breaks(a, b):
    for name in ("i", "j", "break_frame", "broken", "state_broken", "n_reformations", "frames"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.break_strain, b.break_strain, equal_nan=True)
    assert np.array_equal(a.strain, b.strain)


@pytest.mark.filterwarnings("ignore:.*already have a gap above the break threshold")  # a wide network on purpose
def test_file_and_frames_on_pool_equal_serial(rng, shear_tools, tmp_path, pool):
    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path)
    kw = dict(network=net, classes=cls, threshold=0.1, hysteresis=0.05, track_reformation=True)
    serial = bond_breaks(frames, **kw)
    assert serial.broken[-1].any() and not serial.broken[-1].all()  # a non-trivial history
    assert serial.n_reformations.any()
    for src in (path, frames):
        _same_breaks(serial, bond_breaks(src, backend=pool, **kw))
    _same_breaks(serial, bond_breaks(path, backend="processes", n_jobs=2, **kw))  # a fresh pool per call
    d_ser = d2min_series(frames, cutoff=2.5, network=net, classes=cls, keep_values=True)
    for src, backend in ((path, pool), (frames, pool), (path, "processes")):
        d_par = d2min_series(src, cutoff=2.5, network=net, classes=cls, keep_values=True, backend=backend, n_jobs=2)
        assert np.array_equal(d_ser.values, d_par.values, equal_nan=True)
        assert np.array_equal(d_ser.valid, d_par.valid)
        pd.testing.assert_frame_equal(d_ser.table, d_par.table)
    # the other bond analyses on the same warm workers (new contexts, same open file)
    pd.testing.assert_frame_equal(bond_orientation(frames, network=net, classes=cls),
                                  bond_orientation(path, network=net, classes=cls, backend=pool))
    pd.testing.assert_frame_equal(bond_strain(frames, network=net, classes=cls),
                                  bond_strain(path, network=net, classes=cls, backend=pool))


@pytest.mark.parametrize("selection", [dict(frames=[0, 2, 3, 7, 10]), dict(start=1, stop=10, step=3), dict(step=2),
                                       dict(start=4)])
def test_selections_and_chunk_sizes_equal_serial(rng, shear_tools, tmp_path, pool, selection):
    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path, n=200)
    serial = bond_survival(frames, network=net, classes=cls, **selection)
    d_ser = d2min_series(frames, cutoff=2.5, keep_values=True, **selection)
    try:
        for chunk in (1, 2, 7, None):
            pool.chunk_size = chunk  # frames per task (None: about 4 blocks per worker)
            pd.testing.assert_frame_equal(serial, bond_survival(path, network=net, classes=cls, backend=pool, **selection))
            d = d2min_series(path, cutoff=2.5, keep_values=True, backend=pool, **selection)
            assert np.array_equal(d_ser.values, d.values, equal_nan=True)
    finally:
        pool.chunk_size = None


@pytest.mark.filterwarnings("ignore:.*already have a gap above the break threshold")  # a wide network on purpose
def test_trajectory_views_and_other_files_on_one_pool(rng, shear_tools, tmp_path, pool):
    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path, n=200)
    other = tmp_path / "other"
    other.mkdir()
    ref2, frames2, path2, net2, cls2 = _trajectory(rng, shear_tools, other, n=150, k=7)
    with gelnet.io.open(path) as traj:
        view = traj[1::3]  # a view: workers reopen the file and keep its frame indices
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", gelnet.errors.OverlapWarning)  # random points overlap
            net1 = gelnet.topology.contact_network(frames[1], delta=0.3)  # the view's reference is frame 1
        expect = bond_survival(frames[1::3], network=net1, reference=0)
        got = bond_survival(view, network=net1, reference=0, backend=pool)
        pd.testing.assert_frame_equal(expect.reset_index(drop=True), got)
    # the workers switch files between analyses (and back)
    for p, fr, nt in ((path2, frames2, net2), (path, frames, net), (path2, frames2, net2)):
        pd.testing.assert_frame_equal(bond_survival(fr, network=nt), bond_survival(p, network=nt, backend=pool))


def test_spawn_start_method_equals_serial(rng, shear_tools, tmp_path):
    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path, n=150, k=5)
    with FramePool(2, start_method="spawn") as p:
        pd.testing.assert_frame_equal(bond_survival(frames, network=net), bond_survival(path, network=net, backend=p))


def test_worker_errors_reach_the_caller_and_pool_survives(rng, shear_tools, tmp_path, pool):
    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path, n=150, k=5)
    bad = list(frames)
    bad[3] = frames[3].select(np.arange(1, frames[3].n_particles))  # one reference particle missing
    with pytest.raises(InvalidInputError, match="missing"):
        bond_survival(bad, network=net, backend=pool)
    pd.testing.assert_frame_equal(bond_survival(frames, network=net), bond_survival(path, network=net, backend=pool))


def test_pool_options_and_closed_pool(rng, shear_tools, tmp_path):
    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path, n=100, k=3)
    with pytest.raises(InvalidInputError, match="'n_jobs' parameter of FramePool"):
        FramePool(0)
    with pytest.raises(InvalidInputError, match="'start_method'"):
        FramePool(1, start_method="fork")
    with pytest.raises(InvalidInputError, match="'chunk_size'"):
        FramePool(1, chunk_size=0)
    p = FramePool(1, threads=1)
    assert "open" in repr(p) and p.n_jobs == 1
    pd.testing.assert_frame_equal(bond_survival(frames, network=net), bond_survival(path, network=net, backend=p))
    p.close()
    p.close()  # idempotent
    with pytest.raises(InvalidInputError, match="closed"):
        bond_survival(path, network=net, backend=p)


def test_context_file_is_removed(rng, shear_tools, tmp_path, pool, monkeypatch):
    import tempfile

    ref, frames, path, net, cls = _trajectory(rng, shear_tools, tmp_path, n=100, k=3)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    bond_survival(path, network=net, backend=pool)
    assert os.listdir(tmp) == []
