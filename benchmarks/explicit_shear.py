"""A gel aged in implicit solvent, solvated and sheared in explicit CM-DPD solvent at the paper's Mason number (issue 14).

The paper's yielding protocol on gelnet's engines, through ``protocol.start`` (docs/sim.md, "Starting from a
trajectory"): the colloids of an aged implicit gel are taken as they are, rho = 3 DPD beads are placed around them,
``--relax`` time units at kappa a = 10 without flow (the DPD thermostat removes the insertion heat), then shear to
``--strain`` at ``--mason`` (Lees-Edwards, or the authors' ``--deformer boxshear``) with DPD and lubrication.

``--gel demo``: the shipped demo gel (1,990 colloids, L = 42: ~180,000 particles; ~30 min on 2 cores).
``--gel small``: the L = 20 gel of the engines' sheared-gel test (215 colloids, t = 200, made on the embedded engine
with ``--seed``), so that ``--engine embedded`` and ``--engine hoomd`` shear the same gel (~2 and ~5 min).
``--gel PATH``: any gelnet run's trajectory (its scene.toml beside it), frame ``--frame`` (default: the last one
before a shear), e.g. an aged reduced gel of ``gelnet reproduce``.

    python benchmarks/explicit_shear.py --gel small --engine hoomd --seed 1 --out /tmp/xs
    python benchmarks/explicit_shear.py --gel demo --out /tmp/xs-demo

Prints the fraction of the shear's starting bonds (h <= 0.05) broken (h > 3/kappa) at strains 0.5, 1, 3, the same at 3
in sixths of the box along y, the stress over strain windows and the colloids' and beads' temperatures, and writes
them to OUT/summary.json. ``gelnet analyze OUT/shear/trajectory.gsd --reference K`` (K: the last frame before the
shear) gives the findings' yielding rows. Measured numbers: docs/sim.md ("Explicit solvent").
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gsd.hoomd
import numpy as np

import gelnet
import gelnet.sim as gs
from gelnet.topology import contact_network

WINDOWS = ((0.0, 0.1), (0.1, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 3.0))


def small_gel(seed: int, out: Path) -> tuple[gs.Scene, Path]:
    sc = gs.Scene.from_dict({"name": "xs-gel", "system": {"L": 20.0},
                             "protocol": {"seed": seed, "equilibrate": 0.2, "gelate": 200.0},
                             "output": {"frame_period": 100000, "log_period": 100000, "checkpoint_period": 10**7}})
    return sc, gs.run(sc, engine="embedded", out=out / "gel", resume=True).trajectory


def shear_scene(base: gs.Scene, start: Path, *, strain, mason, relax, deformer, lubrication) -> gs.Scene:
    return base.replace(**{
        "name": base.name + "-explicit-shear", "fidelity": "explicit", "system.solvent": True,
        "interactions.dpd": True, "interactions.lubrication": lubrication,
        "protocol.start": str(start), "protocol.equilibrate": 0.0, "protocol.gelate": 0.0,
        "protocol.shear": {"strain": strain, "mason": mason, "kappa": 10.0, "relax": relax, "deformer": deformer},
        "output.frame_period": 500, "output.log_period": 50, "output.checkpoint_period": 1000,
        "output.shear_frame_period": 40, "output.shear_log_period": 8})


def measure(traj: Path, log: Path) -> dict:
    with gsd.hoomd.open(str(traj)) as f:
        strain = np.array([float(x.log["gelnet/strain"][0]) for x in f])
    tr = gelnet.io.open(traj)
    q = int(np.flatnonzero(strain <= 1e-9)[-1])
    f0 = tr[q]
    net = contact_network(f0, delta=0.05)
    L = f0.box.Ly
    mid = f0.positions[net.i, 1] + 0.5 * f0.box.minimum_image(f0.positions[net.j] - f0.positions[net.i])[:, 1]
    sixth = np.clip((((mid + L / 2) % L) / L * 6).astype(int), 0, 5)
    out = {"quiescent_frame": q, "bonds": int(net.n_bonds)}
    for target in (0.5, 1.0, 3.0):
        fr = tr[int(np.argmin(np.abs(strain - target)))]
        d = fr.box.minimum_image(fr.positions[net.j] - fr.positions[net.i])
        broken = np.linalg.norm(d, axis=1) - fr.radii[net.i] - fr.radii[net.j] > 0.3
        out[f"broken_{target:g}"] = float(broken.mean())
    out["broken_3_by_sixth"] = [float(broken[sixth == s].mean()) for s in range(6)]
    with gsd.hoomd.open(str(log)) as f:
        rows = [(float(x.log["gelnet/strain"][0]), float(x.log["gelnet/shear_stress"][0]),
                 float(x.log["md/compute/ThermodynamicQuantities/kinetic_temperature"][0]), int(x.log["gelnet/stage"][0]))
                for x in f]
    g, sxy, T, stage = map(np.array, zip(*rows))
    shear = stage == stage.max()

    def window_means(x):  # windows beyond the run's strain are NaN
        sel = [shear & (g > lo) & (g <= hi + 1e-9) for lo, hi in WINDOWS]
        return {f"{lo:g}-{hi:g}": float(x[m].mean()) if m.any() else float("nan") for (lo, hi), m in zip(WINDOWS, sel)}

    out["stress"] = window_means(sxy)
    out["temperature"] = window_means(T)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gel", default="small", help="demo, small, or a gelnet run's trajectory")
    ap.add_argument("--frame", type=int, default=None, help="with --gel PATH: the frame to start from")
    ap.add_argument("--engine", default="embedded", choices=("embedded", "hoomd"))
    ap.add_argument("--seed", type=int, default=1, help="the small gel's simulation seed")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--strain", type=float, default=3.0)
    ap.add_argument("--mason", type=float, default=5.9)
    ap.add_argument("--relax", type=float, default=2.0)
    ap.add_argument("--deformer", default="lees-edwards", choices=gs.scene.DEFORMERS)
    ap.add_argument("--no-lubrication", action="store_true")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    frame = -1
    if a.gel == "demo":
        base, start = gs.load_scene("demo"), Path(gelnet.datasets.demo_gel(as_path=True))
    elif a.gel == "small":
        base, start = small_gel(a.seed, a.out)
    else:
        start = Path(a.gel)
        base = gs.load_scene(start.parent / "scene.toml").replace(**{"protocol.shear": None, "protocol.quench": None})
        if a.frame is not None:
            frame = a.frame
        else:  # the last frame before any shear
            with gsd.hoomd.open(str(start)) as f:
                strain = [float(x.log["gelnet/strain"][0]) if "gelnet/strain" in x.log else 0.0 for x in f]
            frame = int(np.flatnonzero(np.asarray(strain) <= 1e-9)[-1])
    sc = shear_scene(base, start, strain=a.strain, mason=a.mason, relax=a.relax, deformer=a.deformer,
                     lubrication=not a.no_lubrication).replace(**{"protocol.start_frame": frame})
    t0 = time.perf_counter()
    res = gs.run(sc, engine=a.engine, out=a.out / f"shear-{a.engine}", resume=True, progress=True)
    wall = time.perf_counter() - t0
    out = {"gel": a.gel, "engine": a.engine, "seed": a.seed, "deformer": a.deformer, "mason": a.mason,
           "particles": res.n_particles, "wall_s": wall, **measure(res.trajectory, res.log)}
    (a.out / f"summary-{a.engine}.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
