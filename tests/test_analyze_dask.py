"""Scale-out: the dask path and the process path equal the serial path.

The LocalCluster tests take ~30 s (worker start-up and numba loading in each worker): marked slow.
"""

import warnings

import numpy as np
import pandas as pd
import pytest

import gelnet
from analysis_data import SESSION_SEED, sheared_trajectory, small_gel

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def client():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # distributed's start-up chatter (ports, dashboards) is not ours
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        c = distributed.Client(cluster)
    yield c
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c.close()
        cluster.close()


@pytest.fixture(scope="module")
def traj(tmp_path_factory):
    path = tmp_path_factory.mktemp("dask") / "sheared.gsd"
    sheared_trajectory(path, small_gel(200, SESSION_SEED), seed=SESSION_SEED, n_frames=4)
    return path


def test_dask_threads_scheduler_equals_serial(traj):
    """The dask code path without a cluster (dask's threaded scheduler): fast, in the default run."""
    net = gelnet.topology.contact_network(small_gel(150, SESSION_SEED), delta=0.05)
    exact = gelnet.topology.edge_betweenness(net, method="python")
    np.testing.assert_allclose(gelnet.distributed_edge_betweenness(net, chunks=3, dask_scheduler="threads"), exact,
                               rtol=1e-12)
    opts = dict(classes=("tetrahedra", "ebc"), cache=False)
    ser = gelnet.analyze_frames(traj, frames=[0, 3], **opts)
    par = gelnet.analyze_frames(traj, frames=[0, 3], backend="dask", dask_scheduler="threads", **opts)
    for a, b in zip(ser, par):
        pd.testing.assert_frame_equal(a.bond_table, b.bond_table)


@pytest.mark.slow
def test_ebc_split_by_sources_on_workers(client):
    net = gelnet.topology.contact_network(small_gel(300, SESSION_SEED), delta=0.05)
    exact = gelnet.topology.edge_betweenness(net, method="python")
    par = gelnet.distributed_edge_betweenness(net, chunks=5)
    ser = gelnet.distributed_edge_betweenness(net, chunks=5, backend="serial")
    np.testing.assert_allclose(par, exact, rtol=1e-12)
    np.testing.assert_array_equal(par, ser)
    a = gelnet.analyze(net.frame, classes=("ebc",), mechanics=False, cache=False, ebc_backend="dask")
    np.testing.assert_allclose(a.bond_table["ebc"], exact / net.n_bonds, rtol=1e-12)


@pytest.mark.slow
def test_frames_on_dask_equal_serial(client, traj):
    opts = dict(classes=("tetrahedra", "ebc"), cache=False)
    ser = gelnet.analyze_frames(traj, **opts)
    par = gelnet.analyze_frames(traj, backend="dask", **opts)
    assert [a.frame_index for a in par] == [0, 1, 2, 3]
    for a, b in zip(ser, par):
        pd.testing.assert_frame_equal(a.bond_table, b.bond_table)
        assert a.modulus == b.modulus


@pytest.mark.slow
def test_many_trajectories_on_dask_equal_serial(client, traj):
    opts = dict(classes=("tetrahedra",), reference=0, cache=False)
    ser = gelnet.analyze_many([traj, traj], **opts)
    par = gelnet.analyze_many([traj, traj], backend="dask", **opts)
    for a, b in zip(ser, par):
        pd.testing.assert_frame_equal(a.yielding["survival"], b.yielding["survival"])
        pd.testing.assert_frame_equal(a.bond_table, b.bond_table)


@pytest.mark.slow
def test_frames_on_processes_equal_serial(traj):
    opts = dict(classes=("tetrahedra", "ebc"), cache=False)
    ser = gelnet.analyze_frames(traj, **opts)
    par = gelnet.analyze_frames(traj, backend="processes", n_jobs=2, **opts)
    for a, b in zip(ser, par):
        pd.testing.assert_frame_equal(a.bond_table, b.bond_table)
