"""Golden run: record gelnet's outputs before a restructure, compare after (issue #17).

    python benchmarks/golden.py record DIR      # writes DIR/analyze, DIR/api.npz, DIR/sim-<engine>/...
    python benchmarks/golden.py compare DIR NEW # records NEW the same way, then compares it to DIR

What it runs (every path the restructure touches):

* ``gelnet analyze`` of the shipped demo gel with every class, the mechanics and a synthetic sheared
  trajectory (the demo gel under affine simple shear plus a seeded non-affine displacement, 6 frames to
  γ = 0.5) as ``--reference 0``, so the yielding stage runs too;
* the public multi-frame functions (``bond_breaks``, ``bond_survival``, ``bond_orientation``, ``bond_strain``,
  ``d2min_series``) and ``mechanics.minimize`` / ``shear_modulus`` on the same data, arrays saved to api.npz;
* ``gelnet simulate`` of a ~100-colloid scene (gelation, quench and a short shear) on every engine that runs here
  (embedded always; LAMMPS and HOOMD when importable).

``compare`` reports, per file and array, "identical" or the largest relative difference; it exits 1 when anything
differs by more than ``--rtol`` (default 0: bit-identical). Wall times are not compared (they are in the manifest).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SHEAR_STRAINS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)


def _sheared_trajectory(path: Path) -> None:
    import gelnet
    from gelnet.io import write_gsd

    frame = gelnet.datasets.demo_gel()
    rng = np.random.default_rng(20261217)
    noise = np.zeros_like(frame.positions)
    out = []
    b = frame.box
    for gamma in SHEAR_STRAINS:
        pos = frame.positions.copy()
        pos[:, 0] += gamma * pos[:, 1]
        if gamma > 0:
            noise += rng.normal(scale=0.02, size=noise.shape)
        newbox = gelnet.Box(b.Lx, b.Ly, b.Lz, xy=gamma, periodic=b.periodic)
        out.append(frame.replace(positions=newbox.wrap(pos + noise), box=newbox, strain=gamma))
    write_gsd(path, out)


def _run(cmd, log):
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    log.append({"cmd": cmd, "rc": proc.returncode, "seconds": round(time.perf_counter() - t0, 1)})
    if proc.returncode:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(f"golden: {' '.join(map(str, cmd))} failed")
    return proc


def _api(traj: Path, out: Path) -> None:
    import gelnet
    from gelnet import mechanics, yielding

    arrays = {}
    b = yielding.bond_breaks(str(traj), reference=0)
    for name in ("break_frame", "break_strain", "broken", "state_broken", "n_reformations", "strain"):
        arrays[f"breaks/{name}"] = np.asarray(getattr(b, name))
    for name, f in (("survival", yielding.bond_survival), ("orientation", yielding.bond_orientation),
                    ("bond_strain", yielding.bond_strain)):
        res = f(str(traj), reference=0)
        for col in res.columns:
            arrays[f"{name}/{col}"] = res[col].to_numpy()
    s = yielding.d2min_series(str(traj), cutoff=4.5, reference=0, keep_values=True)
    arrays["d2min/values"] = s.values
    for col in s.table.columns:
        arrays[f"d2min/table/{col}"] = s.table[col].to_numpy()
    demo = gelnet.datasets.demo_gel()
    pot = mechanics.Morse()
    res = mechanics.minimize(demo, potential=pot)
    arrays["minimize/positions"] = res.frame.positions
    arrays["minimize/steps"] = np.array([res.n_steps, res.n_newton])
    mod = mechanics.shear_modulus(res.frame, potential=pot)
    for name in ("G_A", "G_NA", "G", "sigma_yy", "G_A_full", "G_full"):
        arrays[f"modulus/{name}"] = np.asarray(getattr(mod, name), dtype=float)
    for col in mod.per_bond.columns:
        arrays[f"modulus/per_bond/{col}"] = mod.per_bond[col].to_numpy()
    np.savez(out, **arrays)


def _engines():
    """The registered engines that can run here (``Engine.available``)."""
    from gelnet.sim.engines import ENGINES, get_engine

    return [e for e in ENGINES if get_engine(e).available()[0]]


def _tiny_scene(path: Path, shear: bool = True) -> None:
    """The ~100-colloid scene; HOOMD refuses an implicit-solvent shear (its drag is against a solvent at rest)."""
    text = """name = "golden"
[system]
L = 16.0
phi = 0.2
large_fraction = 0.5
[protocol]
seed = 3
equilibrate = 0.2
gelate = 1.0
[protocol.quench]
time = 0.2
[protocol.shear]
strain = 0.05
rate = 0.5
kappa = 10.0
[output]
frame_period = 200
log_period = 50
checkpoint_period = 5000
"""
    if not shear:
        text = text.replace("[protocol.shear]\nstrain = 0.05\nrate = 0.5\nkappa = 10.0\n", "")
    path.write_text(text)


def record(root: Path, skip_sim: bool = False) -> None:
    if root.exists():
        raise SystemExit(f"golden: {root} exists; choose a new directory")
    root.mkdir(parents=True)
    log: list = []
    traj = root / "sheared.gsd"
    _sheared_trajectory(traj)
    py = sys.executable
    _run([py, "-m", "gelnet", "analyze", str(traj), "--out", str(root / "analyze"), "--seed", "0", "--reference", "0",
          "--quiet", "--no-cache", "--frame", "0"], log)
    t0 = time.perf_counter()
    _api(traj, root / "api.npz")
    log.append({"cmd": "api", "seconds": round(time.perf_counter() - t0, 1)})
    if not skip_sim:
        for engine in _engines():
            scene = root / f"golden-{engine}.toml"
            _tiny_scene(scene, shear=engine != "hoomd")
            _run([py, "-m", "gelnet", "simulate", "--scene", str(scene), "--engine", engine, "--quiet",
                  "--out", str(root / f"sim-{engine}")], log)
    (root / "golden.json").write_text(json.dumps(log, indent=1))


_SKIP_SUFFIX = {".html", ".png", ".log", ".toml"}
_SKIP_NAMES = {"golden.json", "run.json", "manifest.json", "timings.csv"}


def _load(path: Path):
    """File → {array name: array} for comparison (None: compare bytes)."""
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=True) as z:  # our own api.npz (object columns from tables)
            return {k: z[k] for k in z.files}
    if path.suffix == ".gsd":
        import gsd.hoomd
        out = {}
        with gsd.hoomd.open(path, "r") as traj:
            for i, fr in enumerate(traj):
                for attr in ("position", "velocity", "image", "typeid", "diameter"):
                    v = getattr(fr.particles, attr)
                    if v is not None:
                        out[f"{i}/{attr}"] = np.asarray(v)
                out[f"{i}/box"] = np.asarray(fr.configuration.box)
                for k, v in fr.log.items():
                    out[f"{i}/log/{k}"] = np.asarray(v)
        return out
    if path.suffix in (".parquet", ".csv"):
        import pandas as pd
        df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
        return {c: df[c].to_numpy() for c in df.columns}
    if path.suffix == ".json":
        def drop(obj):
            if isinstance(obj, dict):
                return {k: drop(v) for k, v in obj.items()
                        if not any(s in k for s in ("time", "timing", "seconds", "elapsed", "wall", "created", "host", "version", "source", "path"))}
            if isinstance(obj, list):
                return [drop(v) for v in obj]
            return obj
        return {"json": json.dumps(drop(json.loads(path.read_text())), sort_keys=True)}
    return {"bytes": path.read_bytes()}


def _diff(a, b) -> float | str:
    if isinstance(a, (bytes, str)) or isinstance(b, (bytes, str)):
        return 0.0 if a == b else "differs"
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == object or b.dtype == object:
        return 0.0 if a.shape == b.shape and all(x == y or (x != x and y != y) for x, y in zip(a.ravel(), b.ravel())) \
            else "differs"
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return f"shape/dtype {a.shape}{a.dtype} vs {b.shape}{b.dtype}"
    if a.dtype.kind not in "fc":
        return 0.0 if np.array_equal(a, b) else "differs"
    if np.array_equal(a, b, equal_nan=True):
        return 0.0
    scale = np.nanmax(np.abs(a)) if np.isfinite(a).any() else 1.0
    return float(np.nanmax(np.abs(a - b)) / (scale or 1.0))


def compare(old: Path, new: Path, rtol: float) -> int:
    bad = 0
    for f in sorted(p for p in old.rglob("*") if p.is_file()):
        rel = f.relative_to(old)
        if f.suffix in _SKIP_SUFFIX or f.name in _SKIP_NAMES or "checkpoint" in f.name:
            continue
        g = new / rel
        if not g.exists():
            print(f"{rel}: missing in {new}")
            bad += 1
            continue
        a, b = _load(f), _load(g)
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                print(f"{rel}:{key}: only in {'old' if key in a else 'new'}")
                bad += 1
                continue
            d = _diff(a[key], b[key])
            if d == 0.0:
                continue
            ok = isinstance(d, float) and d <= rtol
            print(f"{rel}:{key}: {'within rtol' if ok else 'DIFFERS'} ({d})")
            bad += not ok
    print("golden: identical" if not bad else f"golden: {bad} differences")
    return 1 if bad else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("dir", type=Path)
    r.add_argument("--skip-sim", action="store_true")
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--rtol", type=float, default=0.0)
    c.add_argument("--skip-sim", action="store_true")
    c.add_argument("--no-record", action="store_true", help="NEW is already recorded")
    args = p.parse_args(argv)
    if args.cmd == "record":
        record(args.dir, args.skip_sim)
        return 0
    if not args.no_record:
        record(args.new, args.skip_sim)
    return compare(args.old, args.new, args.rtol)


if __name__ == "__main__":
    raise SystemExit(main())
