"""Quench a simulated 16k-particle gel (free bonds) and compute G_A and G_NA: issue 5's targets on a real gel.

The gel is the README demo scene scaled up: the same bimodal composition, phi = 0.2, implicit solvent,
D0 = 12 kT, kappa a_S = 60, gelled for t = 300, in a box of side ``--L`` (84 gives ~16.5k colloids). It is
simulated with the embedded engine into ``--run`` (kept: a second call reuses it through ``resume``), then
``gelnet.mechanics.minimize`` quenches its last frame with bonds free to change (FIRE + Newton to max force
1e-8, with the eigenvalue report), and ``shear_modulus`` computes G_A, G_NA on the quenched contact network.

Usage::

    python benchmarks/bench_quench.py [--L 84] [--run runs/bench-gel16k] [--threads 1]
    python benchmarks/bench_quench.py --levels 1e-3 1e-4 1e-5 1e-6 1e-7 1e-8 [--budget 1800]

Prints a markdown table (stage, wall s, CPU s) with the load average before and after. With
``--levels`` the quench is the fidelity sweep instead: ``minimize`` to each max-force level in turn
(each call starts from the previous one's frame, FIRE velocities reset; at most ``--max-steps`` FIRE
steps per level, ``check=False``), and after each level the cumulative time, the energy, the inertia
count and G_A, G_NA on the quenched contact network; errors relative to the tightest level reached.
The sweep stops when the cumulative quench time passes ``--budget`` seconds.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--L", type=float, default=84.0)
    ap.add_argument("--run", default="runs/bench-gel16k")
    ap.add_argument("--threads", type=int, default=1, help="numba threads of the FIRE force loop")
    ap.add_argument("--levels", type=float, nargs="+", help="fidelity sweep over these max-force levels")
    ap.add_argument("--max-steps", type=int, default=400_000, help="FIRE steps per level (--levels)")
    ap.add_argument("--budget", type=float, default=1800.0, help="stop the sweep after this many seconds")
    args = ap.parse_args(argv)

    import gelnet
    import gelnet.sim as gs
    from gelnet.mechanics import Morse, minimize, shear_modulus
    from gelnet.topology import contact_network

    load0 = os.getloadavg()[0]
    scene = gs.load_scene("demo").replace(**{"name": "bench-gel16k", "system.L": args.L})
    rows = []
    run_dir = Path(args.run)
    t0, c0 = time.perf_counter(), time.process_time()
    if (run_dir / "run.json").exists():
        res = gs.run(scene, out=run_dir, resume=True)
    else:
        res = gs.run(scene, out=run_dir, progress=True)
    rows.append(("simulate (t = 300, or reuse)", time.perf_counter() - t0, time.process_time() - c0))
    frame = gelnet.io.read_frame(res.trajectory)
    n = frame.n_particles
    s = gs.gel_summary(frame)
    print(f"gel: {n} colloids, L = {args.L:g}, mean coordination {s.mean_coordination:.2f}, "
          f"percolation dimension {s.percolation_dimension}", file=sys.stderr)
    if args.levels:
        return _sweep(frame, args, load0)
    t0, c0 = time.perf_counter(), time.process_time()
    q = minimize(frame, potential=Morse(), threads=args.threads)
    rows.append((f"quench (free bonds): {q.n_steps} FIRE + {q.n_newton} Newton steps, max|F| {q.max_force:.2g}, "
                 f"{q.n_negative} negative eigenvalues", time.perf_counter() - t0, time.process_time() - c0))
    t0, c0 = time.perf_counter(), time.process_time()
    net = contact_network(q.frame, delta=0.05)
    m = shear_modulus(q.frame, potential=Morse(), network=net)
    rows.append((f"G_A + G_NA ({net.n_bonds} bonds): G_A = {m.G_A:.4g}, G_NA = {m.G_NA:.4g}",
                 time.perf_counter() - t0, time.process_time() - c0))
    print(f"\n{n} colloids; load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after; threads {args.threads}\n")
    print("| stage | wall s | CPU s |\n|---|---|---|")
    for name, w, c in rows:
        print(f"| {name} | {w:.1f} | {c:.1f} |")
    return 0


def _sweep(frame, args, load0) -> int:
    from gelnet.mechanics import Morse, minimize, shear_modulus
    from gelnet.topology import contact_network

    rows = []
    wall = cpu = 0.0
    current = frame
    for level in sorted(args.levels, reverse=True):
        t0, c0 = time.perf_counter(), time.process_time()
        q = minimize(current, potential=Morse(), fmax=level, max_steps=args.max_steps, check=False,
                     threads=args.threads)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        current = q.frame
        net = contact_network(q.frame, delta=0.05)
        m = shear_modulus(q.frame, potential=Morse(), network=net)
        rows.append(dict(level=level, wall=wall, cpu=cpu, steps=q.n_steps, newton=q.n_newton, fmax=q.max_force,
                         energy=q.energy, n_neg=q.n_negative, bonds=net.n_bonds, G_A=m.G_A, G_NA=m.G_NA, G=m.G,
                         converged=q.converged))
        print(f"level {level:g}: {wall:.0f} s, max|F| {q.max_force:.2e}, E {q.energy:.10f}, "
              f"G_A {m.G_A:.10g}, G_NA {m.G_NA:.10g}", file=sys.stderr, flush=True)
        if wall > args.budget:
            break
    ref = rows[-1]
    print(f"\n{frame.n_particles} colloids; load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after; "
          f"threads {args.threads}; errors relative to the last row\n")
    print("| fmax level | reached max abs F | cumulative wall s | CPU s | FIRE steps | Newton steps | energy | "
          "n_negative | bonds | G_A | rel. err. G_A | G_NA | rel. err. G_NA | G |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ea = abs(r["G_A"] - ref["G_A"]) / abs(ref["G_A"])
        en = abs(r["G_NA"] - ref["G_NA"]) / abs(ref["G_NA"])
        print(f"| {r['level']:g} | {r['fmax']:.2e} | {r['wall']:.0f} | {r['cpu']:.0f} | {r['steps']} | {r['newton']} | "
              f"{r['energy']:.8f} | {r['n_neg']} | {r['bonds']} | {r['G_A']:.6f} | {ea:.1e} | {r['G_NA']:.6f} | "
              f"{en:.1e} | {r['G']:.2e} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
