"""``gelnet selftest``: check an engine's forces against the CM-DPD formulas and run a small gel.

The expected forces are written out here again from the force-law table of docs/sim.md (not taken from
``gelnet.sim._reference``), so the check is independent of every engine.
"""

from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._validation import check_choice
from ..errors import MissingDependencyError
from ..box import Box
from .engines import ENGINES, get_engine
from .engines.base import run
from .engines.hoomd_plan import detect_features
from .protocol import stages
from .scene import Scene

__all__ = ["selftest", "SelftestResult", "SelftestRow"]
EXIT_PASS, EXIT_FAIL, EXIT_UNAVAILABLE = 0, 1, 2


@dataclass(frozen=True)
class SelftestRow:
    """One force check: the force on particle 0 along the pair axis, expected vs engine."""

    check: str
    pair: str
    gap: float
    expected: float
    got: float
    error: float
    tolerance: float
    passed: bool
    note: str = ""


@dataclass(frozen=True)
class SelftestResult:
    """Outcome of :func:`selftest`.

    Attributes
    ----------
    engine : str
    rows : tuple of SelftestRow
        Force checks (empty when the engine is unavailable).
    smoke : dict
        The smoke run's checks (``nan_free``, ``kT_ratio``, ``bonds``, ``mean_coordination``, ``reads_back``,
        ``passed``, ``particles``, ``seconds``), empty when it did not run.
    exit_code : int
        0 pass, 1 a check failed, 2 the engine is unavailable (``message`` says why and how to install it).
    message : str
    """

    engine: str
    rows: tuple = ()
    smoke: dict = field(default_factory=dict)
    exit_code: int = EXIT_PASS
    message: str = ""

    @property
    def passed(self) -> bool:
        return self.exit_code == EXIT_PASS

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame([r.__dict__ for r in self.rows])


# ---------------------------------------------------------------------- the formulas (docs/sim.md)
def _morse(h, U0, kappa, cut):
    if h >= cut:
        return 0.0
    return 2 * kappa * U0 * (math.exp(-2 * kappa * h) - math.exp(-kappa * h))


def _contact(h, ai, aj, fc, dc):
    s3 = ((ai + aj) / 2) ** 3
    if h <= 0:
        return fc * s3 * (1 - h)
    if h < dc:
        return fc * s3 * (1 - h / dc) ** 3
    return 0.0


def _dpd(h, A, hc, gamma, ev):
    if h >= hc:
        return 0.0
    w = 1 - h / hc
    return A * w - gamma * w * w * ev


def _colloid_pair(ia, st, ai, aj, h, ev=0.0, dpd=False, lub=False):
    f = 0.0
    if ia.morse and st.D0 > 0:
        f += _morse(h, st.D0 * (ai + aj) / 2, st.kappa, ia.morse_cutoff / st.kappa)
    if ia.contact:
        f += _contact(h, ai, aj, ia.contact_fc_kT * ia.kT, ia.contact_range)
    if dpd and h < ia.dpd_rc:
        f += _dpd(h, 0.0, ia.dpd_rc, ia.dpd_gamma, ev)
    if lub and h < ia.lubrication_cutoff:
        f -= 3 * math.pi / 8 * ia.eta0 * (ai + aj) ** 2 / max(h, ia.lubrication_hmin) * ev
    return f


def _bead_pair(ia, st, a_c, h, ev=0.0):
    rc = ia.dpd_rc
    rsc = (rc**3 + a_c**3) ** (1 / 3)
    return _dpd(h, ia.dpd_A_kT * st.kT / rsc, rsc - a_c, ia.dpd_gamma, ev)


# ---------------------------------------------------------------------- engines
def _engine_forces(engine):
    """(pair_forces_on, None) or (None, reason the engine cannot run here)."""
    eng = get_engine(engine)
    ok, reason = eng.available()
    return (eng.pair_forces_on, None) if ok else (None, reason)


def _hoomd_authors() -> bool:
    """The installed HOOMD-blue is the authors' build (``hoomd.md.pair.DPDMorse``)."""
    return detect_features().authors_dpdmorse


def _box(L):
    return Box(L, L, L)


def _scenes():
    implicit = Scene.from_dict({"name": "selftest-pairs", "system": {"L": 20.0}, "protocol": {"gelate": 1.0}})
    lub = implicit.replace(**{"interactions.lubrication": True})
    explicit = Scene.from_dict({"name": "selftest-dpd", "fidelity": "explicit",
                                "system": {"L": 15.0, "solvent": True, "phi": 0.05},
                                "interactions": {"dpd": True}, "protocol": {"gelate": 1.0}})
    return implicit, lub, explicit


def _row(check, pair, gap, want, F0, e, tol_rel, scale, note=""):
    got = float(F0 @ e)
    perp = float(np.linalg.norm(F0 - got * e))
    err = max(abs(got - want), perp)
    tol = tol_rel * max(abs(want), scale)
    return SelftestRow(check, pair, float(gap), float(want), got, err, tol, bool(err <= tol), note)


def force_rows(engine, fn):
    """The two- and three-particle force checks of one engine (a list of SelftestRow)."""
    implicit, lub, explicit = _scenes()
    rows = []
    e = np.array([0.3, -0.5, 0.8]) / math.sqrt(0.98)
    o = np.array([0.1, 0.2, 0.3])
    exact = engine == "embedded"
    # the authors' DPDMorse (measured): at h <= 0 only the contact force acts (their convention, docs/sim.md)
    contact_only_overlap = engine == "hoomd" and _hoomd_authors()
    for sc, label in ((implicit, "morse+contact"),):
        ia = sc.interactions
        st = stages(sc)[1]
        fc = ia.contact_fc_kT * ia.kT
        for ti, tj in ((0, 0), (0, 1), (1, 1)):
            ai, aj = [sc.system.a_small, sc.system.a_large][ti], [sc.system.a_small, sc.system.a_large][tj]
            for h in (-0.01, -1e-4, 3e-4, 0.004, 0.02, 0.06):
                pos = np.array([o + (ai + aj + h) * e, o])
                F, _ = fn(sc, st, pos, np.array([ti, tj]), _box(sc.system.L))
                want = _colloid_pair(ia, st, ai, aj, h)
                note = ""
                if contact_only_overlap and h <= 0:
                    want = _contact(h, ai, aj, ia.contact_fc_kT * ia.kT, ia.contact_range)
                    note = "authors' convention: contact only at h <= 0"
                in_table = 0 < h < ia.contact_range and not exact and not contact_only_overlap
                tol = 1e-9 if exact else (2e-4 if in_table else 1e-6)
                rows.append(_row(label, "SL"[ti] + "SL"[tj], h, want, F[0], e, tol, fc * ((ai + aj) / 2) ** 3 * 1e-6,
                                 "table interpolation" if in_table else note))
        # three particles: S, S, L; the force on particle 0 against the sum of its two pair formulas
        a = [sc.system.a_small, sc.system.a_small, sc.system.a_large]
        p1 = o + (2 + 0.01) * np.array([1.0, 0, 0])
        p2 = o + (3 + 0.03) * np.array([0, 1.0, 0])
        pos = np.array([o, p1, p2])
        F, _ = fn(sc, st, pos, np.array([0, 0, 1]), _box(sc.system.L))
        want = np.zeros(3)
        for k in (1, 2):
            d = pos[0] - pos[k]
            r = np.linalg.norm(d)
            want += _colloid_pair(ia, st, a[0], a[k], r - a[0] - a[k]) * d / r
        err = float(np.linalg.norm(F[0] - want))
        tol = (1e-9 if exact else 1e-6) * max(float(np.linalg.norm(want)), 1.0)
        rows.append(SelftestRow("three particles", "S+S+L", float("nan"), float(np.linalg.norm(want)),
                                float(np.linalg.norm(F[0])), err, tol, bool(err <= tol)))
    # lubrication (embedded and the authors' HOOMD build: LAMMPS and stock HOOMD run CM-DPD without it)
    ia = lub.interactions
    st = stages(lub)[1]
    if exact or contact_only_overlap:
        lub = lub.replace(**{"interactions.morse_cutoff": ia.lubrication_cutoff * st.kappa})  # one cutoff: theirs
        ia = lub.interactions
        for h in (0.0005, 0.01, 0.3):
            v = np.zeros((2, 3))
            v[0] = 0.2 * e
            pos = np.array([o + (2 + h) * e, o])
            tol_lub = 1e-9 if exact else 1e-6
            F, _ = fn(lub, st, pos, np.array([0, 0]), _box(lub.system.L), vel=v)
            want = _colloid_pair(ia, st, 1.0, 1.0, h, ev=0.2, lub=True)
            rows.append(_row("lubrication", "SS", h, want, F[0], e, tol_lub, 1e-6))
    # DPD: bead-bead, colloid-bead (conservative), drag with a relative velocity, colloid-colloid drag on h
    ia = explicit.interactions
    st = stages(explicit)[1]
    tol = 1e-9 if exact else 1e-6
    cases = [("dpd conservative", 2, 2, h, 0.0) for h in (0.1, 0.5, 0.95)]
    cases += [("dpd conservative", 0, 2, h, 0.0) for h in (-0.2, 0.1, 0.25)]
    cases += [("dpd conservative", 1, 2, h, 0.0) for h in (0.02, 0.07)]
    cases += [("dpd drag", 2, 2, 0.4, 0.3), ("dpd drag", 0, 2, 0.1, -0.2), ("dpd drag (on h)", 0, 0, 0.5, 0.25),
              ("dpd drag (on h)", 0, 1, 0.8, 0.25)]
    a_t = [explicit.system.a_small, explicit.system.a_large, 0.0]
    for label, ti, tj, h, ev in cases:
        ai, aj = a_t[ti], a_t[tj]
        v = np.zeros((2, 3))
        v[0] = ev * e
        pos = np.array([o + (ai + aj + h) * e, o])
        F, _ = fn(explicit, st, pos, np.array([ti, tj]), _box(explicit.system.L), vel=v)
        if ai > 0 and aj > 0:
            want = _colloid_pair(ia, st, ai, aj, h, ev=ev, dpd=True)
        else:
            want = _bead_pair(ia, st, max(ai, aj), h, ev=ev)
        rows.append(_row(label, "SLW"[ti] + "SLW"[tj], h, want, F[0], e, tol, 1e-6))
    return rows


# ---------------------------------------------------------------------- smoke run
def smoke_run(engine, *, quick, out=None):
    """A small implicit gel through ``gelnet.sim.run``; returns the checks as a dict."""
    import time

    import gsd.hoomd

    from .. import io
    from ..topology import contact_network

    L, eq, gel = (20.0, 0.2, 4.0) if quick else (33.0, 1.0, 20.0)
    sc = Scene.from_dict({"name": "selftest-smoke", "engine": engine, "system": {"L": L},
                          "protocol": {"seed": 1, "equilibrate": eq, "gelate": gel},
                          "output": {"frame_period": 1000, "log_period": 100, "checkpoint_period": 100000}})
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="gelnet-selftest-")
        out = Path(tmp.name) / "run"
    t0 = time.perf_counter()
    try:
        res = run(sc, engine=engine, out=out)
        frame = io.read_frame(res.trajectory)
        with gsd.hoomd.open(str(res.log), "r") as f:
            T = np.array([float(np.asarray(fr.log["md/compute/ThermodynamicQuantities/kinetic_temperature"])[0])
                          for fr in f])
        kT = sc.interactions.kT
        Tm = float(np.mean(T[len(T) // 2:])) if len(T) else float("nan")
        net = contact_network(frame, delta=3.0 / sc.interactions.kappa)
        n = frame.positions.shape[0]
        zbar = 2 * net.n_bonds / max(n, 1)
        d = {
            "particles": int(n),
            "nan_free": bool(np.all(np.isfinite(frame.positions))),
            "kT_ratio": Tm / kT,
            "bonds": int(net.n_bonds),
            "mean_coordination": float(zbar),
            "reads_back": bool(n == sc.system.n_colloids and set(np.round(frame.radii, 6)) <= {1.0, 2.0}),
            "seconds": time.perf_counter() - t0,
        }
        d["kT_ok"] = bool(0.7 < d["kT_ratio"] < 1.6)  # bonds forming heat the gel (the demo: 1.2-1.3)
        d["bonds_ok"] = bool(net.n_bonds >= 1 and (quick or zbar > 0.5))
        d["passed"] = bool(d["nan_free"] and d["kT_ok"] and d["bonds_ok"] and d["reads_back"])
        return d
    finally:
        if tmp is not None:
            tmp.cleanup()


# ---------------------------------------------------------------------- entry points
def selftest(engine: str = "embedded", *, quick: bool = False, stream=sys.stdout) -> SelftestResult:
    """Check an engine: pair forces of every CM-DPD term against the formulas, then a small gel run.

    Parameters
    ----------
    engine : {"embedded", "lammps", "hoomd"}
    quick : bool
        Smoke run of ~220 colloids for 4.2 time units (else ~1,000 colloids for 21 time units).
    stream : file-like or None
        Where the table is printed (None: silent).

    Returns
    -------
    SelftestResult
        ``exit_code`` 0 (all passed), 1 (a check failed) or 2 (the engine is not available here; the message
        says why, e.g. "HOOMD-blue is missing. HOOMD-blue is not on PyPI: conda install -c conda-forge hoomd").

    Notes
    -----
    Force rows: Morse + contact for S-S, S-L, L-L at six gaps (overlap to the Morse range), three particles,
    squeeze lubrication with a relative velocity (embedded and the authors' HOOMD build; the others run CM-DPD
    without squeeze lubrication), DPD repulsion bead-bead and colloid-bead at several gaps, DPD drag with a
    relative velocity (bead pairs on r, colloid pairs on h). Tolerances: 1e-9 relative for the embedded engine; 1e-6 for the
    others, 2e-4 of the contact scale where HOOMD's contact table interpolates (0 < h < 0.001). On the
    authors' HOOMD build the expected values follow their measured conventions: contact only at h <= 0, and one
    cutoff for every term in the lubrication rows (docs/sim.md). Smoke run:
    no NaN, mean kinetic temperature of the second half within 0.7-1.6 kT (bonds forming heat the gel to
    1.2-1.3 kT while the Stokes friction removes the heat),
    bonds at Delta = 3/kappa, and the GSD reads back through gelnet.io with the scene's colloids and radii.

    Examples
    --------
    >>> selftest("embedded", quick=True).exit_code  # doctest: +SKIP
    0
    """
    check_choice(engine, "engine", "selftest", ENGINES)
    say = (lambda *a: print(*a, file=stream, flush=True)) if stream is not None else (lambda *a: None)
    fn, reason = _engine_forces(engine)
    if fn is None:
        say(f"gelnet selftest --engine {engine}: not available: {reason}")
        return SelftestResult(engine=engine, exit_code=EXIT_UNAVAILABLE, message=reason)
    if engine == "hoomd":
        say(detect_features().describe())
    say(f"gelnet selftest --engine {engine}: pair forces against the CM-DPD formulas")
    rows = force_rows(engine, fn)
    say(f"{'check':<18s} {'pair':<6s} {'gap h':>9s} {'expected':>14s} {'engine':>14s} {'error':>10s} "
        f"{'tol':>10s}  result")
    for r in rows:
        say(f"{r.check:<18s} {r.pair:<6s} {r.gap:>9.4g} {r.expected:>14.7g} {r.got:>14.7g} {r.error:>10.2e} "
            f"{r.tolerance:>10.2e}  {'PASS' if r.passed else 'FAIL'}" + (f"  ({r.note})" if r.note else ""))
    forces_ok = all(r.passed for r in rows)
    say(f"pair forces: {sum(r.passed for r in rows)}/{len(rows)} passed")
    say(f"smoke run ({'quick' if quick else 'full'}): implicit bimodal gel through gelnet.sim.run(engine={engine!r})")
    try:
        smoke = smoke_run(engine, quick=quick)
    except MissingDependencyError as exc:
        say(f"smoke run not available: {exc}")
        return SelftestResult(engine=engine, rows=tuple(rows), exit_code=EXIT_UNAVAILABLE, message=str(exc))
    say(f"  {smoke['particles']} colloids in {smoke['seconds']:.1f} s; NaN-free {smoke['nan_free']}; "
        f"<T>/kT = {smoke['kT_ratio']:.3f} ({'PASS' if smoke['kT_ok'] else 'FAIL'}); bonds {smoke['bonds']}, "
        f"mean coordination {smoke['mean_coordination']:.2f} ({'PASS' if smoke['bonds_ok'] else 'FAIL'}); "
        f"GSD reads back {smoke['reads_back']}")
    ok = forces_ok and smoke["passed"]
    say("selftest: PASS" if ok else "selftest: FAIL")
    return SelftestResult(engine=engine, rows=tuple(rows), smoke=smoke, exit_code=EXIT_PASS if ok else EXIT_FAIL,
                          message="passed" if ok else "a check failed")
