"""Benchmark of gelnet.mechanics: quench stages (FIRE, Newton, eigenvalues) and G_A + G_NA per solver, 2k and 16k.

    python benchmarks/bench_mechanics.py [--quick] [--sizes 2000 16000] [--fire-only] [--fixed-bonds] [--dt-factor 0.25]
        [--threads 1] [--save DIR] [--quenched FILE.npz] [--krylov-maxiter 20000] [--dense]

Gels come from benchmarks/gelgen.py (sticky tetrahedral face aggregation, bimodal radii 1 and 2, phi = 0.2, seed 1;
tests/mechanics/mech_reference.py's sticky_gel if gelgen is missing), quenched under Morse(D0=1.2, kappa=60) with free
bonds (range 3/kappa) to max |F| <= 1e-8 with the default FIRE + Newton (``polish="newton"``; ``--fire-only`` adds
FIRE alone, ``--fixed-bonds`` a quench with ``network=`` the raw frame's contacts within 3/kappa). Per quench: wall time per stage, CPU time (all threads) and CPU time per FIRE step, steps, final max
force, energy, and the load average before and after (the machine may be shared: compare CPU / step across runs).
``--save DIR`` writes each quenched frame as ``DIR/quenched_<N>.npz``; ``--quenched FILE`` skips the quench and
measures the solvers on a saved frame. The modulus is computed on the quenched frame (bonds = pairs within 3/kappa)
with each solver; the G_NA error is relative to the direct solver with tight refinement (tol = 1e-14), or to the
dense pseudo-inverse with ``--dense`` (2k only, minutes). Krylov solves stop at ``--krylov-maxiter`` iterations
(reported with their true residual). Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

import gelnet  # noqa: E402
from gelnet.mechanics import Morse, minimize, shear_modulus  # noqa: E402
from gelnet.topology import contact_network  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
try:
    from gelgen import gel_frame as _gel  # noqa: E402
except ImportError:  # pragma: no cover
    from mechanics.mech_reference import sticky_gel as _gel  # noqa: E402

SOLVERS = [("direct", dict(tol=1e-14)), ("direct", {}),
           ("minres", dict(tol=1e-4)), ("minres", dict(tol=1e-6)), ("minres", dict(tol=1e-8)),
           ("cg", dict(tol=1e-4)), ("cg", dict(tol=1e-6)), ("cg", dict(tol=1e-8))]


def _load():
    try:
        return "%.1f" % os.getloadavg()[0]
    except OSError:  # pragma: no cover
        return "n/a"


def quench(frame, pot, label, **kw):
    la = _load()
    t, c = time.perf_counter(), time.process_time()
    q = minimize(frame, potential=pot, fmax=1e-8, eigenvalues=6, check=False, **kw)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    row = dict(N=frame.n_particles, quench=label, wall=wall, fire=q.fire_seconds, newton=q.newton_seconds,
               eig=q.eig_seconds, cpu=cpu, steps=q.n_steps, cpu_ms_step=1e3 * cpu / max(q.n_steps, 1),
               n_newton=q.n_newton, rebuilds=q.n_rebuilds, converged=q.converged, fmax=q.max_force, energy=q.energy,
               n_negative=q.n_negative, lam_min=float(q.eigenvalues.min()) if len(q.eigenvalues) else np.nan,
               load=f"{la}-{_load()}")
    print(f"  {label}: {wall:.1f} s wall (FIRE {q.fire_seconds:.1f}, Newton {q.newton_seconds:.1f}, eig "
          f"{q.eig_seconds:.1f}), cpu {cpu:.1f} s, {q.n_steps} FIRE + {q.n_newton} Newton steps, E={q.energy:.12g}, "
          f"max|F|={q.max_force:.2g}, converged={q.converged}, eig {np.round(q.eigenvalues, 8).tolist()}, "
          f"load {row['load']}", flush=True)
    return q, row


def solvers(frame, pot, maxiter, dense, net=None):
    fixed = net is not None
    net = contact_network(frame, delta=pot.range) if net is None else net
    runs = ([("dense", {})] if dense and frame.n_particles <= 2000 else []) + SOLVERS
    rows, ref = [], None
    for s, kw in runs:
        la = _load()
        opts = dict(kw)
        if s in ("minres", "cg"):
            opts["maxiter"] = maxiter
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                r = shear_modulus(frame, potential=pot, network=net, solver=s, check=False, **opts)
            except Exception as exc:  # report, don't stop the table
                print(f"  {s} {kw}: {type(exc).__name__}: {exc}")
                continue
        dt = time.perf_counter() - t
        if ref is None:
            ref = (s, kw, r)
        err = abs(r.G_NA - ref[2].G_NA) / abs(ref[2].G_NA)
        label = s + (f" tol {kw['tol']:g}" if kw else (" (default tol 1e-10)" if s == "direct" else ""))
        if fixed:
            label += " [fixed-bond quench]"
        rows.append((frame.n_particles, net.n_bonds, label, dt, r.G_A, r.G_NA, r.G, err, r.diagnostics.residual,
                     r.diagnostics.iterations, f"{la}-{_load()}"))
        print(f"  {label}: {dt:.2f} s, rel err {err:.1e}, residual {r.diagnostics.residual:.1e}, "
              f"{r.diagnostics.iterations} it", flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="2k particles only")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--dense", action="store_true", help="also the dense reference at 2k (minutes)")
    ap.add_argument("--fire-only", action="store_true", help="also the FIRE-alone quench (polish=None)")
    ap.add_argument("--fixed-bonds", action="store_true",
                    help="also a quench with the bonds fixed to the raw frame's contacts within the Morse range "
                         "(its frame and network then also go through the solvers)")
    ap.add_argument("--skip-free", action="store_true", help="skip the free-bond quenches (with --fixed-bonds)")
    ap.add_argument("--fire-steps", type=int, default=1_000_000, help="FIRE step budget")
    ap.add_argument("--dt-factor", type=float, default=None, help="dt = factor / sqrt(k_max) (default: minimize's)")
    ap.add_argument("--threads", type=int, default=1, help="numba threads of the FIRE force loop")
    ap.add_argument("--save", default=None, help="directory for the quenched frames")
    ap.add_argument("--quenched", default=None, help="solvers only, on this saved quenched frame (.npz)")
    ap.add_argument("--no-solvers", action="store_true")
    ap.add_argument("--krylov-maxiter", type=int, default=20_000)
    args = ap.parse_args(argv)
    pot = Morse()
    quench_rows, rows = [], []
    if args.quenched:
        d = np.load(args.quenched)
        frames = [(gelnet.Frame(d["positions"], d["radii"], gelnet.Box.from_matrix(d["matrix"])), None)]
    else:
        sizes = args.sizes or ([2000] if args.quick else [2000, 16000])
        minimize(_gel(50, seed=0), potential=pot, eigenvalues=0, check=False, max_steps=10,
                 threads=args.threads)  # compile / load caches
        frames = []
        kw = dict(max_steps=args.fire_steps, threads=args.threads)
        if args.dt_factor is not None:
            kmax = 2 * pot.kappa**2 * pot.D0 * 2.0  # LL pairs at radii 1 and 2
            kw["dt"] = args.dt_factor / np.sqrt(kmax)
        for n in sizes:
            frame = _gel(n, seed=1)
            print(f"N={n}: load {_load()}", flush=True)
            if not args.skip_free:
                q, row = quench(frame, pot, "FIRE + Newton", **kw)
                quench_rows.append(row)
                if args.save:
                    os.makedirs(args.save, exist_ok=True)
                    np.savez(os.path.join(args.save, f"quenched_{n}.npz"), positions=q.frame.positions,
                             radii=q.frame.radii, matrix=q.frame.box.matrix)
                frames.append((q.frame, None))
            if args.fire_only and not args.skip_free:
                _, row = quench(frame, pot, "FIRE alone", polish=None, **kw)
                quench_rows.append(row)
            if args.fixed_bonds:
                net0 = contact_network(frame, delta=pot.range)
                qf, row = quench(frame, pot, f"FIRE + Newton, fixed bonds ({net0.n_bonds})", network=net0, **kw)
                quench_rows.append(row)
                frames.append((qf.frame, net0))
    if not args.no_solvers:
        for fr, net in frames:
            print(f"solvers N={fr.n_particles}{' (fixed bonds)' if net is not None else ''}: load {_load()}", flush=True)
            rows += solvers(fr, pot, args.krylov_maxiter, args.dense, net)
    if quench_rows:
        print()
        print("| N | quench | wall (s) | FIRE (s) | Newton (s) | eig (s) | CPU (s) | FIRE steps | CPU ms / step | "
              "Newton steps | rebuilds | converged | max abs F | energy | n_negative | load |")
        print("|" + "---|" * 16)
        for r in quench_rows:
            print(f"| {r['N']} | {r['quench']} | {r['wall']:.1f} | {r['fire']:.1f} | {r['newton']:.1f} | "
                  f"{r['eig']:.1f} | {r['cpu']:.1f} | {r['steps']} | {r['cpu_ms_step']:.3f} | {r['n_newton']} | "
                  f"{r['rebuilds']} | {r['converged']} | {r['fmax']:.1e} | {r['energy']:.10f} | {r['n_negative']} | "
                  f"{r['load']} |")
    if rows:
        print()
        print("| N | bonds | solver | time (s) | G_A | G_NA | G | rel. error G_NA | true residual | iterations | load |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for n, nb, s, dt, ga, gna, g, err, res, it, la in rows:
            print(f"| {n} | {nb} | {s} | {dt:.2f} | {ga:.6g} | {gna:.6g} | {g:.4g} | {err:.1e} | {res:.1e} | {it} | "
                  f"{la} |")


if __name__ == "__main__":
    main()
