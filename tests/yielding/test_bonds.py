"""Bond survival on synthetic trajectories with known breaks; fabric tensor; bond strain; backends."""

import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.errors import EmptyNetworkError, InvalidInputError
from gelnet.yielding import (
    bond_breaks,
    bond_orientation,
    bond_strain,
    bond_survival,
    fabric_deviator,
    fabric_tensor,
    resolve_classes,
    shear_plane_angle,
)


# ---------------------------------------------------------------------- fabric tensor


def test_fabric_isotropic_random_bonds(rng):
    m = 20000
    v = rng.normal(size=(m, 3)) * rng.uniform(0.5, 3, size=(m, 1))  # lengths do not matter
    phi = fabric_tensor(v)
    # each entry of <n n> has standard deviation <= sqrt(var(n_x^2) / m) = sqrt(4/45 / m) ~ 0.0021
    np.testing.assert_allclose(phi, np.eye(3) / 3, atol=6 * np.sqrt(4 / 45 / m))
    assert np.trace(phi) == pytest.approx(1.0)
    np.testing.assert_allclose(fabric_deviator(phi), 0, atol=7.5 * 6 * np.sqrt(4 / 45 / m))


def test_fabric_bonds_along_x_and_masks(rng):
    v = np.zeros((50, 3))
    v[:, 0] = rng.choice([-1.0, 1.0], size=50) * rng.uniform(1, 2, size=50)
    np.testing.assert_allclose(fabric_tensor(v), np.diag([1.0, 0, 0]), atol=1e-15)
    np.testing.assert_allclose(fabric_deviator(fabric_tensor(v)), np.diag([5.0, -2.5, -2.5]), atol=1e-14)
    w = np.vstack([v, [[0, 3.0, 0]]])
    mask = np.r_[np.zeros(50, bool), True]
    np.testing.assert_allclose(fabric_tensor(w, mask=mask), np.diag([0, 1.0, 0]))
    # a network: its minimum-image bond vectors
    box = gelnet.Box.cube(10)
    f = gelnet.Frame([[4.5, 0, 0], [-4.5, 0, 0], [0, 0, 0], [0, 1.0, 1.0]], 0.45, box)
    net = gelnet.topology.ContactNetwork.from_edges([0, 2], [1, 3], frame=f)
    np.testing.assert_allclose(fabric_tensor(net), [[0.5, 0, 0], [0, 0.25, 0.25], [0, 0.25, 0.25]])
    with pytest.raises(EmptyNetworkError):
        fabric_tensor(v, mask=np.zeros(50, bool))


def test_shear_plane_angle():
    n = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)
    assert shear_plane_angle(fabric_tensor(n)) == pytest.approx(45.0)
    assert shear_plane_angle(fabric_tensor([[0.0, 1.0, 0.0]])) == pytest.approx(90.0)


# ---------------------------------------------------------------------- synthetic pulled-apart bonds


def dimer_trajectory(rng, shear_tools, *, gammas, pulls, box=None):
    """Dimers along z (unchanged by xy shear) on a sheared lattice; ``pulls[k]`` = (frame, gap) events per dimer.

    Returns frames and the gap of every dimer at every frame.
    """
    box = box or gelnet.Box.cube(24)
    nd = len(pulls)
    centres = box.cartesian(rng.random((nd, 3)) * 0.0 + (np.stack(np.meshgrid(*[np.arange(4)] * 3), -1).reshape(-1, 3)[:nd] + 0.5) / 4 - 0.5)
    a = 1.0
    pos = np.empty((2 * nd, 3))
    pos[0::2] = centres - [0, 0, a]
    pos[1::2] = centres + [0, 0, a]
    ref = gelnet.Frame(box.wrap(pos), a, box)
    K = len(gammas)
    gaps = np.zeros((K, nd))
    for d, events in enumerate(pulls):
        for f, g in events:
            gaps[f:, d] = g
    w = np.zeros((K, 2 * nd, 3))
    w[:, 1::2, 2] = gaps  # the upper particle moves up by the gap
    frames, _ = shear_tools["sheared_frames"](ref, gammas, nonaffine=w)
    return ref, frames, gaps


def test_bond_survival_known_breaks(rng, shear_tools):
    gam = np.linspace(0, 3.0, 9)  # several tilt flips
    # dimer -> [(frame, gap from then on)]
    pulls = [[(2, 0.2)], [(5, 0.5)], [(5, 0.04)], [], [(7, 0.3)], [(1, 0.3), (3, 0.0)]]
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=pulls)
    frames[4] = shear_tools["shuffled"](frames[4], rng)
    net = gelnet.topology.contact_network(ref, delta=0.05)
    assert net.n_bonds == 6
    classes = {"even": np.arange(6) % 2 == 0, "odd": np.arange(6) % 2 == 1}
    df = bond_survival(frames, classes=classes)
    assert list(df.columns) == ["frame", "strain", "class", "n_bonds", "n_broken", "fraction_broken"]
    ever = np.logical_or.accumulate(gaps > 0.05, axis=0)
    for k in range(len(frames)):
        sub = df[df.frame == k].set_index("class")
        assert sub.loc["all", "strain"] == pytest.approx(gam[k])
        assert sub.loc["all", "fraction_broken"] == pytest.approx(ever[k].mean())
        assert sub.loc["even", "n_broken"] == ever[k][0::2].sum()
        assert sub.loc["odd", "fraction_broken"] == pytest.approx(ever[k][1::2].mean())
    br = bond_breaks(frames)
    np.testing.assert_array_equal(br.break_frame, [2, 5, -1, -1, 7, 1])
    np.testing.assert_allclose(br.break_strain[[0, 1, 4, 5]], gam[[2, 5, 7, 1]])
    # a threshold above 0.3 keeps only the 0.5 break
    br2 = bond_breaks(frames, threshold=0.4)
    np.testing.assert_array_equal(br2.break_frame, [-1, 5, -1, -1, -1, -1])
    # hysteresis: breaking needs gap > 0.05 + 0.2
    br3 = bond_breaks(frames, hysteresis=0.2)
    np.testing.assert_array_equal(br3.break_frame, [-1, 5, -1, -1, 7, 1])


def test_reformation_tracking(rng, shear_tools):
    gam = np.linspace(0, 1.2, 7)
    # dimer 0: breaks at 1, re-forms at 3, breaks again at 5. dimer 1: opens into the hysteresis band
    # (0.05, 0.15] at 2 (not broken), breaks at 4 (0.3), comes back to the band at 5 (still broken).
    pulls = [[(1, 0.3), (3, 0.0), (5, 0.3)], [(2, 0.1), (4, 0.3), (5, 0.1)], []]
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=pulls)
    br = bond_breaks(frames, hysteresis=0.1, track_reformation=True)
    np.testing.assert_array_equal(br.break_frame, [1, 4, -1])
    np.testing.assert_array_equal(br.n_reformations, [1, 0, 0])
    expect_state = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 1, 0]], bool)
    np.testing.assert_array_equal(br.state_broken, expect_state)
    df = bond_survival(frames, hysteresis=0.1, track_reformation=True)
    allc = df[df["class"] == "all"].reset_index()
    np.testing.assert_allclose(allc["fraction_broken"], [0, 1, 1, 1, 2, 2, 2] / np.float64(3))
    np.testing.assert_allclose(allc["fraction_broken_now"], expect_state.mean(axis=1))
    np.testing.assert_array_equal(allc["n_reformed"], [0, 0, 0, 1, 1, 0, 0])


def test_bond_table_classes():
    box = gelnet.Box.cube(20)
    pos = [[0, 0, 0], [2.0, 0, 0], [4.0, 0, 0], [6.0, 0, 0]]
    f = gelnet.Frame(pos, 1.0, box)
    net = gelnet.topology.contact_network(f)
    table = pd.DataFrame(
        {"i": [2, 0, 1], "j": [3, 1, 2], "kind": ["SS"] * 3, "high_ebc": [True, False, False],
         "in_tetrahedron": [False, True, False], "bridge": pd.Categorical(["SB", "none", "none"])}
    )
    cls = resolve_classes(table, net, "test")
    assert list(cls) == ["all", "tetrahedra", "high_ebc", "SB", "MB", "other"]  # the registry order
    np.testing.assert_array_equal(cls["high_ebc"], [False, False, True])
    np.testing.assert_array_equal(cls["SB"], [False, False, True])
    np.testing.assert_array_equal(cls["tetrahedra"], [True, False, False])
    np.testing.assert_array_equal(cls["other"], [False, True, False])
    bad = table.assign(j=[0, 1, 3])
    with pytest.raises(InvalidInputError, match="not bonds"):
        resolve_classes(bad, net, "test")
    with pytest.raises(InvalidInputError, match="shape"):
        resolve_classes({"x": np.ones(5, bool)}, net, "test")
    df = bond_survival([f, f], classes=table)
    assert set(df["class"]) == set(cls)


def test_bond_strain_and_orientation(rng, shear_tools):
    gam = np.linspace(0, 2.2, 5)
    pulls = [[(1, 0.1)], [(2, 0.3)], [], [(3, 0.5)]]
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=pulls)
    st = bond_strain(frames, classes={"first": np.array([True, False, False, False])})
    r0 = 2.0
    for k in range(len(frames)):
        sub = st[st.frame == k].set_index("class")
        assert sub.loc["all", "mean_bond_strain"] == pytest.approx(np.mean(gaps[k] / r0))
        assert sub.loc["first", "mean_bond_strain"] == pytest.approx(gaps[k, 0] / r0)
    # dimers along z stay along z under xy shear: phi = diag(0, 0, 1)
    ori = bond_orientation(frames)
    np.testing.assert_allclose(ori[["phi_xx", "phi_yy", "phi_zz", "phi_xy"]].to_numpy(), [[0, 0, 1, 0]] * 5, atol=1e-12)


def test_orientation_follows_affine_shear(rng, shear_tools):
    """Bonds of a random packing sheared affinely: phi from the tracked vectors = fabric of F d0."""
    box = gelnet.Box.cube(12)
    from helpers import random_frame

    ref = random_frame(box, rng, n=300, small=0.4, ratio=1.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gelnet.errors.OverlapWarning)
        net = gelnet.topology.contact_network(ref, delta=0.3)
    gam = np.array([0.0, 0.4, 0.9, 1.6])
    frames, _ = shear_tools["sheared_frames"](ref, gam)
    ori = bond_orientation(frames, network=net).set_index("frame")
    for k, g in enumerate(gam):
        F = np.eye(3)
        F[0, 1] = g
        phi = fabric_tensor(net.vectors @ F.T)
        assert ori.loc[k, "phi_xy"] == pytest.approx(phi[0, 1], abs=1e-12)
        assert ori.loc[k, "angle"] == pytest.approx(shear_plane_angle(phi), abs=1e-9)
    assert ori.loc[3, "phi_xy"] > 0.1  # bonds tilt towards the flow direction


def test_backends_and_gsd_file_equal_serial(tmp_path, rng, shear_tools):
    gam = np.linspace(0, 2.5, 12)
    pulls = [[(k % 11 + 1, 0.2)] if k % 3 else [] for k in range(12)]
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=pulls)
    serial = bond_survival(frames)
    path = tmp_path / "shear.gsd"
    gelnet.io.write_gsd(path, frames)
    from_file = bond_survival(str(path))
    pd.testing.assert_frame_equal(serial, from_file)
    # each worker process opens the file itself (a Trajectory opened from a path is re-opened by path)
    with gelnet.io.open(path) as traj:
        procs = bond_survival(traj, backend="processes", n_jobs=2, progress=True)
    pd.testing.assert_frame_equal(serial, procs)
    pytest.importorskip("dask")
    pd.testing.assert_frame_equal(serial, bond_survival(str(path), backend="dask"))


@pytest.mark.slow
def test_process_backend_all_sources(tmp_path, rng, shear_tools):
    gam = np.linspace(0, 2.5, 12)
    pulls = [[(k % 11 + 1, 0.2)] if k % 3 else [] for k in range(12)]
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=pulls)
    serial = bond_survival(frames)
    path = tmp_path / "shear.gsd"
    gelnet.io.write_gsd(path, frames)
    pd.testing.assert_frame_equal(serial, bond_survival(str(path), backend="processes", n_jobs=2))
    pd.testing.assert_frame_equal(serial, bond_survival(frames, backend="processes", n_jobs=2))  # frames pickled
    with gelnet.io.open(path) as traj:
        sub = bond_survival(traj[::2], backend="processes", n_jobs=2)
    pd.testing.assert_frame_equal(bond_survival(frames, step=2).reset_index(drop=True).assign(frame=lambda d: d.frame // 2), sub)


def test_selection_errors(rng, shear_tools):
    ref, frames, _ = dimer_trajectory(rng, shear_tools, gammas=[0, 0.1, 0.2], pulls=[[]])
    with pytest.raises(InvalidInputError, match="not both"):
        bond_survival(frames, frames=[0, 1], stop=2)
    with pytest.raises(InvalidInputError, match="increasing"):
        bond_survival(frames, frames=[2, 1])
    with pytest.raises(InvalidInputError, match="'backend'"):
        bond_survival(frames, backend="threads")
    df = bond_survival(frames, start=1)
    assert list(df.frame) == [1, 2]


def test_bond_survival_starts_at_the_reference_and_checks_its_network(rng, shear_tools):
    """Frames before the reference, a threshold under the network's delta, a network of another frame: each counted
    bonds as broken at zero strain without a word."""
    from gelnet.errors import GelnetWarning

    gam = np.linspace(0, 1.0, 5)
    pulls = [[(3, 0.2)], [(2, 0.04)], [(4, 0.3)]]  # dimer 1 sits at h = 0.04 from frame 2 on (still bonded)
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=pulls)
    # reference 2: the default selection starts there (frames 2, 3, 4), so nothing broke at the reference itself
    br = bond_breaks(frames, reference=2)
    np.testing.assert_array_equal(br.frames, [2, 3, 4])
    assert not br.broken[0].any()
    np.testing.assert_array_equal(br.break_frame, [3, -1, 4])
    with pytest.raises(InvalidInputError, match="before the reference 2.*start=2"):
        bond_breaks(frames, reference=2, start=0)
    with pytest.raises(InvalidInputError, match="'threshold' parameter of bond_breaks"):
        bond_breaks(frames, threshold=-0.5)
    with pytest.warns(GelnetWarning, match=r"1 of the 3 reference bonds already have a gap above the break threshold"):
        low = bond_breaks(frames, reference=2, threshold=0.01)
    assert low.broken[0, 1]  # what the warning is about
    other = gelnet.topology.contact_network(frames[3], delta=0.3)  # same particles, another frame
    with pytest.raises(InvalidInputError, match="does not belong to the reference frame"):
        bond_breaks(frames, network=other)


def test_class_masks_are_not_misread(rng, shear_tools):
    gam = np.linspace(0, 1.0, 3)
    ref, frames, gaps = dimer_trajectory(rng, shear_tools, gammas=gam, pulls=[[], [], [], []])
    net = gelnet.topology.contact_network(ref, delta=0.05)
    m = np.zeros(net.n_bonds, int)
    m[2:] = 1
    with pytest.raises(InvalidInputError, match="all 0 or 1: a 0/1 mask or the indices 0 and 1"):
        bond_survival(frames, classes={"x": m})
    assert bond_survival(frames, classes={"x": m.astype(bool)}).query("`class` == 'x'").n_bonds.iloc[0] == 2
    with pytest.raises(InvalidInputError, match="indices up to 500"):
        bond_survival(frames, classes={"x": [0, 500]})
    table = gelnet.topology.bond_table(ref, classes=("tetrahedra",))
    table["in_tetrahedron"] = np.where(np.arange(len(table)) % 2 == 0, "True", "False")  # strings, e.g. from a CSV
    with pytest.raises(InvalidInputError, match="'in_tetrahedron'.*must be bool"):
        bond_survival(frames, classes=table)
