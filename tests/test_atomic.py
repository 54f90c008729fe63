"""Atomic writes leave files with the permissions a plain open() gives (not mkstemp's 0600)."""

import os
import stat

import pandas as pd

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
