"""Benchmark of gelnet.mechanics: FIRE quench and G_A + G_NA per solver on sticky gels of 2k and 16k particles.

    python benchmarks/bench_mechanics.py [--quick]

Gels come from benchmarks/gelgen.py (sticky tetrahedral face aggregation, bimodal radii 1 and 2, z ~ 6;
tests/mechanics/mech_reference.py's sticky_gel if gelgen is missing), then FIRE-quenched under Morse(D0=1.2, kappa=60)
with free bonds (range 3/kappa) to max |F| <= 1e-8. The modulus is computed on the quenched frame
(bonds = pairs within 3/kappa) with each solver; the G_NA error is relative to the dense
pseudo-inverse (``--dense``; 182 s at 2k on 2 cores) or else to the direct solver. Prints a markdown table.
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


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="2k particles only")
    ap.add_argument("--dense", action="store_true", help="also the dense reference at 2k (minutes)")
    args = ap.parse_args(argv)
    sizes = [2000] if args.quick else [2000, 16000]
    pot = Morse()
    rows = []
    for n in sizes:
        t = time.perf_counter()
        frame = _gel(n, seed=1)
        t_gen = time.perf_counter() - t
        t = time.perf_counter()
        q = minimize(frame, potential=pot, fmax=1e-8, max_steps=500_000, eigenvalues=6)
        t_fire = time.perf_counter() - t
        net = contact_network(q.frame, delta=pot.range)
        print(
            f"N={n}: generated in {t_gen:.1f} s; FIRE {q.n_steps} steps, {q.n_rebuilds} rebuilds, {t_fire:.1f} s "
            f"(incl. eigsh), max|F|={q.max_force:.2g}, lowest eigenvalues {np.round(q.eigenvalues, 8).tolist()}; "
            f"{net.n_bonds} bonds, mean z={2 * net.n_bonds / n:.2f}",
            flush=True,
        )
        solvers = (["dense"] if args.dense and n <= 2000 else []) + ["direct", "minres", "cg"]
        ref = None
        for s in solvers:
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                kw = dict(tol=1e-8) if s in ("minres", "cg") else {}
                try:
                    r = shear_modulus(q.frame, potential=pot, network=net, solver=s, **kw)
                except Exception as exc:  # report, don't stop the table
                    print(f"  {s}: {type(exc).__name__}: {exc}")
                    continue
            dt = time.perf_counter() - t
            if ref is None:
                ref = r
            err = abs(r.G_NA - ref.G_NA) / abs(ref.G_NA)
            rows.append((n, s, dt, r.G_A, r.G_NA, r.G, err, r.diagnostics.residual, r.diagnostics.iterations))
            print(f"  {s}: {dt:.2f} s", flush=True)
    print()
    print("| N | solver | time (s) | G_A | G_NA | G | rel. error G_NA | true residual | iterations |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, s, dt, ga, gna, g, err, res, it in rows:
        print(f"| {n} | {s} | {dt:.2f} | {ga:.6g} | {gna:.6g} | {g:.3g} | {err:.1e} | {res:.1e} | {it} |")


if __name__ == "__main__":
    main()
