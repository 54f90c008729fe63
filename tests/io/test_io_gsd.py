"""GSD reader and writer: round trips, diameters, solvent, logs, ids, corrupt files."""

from __future__ import annotations

import gsd.hoomd
import numpy as np
import pytest

import gelnet
import gelnet.io
from gelnet.errors import CorruptFileError, EmptyNetworkError, InvalidInputError


def _gsd_frame(n, types, typeid, pos, box, *, diameter=None, step=0, log=None):
    g = gsd.hoomd.Frame()
    g.configuration.step = step
    g.configuration.box = box
    g.particles.N = n
    g.particles.types = list(types)
    g.particles.typeid = typeid
    g.particles.position = pos
    if diameter is not None:
        g.particles.diameter = diameter
    for k, v in (log or {}).items():
        g.log[k] = v
    return g


def _write_native(path, frames):
    with gsd.hoomd.open(path, "w") as f:
        for g in frames:
            f.append(g)


def test_round_trip_gsd_frame_write_read(rng, tmp_path, make_frame, same_frame):
    """gsd (gsd.hoomd) -> Frame -> write_gsd -> read gives the same Frame, tilted box, images and velocities."""
    n = 60
    box = [10.0, 12.0, 9.0, 0.45, -0.3, 0.2]
    pos = gelnet.Box(*box).cartesian(rng.uniform(-0.5, 0.5, (n, 3))).astype(np.float32)
    g = _gsd_frame(n, ["S", "L"], rng.integers(0, 2, n), pos, box, diameter=rng.choice([2.0, 4.0], n), step=500)
    g.particles.image = rng.integers(-3, 4, (n, 3))
    g.particles.velocity = rng.normal(size=(n, 3)).astype(np.float32)
    g.log["gelnet/strain"] = [0.75]
    _write_native(tmp_path / "in.gsd", [g])
    first = gelnet.io.read_frame(tmp_path / "in.gsd")
    # independent check of the first read against the gsd frame itself
    np.testing.assert_array_equal(first.positions, pos.astype(np.float64))
    np.testing.assert_array_equal(first.radii, np.asarray(g.particles.diameter, dtype=np.float64) / 2)
    np.testing.assert_array_equal(first.images, g.particles.image)
    assert first.box == gelnet.Box(*np.float32(box))
    assert first.step == 500 and first.strain == 0.75
    gelnet.io.write_gsd(tmp_path / "out.gsd", first)
    second = gelnet.io.read_frame(tmp_path / "out.gsd")
    same_frame(second, first, ids=first.ids, check_images=True)
    np.testing.assert_array_equal(second.velocities, first.velocities)
    assert (second.step, second.strain, second.time) == (first.step, first.strain, first.time)


def test_write_read_exact_multi_frame(rng, tmp_path, make_frame, same_frame):
    frames = [make_frame(rng, step=s, strain=0.1 * s) for s in range(4)]
    frames[2] = frames[2].replace(images=rng.integers(-2, 3, (frames[2].n_particles, 3)))
    gelnet.io.write_gsd(tmp_path / "t.gsd", frames)
    with gelnet.io.open(tmp_path / "t.gsd") as traj:
        assert len(traj) == 4
        for want, got in zip(frames, traj):
            same_frame(got, want, ids=want.ids)
            assert got.step == want.step and got.strain == want.strain
        # frames without images are written with zero images (gsd would otherwise repeat frame 0's)
        np.testing.assert_array_equal(traj[2].images, frames[2].images)
        np.testing.assert_array_equal(traj[3].images, 0)
        log = traj.read_log()
        np.testing.assert_array_equal(log["step"], [0, 1, 2, 3])
        np.testing.assert_allclose(log["gelnet/strain"], [0.0, 0.1, 0.2, 0.3])
        np.testing.assert_array_equal(traj[::2].read_log()["frame"], [0, 2])


def test_missing_diameter_needs_radius(rng, tmp_path):
    n = 10
    pos = rng.uniform(-4, 4, (n, 3))
    _write_native(tmp_path / "nod.gsd", [_gsd_frame(n, ["A", "B"], np.arange(n) % 2, pos, [10, 10, 10, 0, 0, 0])])
    with pytest.raises(InvalidInputError, match="no 'particles/diameter'.*radius="):
        gelnet.io.read_frame(tmp_path / "nod.gsd")
    f = gelnet.io.read_frame(tmp_path / "nod.gsd", radius=0.5)
    np.testing.assert_array_equal(f.radii, 0.5)
    f = gelnet.io.read_frame(tmp_path / "nod.gsd", radius={"A": 1.0, "B": 2.0})
    np.testing.assert_array_equal(f.radii, np.where(np.arange(n) % 2, 2.0, 1.0))
    with pytest.raises(InvalidInputError, match="no entry for the types"):
        gelnet.io.read_frame(tmp_path / "nod.gsd", radius={"A": 1.0})


def test_radius_overrides_file_diameter(rng, tmp_path):
    n = 6
    g = _gsd_frame(n, ["A"], np.zeros(n, int), rng.uniform(-4, 4, (n, 3)), [10, 10, 10, 0, 0, 0], diameter=np.full(n, 3.0))
    _write_native(tmp_path / "d.gsd", [g])
    np.testing.assert_array_equal(gelnet.io.read_frame(tmp_path / "d.gsd").radii, 1.5)
    np.testing.assert_array_equal(gelnet.io.read_frame(tmp_path / "d.gsd", radius=0.7).radii, 0.7)


def test_solvent_dropped_by_default(rng, tmp_path):
    n = 30
    typeid = rng.integers(0, 3, n)
    typeid[:3] = [0, 1, 2]
    g = _gsd_frame(n, ["S", "L", "W"], typeid, rng.uniform(-4, 4, (n, 3)), [10, 10, 10, 0, 0, 0],
                   diameter=np.choose(typeid, [2.0, 4.0, 0.5]))
    g.log["particles/charge2"] = np.arange(n, dtype=np.float64)
    _write_native(tmp_path / "s.gsd", [g])
    f = gelnet.io.read_frame(tmp_path / "s.gsd")
    keep = typeid != 2
    assert f.n_particles == keep.sum()
    np.testing.assert_array_equal(f.ids, np.flatnonzero(keep))  # ids are the indices in the file
    np.testing.assert_array_equal(f.positions, np.asarray(g.particles.position, dtype=np.float32)[keep].astype(float))
    assert "W" not in set(f.type_names)
    assert gelnet.io.read_frame(tmp_path / "s.gsd", keep_solvent=True).n_particles == n
    f = gelnet.io.read_frame(tmp_path / "s.gsd", solvent=("W", "L"))
    assert set(f.type_names) == {"S"}
    with gelnet.io.open(tmp_path / "s.gsd") as traj:
        np.testing.assert_array_equal(traj.frame_log(0)["particles/charge2"], np.flatnonzero(keep))
    only_w = _gsd_frame(4, ["W"], np.zeros(4, int), np.zeros((4, 3)), [10, 10, 10, 0, 0, 0], diameter=np.ones(4))
    _write_native(tmp_path / "w.gsd", [only_w])
    with pytest.raises(EmptyNetworkError, match="solvent"):
        gelnet.io.read_frame(tmp_path / "w.gsd")


def test_ids_from_log_and_strain_key(rng, tmp_path):
    n = 8
    ids = rng.permutation(1000)[:n]
    g = _gsd_frame(n, ["A"], np.zeros(n, int), rng.uniform(-4, 4, (n, 3)), [10, 10, 10, 0.2, 0, 0],
                   diameter=np.ones(n) * 2, log={"particles/id": ids, "md/shear/gamma_total": [1.25], "strain": [9.0]})
    _write_native(tmp_path / "i.gsd", [g])
    f = gelnet.io.read_frame(tmp_path / "i.gsd")
    np.testing.assert_array_equal(f.ids, ids)
    assert f.strain == 9.0  # default key "strain"
    assert gelnet.io.read_frame(tmp_path / "i.gsd", strain_key="md/shear/gamma_total").strain == 1.25
    with pytest.raises(InvalidInputError, match="Logged quantities"):
        gelnet.io.read_frame(tmp_path / "i.gsd", strain_key="nope")
    assert gelnet.io.read_frame(tmp_path / "i.gsd", dt=0.01).time == 0.0


def test_truncated_gsd_raises_corrupt(rng, tmp_path, make_frame):
    path = tmp_path / "t.gsd"
    gelnet.io.write_gsd(path, [make_frame(rng, step=s) for s in range(3)])
    data = path.read_bytes()
    for cut in (len(data) - 7, len(data) // 2, 100):
        bad = tmp_path / f"cut{cut}.gsd"
        bad.write_bytes(data[:cut])
        with pytest.raises(CorruptFileError, match="truncated"):
            gelnet.io.open(bad)
    garbage = tmp_path / "garbage.gsd"
    garbage.write_bytes(b"not a gsd file at all" * 20)
    with pytest.raises(CorruptFileError):
        gelnet.io.open(garbage)


def test_gsd_detected_by_content(rng, tmp_path, make_frame):
    path = tmp_path / "trajectory.bin"
    gelnet.io.write_gsd(path, make_frame(rng))
    with gelnet.io.open(path) as traj:
        assert traj.format == "gsd"


def test_empty_gsd_frame(tmp_path):
    g = _gsd_frame(0, ["A"], np.zeros(0, int), np.zeros((0, 3)), [10, 10, 10, 0, 0, 0])
    _write_native(tmp_path / "e.gsd", [g])
    f = gelnet.io.read_frame(tmp_path / "e.gsd", radius=1.0)
    assert f.n_particles == 0
    with pytest.raises(EmptyNetworkError):
        gelnet.topology.contact_network(f)


def test_two_dimensional_gsd_refused(tmp_path):
    g = _gsd_frame(2, ["A"], np.zeros(2, int), np.zeros((2, 3)), [10, 10, 0, 0, 0, 0], diameter=np.ones(2))
    _write_native(tmp_path / "2d.gsd", [g])
    with pytest.raises(InvalidInputError, match="two-dimensional"):
        gelnet.io.read_frame(tmp_path / "2d.gsd")


def test_gsd_not_read_through_mdanalysis(rng, tmp_path, make_frame):
    """MDAnalysis turns GSD tilt factors into wrong angles, so gelnet refuses that path."""
    path = tmp_path / "t.gsd"
    gelnet.io.write_gsd(path, make_frame(rng))
    with pytest.raises(InvalidInputError, match="tilt factors"):
        gelnet.io.open(path, format="mdanalysis")


def test_issue_box_lengths_angles():
    """The issue's example: box [10, 10, 10, xy=0.5] is lengths 10, 11.18, 10 and angles 90, 90, 63.43 (analytic)."""
    lengths, angles = gelnet.Box(10, 10, 10, xy=0.5).to_lengths_angles()
    np.testing.assert_allclose(lengths, [10, np.sqrt(125), 10])
    np.testing.assert_allclose(angles, [90, 90, np.degrees(np.arctan2(1, 0.5))])


def test_as_frame_from_gsd_frame(rng):
    n = 5
    g = _gsd_frame(n, ["A"], np.zeros(n, int), rng.uniform(-4, 4, (n, 3)), [10, 10, 10, 0.1, 0, 0], diameter=np.full(n, 2.0))
    f = gelnet.io.as_frame(g)
    np.testing.assert_array_equal(f.positions, g.particles.position)
    np.testing.assert_array_equal(f.radii, 1.0)
    g.particles.diameter = None
    with pytest.raises(InvalidInputError, match="radius="):
        gelnet.io.as_frame(g)
    np.testing.assert_array_equal(gelnet.io.as_frame(g, radius=0.3).radii, 0.3)


def test_open_gsd_trajectory_object(rng, tmp_path, make_frame, same_frame):
    want = make_frame(rng)
    gelnet.io.write_gsd(tmp_path / "t.gsd", want)
    with gsd.hoomd.open(tmp_path / "t.gsd", "r") as handle:
        traj = gelnet.io.open(handle)
        same_frame(traj[0], want)
        traj.close()  # does not close a handle it does not own
        assert len(handle) == 1


def test_read_log_scalar_only_skips_per_particle_logs(rng, tmp_path):
    # a per-particle log (HOOMD's particles/... loggables) of a 1-particle system is size 1 but never a scalar column
    frames = []
    for k, n in enumerate((1, 1, 1)):
        g = _gsd_frame(n, ["A"], np.zeros(n, dtype=int), rng.uniform(-4, 4, (n, 3)), [10, 10, 10, 0, 0, 0], step=k)
        g.log["md/compute/ThermodynamicQuantities/kinetic_temperature"] = [0.1 * k]
        g.log["particles/md/pair/Morse/energies"] = rng.normal(size=n)
        frames.append(g)
    _write_native(tmp_path / "log.gsd", frames)
    with gelnet.io.open(tmp_path / "log.gsd") as traj:
        log = traj.read_log()
        assert "particles/md/pair/Morse/energies" not in log
        np.testing.assert_allclose(log["md/compute/ThermodynamicQuantities/kinetic_temperature"], [0.0, 0.1, 0.2])
        full = traj.read_log(scalar_only=False)
        assert len(full["particles/md/pair/Morse/energies"]) == 3
        np.testing.assert_array_equal(full["particles/md/pair/Morse/energies"][2], frames[2].log["particles/md/pair/Morse/energies"])
