"""The HOOMD-blue runner: the plan against the CM-DPD formulas and gelnet's pair table; the executor against a fake
``hoomd`` package that records calls with the real API's signatures and evaluates HOOMD's documented force laws.
"""

import dataclasses
import math
import sys
import types
from types import SimpleNamespace

import numpy as np
import pytest

import gelnet.sim as gs
from gelnet.errors import MissingDependencyError
from gelnet.sim import stages
from gelnet.sim.engines import hoomd as H
from gelnet.sim import _reference as R
from gelnet.sim.protocol import build_system, pair_table
from gelnet.sim._kernels_meta import P_KT, T_A, T_GAMMA, T_RCC, T_RCD

try:  # noqa: SIM105
    import hoomd as _real_hoomd  # noqa: F401

    HAVE_HOOMD = True
except ImportError:
    HAVE_HOOMD = False
needs_hoomd = pytest.mark.skipif(not HAVE_HOOMD, reason=f"HOOMD-blue is not installed ({H.INSTALL_HINT})")
ABC = {"S": 0, "L": 1, "W": 2}


def _explicit(**kw):
    d = {"fidelity": "explicit", "system": {"L": 15.0, "solvent": True, "phi": 0.05},
         "interactions": {"dpd": True, "lubrication": False}, "protocol": {"equilibrate": 0.01, "gelate": 0.01}}
    d.update(kw)
    return gs.Scene.from_dict(d)


def _implicit(**kw):
    d = {"system": {"L": 16.0}, "protocol": {"seed": 5, "equilibrate": 0.01, "gelate": 0.02}}
    d.update(kw)
    return gs.Scene.from_dict(d)


LE72 = H.HoomdFeatures(version="7.2.0", deformer="hoomd.md.deformer.LeesEdwardsBoxDeformer",
                       deformer_tilt_kwarg="max_tilt", deformer_attach="integrator_kwarg")


# ---------------------------------------------------------------------- plan vs formulas
def test_rescaled_dpd_weight_equals_cm_dpd_weight(rng):
    sc = _explicit()
    st = stages(sc)[1]
    tab, _ = pair_table(sc, st)
    plan = H.hoomd_plan(sc)
    a = build_system(sc)["a_type"]
    assert set(plan.stages[1].dpd) == {(x, y) for x, y in H._pairs(plan.types)}
    for (ti, tj), p in plan.stages[1].dpd.items():
        i, j = ABC[ti], ABC[tj]
        D = a[i] + a[j]
        hc = tab[T_RCD, i, j]
        assert p["r_cut"] == pytest.approx(D + hc, rel=1e-14)
        h = rng.uniform(-0.3 * hc, hc, 50)
        r = D + h
        w_hoomd = 1 - r / p["r_cut"]  # hoomd/md/pair/pair.py DPD: w = 1 - r / r_cut
        w_h = 1 - h / hc
        np.testing.assert_allclose(p["A"] * w_hoomd, tab[T_A, i, j] * w_h, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(p["gamma"] * w_hoomd**2, tab[T_GAMMA, i, j] * w_h**2, rtol=1e-12, atol=1e-12)
        # random amplitude sqrt(2 kT gamma') w' = sqrt(2 kT gamma) w_h
        np.testing.assert_allclose(np.sqrt(p["gamma"]) * w_hoomd, np.sqrt(tab[T_GAMMA, i, j]) * w_h, rtol=1e-12,
                                   atol=1e-13)
        if tab[T_A, i, j]:
            assert tab[T_RCC, i, j] == pytest.approx(hc)
    # the cutoffs of issue 7: 0.260 (a = 1) and 0.080 (a = 2) on h
    assert plan.stages[1].dpd[("S", "W")]["h_cut"] == pytest.approx(0.260, abs=5e-4)
    assert plan.stages[1].dpd[("L", "W")]["h_cut"] == pytest.approx(0.080, abs=5e-4)
    assert plan.stages[1].dpd[("S", "S")]["A"] == 0.0  # colloid pairs: Morse instead of DPD repulsion


@pytest.mark.parametrize("ti,tj", [("S", "S"), ("S", "L"), ("L", "L")])
def test_morse_parameters_reproduce_reference_force(ti, tj):
    sc = _implicit(interactions={"contact": False})
    st = stages(sc)[1]
    tab, prm = pair_table(sc, st)
    p = H.hoomd_plan(sc).stages[1].morse[(ti, tj)]
    i, j = ABC[ti], ABC[tj]
    h = np.array([-0.01, -1e-4, 3e-4, 0.004, 0.02, 0.06, 0.0999])
    r = p["r0"] + h
    x = np.exp(-p["alpha"] * (r - p["r0"]))
    f_hoomd = 2 * p["D0"] * p["alpha"] * (x * x - x)  # -dU/dr of D0 [e^{-2a(r-r0)} - 2 e^{-a(r-r0)}]
    f_ref, _ = R.pair_scalar(h, r, np.zeros_like(h), np.zeros_like(h), i, j, tab, prm)
    np.testing.assert_allclose(f_hoomd, f_ref, rtol=1e-10, atol=1e-9)
    assert p["r_cut"] == pytest.approx(p["r0"] + 6 / 60)
    assert p["D0"] == pytest.approx(1.2 * (sc.system.a_small * (1 + i) + sc.system.a_small * (1 + j)) / 2)


@pytest.mark.parametrize("ti,tj", [("S", "S"), ("S", "L"), ("L", "L")])
def test_contact_table_equals_reference_contact_force(ti, tj, rng):
    sc = _implicit(interactions={"morse": False})
    st = stages(sc)[1]
    tab, prm = pair_table(sc, st)
    p = H.hoomd_plan(sc).stages[1].table[(ti, tj)]
    i, j = ABC[ti], ABC[tj]
    D = [1.0, 2.0][i] + [1.0, 2.0][j]
    grid = np.linspace(p["r_min"], p["r_cut"], len(p["U"]), endpoint=False)  # HOOMD's grid (pair.py Table note)
    f_ref, u_ref = R.pair_scalar(grid - D, grid, 0 * grid, 0 * grid, i, j, tab, prm)
    np.testing.assert_allclose(p["F"], f_ref, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(p["U"], u_ref, rtol=1e-10, atol=1e-12)
    # between grid points: HOOMD's linear interpolation against the exact law, within dr^2 max|f''| / 8
    r = rng.uniform(p["r_min"], p["r_cut"], 400)
    f_int = np.interp(r, np.r_[grid, p["r_cut"]], np.r_[p["F"], 0.0])
    f_ex, _ = R.pair_scalar(r - D, r, 0 * r, 0 * r, i, j, tab, prm)
    fc = 1e3 * ((ti == "L") + (tj == "L") + 2) ** 3 / 8
    dr = grid[1] - grid[0]
    bound = dr**2 * 6 * fc / 1e-3**2 / 8
    assert np.max(np.abs(f_int - f_ex)) <= bound * 1.0001
    assert bound / fc < 1e-4
    # F is -dU/dr of the tabulated energy (HOOMD requires them commensurate)
    mid = 0.5 * (grid[1:] + grid[:-1])
    dUdr = -np.diff(p["U"]) / dr
    f_mid, _ = R.pair_scalar(mid - D, mid, 0 * mid, 0 * mid, i, j, tab, prm)
    np.testing.assert_allclose(dUdr, f_mid, rtol=1e-9, atol=dr**2 * 6 * fc / 1e-3**2 / 24 * 1.01)
    assert p["r_min"] == pytest.approx(D - 0.05) and p["r_cut"] == pytest.approx(D + 1e-3)
    assert np.any(np.isclose(grid, D, atol=1e-12))  # h = 0 is a grid point


def test_methods_per_fidelity_and_stage():
    plan = H.hoomd_plan(_implicit())
    for st in plan.stages:
        assert st.method == "Langevin"
        assert st.langevin_gamma == pytest.approx({"S": 6 * math.pi * 0.3, "L": 12 * math.pi * 0.3})
    assert plan.stages[0].morse == {} and plan.stages[1].morse  # D0 = 0 while equilibrating: no Morse object
    pe = H.hoomd_plan(_explicit())
    assert pe.stages[0].method == "Langevin" and pe.stages[1].method == "ConstantVolume"
    assert pe.stages[0].langevin_gamma["W"] == pytest.approx(10.0)
    assert pe.nlist == "Tree" and pe.types == ("S", "L", "W")
    assert any("virial" in n for n in pe.notes)


def test_quench_changes_kT_kappa_and_dpd_A():
    sc = _explicit(protocol={"equilibrate": 0.01, "gelate": 0.01, "quench": {"time": 0.01, "kT": 0.05, "kappa": 30.0}})
    plan = H.hoomd_plan(sc)
    g, q = plan.stages[1], plan.stages[2]
    assert q.kT == 0.05 and q.kappa == 30.0
    assert q.dpd[("W", "W")]["A"] == pytest.approx(g.dpd[("W", "W")]["A"] / 2)
    assert q.morse[("S", "S")]["alpha"] == 30.0 and q.morse[("S", "S")]["r_cut"] == pytest.approx(2 + 6 / 30)


def test_refusals_lubrication_shear_and_implicit_shear():
    lub = H.hoomd_plan(_implicit(interactions={"lubrication": True}))
    assert any(H.NO_LUBRICATION in p for p in lub.problems)
    sh = {"equilibrate": 0.01, "gelate": 0.01, "shear": {"strain": 0.01, "rate": 0.1}}
    no_le = H.hoomd_plan(_explicit(protocol=sh))
    assert any("BoxResize is not Lees-Edwards" in p for p in no_le.problems)
    assert no_le.stages[-1].deformer is None
    ok = H.hoomd_plan(_explicit(protocol=sh), features=LE72)
    assert ok.problems == ()
    assert ok.stages[-1].deformer == {"kind": "LeesEdwardsBoxDeformer", "shear_rate": 0.1, "max_tilt": 0.5}
    bs = H.hoomd_plan(_explicit(protocol=sh), features=H.HoomdFeatures(authors_dpdmorse=True, box_shear=True))
    assert bs.problems == () and bs.stages[-1].deformer["kind"] == "BoxShear"
    assert bs.stages[-1].deformer["vinf"] == pytest.approx(0.1 * bs_L(sh))
    imp = H.hoomd_plan(_implicit(protocol=sh), features=LE72)
    assert len(imp.problems) == 1 and "Langevin drag" in imp.problems[0]
    authors = H.hoomd_plan(_implicit(interactions={"lubrication": True}),
                           features=H.HoomdFeatures(authors_dpdmorse=True))
    assert authors.problems == () and authors.backend == "authors-DPDMorse" and authors.types[0] == "W"
    p = authors.stages[1].dpdmorse[("S", "L")]
    assert p["eta"] == pytest.approx(0.3 * (3 * math.pi / 8) / 1.178225, rel=1e-15)
    assert p["a1"] + p["a2"] == 3.0 and p["D0"] == pytest.approx(1.8)
    assert p["rcut"] == pytest.approx(1.0)  # one cutoff for every term: the lubrication range
    assert p["f_contact"] == pytest.approx(1e3) and p["r0"] == 0.0


def bs_L(protocol):
    return _explicit(protocol=protocol).system.L


def test_boxshear_asked_for_by_the_scene():
    sh = {"equilibrate": 0.01, "gelate": 0.01, "shear": {"strain": 0.01, "rate": 0.1, "deformer": "boxshear"}}
    both = dataclasses.replace(LE72, box_shear=True, authors_dpdmorse=True)
    # asked for: the authors' BoxShear even where a Lees-Edwards deformer exists, and no "not Lees-Edwards" warning
    plan = H.hoomd_plan(_explicit(protocol=sh), features=both)
    assert plan.problems == () and plan.stages[-1].deformer["kind"] == "BoxShear"
    assert plan.stages[-1].deformer["requested"] is True
    # an implicit solvent at rest is part of that protocol: not refused
    imp = H.hoomd_plan(_implicit(protocol=sh), features=both)
    assert imp.problems == () and imp.stages[-1].deformer["kind"] == "BoxShear"
    # a build without BoxShear says so
    no = H.hoomd_plan(_explicit(protocol=sh), features=LE72)
    assert len(no.problems) == 1 and "deformer 'boxshear'" in no.problems[0] and no.stages[-1].deformer is None
    # the stage carries it; the run id of a Lees-Edwards scene is unchanged by the new field
    sc = _explicit(protocol=sh)
    assert gs.stages(sc)[-1].deformer == "boxshear"
    le = _explicit(protocol={**sh, "shear": {"strain": 0.01, "rate": 0.1}})
    assert le.run_id == le.replace(**{"protocol.shear.deformer": "lees-edwards"}).run_id != sc.run_id


def test_plan_dataframe_and_seed():
    plan = H.hoomd_plan(_implicit(protocol={"seed": 70000, "gelate": 0.01}))
    assert plan.seed == 70000 & 0xFFFF
    df = plan.to_dataframe()
    assert {"table", "morse", "Langevin.gamma"} <= set(df["object"])


# ---------------------------------------------------------------------- fake hoomd


class _TP(dict):
    def __setitem__(self, key, value):
        super().__setitem__(key if isinstance(key, str) else tuple(key), value)

    def get_pair(self, a, b):
        return self.get((a, b), self.get((b, a)))


def make_fake_hoomd(*, deformer=None, dpdmorse=False, version="5.0.0"):
    """A fake ``hoomd`` package recording calls, with HOOMD's documented pair laws for ``forces``/``virials``."""
    calls = []
    h = types.ModuleType("hoomd")
    h.__version__ = version
    h.calls = calls
    md = types.ModuleType("hoomd.md")
    h.md = md

    def rec(name, **kw):
        calls.append((name, kw))

    class _Particles:
        types = []

        @property
        def N(self):
            return self._N

        @N.setter
        def N(self, n):
            self._N = n
            self.position = np.zeros((n, 3))
            self.velocity = np.zeros((n, 3))
            self.typeid = np.zeros(n, np.uint32)
            self.mass = np.ones(n)
            self.diameter = np.ones(n)
            self.image = np.zeros((n, 3), np.int32)

    class Snapshot:
        def __init__(self):
            self.configuration = SimpleNamespace(box=None)
            self.particles = _Particles()

    h.Snapshot = Snapshot

    class _State:
        def __init__(self, snap):
            self._snap = snap

        def get_snapshot(self):
            return self._snap

        def set_snapshot(self, snap):
            rec("State.set_snapshot", velocity=np.array(snap.particles.velocity))
            self._snap = snap

    class _Ops:
        def __init__(self):
            self.integrator = None
            self.writers = []
            self.computes = []
            self.updaters = []

    class Simulation:
        def __init__(self, device, seed=None):
            rec("Simulation", device=device, seed=seed)
            self.timestep = 0
            self.operations = _Ops()
            self.always_compute_pressure = False

        def create_state_from_snapshot(self, snapshot):
            rec("create_state_from_snapshot", N=snapshot.particles.N, types=list(snapshot.particles.types),
                box=list(snapshot.configuration.box), typeid=np.array(snapshot.particles.typeid))
            self.state = _State(snapshot)

        def create_state_from_gsd(self, filename, frame=-1):
            rec("create_state_from_gsd", filename=filename)
            self.state = _State(self._restart)
            self.timestep = self._restart_step

        def run(self, steps):
            integ = self.operations.integrator
            rec("run", steps=steps, timestep=self.timestep, forces=[type(f).__name__ for f in integ.forces],
                methods=[type(m).__name__ for m in integ.methods], n_writers=len(self.operations.writers))
            if steps == 0 and not self.operations.computes:  # pair_forces_on: HOOMD's documented force laws
                for f in integ.forces:
                    f._evaluate(self)
            for w in self.operations.writers:
                if w.logger is not None:
                    w.logger._evaluate()
            self.timestep += steps

    h.Simulation = Simulation
    h.device = SimpleNamespace(CPU=lambda: "cpu", GPU=lambda: "gpu", auto_select=lambda: "auto")
    h.filter = SimpleNamespace(All=lambda: "All", Null=lambda: "Null")
    h.trigger = SimpleNamespace(Periodic=lambda period: ("Periodic", period))

    class GSD:
        def __init__(self, trigger, filename, filter="All", mode="ab", truncate=False, dynamic=None, logger=None):
            rec("write.GSD", trigger=trigger, filename=filename, filter=filter, mode=mode, truncate=truncate,
                dynamic=dynamic, logger=logger is not None)
            self.logger = logger

        @staticmethod
        def write(state, filename, filter="All", mode="wb", logger=None):
            rec("write.GSD.write", filename=filename, mode=mode)
            with open(filename, "wb") as fh:  # the fake's restart file: a marker (its state is in attributes)
                fh.write(b"fake restart")

        def flush(self):
            pass

    h.write = SimpleNamespace(GSD=GSD)

    class BoxShear:
        def __init__(self, trigger, vinf, deltaT, flip, filter="All"):  # noqa: N803 (the authors' names)
            rec("BoxShear", trigger=trigger, vinf=vinf, deltaT=deltaT, flip=flip)

    h.update = SimpleNamespace(BoxShear=BoxShear) if dpdmorse else SimpleNamespace()

    class Logger(dict):
        def __init__(self, categories=None):
            super().__init__()
            rec("Logger", categories=categories)
            self.values = {}

        def add(self, obj, quantities=None):
            for q in quantities:
                self["/".join(("md", "compute", type(obj).__name__, q))] = (lambda o=obj, q=q: getattr(o, q), "x")

        def __setitem__(self, key, value):
            super().__setitem__("/".join(key) if isinstance(key, tuple) else key, value)

        def _evaluate(self):
            self.values = {k: v[0]() for k, v in self.items()}

    h.logging = SimpleNamespace(Logger=Logger)

    class ThermodynamicQuantities:
        def __init__(self, filter):
            self.pressure_tensor = np.arange(6.0)
            self.pressure = 1.0
            self.kinetic_temperature = 0.1
            self.potential_energy = -1.0

    md.compute = SimpleNamespace(ThermodynamicQuantities=ThermodynamicQuantities)

    class Integrator:
        def __init__(self, dt, forces=None, methods=None, **kw):
            rec("Integrator", dt=dt, **kw)
            self.dt, self.forces, self.methods = dt, list(forces or []), list(methods or [])
            self.deformer = kw.get("deformer")

    if deformer == "integrator_attr":
        def Integrator_init(self, dt, forces=None, methods=None):  # noqa: N802
            rec("Integrator", dt=dt)
            self.dt, self.forces, self.methods = dt, list(forces or []), list(methods or [])
        Integrator = type("Integrator", (), {"__init__": Integrator_init})
    md.Integrator = Integrator

    class _NList:
        def __init__(self, buffer, exclusions=("bond",), rebuild_check_delay=1, check_dist=True, default_r_cut=0.0):
            rec(type(self).__name__, buffer=buffer, exclusions=exclusions)

    md.nlist = SimpleNamespace(Cell=type("Cell", (_NList,), {}), Tree=type("Tree", (_NList,), {}))

    class _Pair:
        def __init__(self, nlist, default_r_cut=None, **kw):
            rec(type(self).__name__, default_r_cut=default_r_cut, **kw)
            self.nlist, self.kw = nlist, kw
            self.params, self.r_cut = _TP(), _TP()
            self.forces = self.virials = None

        def _evaluate(self, sim):
            snap = sim.state.get_snapshot()
            p = snap.particles
            names = [p.types[t] for t in p.typeid]
            pos, vel = np.asarray(p.position, float), np.asarray(p.velocity, float)
            F, Wp = np.zeros((p.N, 3)), np.zeros((p.N, 6))
            i, j, d = R.all_pairs(pos, snap.configuration.box[:4])
            for a, b, dv in zip(i, j, d):
                key = (names[a], names[b])
                rc = self.r_cut.get_pair(*key)
                r = float(np.linalg.norm(dv))
                if rc is None or r >= rc:
                    continue
                e = dv / r
                fcons, fdiss = self._law(self.params.get_pair(*key), rc, r, float(e @ (vel[a] - vel[b])))
                fv = (fcons + fdiss) * e
                F[a] += fv
                F[b] -= fv
                w = np.outer(dv, fcons * e)  # virial of the part HOOMD puts in it
                Wp[a] += 0.5 * w[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
                Wp[b] += 0.5 * w[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
            self.forces = F
            self.virials = Wp if sim.always_compute_pressure else None

    class DPD(_Pair):
        def __init__(self, nlist, kT, default_r_cut=None):
            super().__init__(nlist, default_r_cut=default_r_cut, kT=kT)
            self.kT = kT

        def _law(self, prm, rc, r, edv):
            w = 1 - r / rc
            assert self.kT == 0.0  # deterministic evaluation only
            return prm["A"] * w, -prm["gamma"] * w * w * edv

    class Morse(_Pair):
        def __init__(self, nlist, default_r_cut=None, default_r_on=0.0, mode="none"):
            super().__init__(nlist, default_r_cut=default_r_cut, mode=mode)

        def _law(self, prm, rc, r, edv):
            x = math.exp(-prm["alpha"] * (r - prm["r0"]))
            return 2 * prm["D0"] * prm["alpha"] * (x * x - x), 0.0

    class Table(_Pair):
        def __init__(self, nlist, default_r_cut=None):
            super().__init__(nlist, default_r_cut=default_r_cut)

        def _law(self, prm, rc, r, edv):
            if r < prm["r_min"]:
                return 0.0, 0.0
            grid = np.linspace(prm["r_min"], rc, len(prm["F"]), endpoint=False)
            return float(np.interp(r, np.r_[grid, rc], np.r_[prm["F"], 0.0])), 0.0

    pair_ns = {"DPD": DPD, "Morse": Morse, "Table": Table}
    if dpdmorse:
        class DPDMorse(_Pair):
            def __init__(self, nlist, kT, default_r_cut=None, sys_kT=None):  # noqa: N803 (the authors' names)
                super().__init__(nlist, default_r_cut=default_r_cut, kT=kT)

            def _law(self, prm, rc, r, edv):
                return 0.0, 0.0
        pair_ns["DPDMorse"] = DPDMorse
    md.pair = SimpleNamespace(**pair_ns)

    class ConstantVolume:
        def __init__(self, filter, thermostat=None):
            rec("ConstantVolume", filter=filter, thermostat=thermostat)

    class Langevin:
        def __init__(self, filter, kT, tally_reservoir_energy=False, default_gamma=1.0, default_gamma_r=(1, 1, 1)):
            rec("Langevin", filter=filter, kT=kT, default_gamma=default_gamma)
            self.gamma = _TP()

    md.methods = SimpleNamespace(ConstantVolume=ConstantVolume, Langevin=Langevin)
    if deformer in ("deformer", "deform", "integrator_attr"):
        modname = "box_deformer" if deformer == "integrator_attr" else deformer
        tilt = "max_xy_tilt" if deformer == "integrator_attr" else "max_tilt"

        if tilt == "max_tilt":
            def LE_init(self, shear_rate, max_tilt=0.5):  # noqa: N802 (hoomd/md/deformer.py, 7.2)
                rec("LeesEdwardsBoxDeformer", shear_rate=shear_rate, max_tilt=max_tilt)
        else:
            def LE_init(self, shear_rate, max_xy_tilt=0.5):  # noqa: N802 (hoomd/md/box_deformer.py)
                rec("LeesEdwardsBoxDeformer", shear_rate=shear_rate, max_xy_tilt=max_xy_tilt)

        setattr(md, modname, SimpleNamespace(LeesEdwardsBoxDeformer=type("LeesEdwardsBoxDeformer", (),
                                                                          {"__init__": LE_init})))
    return h


@pytest.fixture
def fake_hoomd(monkeypatch):
    def install(**kw):
        h = make_fake_hoomd(**kw)
        monkeypatch.setitem(sys.modules, "hoomd", h)
        monkeypatch.setitem(sys.modules, "hoomd.md", h.md)
        for name in ("deform", "deformer", "box_deformer"):
            monkeypatch.delitem(sys.modules, f"hoomd.md.{name}", raising=False)
        return h
    return install


def _names(calls, name):
    return [kw for n, kw in calls if n == name]


# ---------------------------------------------------------------------- detection
def test_detect_features_variants(fake_hoomd):
    f = H.detect_features(fake_hoomd())
    assert f.deformer is None and not f.authors_dpdmorse and f.version == "5.0.0"
    f = H.detect_features(fake_hoomd(deformer="deformer"))
    assert f.deformer == "hoomd.md.deformer.LeesEdwardsBoxDeformer" and f.deformer_tilt_kwarg == "max_tilt"
    assert f.deformer_attach == "integrator_kwarg"
    f = H.detect_features(fake_hoomd(deformer="deform"))
    assert f.deformer == "hoomd.md.deform.LeesEdwardsBoxDeformer"
    f = H.detect_features(fake_hoomd(deformer="integrator_attr"))
    assert f.deformer_tilt_kwarg == "max_xy_tilt" and f.deformer_attach == "integrator_attr"
    assert H.detect_features(fake_hoomd(dpdmorse=True)).authors_dpdmorse
    assert "Lees-Edwards via" in H.detect_features(fake_hoomd(deformer="deform")).describe()


def test_missing_hoomd_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "hoomd", None)
    with pytest.raises(MissingDependencyError, match="conda install -c conda-forge hoomd"):
        gs.run(_implicit(), engine="hoomd", out=tmp_path / "r")
    with pytest.raises(MissingDependencyError, match="not on PyPI"):
        H.detect_features()


# ---------------------------------------------------------------------- pair_forces_on through the fake
def _two(a_i, a_j, h, e=(0.3, -0.5, 0.8)):
    e = np.asarray(e) / np.linalg.norm(e)
    pos = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3]])
    pos[0] += (a_i + a_j + h) * e
    return pos


@pytest.mark.parametrize("ti,tj", [(0, 0), (0, 1), (1, 1)])
@pytest.mark.parametrize("h", [-0.01, -1e-4, 3e-4, 0.0009, 0.004, 0.02, 0.06])
def test_pair_forces_on_matches_reference_two_colloids(fake_hoomd, ti, tj, h):
    fake_hoomd()
    sc = _implicit()
    st = stages(sc)[1]
    a = [1.0, 2.0]
    pos = _two(a[ti], a[tj], h)
    typ = np.array([ti, tj])
    F, W = H.pair_forces_on(sc, st, pos, typ, gs_box(16.0))
    Fr, Wr = _ref_forces(sc, st, pos, typ, np.zeros((2, 3)), 16.0)
    fc = 1e3 * ((a[ti] + a[tj]) / 2) ** 3
    tol = 1e-4 * fc if 0 < h < 1e-3 else 1e-9 * max(1.0, np.abs(Fr).max())  # table interpolation inside delta_c
    np.testing.assert_allclose(F, Fr, atol=tol, rtol=0)
    np.testing.assert_allclose(W, Wr, atol=tol * 5, rtol=0)


def test_pair_forces_on_explicit_with_velocities(fake_hoomd, rng):
    fake_hoomd()
    sc = _explicit()
    st = stages(sc)[1]
    sysd = build_system(sc)
    # a bead near each colloid type, two beads together, a colloid pair in the DPD drag range
    typ = np.array([0, 2, 1, 2, 2, 2, 0])
    pos = np.array([[0, 0, 0], [1.1, 0, 0], [4, 4, 4], [4, 6.05, 4], [-4, -4, -4], [-4, -3.4, -4.3], [2.5, 0, 0]],
                   dtype=float)
    vel = rng.normal(0, 0.3, (len(typ), 3))
    F, W = H.pair_forces_on(sc, st, pos, typ, gs_box(sc.system.L), vel=vel)
    Fr, Wr = _ref_forces(sc, st, pos, typ, vel, sc.system.L)
    np.testing.assert_allclose(F, Fr, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-12)
    # HOOMD's DPD virial is conservative-only: with zero velocities both agree
    F0, W0 = H.pair_forces_on(sc, st, pos, typ, gs_box(sc.system.L))
    _, Wr0 = _ref_forces(sc, st, pos, typ, np.zeros_like(vel), sc.system.L)
    np.testing.assert_allclose(W0, Wr0, rtol=1e-10, atol=1e-12)
    assert not np.allclose(W, Wr)
    assert sysd["n_colloids"] > 0


def gs_box(L):
    import gelnet

    return gelnet.Box(L, L, L)


def _ref_forces(sc, st, pos, typ, vel, L):
    tab, prm = pair_table(sc, st)
    prm = prm.copy()
    prm[P_KT] = 0.0  # deterministic: no random force (the DPD repulsion keeps the stage's kT)
    a = build_system(sc)["a_type"]
    radii = np.asarray(a)[typ].astype(float)
    pi, pj = R.build_pairs(pos, typ, radii, np.array([L, L, L, 0.0]), tab, 0.0)
    force, vir = np.zeros_like(pos), np.zeros(6)
    R.pair_forces(pos, vel, typ, radii, pi, pj, np.array([L, L, L, 0.0]), tab, prm, 0, 0, force, vir)
    return force, vir


# ---------------------------------------------------------------------- executor through the fake
def test_run_hoomd_call_sequence(fake_hoomd, tmp_path):
    import gsd.hoomd

    h = fake_hoomd()
    sc = _implicit(output={"frame_period": 10, "log_period": 5, "checkpoint_period": 10})
    res = gs.run(sc, engine="hoomd", out=tmp_path / "run")
    calls = h.calls
    assert _names(calls, "Simulation")[0]["seed"] == 5
    st0 = _names(calls, "create_state_from_snapshot")[0]
    n = sc.system.n_colloids
    assert st0["N"] == n and st0["types"] == ["S", "L"] and st0["box"] == [16.0, 16.0, 16.0, 0.0, 0.0, 0.0]
    assert list(np.bincount(st0["typeid"])) == [sc.system.n_small, sc.system.n_large]
    runs = _names(calls, "run")
    plan = H.hoomd_plan(sc)
    total = sum(s.n_steps for s in plan.stages)
    assert sum(r["steps"] for r in runs) == total
    assert runs[0]["forces"] == ["Table"] and runs[0]["methods"] == ["Langevin"]
    assert runs[-1]["forces"] == ["Morse", "Table"]
    lang = _names(calls, "Langevin")
    assert [x["kT"] for x in lang] == [0.1, 0.1]
    # HOOMD writes only its restart file; trajectory and log are gelnet's, on the embedded engine's steps
    assert {g["filename"].rsplit("/", 1)[-1] for g in _names(calls, "write.GSD.write")} == {"restart.gsd.tmp"}
    with gsd.hoomd.open(str(res.trajectory)) as f:
        steps = [int(fr.configuration.step) for fr in f]
        assert list(f[0].particles.types) == ["S", "L"] and f[0].particles.N == n
        assert set(np.round(f[0].particles.diameter, 6)) == {2.0, 4.0}
    assert steps == sorted(set(list(range(0, total + 1, 10)) + [plan.stages[0].n_steps, total]))
    with gsd.hoomd.open(str(res.log)) as f:
        assert [int(fr.configuration.step) for fr in f][:3] == [0, 5, 10]
    assert _names(calls, "Tree") or _names(calls, "Cell")
    assert (tmp_path / "run" / "scene.toml").exists() and (tmp_path / "run" / "restart.gsd").exists()
    assert '"complete"' in (tmp_path / "run" / "run.json").read_text()
    assert res.n_colloids == n and res.n_steps == total


def test_run_hoomd_log_names_and_values(fake_hoomd, tmp_path):
    import gsd.hoomd

    fake_hoomd()
    sc = _implicit(output={"frame_period": 10, "log_period": 5, "checkpoint_period": 10})
    res = gs.run(sc, engine="hoomd", out=tmp_path / "run")
    with gsd.hoomd.open(str(res.log)) as f:
        log = f[-1].log
    want = {f"md/compute/ThermodynamicQuantities/{q}" for q in
            ("pressure_tensor", "pressure", "kinetic_temperature", "potential_energy")}
    want |= {f"gelnet/{q}" for q in ("strain", "shear_rate", "shear_stress", "stage", "kappa", "time", "momentum")}
    assert want <= set(log)
    # the fake's virial is P = (0, 1, ..., 5) with HOOMD's kinetic part; gelnet swaps in its own kinetic part
    # (the same here: no shear), so -P_xy = -1 up to the fake's zero velocities
    assert float(log["gelnet/shear_stress"][0]) == pytest.approx(-1.0)
    assert float(log["gelnet/strain"][0]) == 0.0 and np.asarray(log["gelnet/momentum"]).shape == (3,)


def test_run_hoomd_shear_with_deformer(fake_hoomd, tmp_path):
    h = fake_hoomd(deformer="deformer")
    sc = _explicit(protocol={"equilibrate": 0.002, "gelate": 0.002, "shear": {"strain": 0.0005, "rate": 0.1}},
                   output={"frame_period": 1, "log_period": 1, "checkpoint_period": 1})
    gs.run(sc, engine="hoomd", out=tmp_path / "s")
    le = _names(h.calls, "LeesEdwardsBoxDeformer")
    assert le == [{"shear_rate": 0.1, "max_tilt": 0.5}]
    integ = _names(h.calls, "Integrator")
    assert "deformer" in integ[-1] and all("deformer" not in x for x in integ[:-1])
    assert [r["methods"] for r in _names(h.calls, "run")][-1] == ["ConstantVolume"]
    assert _names(h.calls, "run")[-1]["forces"] == ["DPD", "Morse", "Table"]
    assert not _names(h.calls, "BoxShear")
    # the affine start profile u = rate y x
    sv = _names(h.calls, "State.set_snapshot")
    assert len(sv) == 1
    dpd = _names(h.calls, "DPD")
    assert dpd and all(x["kT"] == 0.1 for x in dpd)


def test_run_hoomd_deformer_attribute_variant(fake_hoomd, tmp_path):
    h = fake_hoomd(deformer="integrator_attr")
    sc = _explicit(protocol={"equilibrate": 0.001, "gelate": 0.001, "shear": {"strain": 0.0002, "rate": 0.1}})
    gs.run(sc, engine="hoomd", out=tmp_path / "s")
    assert _names(h.calls, "LeesEdwardsBoxDeformer") == [{"shear_rate": 0.1, "max_xy_tilt": 0.5}]


def test_run_hoomd_refuses(fake_hoomd, tmp_path):
    fake_hoomd()
    sh = {"equilibrate": 0.01, "gelate": 0.01, "shear": {"strain": 0.01, "rate": 0.1}}
    with pytest.raises(MissingDependencyError, match="BoxResize is not Lees-Edwards"):
        gs.run(_explicit(protocol=sh), engine="hoomd", out=tmp_path / "a")
    with pytest.raises(MissingDependencyError, match=H.NO_LUBRICATION):
        gs.run(_implicit(interactions={"lubrication": True}), engine="hoomd", out=tmp_path / "b")
    gs.run(_implicit(), engine="hoomd", out=tmp_path / "c")
    with pytest.raises(gs.SimulationError, match="already holds a run"):
        gs.run(_implicit(), engine="hoomd", out=tmp_path / "c")


def test_run_hoomd_resume_from_restart(fake_hoomd, tmp_path):
    h = fake_hoomd()
    sc = _implicit()
    out = tmp_path / "r"
    gs.run(sc, engine="hoomd", out=out)
    total = sum(s.n_steps for s in H.hoomd_plan(sc).stages)
    snap = h.Snapshot()
    snap.particles.N = sc.system.n_colloids
    snap.particles.types = ["S", "L"]
    snap.configuration.box = [16.0, 16.0, 16.0, 0.0, 0.0, 0.0]
    h.Simulation._restart, h.Simulation._restart_step = snap, 15
    (out / "restart.gsd").write_bytes(b"")  # the fake reads its state from the attributes above
    from gelnet.sim.rundir import write_status

    write_status(out, sc, "running", 15)  # as a run killed at step 15 leaves it (a finished run is not re-opened)
    h.calls.clear()
    res = gs.run(sc, engine="hoomd", out=out, resume=True)
    assert _names(h.calls, "create_state_from_gsd")[0]["filename"].endswith("restart.gsd")
    runs = _names(h.calls, "run")
    assert runs[0]["timestep"] == 15 and sum(r["steps"] for r in runs) == total - 15
    assert res.resumed and not _names(h.calls, "create_state_from_snapshot")


def test_authors_build_shears_with_box_shear(fake_hoomd, tmp_path):
    h = fake_hoomd(dpdmorse=True)
    sc = _explicit(protocol={"equilibrate": 0.002, "gelate": 0.002, "shear": {"strain": 0.0005, "rate": 0.1}},
                   output={"frame_period": 1, "log_period": 1, "checkpoint_period": 1})
    with pytest.warns(Warning, match="not Lees-Edwards"):
        gs.run(sc, engine="hoomd", out=tmp_path / "s")
    assert _names(h.calls, "BoxShear") == [{"trigger": ("Periodic", 1), "vinf": pytest.approx(0.1 * 15.0),
                                            "deltaT": 1e-3, "flip": True}]
    assert _names(h.calls, "run")[-1]["forces"] == ["DPDMorse"]


def test_authors_build_gets_dpdmorse(fake_hoomd, tmp_path):
    h = fake_hoomd(dpdmorse=True)
    sc = _implicit(interactions={"lubrication": True})
    with pytest.warns(Warning, match="fluctuation-dissipation"):
        gs.run(sc, engine="hoomd", out=tmp_path / "a")
    assert _names(h.calls, "DPDMorse") and not _names(h.calls, "Morse")
    assert _names(h.calls, "create_state_from_snapshot")[0]["types"] == ["W", "S", "L"]


# ---------------------------------------------------------------------- real HOOMD
def test_vendored_hoomd_is_installed():
    """Where the authors' wheel is vendored (CI), it must be the installed HOOMD-blue (tests/conftest.py)."""
    from conftest import HOOMD_REQUIRED

    if not HOOMD_REQUIRED:
        pytest.skip("no vendored HOOMD-blue wheel beside this checkout and GELNET_REQUIRE_HOOMD unset")
    import hoomd

    assert hoomd.version.version == "4.2.1"
    f = H.detect_features(hoomd)
    assert f.authors_dpdmorse and f.box_shear and "f_contact" in f.morse_keys and f.deformer is None


@needs_hoomd
def test_real_hoomd_two_particle_forces():
    sc = _implicit()
    st = stages(sc)[1]
    for h in (-0.005, 0.0005, 0.01, 0.05):
        pos = _two(1.0, 2.0, h)
        F, _ = H.pair_forces_on(sc, st, pos, np.array([0, 1]), gs_box(16.0), backend="stock")
        Fr, _ = _ref_forces(sc, st, pos, np.array([0, 1]), np.zeros((2, 3)), 16.0)
        np.testing.assert_allclose(F, Fr, rtol=2e-4, atol=1e-3)


@needs_hoomd
def test_real_hoomd_selftest_quick():
    from gelnet.sim import selftest

    res = selftest("hoomd", quick=True, stream=None)
    assert res.exit_code == 0, res.to_dataframe().query("not passed")
