"""Reader registry: decorator, entry points, detection order, unknown formats, lazy Trajectory views."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys

import numpy as np
import pytest

import gelnet
import gelnet.io
from gelnet.errors import FrameIndexError, InvalidInputError, UnknownFormatError
from gelnet.io import _registry


class CountingReader:
    """A fake reader that records which frames were read."""

    def __init__(self, source, *, n=10, **options):
        self.n, self.reads, self.closed, self.options = n, [], False, options

    def __len__(self):
        return self.n

    def read_frame(self, index):
        self.reads.append(index)
        return gelnet.Frame(np.full((1, 3), float(index)), 1.0, gelnet.Box.cube(10), step=index)

    def close(self):
        self.closed = True


@pytest.fixture
def isolated_registry(monkeypatch):
    """Register test readers without leaking them into other tests."""
    monkeypatch.setattr(_registry, "_READERS", dict(_registry._READERS))
    monkeypatch.setattr(_registry, "_ALIASES", dict(_registry._ALIASES))
    return _registry


def test_known_formats_lists_builtins():
    assert {"gsd", "mdanalysis", "mdtraj", "table"} <= set(gelnet.io.known_formats())


def test_unknown_format_lists_known(tmp_path):
    path = tmp_path / "a.gsd"
    path.write_bytes(b"")
    with pytest.raises(UnknownFormatError, match=r"'weird'.*Known formats: .*gsd.*table"):
        gelnet.io.open(path, format="weird")
    odd = tmp_path / "data.unknownext"
    odd.write_text("hello\n")
    with pytest.raises(UnknownFormatError, match="Cannot tell the format.*Known formats"):
        gelnet.io.open(odd)
    with pytest.raises(ValueError):  # also a ValueError for code that does not know gelnet
        gelnet.io.open(odd)
    with pytest.raises(FileNotFoundError):
        gelnet.io.open(tmp_path / "missing.gsd")


def test_register_sniff_extension_override(isolated_registry, tmp_path):
    @gelnet.io.register_reader("counting", extensions=("cnt",), sniff=lambda head: head.startswith(b"COUNT"))
    def open_counting(source, **options):
        return CountingReader(source, **options)

    by_ext = tmp_path / "a.cnt"
    by_ext.write_text("anything")
    by_magic = tmp_path / "b.csv"  # content wins over the extension
    by_magic.write_text("COUNT 5")
    assert gelnet.io.open(by_ext).format == "counting"
    assert gelnet.io.open(by_magic).format == "counting"
    other = tmp_path / "c.cnt"
    other.write_text("x,y,z\n0,0,0\n")
    assert gelnet.io.open(other, format="table", radius=1.0).format == "table"  # format= overrides
    traj = gelnet.io.open(by_ext, n=4, flag=True)
    assert len(traj) == 4 and traj._reader.options == {"flag": True}


def test_register_validation():
    with pytest.raises(InvalidInputError, match="non-empty str"):
        gelnet.io.register_reader("")
    with pytest.raises(InvalidInputError, match="callable"):
        gelnet.io.register_reader("x")(42)


def test_entry_points_loaded_lazily(isolated_registry, monkeypatch):
    calls = []

    def fake_entry_points(*, group):
        calls.append(group)
        ep = importlib.metadata.EntryPoint(name="plugin", value="test_io_registry:CountingReader", group=group)
        return [ep]

    monkeypatch.setattr(importlib.metadata, "entry_points", fake_entry_points)
    monkeypatch.setattr(_registry, "_entry_points_loaded", False)
    monkeypatch.setattr(importlib.metadata.EntryPoint, "load", lambda self: CountingReader)
    assert calls == []  # nothing until first use
    assert "plugin" in gelnet.io.known_formats()
    assert calls == ["gelnet.readers"]
    gelnet.io.known_formats()
    assert calls == ["gelnet.readers"]  # loaded once
    assert _registry.get_reader("plugin").opener is CountingReader


def test_import_is_cheap():
    code = ("import sys, gelnet.io; mods = ['MDAnalysis', 'mdtraj', 'pyarrow']; "
            "print(sum(m in sys.modules for m in mods))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"


def test_trajectory_views_are_lazy():
    reader = CountingReader(None, n=10)
    traj = gelnet.io.Trajectory(reader, format="counting")
    view = traj[2:9:3]
    assert reader.reads == [] and len(view) == 3
    np.testing.assert_array_equal(view.indices, [2, 5, 8])
    assert view[-1].step == 8 and reader.reads == [8]
    sub = view[[0, -1]]
    np.testing.assert_array_equal(sub.indices, [2, 8])
    masked = traj[np.arange(10) % 2 == 0]
    np.testing.assert_array_equal(masked.indices, [0, 2, 4, 6, 8])
    assert [f.step for f in view[::-1]] == [8, 5, 2]
    assert traj[-10].step == 0
    with pytest.raises(FrameIndexError, match="out of range.*10 frames"):
        traj[10]
    with pytest.raises(FrameIndexError):
        traj[[0, 11]]
    with pytest.raises(InvalidInputError, match="boolean frame mask"):
        traj[np.ones(3, bool)]
    with pytest.raises(InvalidInputError, match="indices must be"):
        traj["a"]
    with traj:
        pass
    assert reader.closed
    with pytest.raises(InvalidInputError, match="closed"):
        traj[0]
    log = gelnet.io.Trajectory(CountingReader(None, n=3)).read_log()
    np.testing.assert_array_equal(log["step"], [0, 1, 2])


def test_read_frame_default_is_last(rng, tmp_path, make_frame):
    frames = [make_frame(rng, step=s) for s in (10, 20, 30)]
    gelnet.io.write_gsd(tmp_path / "t.gsd", frames)
    assert gelnet.io.read_frame(tmp_path / "t.gsd").step == 30
    assert gelnet.io.read_frame(tmp_path / "t.gsd", 0).step == 10
    with pytest.raises(FrameIndexError, match="out of range"):
        gelnet.io.read_frame(tmp_path / "t.gsd", 3)
