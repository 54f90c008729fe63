"""Atomic writes leave files with the permissions a plain open() gives (not mkstemp's 0600)."""

import os
import stat

import pandas as pd
import pytest

from gelnet._atomic import write_table, write_text


def test_atomic_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.json", "{}")
        write_table(pd.DataFrame({"x": [1, 2]}), tmp_path / "b.csv")
        with open(tmp_path / "c.txt", "w") as fh:     # the reference: a plain open()
            fh.write("x")
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
    assert modes["a.json"] == modes["b.csv"] == modes["c.txt"] == 0o644
    assert not list(tmp_path.glob(".*.tmp"))


def test_user_files_with_owned_suffixes_are_never_replaced(tmp_path):
    """A directory is an earlier output only with its manifest, and only files that manifest lists are replaced."""
    from gelnet._atomic import MANIFEST, atomic_directory, check_output_dir
    from gelnet.errors import OutputError

    mine = tmp_path / "mydata"
    mine.mkdir()
    (mine / "photo.png").write_bytes(b"user")
    with pytest.raises(OutputError, match=r"photo.png\) \(it has no manifest.json"):
        check_output_dir(mine, owned_suffixes=(".png", ".csv"))
    out = tmp_path / "report"
    with atomic_directory(out) as d:
        (d / "fig1.png").write_bytes(b"gelnet")
    assert check_output_dir(out, owned_suffixes=(".png",)) == out  # an earlier output: replaced as a whole
    (out / "notes.png").write_bytes(b"added by the user")  # not in the manifest
    with pytest.raises(OutputError, match="notes.png"):
        check_output_dir(out, owned_suffixes=(".png",))
    assert (out / MANIFEST).is_file() and (mine / "photo.png").read_bytes() == b"user"
