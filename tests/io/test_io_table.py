"""Table reader (confocal microscopy): trackpy / TrackMate columns, scaling, open boundaries, bad tables."""

from __future__ import annotations

import sys

import warnings

import numpy as np
import pandas as pd
import pytest

import gelnet
import gelnet.io
from gelnet.errors import EmptyNetworkError, InvalidInputError, MissingDependencyError


def _tracks(rng, n=25, n_frames=3):
    """trackpy-style table: particles with ids drifting over frames, rows shuffled."""
    ids = rng.permutation(10 * n)[:n]
    base = rng.uniform(0, 50, (n, 3))
    rows = []
    for t in range(n_frames):
        pos = base + t * np.array([0.5, -0.2, 0.1])
        rows.append(pd.DataFrame({"frame": t, "particle": ids, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
                                  "mass": 1.0, "size": 2.0, "ecc": 0.1, "signal": 3.0}))
    df = pd.concat(rows, ignore_index=True)
    return df.sample(frac=1.0, random_state=int(rng.integers(1 << 30))), ids, base


def test_trackpy_frames_matched_by_id(rng):
    df, ids, base = _tracks(rng)
    frames = gelnet.io._table.frames_from_dataframe(df, radius=1.5)
    assert len(frames) == 3
    order = np.argsort(ids)
    for t, f in enumerate(frames):
        np.testing.assert_array_equal(f.ids, ids[order])
        np.testing.assert_allclose(f.positions, base[order] + t * np.array([0.5, -0.2, 0.1]), atol=1e-12)
        assert f.step == t
        assert f.box.periodic == (False, False, False)
    # one bounding box for the whole table, so all frames share it
    allpos = df[["x", "y", "z"]].to_numpy()
    assert frames[0].box is frames[2].box
    np.testing.assert_allclose(frames[0].box.origin, (allpos.min(0) + allpos.max(0)) / 2)
    np.testing.assert_allclose([frames[0].box.Lx, frames[0].box.Ly, frames[0].box.Lz], np.ptp(allpos, axis=0))
    # displacement of particle k between frames, matched by id
    np.testing.assert_allclose(frames[2].positions - frames[0].positions, np.tile([1.0, -0.4, 0.2], (25, 1)), atol=1e-12)


def test_open_trajectory_from_dataframe_and_views(rng):
    df, ids, _ = _tracks(rng, n_frames=5)
    with gelnet.io.open(df, radius=1.0) as traj:
        assert traj.format == "table" and len(traj) == 5 and traj.path is None
        assert [f.step for f in traj[::-2]] == [4, 2, 0]
        np.testing.assert_array_equal(traj.read_log()["n_particles"], 25)


def test_anisotropic_scale(rng):
    df, ids, base = _tracks(rng, n_frames=1)
    f = gelnet.io.read_frame(df, 0, radius=0.4, scale=(0.1, 0.1, 0.25))
    np.testing.assert_allclose(f.positions, base[np.argsort(ids)] * [0.1, 0.1, 0.25], atol=1e-12)
    f = gelnet.io.read_frame(df, 0, radius=0.4, scale=0.5)
    np.testing.assert_allclose(f.positions, base[np.argsort(ids)] * 0.5, atol=1e-12)
    with pytest.raises(InvalidInputError, match="voxel size"):
        gelnet.io.read_frame(df, 0, radius=0.4, scale=(1, 1, -1))


def test_periodic_box_option(rng):
    df, _, _ = _tracks(rng, n_frames=1)
    f = gelnet.io.read_frame(df, radius=1.0, box=gelnet.Box(60, 60, 60))
    assert f.box == gelnet.Box(60, 60, 60)


def test_radius_column_and_type_mapping(rng):
    df = pd.DataFrame({"x": [0.0, 1, 2], "y": [0.0, 0, 0], "z": [0.0, 0, 0], "r": [0.5, 1.0, 0.5], "type": ["s", "l", "s"]})
    f = gelnet.io.read_frame(df)
    np.testing.assert_array_equal(f.radii, [0.5, 1.0, 0.5])
    np.testing.assert_array_equal(f.type_names, ["s", "l", "s"])
    np.testing.assert_array_equal(gelnet.io.read_frame(df, radius={"s": 2.0, "l": 3.0}).radii, [2, 3, 2])
    np.testing.assert_array_equal(gelnet.io.read_frame(df, radius_scale=0.1).radii, [0.05, 0.1, 0.05])


def test_custom_columns(rng):
    df = pd.DataFrame({"cx": [1.0, 2.0], "cy": [3.0, 4.0], "cz": [5.0, 6.0], "t": [7, 7], "rad_um": [0.3, 0.4]})
    f = gelnet.io.read_frame(df, columns={"x": "cx", "y": "cy", "z": "cz", "frame": "t", "radius": "rad_um"})
    np.testing.assert_array_equal(f.positions, [[1, 3, 5], [2, 4, 6]])
    assert f.step == 7
    with pytest.raises(InvalidInputError, match=r"no columns \['nope'\].*Columns found"):
        gelnet.io.read_frame(df, columns={"x": "nope", "y": "cy", "z": "cz"})
    with pytest.raises(InvalidInputError, match="unknown fields"):
        gelnet.io.read_frame(df, columns={"colour": "cx"})


def test_missing_columns_named():
    df = pd.DataFrame({"x": [1.0], "y": [2.0], "intensity": [3.0]})
    with pytest.raises(InvalidInputError, match=r"position columns \['z'\]\. Columns found: \['x', 'y', 'intensity'\]"):
        gelnet.io.read_frame(df, radius=1.0)
    df = pd.DataFrame({"x": [1.0], "y": [2.0], "z": [3.0], "size": [2.0]})
    with pytest.raises(InvalidInputError, match="no radius column.*radius of gyration"):
        gelnet.io.read_frame(df)


def test_nan_coordinates_rejected():
    df = pd.DataFrame({"x": [1.0, np.nan, 3.0], "y": [0.0, 0.0, np.inf], "z": [0.0, 0.0, 0.0]})
    with pytest.raises(InvalidInputError, match=r"2 rows with NaN.*first rows: \[1, 2\]"):
        gelnet.io.read_frame(df, radius=1.0)


def test_empty_table_and_duplicate_ids():
    with pytest.raises(EmptyNetworkError, match="no rows"):
        gelnet.io.read_frame(pd.DataFrame({"x": [], "y": [], "z": []}), radius=1.0)
    df = pd.DataFrame({"x": [0.0, 1.0], "y": [0.0, 0.0], "z": [0.0, 0.0], "particle": [4, 4]})
    with pytest.raises(InvalidInputError, match="repeats ids within frame 0"):
        gelnet.io.read_frame(df, radius=1.0)


def test_as_frame_dataframe():
    df = pd.DataFrame({"x": [0.0, 1.0], "y": [0.0, 0.0], "z": [0.0, 0.0], "radius": [0.5, 0.5], "frame": [0, 1]})
    with pytest.raises(InvalidInputError, match="holds 2"):
        gelnet.io.as_frame(df)
    f = gelnet.io.as_frame(df[df.frame == 1])
    np.testing.assert_array_equal(f.positions, [[1.0, 0, 0]])


def test_trackmate_untracked_spots_explained(tmp_path):
    df = pd.DataFrame({"ID": [10, 11], "TRACK_ID": [0, np.nan], "POSITION_X": [1.0, 2.0], "POSITION_Y": [0.0, 0.0],
                       "POSITION_Z": [0.0, 0.0], "FRAME": [0, 0], "RADIUS": [0.5, 0.5]})
    with pytest.raises(InvalidInputError, match="TRACK_ID.*missing"):
        gelnet.io.read_frame(df)
    f = gelnet.io.read_frame(df, columns={"id": "ID"})
    np.testing.assert_array_equal(f.ids, [10, 11])


def test_missing_pyarrow_names_package(monkeypatch, tmp_path):
    path = tmp_path / "t.parquet"
    pd.DataFrame({"x": [1.0], "y": [1.0], "z": [1.0]}).to_parquet(path)
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(MissingDependencyError, match="pip install pyarrow"):
        gelnet.io.read_frame(path, radius=1.0)


def test_frames_matched_by_row_order_are_warned_about():
    """Without an id column the particles of two frames are paired by row order: said once, when a second frame is read
    (a shuffled but identical configuration would otherwise show broken bonds)."""
    from gelnet.errors import GelnetWarning

    x = np.arange(6) * 2.0
    perm = [3, 2, 5, 4, 0, 1]
    df = pd.concat([pd.DataFrame({"x": x, "y": 0.0, "z": 0.0, "radius": 1.0, "frame": 0}),
                    pd.DataFrame({"x": x[perm], "y": 0.0, "z": 0.0, "radius": 1.0, "frame": 1})])
    with warnings.catch_warnings():
        warnings.simplefilter("error", GelnetWarning)
        last = gelnet.io.read_frame(df)  # one frame: nothing to match
    np.testing.assert_array_equal(last.positions[:, 0], x[perm])
    traj = gelnet.io.open(df)
    traj[0]
    with pytest.warns(GelnetWarning, match=r"2 frames and no particle id column.*columns=\{'id'"):
        traj[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error", GelnetWarning)
        traj[1], traj[0]  # said once
        tracked = gelnet.io.open(df.assign(particle=np.r_[np.arange(6), np.array(perm)]))
        a, b = tracked[0], tracked[1]
    np.testing.assert_array_equal(a.positions, b.positions)  # the id column pairs them right
