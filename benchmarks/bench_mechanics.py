"""Benchmark of gelnet.mechanics: quench (FIRE alone vs FIRE + Newton) and G_A + G_NA per solver on gels of 2k and 16k.

    python benchmarks/bench_mechanics.py [--quick] [--dense] [--fire-only-limit SECONDS]

Gels come from benchmarks/gelgen.py (sticky tetrahedral face aggregation, bimodal radii 1 and 2, phi = 0.2;
tests/mechanics/mech_reference.py's sticky_gel if gelgen is missing), quenched under Morse(D0=1.2, kappa=60)
with free bonds (range 3/kappa) to max |F| <= 1e-8, once with ``polish="newton"`` (the default: FIRE to
1.44e-3, then Newton) and once with FIRE alone (``polish=None``; stopped after ``--fire-only-limit`` FIRE steps
scaled from 2k, reported as not reached). The modulus is computed on the FIRE + Newton frame (bonds = pairs within
3/kappa) with each solver; the G_NA error is relative to the dense pseudo-inverse (``--dense``, 2k only, minutes)
or else to the direct solver with tight refinement (tol = 1e-14). Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

from gelnet.mechanics import Morse, minimize, shear_modulus  # noqa: E402
from gelnet.topology import contact_network  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
try:
    from gelgen import gel_frame as _gel  # noqa: E402
except ImportError:  # pragma: no cover
    from mechanics.mech_reference import sticky_gel as _gel  # noqa: E402


def _load():
    try:
        return "load average %.1f %.1f %.1f" % os.getloadavg()
    except OSError:  # pragma: no cover
        return "load n/a"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="2k particles only")
    ap.add_argument("--dense", action="store_true", help="also the dense reference at 2k (minutes)")
    ap.add_argument("--no-fire-only", action="store_true", help="skip the FIRE-alone quench")
    ap.add_argument("--fire-steps", type=int, default=600_000, help="FIRE-alone step budget")
    args = ap.parse_args(argv)
    sizes = [2000] if args.quick else [2000, 16000]
    pot = Morse()
    quench_rows, rows = [], []
    minimize(_gel(50, seed=0), potential=pot, eigenvalues=0, check=False, max_steps=10)  # compile / load caches
    for n in sizes:
        frame = _gel(n, seed=1)
        print(f"N={n}: {_load()}", flush=True)
        t = time.perf_counter()
        q = minimize(frame, potential=pot, fmax=1e-8, max_steps=args.fire_steps, eigenvalues=6)
        t_newton = time.perf_counter() - t
        quench_rows.append((n, "FIRE + Newton", t_newton, q))
        print(f"  FIRE+Newton {t_newton:.1f} s: {q.n_steps} FIRE + {q.n_newton} Newton steps, E={q.energy:.12g}, "
              f"max|F|={q.max_force:.2g}, eig {np.round(q.eigenvalues, 8).tolist()}", flush=True)
        if not args.no_fire_only:
            t = time.perf_counter()
            qf = minimize(frame, potential=pot, fmax=1e-8, max_steps=args.fire_steps, eigenvalues=6, polish=None,
                          check=False)
            t_fire = time.perf_counter() - t
            quench_rows.append((n, "FIRE alone", t_fire, qf))
            print(f"  FIRE alone {t_fire:.1f} s: {qf.n_steps} steps, converged={qf.converged}, E={qf.energy:.12g} "
                  f"(dE/|E| = {abs(qf.energy - q.energy) / abs(q.energy):.1e}), max|F|={qf.max_force:.2g}", flush=True)
        net = contact_network(q.frame, delta=pot.range)
        runs = (
            ([("dense", {})] if args.dense and n <= 2000 else [])
            + [("direct", dict(tol=1e-14)), ("direct", {}), ("minres", dict(tol=1e-8)), ("minres", dict(tol=1e-6)),
               ("cg", dict(tol=1e-8)), ("cg", dict(tol=1e-6))]
        )
        ref = None
        for s, kw in runs:
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    r = shear_modulus(q.frame, potential=pot, network=net, solver=s, **kw)
                except Exception as exc:  # report, don't stop the table
                    print(f"  {s} {kw}: {type(exc).__name__}: {exc}")
                    continue
            dt = time.perf_counter() - t
            if ref is None:
                ref = (s, kw, r)
            err = abs(r.G_NA - ref[2].G_NA) / abs(ref[2].G_NA)
            label = s + (f" tol {kw['tol']:g}" if kw else (" (default tol 1e-10)" if s == "direct" else ""))
            rows.append((n, net.n_bonds, label, dt, r.G_A, r.G_NA, r.G, err, r.diagnostics.residual,
                         r.diagnostics.iterations))
            print(f"  {label}: {dt:.2f} s", flush=True)
        print(f"  reference: {ref[0]} {ref[1]}; {_load()}", flush=True)
    print()
    print("| N | quench | time (s) | FIRE steps | Newton steps | rebuilds | converged | max abs F | energy |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, name, dt, q in quench_rows:
        print(f"| {n} | {name} | {dt:.1f} | {q.n_steps} | {q.n_newton} | {q.n_rebuilds} | {q.converged} | "
              f"{q.max_force:.1e} | {q.energy:.12g} |")
    print()
    print("| N | bonds | solver | time (s) | G_A | G_NA | G | rel. error G_NA | true residual | iterations |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, nb, s, dt, ga, gna, g, err, res, it in rows:
        print(f"| {n} | {nb} | {s} | {dt:.2f} | {ga:.6g} | {gna:.6g} | {g:.4g} | {err:.1e} | {res:.1e} | {it} |")


if __name__ == "__main__":
    main()
