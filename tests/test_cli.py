"""The gelnet command line: version, subcommands, exit codes and one-line errors."""

import json
import subprocess
import sys

import gsd.hoomd
import numpy as np
import pandas as pd
import pytest

import gelnet
from gelnet.cli import main
from gelnet.topology import contact_network


def _write_gsd(path, frame):
    snap = gsd.hoomd.Frame()
    snap.particles.N = frame.n_particles
    snap.particles.position = frame.positions.astype(np.float32)
    snap.particles.diameter = (2 * frame.radii).astype(np.float32)
    snap.particles.types = list(frame.types)
    snap.particles.typeid = frame.typeid.astype(np.uint32)
    snap.configuration.box = frame.box.to_hoomd()
    with gsd.hoomd.open(path, "w") as fh:
        fh.append(snap)


@pytest.fixture
def gel_file(tmp_path, rng):
    box = gelnet.Box(12, 12, 12, xy=0.3)
    # a chain of touching spheres along x plus a few random ones
    pos = np.array([[-5.0 + 1.01 * k, 0.0, 0.0] for k in range(10)])
    frame = gelnet.Frame(2 * pos, 1.0, gelnet.Box(24, 24, 24, xy=0.3))
    path = tmp_path / "gel.gsd"
    _write_gsd(path, frame)
    return path, frame


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert gelnet.__version__ in capsys.readouterr().out


def test_python_dash_m():
    out = subprocess.run([sys.executable, "-m", "gelnet", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"gelnet {gelnet.__version__}"


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_info(gel_file, capsys):
    path, frame = gel_file
    assert main(["info", str(path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 1 and info["particles"] == 10
    np.testing.assert_allclose(info["box_first"], frame.box.to_hoomd(), rtol=1e-6)


def test_contacts_writes_bonds_equal_to_api(gel_file, tmp_path):
    path, frame = gel_file
    out = tmp_path / "bonds.csv"
    assert main(["contacts", str(path), "--delta", "0.05", "--out", str(out), "--quiet"]) == 0
    df = pd.read_csv(out)
    net = contact_network(gelnet.io.read_frame(path), delta=0.05)
    assert len(df) == net.n_bonds == 9  # the chain, wrapped positions in float32 included
    np.testing.assert_array_equal(df["i"], net.i)
    np.testing.assert_array_equal(df["j"], net.j)


def test_analyze_writes_table_and_summary(gel_file, tmp_path):
    path, _ = gel_file
    out = tmp_path / "analysis"
    assert main(["analyze", str(path), "--out", str(out), "--classes", "tetrahedra,ebc", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bonds"] == 9 and summary["particles"] == 10
    assert summary["mean_coordination"] == pytest.approx(1.8)
    assert summary["largest_component_fraction"] == 1.0
    table = pd.read_csv(out / "bonds.csv")
    assert len(table) == 9
    assert not table["in_tetrahedron"].any()  # a chain has no 4-cliques
    assert summary["classes"] == ["tetrahedra", "ebc"]


def test_analyze_passes_cluster_seeds_and_jobs(gel_file, tmp_path, monkeypatch):
    import gelnet.analysis

    seen = {}
    real = gelnet.analysis.analyze

    def spy(*a, **k):
        seen.update(k)
        return real(*a, **dict(k, classes=("tetrahedra",)))

    monkeypatch.setattr(gelnet.analysis, "analyze", spy)
    path, _ = gel_file
    args = ["analyze", str(path), "--out", str(tmp_path / "a"), "--quiet", "--cluster-seeds", "3", "--jobs", "2"]
    assert main(args) == 0
    assert seen["cluster_options"] == {"n_seeds": 3, "n_jobs": 2} and seen["n_jobs"] == 2
    assert main(args[:-2] + ["--cluster-seeds", "1", "--jobs", "2"]) == 0  # one seed: nothing to spread
    assert seen["cluster_options"] == {"n_seeds": 1}


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["info", "does-not-exist.gsd"], "does-not-exist.gsd"),
        (["contacts", "{bad}", "--delta", "-1"], "delta"),
        (["contacts", "{gsd}", "--frame", "7"], "frame"),
        (["analyze", "{gsd}", "--out", "{tmp}", "--classes", "rigid"], "rigid"),
    ],
)
def test_bad_input_exits_one_with_one_line(argv, needle, gel_file, tmp_path, capsys):
    path, _ = gel_file
    bad = tmp_path / "notes.txt"
    bad.write_text("not a trajectory\n")
    argv = [a.replace("{bad}", str(path)).replace("{gsd}", str(path)).replace("{tmp}", str(tmp_path / "o")) for a in argv]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_unknown_format_exit_code(tmp_path, capsys):
    bad = tmp_path / "notes.weird"
    bad.write_text("hello\n")
    assert main(["info", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "UnknownFormatError" in err


def test_radius_per_type_on_the_command_line(tmp_path, capsys):
    import json

    import pandas as pd

    from gelnet.cli import main

    path = tmp_path / "typed.csv"
    pd.DataFrame({"x": [0.0, 3.0, 6.0], "y": 0.0, "z": 0.0, "type": ["S", "L", "S"]}).to_csv(path, index=False)
    assert main(["info", str(path), "--radius", "S=1,L=1.5"]) == 0
    assert json.loads(capsys.readouterr().out)["radii"] == [1.0, 1.5]
    with pytest.raises(SystemExit):
        main(["info", str(path), "--radius", "S1"])
    assert "neither a number nor a list of type=radius pairs" in capsys.readouterr().err
