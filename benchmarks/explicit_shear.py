"""The shipped demo gel sheared in explicit CM-DPD solvent at the paper's Mason number (issue 14, measured).

The demo gel (``gelnet.datasets.demo_gel()``: 1,990 colloids aged in implicit solvent, t = 302) is solvated with
rho = 3 DPD beads (``gelnet.sim.protocol.place_solvent``: 177,817 at L = 42), relaxed ``--relax`` time units at
kappa a = 10 (a bath on the beads alone for the first ``--bath`` of them removes the insertion heat), then sheared
with DPD (and lubrication) alone to ``--strain`` at ``--mason`` (Lees-Edwards, or the authors' ``--deformer
boxshear``): the paper's protocol for the yielding figures, on the embedded engine. The trajectory (colloids and
beads) goes to ``--out``; ``gelnet analyze OUT/trajectory.gsd --reference K`` (K: the last frame before the shear)
gives the findings' yielding rows.

    python benchmarks/explicit_shear.py --out /tmp/explicit-shear        # ~10-20 min on 2 cores

Measured numbers: docs/sim.md ("The demo gel sheared in explicit solvent").
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gsd.hoomd
import numpy as np

import gelnet
import gelnet.sim as gs
from gelnet.sim.engines.embedded import EmbeddedRun
from gelnet.sim.protocol import place_solvent
from gelnet.sim.rundir import open_gsd


def explicit_scene(*, strain, mason, relax, deformer, lubrication):
    return gs.load_scene("demo").replace(**{
        "fidelity": "explicit", "system.solvent": True, "interactions.dpd": True,
        "interactions.lubrication": lubrication,
        "protocol.shear": {"strain": strain, "mason": mason, "kappa": 10.0, "relax": relax, "deformer": deformer},
        "output.shear_frame_period": 40, "output.shear_log_period": 8,
        "output.frame_period": 500, "output.log_period": 50, "output.checkpoint_period": 10**9})


def run(out: Path, *, strain=3.0, mason=5.9, relax=2.0, bath=1.0, deformer="lees-edwards", lubrication=True,
        seed=7) -> Path:
    sc = explicit_scene(strain=strain, mason=mason, relax=relax, deformer=deformer, lubrication=lubrication)
    out.mkdir(parents=True, exist_ok=True)
    r = EmbeddedRun(sc, out, progress=True)
    f = gsd.hoomd.open(gelnet.datasets.demo_gel(as_path=True))[0]
    nc = r.sysd["n_colloids"]
    if int(f.particles.N) != nc:
        raise SystemExit(f"the demo gel has {f.particles.N} colloids, the scene {nc}")
    rng = np.random.default_rng(seed)
    pos = np.empty((r.n, 3))
    pos[:nc] = f.particles.position
    pos[nc:] = place_solvent(pos[:nc], r.sysd["radii"][:nc], r.n - nc, sc.system.L, rng)
    m = r.sysd["mass"]
    vel = rng.standard_normal((r.n, 3)) * np.sqrt(sc.interactions.kT / m)[:, None]
    vel[:nc] = f.particles.velocity
    vel[nc:] -= (m[nc:, None] * vel[nc:]).sum(axis=0) / m[nc:].sum()
    r.pos, r.vel = pos, vel
    r.force = np.zeros_like(pos)
    r.image = np.zeros((r.n, 3), np.int64)
    r.disp = np.zeros((r.n, 3))
    names = [s.name for s in r.stages]
    gi = names.index("gelate")
    g = r.stages[gi]
    # the demo run's equilibrate + gelate ended at step 302,000: continue its step count
    r.stages[gi] = gs.Stage("gelate", int(f.configuration.step) - r.stages[0].n_steps, g.kT, g.D0, g.kappa, g.rate)
    r.step = int(f.configuration.step)
    r.stage_index = gi + 1
    print("particles", r.n, "colloids", nc, "stages", [(s.name, s.n_steps) for s in r.stages[gi + 1:]], flush=True)
    r.gsd = open_gsd(out / sc.output.gsd, "w")
    r.log = open_gsd(out / sc.output.log, "w")
    sc.write(out / "scene.toml")
    nbath = int(round(bath / sc.protocol.dt))
    start = r.step
    enter, advance = r.enter_stage, r.advance

    def enter_stage():
        enter()
        if r.stages[r.stage_index].name == "relax":
            z = np.zeros(r.n)
            z[nc:] = 10.0 * m[nc:]  # a bath on the beads only, for the first `bath` time units
            r.zeta = z

    def advance_(n):  # the loop advances to the next output (every 50 steps here): the bath ends on one
        advance(n)
        if r.stages[r.stage_index].name == "relax" and r.step - start >= nbath and r.zeta.any():
            r.zeta = np.zeros(r.n)

    r.enter_stage, r.advance = enter_stage, advance_
    t0 = time.perf_counter()
    r.enter_stage()
    r.write_frame()
    r.write_log()
    r.loop(entered=True)
    r.log.close()
    r.gsd.close()
    print(f"wall {time.perf_counter() - t0:.0f} s", flush=True)
    return out / sc.output.gsd


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--strain", type=float, default=3.0)
    ap.add_argument("--mason", type=float, default=5.9)
    ap.add_argument("--relax", type=float, default=2.0)
    ap.add_argument("--bath", type=float, default=1.0)
    ap.add_argument("--deformer", default="lees-edwards", choices=gs.scene.DEFORMERS)
    ap.add_argument("--no-lubrication", action="store_true")
    a = ap.parse_args(argv)
    run(a.out, strain=a.strain, mason=a.mason, relax=a.relax, bath=a.bath, deformer=a.deformer,
        lubrication=not a.no_lubrication)


if __name__ == "__main__":
    main()
