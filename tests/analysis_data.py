"""Small gels for the analysis, report and notebook tests (shared helpers; not a test module).

``small_gel(n, seed)``: a gel-like frame from benchmarks/gelgen.py (sticky tetrahedral
aggregation; strands of tetrahedra, junctions, a heavy EBC tail).
``gelnet.datasets.demo_gel()``: the README demo's simulated gel (1990 bimodal colloids), the gel the
end-to-end tests run on (``analyzed_dir(..., source="demo")``).
``sheared_trajectory(path, frame, seed)``: that frame under a growing affine xy shear with
non-affine noise, bonds that open progressively, and a logged stress with an overshoot,
written with gelnet.io.write_gsd (HOOMD schema, strain and stress in the log).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import gelnet

_BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
if str(_BENCH) not in sys.path:
    sys.path.insert(0, str(_BENCH))

# fast clustering settings for tests (the paper preset costs minutes)
FAST_CLUSTERS = {"preset": "fast", "k_max": 6, "umap_epochs": 50}


def small_gel(n: int = 300, seed: int = 0) -> gelnet.Frame:
    from gelgen import gel_frame

    return gel_frame(n, seed=int(seed))


def sheared_trajectory(path, frame: gelnet.Frame, seed: int = 0, n_frames: int = 12, max_strain: float = 0.44):
    rng = np.random.default_rng(seed)
    gammas = np.linspace(0.0, max_strain, n_frames)
    frames, logs = [], []
    pos0 = frame.positions
    L = frame.box.Lx
    for k, g in enumerate(gammas):
        box = gelnet.Box(L, L, L, xy=g)
        disp = np.zeros_like(pos0)
        disp[:, 0] = g * pos0[:, 1]
        disp += rng.normal(scale=0.02 * g, size=pos0.shape)  # non-affine part grows with strain
        frames.append(frame.replace(positions=pos0 + disp, box=box, step=1000 * k, strain=float(g)))
        stress = float(g * np.exp(-((g / 0.2) ** 2)))  # overshoot at 0.2 / sqrt(2)
        logs.append({"gelnet/shear_stress": stress})
    gelnet.io.write_gsd(path, frames, log=logs)
    return gammas


def _test_seed() -> int:
    import os

    return int(os.environ.get("GELNET_TEST_SEED", np.random.SeedSequence().entropy % 2**31)) % 1000


# one seed per test session (this module is imported once), so that the analysis test
# modules share cache entries through a session-wide cache directory
SESSION_SEED = _test_seed()


def cache_dir(tmp_path_factory):
    """A cache directory shared by every test of the session (its clusters step is the slow one)."""
    d = tmp_path_factory.getbasetemp() / "gelnet-cache"
    d.mkdir(exist_ok=True)
    return d


def analyzed_dir(tmp_path_factory, name: str, *, n: int = 300, seed: int | None = None, large_fraction=None,
                 source: str = "gelgen"):
    """Write a sheared trajectory of a small gel and run ``gelnet analyze`` on it (all classes, yielding).

    ``source="gelgen"``: a synthetic ``n``-particle gel from benchmarks/gelgen.py; ``source="demo"``: the
    simulated demo gel shipped as ``gelnet.datasets.demo_gel()`` (``n`` and ``large_fraction`` ignored).

    Returns (trajectory path, output dir, the gel frame). Reuses the directory when called twice.
    """
    import json

    from gelnet.cli import main

    seed = SESSION_SEED if seed is None else seed
    base = tmp_path_factory.getbasetemp() / f"analysis-{name}-{source}-{seed}"
    traj, out = base / "sheared.gsd", base / "out"
    if not (out / "summary.json").exists():
        base.mkdir(parents=True, exist_ok=True)
        if source == "demo":
            frame = gelnet.datasets.demo_gel()
        else:
            from gelgen import gel_frame

            kw = {} if large_fraction is None else {"large_fraction": large_fraction}
            frame = gel_frame(n, seed=seed, **kw)
        sheared_trajectory(traj, frame, seed=seed)
        rc = main(["analyze", str(traj), "--out", str(out), "--reference", "0", "--seed", str(seed),
                   "--cluster-options", json.dumps(FAST_CLUSTERS), "--cache", str(cache_dir(tmp_path_factory)),
                   "--quiet"])
        assert rc == 0
    return traj, out, gelnet.io.read_frame(traj, index=0)
