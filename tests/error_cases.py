"""The bad inputs of docs/errors.md: each case builds its input, runs gelnet on it and says what must come out.

``tests/test_error_table.py`` runs every case (the error type, or warning, and a one-line message that names
the fix) and checks that docs/errors.md is the table rendered from them; ``GELNET_WRITE_DOCS=1`` rewrites the
page. Add a case here, not a row there.

A case's ``run(tmp)`` gets an empty directory and returns a zero-argument callable. For ``kind="error"`` the
callable must raise ``expected``; ``"warning"``: it must warn ``expected``; ``"cli"``: it returns the
``gelnet`` command line (a list) that must exit with ``code`` and print one line naming ``expected``.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import gsd.hoomd
import numpy as np
import pandas as pd

import gelnet
import gelnet.io
from gelnet import errors as E


@dataclass(frozen=True)
class Case:
    category: str
    bad_input: str
    run: Callable
    expected: type
    kind: str = "error"  # "error" | "warning" | "cli"
    code: int = 1


# ------------------------------------------------------------------ helpers
def small_frame(n=3, box=12.0):
    pos = np.array([[1.0 + 2.02 * k, 0.0, 0.0] for k in range(n)])
    return gelnet.Frame(pos, 1.0, gelnet.Box.cube(box))


def write_plain_gsd(path, frames, *, diameter_frames=None, typeid_frames=None):
    """A GSD file through gsd.hoomd; ``diameter_frames``: frame indices that store diameters (default all)."""
    with gsd.hoomd.open(str(path), "w") as t:
        for k, f in enumerate(frames):
            g = gsd.hoomd.Frame()
            g.configuration.box = f.box.to_hoomd()
            g.configuration.step = k
            g.particles.N = f.n_particles
            g.particles.types = list(f.types)
            g.particles.position = f.positions.astype(np.float32)
            if diameter_frames is None or k in diameter_frames:
                g.particles.diameter = (2 * f.radii).astype(np.float32)
            if typeid_frames is None or k in typeid_frames:
                g.particles.typeid = f.typeid.astype(np.uint32)
            t.append(g)
    return path


def table_df(n=4):
    return pd.DataFrame({"x": np.arange(n, dtype=float) * 2.5, "y": np.zeros(n), "z": np.zeros(n),
                         "radius": np.ones(n), "frame": np.zeros(n, dtype=int), "particle": np.arange(n)})


def _read(path, **kw):
    return lambda: gelnet.io.read_frame(path, **kw)


# ------------------------------------------------------------------ cases: tables
def _empty_csv(tmp):
    p = tmp / "empty.csv"
    p.write_bytes(b"")
    return _read(p)


def _comments_only_csv(tmp):
    p = tmp / "comments.csv"
    p.write_text("# exported by a microscope\n# no data\n")
    return _read(p)


def _truncated_parquet(tmp):
    p = tmp / "spots.parquet"
    table_df().to_parquet(p)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return _read(p)


def _ragged_csv(tmp):
    p = tmp / "ragged.csv"
    p.write_text("x,y,z,radius\n1,2,3,0.5\n1,2,3,0.5,7,8\n")
    return _read(p)


def _datetime_column(tmp):
    df = table_df()
    df["x"] = pd.to_datetime(["2024-01-01"] * len(df))
    p = tmp / "dates.parquet"
    df.to_parquet(p)
    return _read(p)


def _bool_radius(tmp):
    df = table_df()
    df["radius"] = [True, True, False, True]
    p = tmp / "bools.parquet"
    df.to_parquet(p)
    return _read(p)


def _fractional_frame(tmp):
    df = table_df()
    df["frame"] = [0.0, 0.5, 1.0, 1.0]
    p = tmp / "frames.csv"
    df.to_csv(p, index=False)
    return _read(p)


def _absurd_scale(tmp):
    p = tmp / "spots.csv"
    table_df().to_csv(p, index=False)
    return _read(p, scale=1e300)


def _overflowing_scale(tmp):
    df = table_df()
    df.loc[0, "x"] = 1e300
    p = tmp / "huge.csv"
    df.to_csv(p, index=False)
    return _read(p, scale=1e10)


def _no_position_columns(tmp):
    p = tmp / "cols.csv"
    table_df().rename(columns={"z": "depth"}).to_csv(p, index=False)
    return _read(p)


# ------------------------------------------------------------------ cases: GSD
def _gsd_varying_n(tmp):
    f0 = small_frame(3)
    f1 = small_frame(4)
    return _read(write_plain_gsd(tmp / "grow.gsd", [f0, f1], diameter_frames={0}), index=1)


def _gsd_far_outside(tmp):
    f = small_frame(3, box=42.0)
    p = write_plain_gsd(tmp / "garbled.gsd", [f])
    with gsd.hoomd.open(str(p), "r+") as t:
        g = t[0]
    g.particles.position = np.array(g.particles.position)
    g.particles.position[1] = [1e34, 0, 0]
    with gsd.hoomd.open(str(p), "w") as t:
        t.append(g)
    return _read(p)


def _gsd_truncated(tmp):
    p = write_plain_gsd(tmp / "cut.gsd", [small_frame(3)])
    p.write_bytes(p.read_bytes()[:300])
    return _read(p)


def _unresolvable_coordinates(tmp):
    f = small_frame(3)
    shifted = f.replace(positions=f.positions + 1e17, box=gelnet.Box(12, 12, 12, periodic=(False,) * 3))
    from gelnet.topology import contact_network

    return lambda: contact_network(shifted)


# ------------------------------------------------------------------ cases: paths
def _directory_input(tmp):
    d = tmp / "run.gsd"
    d.mkdir()
    return _read(d)


def _missing_input(tmp):
    return _read(tmp / "nope.gsd")


# ------------------------------------------------------------------ cases: mechanics
def _deep_overlap_modulus(tmp):
    from gelnet.mechanics import Morse, shear_modulus

    f = gelnet.Frame([[0.0, 0, 0], [1.0, 0, 0]], 1.0, gelnet.Box.cube(10))
    return lambda: shear_modulus(f, potential=Morse(kappa=1000.0), network=_dimer_network(f))


def _deep_overlap_minimize(tmp):
    from gelnet.mechanics import Morse, minimize

    f = gelnet.Frame([[0.0, 0, 0], [1.0, 0, 0]], 1.0, gelnet.Box.cube(10))
    return lambda: minimize(f, potential=Morse(kappa=1000.0))


def _dimer_network(f):
    from gelnet.topology import ContactNetwork

    return ContactNetwork.from_edges([0], [1], frame=f)


def _far_from_balance(tmp):
    from gelnet.datasets import demo_gel
    from gelnet.mechanics import Morse, shear_modulus

    f = demo_gel()
    noisy = f.replace(positions=f.positions + 0.02 * np.random.default_rng(0).standard_normal(f.positions.shape))
    return lambda: shear_modulus(noisy, potential=Morse())


# ------------------------------------------------------------------ cases: cache
def _damaged_cache_entry(tmp):
    from gelnet._cache import Cache

    c = Cache(tmp / "cache")
    key = c.key("demo", input="x")
    c.put(key, {"x": np.arange(4)})
    f = c._file(key)
    f.write_bytes(f.read_bytes()[:40])
    return lambda: c.get(key)


def _unwritable_cache(tmp):
    from gelnet._cache import Cache

    (tmp / "file").write_text("not a directory")
    c = Cache(tmp / "file" / "cache")
    return lambda: c.put(c.key("demo", input="x"), {"x": np.arange(4)})


def _manifest_mismatch(tmp):
    from gelnet._atomic import atomic_directory
    from gelnet.report import load_run

    out = tmp / "analysis"
    with atomic_directory(out) as d:
        (d / "summary.json").write_text(json.dumps({"particles": 1}))
        (d / "bonds.csv").write_text("i,j\n0,1\n")
    (out / "bonds.csv").write_text("i,j\n0,2\n")  # a later, partial write of another run
    return lambda: load_run(out)


# ------------------------------------------------------------------ cases: CLI destinations
def _cli_contacts_xlsx(tmp):
    p = write_plain_gsd(tmp / "gel.gsd", [small_frame(3)])
    return ["contacts", str(p), "--out", str(tmp / "bonds.xlsx")]


def _cli_contacts_out_dir(tmp):
    p = write_plain_gsd(tmp / "gel.gsd", [small_frame(3)])
    (tmp / "out").mkdir()
    return ["contacts", str(p), "--out", str(tmp / "out")]


def _cli_analyze_out_file(tmp):
    p = write_plain_gsd(tmp / "gel.gsd", [small_frame(3)])
    (tmp / "results").write_text("an earlier file")
    return ["analyze", str(p), "--out", str(tmp / "results")]


def _cli_analyze_foreign_dir(tmp):
    p = write_plain_gsd(tmp / "gel.gsd", [small_frame(3)])
    (tmp / "results").mkdir()
    (tmp / "results" / "notes.txt").write_text("mine")
    return ["analyze", str(p), "--out", str(tmp / "results")]


def _cli_report_out_file(tmp):
    (tmp / "report").write_text("an earlier file")
    (tmp / "analysis").mkdir()
    return ["report", str(tmp / "analysis"), "--out", str(tmp / "report")]


def _cli_report_user_pictures(tmp):
    (tmp / "mydata").mkdir()
    (tmp / "mydata" / "photo.png").write_bytes(b"\x89PNG user's own")
    (tmp / "mydata" / "precious.csv").write_text("a,b\n1,2\n")
    (tmp / "analysis").mkdir()
    return ["report", str(tmp / "analysis"), "--out", str(tmp / "mydata")]


def _cli_demo_out_file(tmp):
    (tmp / "demo").write_text("an earlier file")
    return ["demo", "--out", str(tmp / "demo"), "--quiet"]


def _cli_directory_input(tmp):
    (tmp / "run").mkdir()
    return ["info", str(tmp / "run")]


def _start_of_another_system(tmp):
    import gelnet.sim as gs
    from gelnet.sim.protocol import initial_state

    path = gelnet.io.write_gsd(tmp / "other.gsd", [small_frame()]) or tmp / "other.gsd"
    sc = gs.load_scene("demo").replace(**{"protocol.start": str(path)})
    return lambda: initial_state(sc)


def _fcc_open(cells=3):
    a = 2.0 * np.sqrt(2.0)
    c = np.stack(np.meshgrid(*[np.arange(cells)] * 3, indexing="ij"), -1).reshape(-1, 1, 3)
    pos = ((c + np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])) * a).reshape(-1, 3)
    return pos


def _confocal_modulus(one_layer):
    """A case: shear_modulus of an FCC cluster read as confocal data (an open box), or of its bottom layer only."""
    def run(tmp):
        pos = _fcc_open()
        if one_layer:
            pos = pos[pos[:, 2] == 0]
        frame = gelnet.io.read_frame(pd.DataFrame(pos, columns=list("xyz")).assign(radius=1.0))
        return lambda: gelnet.mechanics.shear_modulus(frame, potential=gelnet.mechanics.HarmonicSpring(cutoff=0.1))
    return run


def _two_frames_no_ids(tmp):
    df = pd.DataFrame({"x": [0.0, 3.0, 3.0, 0.0], "y": 0.0, "z": 0.0, "radius": 1.0, "frame": [0, 0, 1, 1]})
    traj = gelnet.io.open(df)
    traj[0]
    return lambda: traj[1]


def _fractional_typeid(tmp):
    return lambda: gelnet.Frame([[0, 0, 0], [3, 0, 0]], 1.0, gelnet.Box.cube(10), typeid=np.array([0, 0.9]),
                                types=("S", "L"))


def _periodic_string(tmp):
    return lambda: gelnet.Box(10, 10, 10, periodic="off")


def _coincident_minimize(tmp):
    f = gelnet.Frame([[0, 0, 0], [0, 0, 0], [5, 5, 5]], 1.0, gelnet.Box.cube(10))
    return lambda: gelnet.mechanics.minimize(f, potential=gelnet.mechanics.Morse())


def _cli_unknown_cluster_option(tmp):
    gelnet.io.write_gsd(tmp / "gel.gsd", [small_frame()])
    return ["analyze", str(tmp / "gel.gsd"), "--out", str(tmp / "out"), "--quiet", "--cluster-options",
            '{"nonsense": 1}']


def _scene_not_utf8(tmp):
    import gelnet.sim as gs

    (tmp / "scene.toml").write_bytes(b"\xff\xfe name = 1")
    return lambda: gs.Scene.from_toml(tmp / "scene.toml")


def _duplicate_types(tmp):
    return lambda: gelnet.Frame([[0, 0, 0], [3, 0, 0]], 1.0, gelnet.Box.cube(10), typeid=[0, 1], types=("A", "A"))


def _select_out_of_range(tmp):
    return lambda: small_frame().select(np.array([10]))


def _neighbors_out_of_range(tmp):
    net = gelnet.topology.ContactNetwork.from_edges([0], [1])
    return lambda: net.neighbors(5)


def _box_word(tmp):
    df = pd.DataFrame({"x": [0.0], "y": [0.0], "z": [0.0], "radius": [1.0]})
    return lambda: gelnet.io.read_frame(df, box="cube")


def _agreement_lengths(tmp):
    return lambda: gelnet.topology.partition_agreement([0, 0, 1], [0, 1])


def _percolation_no_frame(tmp):
    net = gelnet.topology.ContactNetwork.from_edges([0], [1])
    return lambda: gelnet.topology.percolation_dimension(net)


def _summary_not_object(tmp):
    from gelnet.analysis.study import Analysis

    out = tmp / "an"
    out.mkdir()
    (out / "summary.json").write_text("[]")
    return lambda: Analysis.read(out)


def _cli_simulate_out_file(tmp):
    (tmp / "run").write_text("an earlier file")
    return ["simulate", "--scene", "demo", "--out", str(tmp / "run"), "--quiet"]


def _slice_step_zero(tmp):
    gelnet.io.write_gsd(tmp / "t.gsd", [small_frame(), small_frame()])
    traj = gelnet.io.open(tmp / "t.gsd")
    return lambda: traj[::0]


def _negative_padding(tmp):
    return lambda: gelnet.Box.bounding(np.zeros((2, 3)), padding=-10)


def _negative_seed(tmp):
    return lambda: gelnet.analyze(small_frame(), seed=-3)


def _dataframe_typo_option(tmp):
    df = pd.DataFrame({"x": [0.0], "y": [0.0], "z": [0.0], "radius": [1.0]})
    return lambda: gelnet.io.read_frame(df, radiuss=2.0)


def _gsd_unknown_option(tmp):
    gelnet.io.write_gsd(tmp / "t.gsd", [small_frame()])
    return lambda: gelnet.io.read_frame(tmp / "t.gsd", radiuss=2.0)


def _demo_scene_change(**changes):
    """A case: the demo scene with ``changes`` (dotted keys), built lazily."""
    def run(tmp):
        import gelnet.sim as gs

        return lambda: gs.load_scene("demo").replace(**changes)
    return run


CASES = [
    Case("tables", "0-byte CSV", _empty_csv, E.EmptyNetworkError),
    Case("tables", "CSV holding only `#` comment lines", _comments_only_csv, E.EmptyNetworkError),
    Case("tables", "truncated parquet file", _truncated_parquet, E.CorruptFileError),
    Case("tables", "CSV with ragged rows", _ragged_csv, E.CorruptFileError),
    Case("tables", "datetime64 coordinate column", _datetime_column, E.InvalidInputError),
    Case("tables", "bool radius column", _bool_radius, E.InvalidInputError),
    Case("tables", "frame column with non-integer values", _fractional_frame, E.InvalidInputError),
    Case("tables", "`scale=1e300`", _absurd_scale, E.InvalidInputError),
    Case("tables", "positions that overflow when scaled", _overflowing_scale, E.InvalidInputError),
    Case("tables", "no z column", _no_position_columns, E.InvalidInputError),
    Case("GSD", "particle count changes, diameters only in frame 0", _gsd_varying_n, E.InvalidInputError),
    Case("GSD", "position 1e34 in a box of 42 (garbled file)", _gsd_far_outside, E.CorruptFileError),
    Case("GSD", "file truncated after 300 bytes", _gsd_truncated, E.CorruptFileError),
    Case("frames", "gel shifted by 1e17 (float64 cannot resolve delta)", _unresolvable_coordinates,
         E.InvalidInputError),
    Case("paths", "a directory as input", _directory_input, E.NotAFileError),
    Case("paths", "a missing input file", _missing_input, E.MissingFileError),
    Case("mechanics", "`shear_modulus`, pair overlapping by h = -1 at kappa = 1000", _deep_overlap_modulus,
         E.InvalidInputError),
    Case("mechanics", "`minimize`, pair overlapping by h = -1 at kappa = 1000", _deep_overlap_minimize,
         E.InvalidInputError),
    Case("mechanics", "`shear_modulus` of the demo gel with 2 % noise", _far_from_balance, E.ForceBalanceWarning,
         kind="warning"),
    Case("cache", "truncated cache entry (recomputed, overwritten)", _damaged_cache_entry, E.CacheWarning,
         kind="warning"),
    Case("cache", "cache directory that cannot be created (runs uncached)", _unwritable_cache, E.CacheWarning,
         kind="warning"),
    Case("outputs", "`gelnet report` of a directory that differs from its manifest", _manifest_mismatch,
         E.CorruptFileError),
    Case("CLI", "`gelnet contacts --out bonds.xlsx`", _cli_contacts_xlsx, E.OutputError, kind="cli"),
    Case("CLI", "`gelnet contacts --out DIR` (an existing directory)", _cli_contacts_out_dir, E.OutputError,
         kind="cli"),
    Case("CLI", "`gelnet analyze --out FILE` (an existing file)", _cli_analyze_out_file, E.OutputError, kind="cli"),
    Case("CLI", "`gelnet analyze --out DIR` holding other files", _cli_analyze_foreign_dir, E.OutputError,
         kind="cli"),
    Case("CLI", "`gelnet report --out FILE` (an existing file)", _cli_report_out_file, E.OutputError, kind="cli"),
    Case("CLI", "`gelnet demo --out FILE` (an existing file)", _cli_demo_out_file, E.OutputError, kind="cli"),
    Case("CLI", "`gelnet report --out DIR` holding the user's own .png and .csv (no manifest; they were deleted)",
         _cli_report_user_pictures, E.OutputError, kind="cli"),
    Case("CLI", "`gelnet info DIR`", _cli_directory_input, E.NotAFileError, kind="cli"),
    Case("simulation", "`protocol.start` naming a trajectory of another system", _start_of_another_system,
         E.InvalidInputError),
    Case("tables", "a second frame read from a table with no id column", _two_frames_no_ids, E.GelnetWarning,
         kind="warning"),
    Case("frames", "`typeid` 0.9 (not an integer)", _fractional_typeid, E.InvalidInputError),
    Case("frames", "`Box(periodic=\"off\")`", _periodic_string, E.InvalidInputError),
    Case("mechanics", "`shear_modulus` of confocal data (open box: per the centres' bounding region)",
         _confocal_modulus(one_layer=False), E.GelnetWarning, kind="warning"),
    Case("mechanics", "`shear_modulus` of one confocal layer (open box thinner than a particle)",
         _confocal_modulus(one_layer=True), E.InvalidInputError),
    Case("mechanics", "`minimize`, two particles at the same position", _coincident_minimize, E.InvalidInputError),
    Case("CLI", "`gelnet analyze --cluster-options '{\"nonsense\": 1}'`", _cli_unknown_cluster_option,
         E.InvalidInputError, kind="cli"),
    Case("frames", "type names repeated (`types=(\"A\", \"A\")`)", _duplicate_types, E.InvalidInputError),
    Case("simulation", "scene `name = \"../../elsewhere\"` (would leave runs/)",
         _demo_scene_change(name="../../elsewhere"), E.InvalidInputError),
    Case("simulation", "scene file that is not UTF-8", _scene_not_utf8, E.InvalidInputError),
    Case("frames", "`Frame.select([10])` on 3 particles", _select_out_of_range, E.InvalidInputError),
    Case("frames", "`read_frame(..., box=\"cube\")`", _box_word, E.InvalidInputError),
    Case("networks", "`ContactNetwork.neighbors(5)` of a 2-particle network", _neighbors_out_of_range,
         E.InvalidInputError),
    Case("networks", "`percolation_dimension` of a network without a frame", _percolation_no_frame,
         E.InvalidInputError),
    Case("clusters", "`partition_agreement` of partitions of different lengths", _agreement_lengths,
         E.InvalidInputError),
    Case("outputs", "analysis directory whose summary.json is a JSON list", _summary_not_object, E.CorruptFileError),
    Case("CLI", "`gelnet simulate --out FILE` (an existing file)", _cli_simulate_out_file, E.OutputError, kind="cli"),
    Case("frames", "`traj[::0]`", _slice_step_zero, E.InvalidInputError),
    Case("frames", "`Box.bounding(..., padding=-10)`", _negative_padding, E.InvalidInputError),
    Case("analysis", "`analyze(..., seed=-3)` (checked before any work)", _negative_seed, E.InvalidInputError),
    Case("tables", "`read_frame(DataFrame, radiuss=2.0)` (a typo: was silently ignored)", _dataframe_typo_option,
         E.InvalidInputError),
    Case("GSD", "`read_frame(\"t.gsd\", radiuss=2.0)`", _gsd_unknown_option, E.InvalidInputError),
    Case("simulation", "`output.gsd = \"log.gsd\"` (the log's file)",
         _demo_scene_change(**{"output.gsd": "log.gsd"}), E.InvalidInputError),
    Case("simulation", "`output.gsd = \"restart.gsd\"` (HOOMD's restart file)",
         _demo_scene_change(**{"output.gsd": "restart.gsd"}), E.InvalidInputError),
]


# ------------------------------------------------------------------ running and rendering
def run_case(case: Case, tmp: Path) -> str:
    """Run one case; returns its one-line message (with ``tmp`` replaced by ``…``). Raises AssertionError on a
    wrong outcome."""
    import warnings

    target = case.run(tmp)
    if case.kind == "cli":
        from contextlib import redirect_stderr, redirect_stdout

        from gelnet.cli import main

        err, out = io.StringIO(), io.StringIO()
        with redirect_stderr(err), redirect_stdout(out), warnings.catch_warnings():
            warnings.simplefilter("ignore", E.GelnetWarning)
            rc = main(target)
        lines = err.getvalue().strip().splitlines()
        assert rc == case.code, (case.bad_input, rc, err.getvalue())
        assert len(lines) == 1, (case.bad_input, lines)
        assert case.expected.__name__ in lines[0], (case.bad_input, lines[0])
        message = lines[0]
    elif case.kind == "warning":
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            target()
        mine = [w for w in caught if isinstance(w.message, case.expected)]
        assert mine, (case.bad_input, [str(w.message) for w in caught])
        message = str(mine[0].message)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", E.GelnetWarning)  # e.g. the OverlapWarning before the error
            try:
                target()
            except E.GelnetError as exc:
                assert isinstance(exc, case.expected), (case.bad_input, type(exc), exc)
                message = str(exc)
            else:
                raise AssertionError(f"{case.bad_input}: no error raised")
    assert "\n" not in message.strip(), (case.bad_input, message)
    return message.replace(str(tmp), "…")


def render(rows) -> str:
    """docs/errors.md from (case, message) rows."""
    out = [
        "# Errors: bad input → error type → message",
        "",
        "Every bad input gelnet knows about ends in a typed error (a subclass of `gelnet.errors.GelnetError`, which",
        "also inherits the builtin you would catch: `ValueError`, `OSError`, ...) or a warning, with a one-line",
        "message that says what was wrong and what to do. The command line prints that line and exits 1 (130 on",
        "Ctrl-C), never a traceback. Destinations (`--out`) are checked before any work; output directories are",
        "all-or-nothing; damaged cache entries are recomputed.",
        "",
        "**This page is generated from the test suite** (`tests/error_cases.py`, checked by",
        "`tests/test_error_table.py`; regenerate with `GELNET_WRITE_DOCS=1 python -m pytest tests/test_error_table.py`),",
        "so it cannot drift from what gelnet does. Paths of the test's temporary directory read `…`.",
        "",
        "| area | bad input | outcome | message |",
        "|---|---|---|---|",
    ]
    for case, message in rows:
        what = {"error": f"`{case.expected.__name__}`", "warning": f"warning `{case.expected.__name__}`",
                "cli": f"exit {case.code}, `{case.expected.__name__}`"}[case.kind]
        out.append(f"| {case.category} | {case.bad_input} | {what} | {message.replace('|', chr(92) + '|')} |")
    out += [
        "",
        "Also: Ctrl-C during `gelnet analyze`, `report` or `contacts` exits 130 with one line and leaves the earlier",
        "output untouched (or none); during `gelnet simulate` it exits 130 with one line and the last checkpoint",
        "stays valid, so `--resume` continues the run (tests/test_hardening.py interrupts every writer at random",
        "points).",
        "",
    ]
    return "\n".join(out)
