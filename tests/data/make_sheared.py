"""Make tests/data/demo_sheared.gsd: the shipped demo gel sheared with the reduced scenes' protocol (issue 14).

The demo gel's last frame (gelnet/data/demo_gel.gsd, t = 302) is continued on the embedded engine with the demo scene
plus ``protocol.shear = {strain = 3, mason = 0.6, kappa = 10, relax = 10}``: 10 time units at kappa a = 10 without flow,
then Lees-Edwards shear at Mn_SS = 0.6 to gamma = 3 (docs/sim.md, "Shearing a gel"). Eight frames are kept (the end of
the relax stage, then gamma ~ 0.1, 0.2, 0.3, 0.5, 1, 2, 3), with positions, images, types and diameters only, so the
file stays small. About 2 min on 2 cores.

    python tests/data/make_sheared.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import gsd.hoomd
import numpy as np

import gelnet
import gelnet.sim as gs
from gelnet.sim.engines.embedded import EmbeddedRun
from gelnet.sim.rundir import open_gsd

HERE = Path(__file__).resolve().parent
KEEP = (0.0, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0)


def shear_demo_gel(out: Path) -> Path:
    """Run the shear stage from the demo gel's last frame into ``out``; returns the trajectory path."""
    sc = gs.load_scene("demo").replace(**{
        "protocol.shear": {"strain": 3.0, "mason": 0.6, "kappa": 10.0, "relax": 10.0},
        "output.shear_frame_period": 40, "output.shear_log_period": 40})
    r = EmbeddedRun(sc, out, progress=True)
    f = gsd.hoomd.open(gelnet.datasets.demo_gel(as_path=True))[0]
    r.pos = np.array(f.particles.position, dtype=np.float64)
    r.vel = np.array(f.particles.velocity, dtype=np.float64)
    r.force = np.zeros_like(r.pos)
    r.image = np.zeros((r.n, 3), np.int64)
    r.disp = np.zeros((r.n, 3))
    names = [s.name for s in r.stages]
    gi = names.index("gelate")
    g = r.stages[gi]
    # the demo run's equilibrate + gelate ended at step 302,000: continue its step count
    r.stages[gi] = gs.Stage("gelate", int(f.configuration.step) - r.stages[0].n_steps, g.kT, g.D0, g.kappa, g.rate)
    r.step = int(f.configuration.step)
    r.stage_index = gi + 1
    r.gsd = open_gsd(out / sc.output.gsd, "w")
    r.log = open_gsd(out / sc.output.log, "w")
    sc.write(out / "scene.toml")
    r.enter_stage()
    r.loop(entered=True)
    r.log.close()
    r.gsd.close()
    return out / sc.output.gsd


def thin(src: Path, dst: Path) -> None:
    with gsd.hoomd.open(src) as t:
        frames = list(t)
    rate = np.array([fr.log["gelnet/shear_rate"][0] for fr in frames])
    strain = np.array([fr.log["gelnet/strain"][0] for fr in frames])
    first = int(np.flatnonzero(rate > 0)[0]) - 1  # the last frame of the relax stage
    picks = sorted({first} | {first + int(np.argmin(np.abs(strain[first:] - g))) for g in KEEP[1:]})
    with gsd.hoomd.open(dst, "w") as out:
        for k in picks:
            fr = frames[k]
            g = gsd.hoomd.Frame()
            g.configuration.step = fr.configuration.step
            g.configuration.box = fr.configuration.box
            g.particles.N = fr.particles.N
            g.particles.types = fr.particles.types
            g.particles.typeid = fr.particles.typeid
            g.particles.diameter = fr.particles.diameter
            g.particles.position = fr.particles.position
            g.particles.image = fr.particles.image
            g.log = {k2: v for k2, v in fr.log.items() if k2.startswith("gelnet/")}
            out.append(g)


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        thin(shear_demo_gel(Path(tmp)), HERE / "demo_sheared.gsd")
    print("wrote", HERE / "demo_sheared.gsd", file=sys.stderr)
