"""Make gelnet/data/demo_gel.gsd: the last frame of ``gelnet simulate --scene demo``.

    python tools/make_demo_gel.py                 # simulate the demo scene (~2.5 min on 2 cores), keep its last frame
    python tools/make_demo_gel.py --from RUN_DIR  # take the last frame of a finished demo run

The frame is copied chunk for chunk (float32 positions and velocities, images, types, diameters, masses, the log
quantities of that frame), and ``demo_gel.json`` beside it records where it came from (run id, scene, engine,
gelnet version and git commit, wall time). ``gelnet.datasets.demo_gel()`` reads it; a test checks that the
shipped run id is the current demo scene's, so changing the demo scene without re-making the data fails CI.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

import gsd.hoomd

import gelnet
import gelnet.sim as gs
from gelnet._atomic import write_text

DATA = Path(gelnet.__file__).resolve().parent / "data"


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                             cwd=Path(__file__).resolve().parents[1])
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", type=Path, help="a finished demo run directory")
    ap.add_argument("--out", type=Path, default=DATA, help="target folder (default gelnet/data)")
    args = ap.parse_args(argv)
    scene = gs.load_scene("demo")
    with tempfile.TemporaryDirectory() as tmp:
        if args.source is None:
            result = gs.run(scene, out=Path(tmp) / "run", progress=True)
            run_dir, wall = result.directory, result.wall_time
        else:
            run_dir = args.source
            wall = json.loads((run_dir / "run.json").read_text()).get("wall_time_s")
        run = json.loads((run_dir / "run.json").read_text())
        if run.get("status") != "complete":
            raise SystemExit(f"{run_dir} holds an unfinished run (status {run.get('status')!r}); finish it first.")
        ran = gs.Scene.from_toml(run_dir / "scene.toml")
        if ran.run_id != scene.run_id:
            raise SystemExit(f"{run_dir} ran scene {ran.run_id}, not the current demo scene {scene.run_id}.")
        with gsd.hoomd.open(str(run_dir / scene.output.gsd), "r") as traj:
            last = traj[-1]
        args.out.mkdir(parents=True, exist_ok=True)
        tmp_gsd = args.out / "demo_gel.gsd.tmp"
        with gsd.hoomd.open(str(tmp_gsd), "w") as dst:
            dst.append(last)
        tmp_gsd.replace(args.out / "demo_gel.gsd")
    info = {
        "what": "last frame of `gelnet simulate --scene demo`",
        "run_id": scene.run_id,
        "scene": scene.to_dict(),
        "step": int(last.configuration.step),
        "particles": int(last.particles.N),
        "engine": "embedded",
        "gelnet_version": gelnet.__version__,
        "git_commit": _git_commit() if args.source is None else None,  # unknown for --from
        "simulation_wall_time_s": wall,
        "made": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "made_by": "tools/make_demo_gel.py",
    }
    write_text(args.out / "demo_gel.json", json.dumps(info, indent=1) + "\n")
    print(f"wrote {args.out / 'demo_gel.gsd'} ({last.particles.N} particles, step {last.configuration.step})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
