"""The HOOMD-blue runner: a scene translated to HOOMD-blue 4.x-7.x objects, and run.

Two layers:

- :func:`hoomd_plan` (pure, no HOOMD needed): Scene -> :class:`HoomdPlan`, every number HOOMD gets (rescaled
  ``md.pair.DPD``, ``md.pair.Morse`` on the surface gap, a ``md.pair.Table`` for the stiff contact force, the
  integration method per stage, the Lees-Edwards deformer), tested here against the CM-DPD formulas and
  :func:`gelnet.sim.protocol.pair_table` (module :mod:`.hoomd_plan`).
- :func:`run_hoomd` and :func:`pair_forces_on` build the HOOMD objects from a plan (``import hoomd`` happens
  inside them, never on import of gelnet).

The HOOMD API used here was read from the glotzerlab/hoomd-blue sources (cited next to each call):

- ``hoomd/md/pair/pair.py`` (v4.x, "Copyright 2009-2024"): ``DPD(nlist, kT, default_r_cut=None)`` with
  ``params[(a, b)] = dict(A=, gamma=)`` and weight w = 1 - r/r_cut on the *centre* distance; ``Morse(nlist,
  default_r_cut=None, default_r_on=0., mode='none')`` with ``params = dict(D0=, alpha=, r0=)``,
  U = D0 [e^{-2 alpha (r - r0)} - 2 e^{-alpha (r - r0)}]; ``Table(nlist, default_r_cut=None)`` with
  ``params = dict(r_min=, U=, F=)`` on ``numpy.linspace(r_min, r_cut, len(U), endpoint=False)``, linear
  interpolation, zero force below r_min and above r_cut, ``r_cut = 0`` disables a pair.
- ``hoomd/md/nlist.py`` (v4.x): ``Cell(buffer, exclusions=('bond',), ..., default_r_cut=0.0)``, ``Tree(buffer,
  ...)`` (recommended for cutoff asymmetry > 2:1, as CM-DPD has: W-W 1, L-L 5).
- ``hoomd/md/methods/methods.py`` (v4.x): ``ConstantVolume(filter, thermostat=None)`` (NVE with the DPD
  thermostat), ``Langevin(filter, kT, tally_reservoir_energy=False, default_gamma=1.0, ...)`` with
  ``gamma[type]``; drag -gamma v (towards v = 0, not towards a streaming profile).
- ``hoomd/md/force.py`` (v4.x): ``Force.forces`` (N, 3) and ``Force.virials`` (N, 6: xx, xy, xz, yy, yz, zz)
  in tag order, virials only when ``Simulation.always_compute_pressure`` is True.
- A ``LeesEdwardsBoxDeformer(shear_rate, max_tilt=0.5)`` passed as ``hoomd.md.Integrator(dt=..., deformer=...)``
  (or set as ``Integrator.box_deformer``, with ``max_xy_tilt``), looked for in ``hoomd.md.deform``,
  ``hoomd.md.deformer`` and ``hoomd.md.box_deformer`` and detected by feature (:func:`detect_features`). Which
  HOOMD-blue release ships one is **unverified** (earlier notes here said "7.2.0, PR #2122"; no such release was
  installed to check, and the authors' 4.2.1 build has none).
- The authors' modified build 4.2.1 + procf 9ba0ee7 (vendored wheel; API from its installed docstrings, behaviour
  measured, docs/sim.md "The authors' HOOMD-blue build, measured"): ``hoomd.md.pair.DPDMorse(nlist, kT,
  default_r_cut, ..., scaled_D0, sys_kT)`` with params ``A0, gamma, D0, alpha, r0, eta, f_contact, a1, a2, rcut``
  (on the surface gap h; radii from the diameters, type id 0 = solvent with its radius zeroed);
  ``hoomd.md.pair.Morse`` with the extra ``f_contact`` and ``scaled_D0``; ``hoomd.update.BoxShear(trigger, vinf,
  deltaT, flip)``.
- Trajectory and log are written by gelnet (``_Output``) in the embedded engine's schema; ``hoomd.write.GSD.write``
  only writes the restart file.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ...errors import GelnetWarning, MissingDependencyError
from ..protocol import build_system, initial_state, stages
from ..rundir import (
    SCENE_FILE, STATUS_FILE, gsd_frame, log_entries, open_gsd, result, truncate_after, write_status,
)
from ..scene import Scene, load_scene
from .base import Engine, begin, next_multiple
from .hoomd_plan import (  # noqa: F401  (the plan's names are this engine's too)
    AUTHORS_NOTE, BACKENDS, BOXSHEAR_NOTE, ENGINE_TYPES, ETA_MAP, INSTALL_HINT, MAX_TILT, NO_LUBRICATION, RESTART,
    HoomdFeatures, HoomdPlan, StagePlan, _pairs, contact_table, detect_features, hoomd_plan, import_hoomd,
)

__all__ = ["HoomdEngine", "HoomdFeatures", "HoomdPlan", "StagePlan", "detect_features", "hoomd_plan",
           "contact_table", "run_hoomd", "pair_forces_on", "INSTALL_HINT", "NO_LUBRICATION"]


# ---------------------------------------------------------------------- building HOOMD objects
def _stage_forces(h, plan: HoomdPlan, st: StagePlan, nl, kT: float):
    """The pair-force objects of one stage (fresh objects; they share ``nl``)."""
    md = h.md
    forces = []
    if st.dpdmorse:
        # sys_kT (measured): D0 of their overlap Morse where D0 = 0 and f_contact = 0 is 10 sys_kT
        f = md.pair.DPDMorse(nlist=nl, kT=kT, default_r_cut=0.0, sys_kT=float(plan.kT_sys))
        for key in _pairs(plan.types):
            prm = st.dpdmorse.get(key)
            if prm is None:
                f.params[key] = {k: 0.0 for k in ("A0", "gamma", "D0", "alpha", "r0", "eta", "f_contact", "a1", "a2",
                                                  "rcut")}
                f.r_cut[key] = 0.0
            else:
                f.params[key] = {k: v for k, v in prm.items() if k != "r_cut"}
                f.r_cut[key] = prm["r_cut"]
        return [f]
    if st.dpd and all(p["gamma"] == 0 for p in st.dpd.values()):
        # HOOMD refuses gamma = 0 in DPD ("try using DPDConservative"): the repulsion alone, if any
        if any(p["A"] != 0 for p in st.dpd.values()):
            f = md.pair.DPDConservative(nlist=nl, default_r_cut=0.0)
            for key in _pairs(plan.types):
                prm = st.dpd.get(key)
                f.params[key] = {"A": prm["A"] if prm else 0.0}
                f.r_cut[key] = prm["r_cut"] if prm else 0.0
            forces.append(f)
    elif st.dpd:
        # hoomd/md/pair/pair.py (4.x): DPD(nlist, kT, default_r_cut=None); params A, gamma (gamma = 0 refused:
        # pairs without DPD get gamma = 1 and r_cut = 0, i.e. off)
        f = md.pair.DPD(nlist=nl, kT=kT, default_r_cut=0.0)
        for key in _pairs(plan.types):
            prm = st.dpd.get(key)
            f.params[key] = {"A": prm["A"], "gamma": prm["gamma"]} if prm else {"A": 0.0, "gamma": 1.0}
            f.r_cut[key] = prm["r_cut"] if prm else 0.0
        forces.append(f)
    if st.morse:
        f = md.pair.Morse(nlist=nl, default_r_cut=0.0, mode="none")
        for key in _pairs(plan.types):
            prm = st.morse.get(key)
            f.params[key] = ({"D0": prm["D0"], "alpha": prm["alpha"], "r0": prm["r0"]} if prm
                             else {"D0": 0.0, "alpha": 1.0, "r0": 0.0})
            if "f_contact" in plan.features.morse_keys:
                # the authors' Morse (measured): f_contact = 0 keeps the plain Morse law; it takes the gap from
                # the particle diameters (r0 ignored), which gelnet sets to 2a, so h = r - (a_i + a_j) as here
                f.params[key] = {**f.params[key], "f_contact": 0.0, "scaled_D0": False}
            f.r_cut[key] = prm["r_cut"] if prm else 0.0
        forces.append(f)
    if st.table:
        f = md.pair.Table(nlist=nl, default_r_cut=0.0)
        for key in _pairs(plan.types):
            prm = st.table.get(key)
            # "Define non-interacting potentials with params = dict(r_min=0, U=[0], F=[0]); r_cut = 0" (pair.py)
            f.params[key] = ({"r_min": prm["r_min"], "U": prm["U"], "F": prm["F"]} if prm
                             else {"r_min": 0.0, "U": np.zeros(1), "F": np.zeros(1)})
            f.r_cut[key] = prm["r_cut"] if prm else 0.0
        forces.append(f)
    return forces


def _nlist(h, plan: HoomdPlan):
    cls = getattr(h.md.nlist, plan.nlist)
    return cls(buffer=plan.buffer, exclusions=())


def _method(h, plan: HoomdPlan, st: StagePlan, kT: float):
    everyone = h.filter.All()
    if st.method == "Langevin":
        m = h.md.methods.Langevin(filter=everyone, kT=kT, default_gamma=0.0)
        for t in plan.types:
            m.gamma[t] = float(st.langevin_gamma.get(t, 0.0))
        return m
    return h.md.methods.ConstantVolume(filter=everyone, thermostat=None)


def _box_shear(h, plan: HoomdPlan, st: StagePlan):
    """The authors' ``hoomd.update.BoxShear`` for a shear stage (None for other stages or deformers)."""
    if st.deformer is None or st.deformer.get("kind") != "BoxShear":
        return None
    # measured: the tilt grows by vinf deltaT / L_y per trigger, so deltaT = dt with a trigger every step
    return h.update.BoxShear(trigger=h.trigger.Periodic(1), vinf=float(st.deformer["vinf"]), deltaT=float(plan.dt),
                             flip=bool(st.deformer["flip"]))


def _integrator(h, plan: HoomdPlan, st: StagePlan):
    md = h.md
    if st.deformer is None or st.deformer.get("kind") == "BoxShear":
        return md.Integrator(dt=plan.dt)
    f = plan.features
    modname, clsname = f.deformer.rsplit(".", 2)[-2:]
    cls = getattr(getattr(md, modname), clsname)
    deformer = cls(shear_rate=st.deformer["shear_rate"], **{f.deformer_tilt_kwarg: st.deformer["max_tilt"]})
    if f.deformer_attach == "integrator_kwarg":
        return md.Integrator(dt=plan.dt, deformer=deformer)
    integ = md.Integrator(dt=plan.dt)
    integ.box_deformer = deformer
    return integ


def _snapshot(h, plan: HoomdPlan, pos, vel, typ_names, box, image=None):
    snap = h.Snapshot()
    n = len(pos)
    snap.configuration.box = [float(box[0]), float(box[1]), float(box[2]), float(box[3]), 0.0, 0.0]
    snap.particles.N = n
    snap.particles.types = list(plan.types)
    tid = np.array([plan.types.index(t) for t in typ_names], dtype=np.uint32)
    snap.particles.typeid[:] = tid
    snap.particles.position[:] = pos
    snap.particles.velocity[:] = vel
    snap.particles.mass[:] = np.array([plan.masses[t] for t in typ_names])
    if hasattr(snap.particles, "diameter"):
        # the authors' build reads radii from diameters and takes the solvent as diameter 1 (radius 0.5)
        d = np.array([2 * plan.radii[t] for t in typ_names])
        if plan.backend == "authors-DPDMorse":
            d = np.where(d == 0, 1.0, d)
        snap.particles.diameter[:] = d
    if image is not None and hasattr(snap.particles, "image"):
        snap.particles.image[:] = image
    return snap


def _device(h, device):
    if device == "cpu":
        return h.device.CPU()
    if device == "gpu":
        return h.device.GPU()
    if hasattr(h.device, "auto_select"):
        return h.device.auto_select()
    return h.device.CPU()


def _box4(box):
    if hasattr(box, "Lx"):
        return np.array([box.Lx, box.Ly, box.Lz, box.xy], dtype=np.float64)
    b = np.asarray(box, dtype=np.float64).ravel()
    if b.size == 1:
        return np.array([b[0], b[0], b[0], 0.0])
    return np.array([b[0], b[1], b[2], b[3] if b.size > 3 else 0.0])


# ---------------------------------------------------------------------- engine interface
def pair_forces_on(scene, stage, pos, typ, box, *, vel=None, device="cpu", backend="auto"):
    """Deterministic pair forces of ``scene`` in ``stage`` on one configuration, computed by HOOMD-blue.

    Follows the engine interface (docs/sim.md): ``typ`` in gelnet's engine order (0 = S, 1 = L, 2 = W);
    kT = 0 (no random force), no Langevin terms. Runs ``Simulation.run(0)`` and sums ``Force.forces`` and
    ``Force.virials`` over the pair-force objects (``always_compute_pressure = True``).

    Returns
    -------
    forces : (N, 3) float64
    virial : (6,) float64
        xx, xy, xz, yy, yz, zz, summed over particles: HOOMD's own bookkeeping (measured on the authors' build:
        ``DPDMorse`` leaves the contact and random forces out; ``md.pair.DPD`` holds conservative + dissipative).

    Other parameters
    ----------------
    backend : {"auto", "authors", "stock"}
        As :func:`hoomd_plan`.
    """
    h = import_hoomd()
    scene = load_scene(scene)
    features = detect_features(h)
    plan = hoomd_plan(scene, features=features, backend=backend)
    st = next((s for s in plan.stages if s.name == stage.name), None)
    if st is None:
        raise ValueError(f"Stage {stage.name!r} is not a stage of scene {scene.name!r}.")
    lub = [p for p in plan.problems if "lubrication" in p or "backend" in p]
    if lub:
        raise MissingDependencyError(lub[0])
    pos = np.asarray(pos, dtype=np.float64)
    n = len(pos)
    vel = np.zeros((n, 3)) if vel is None else np.asarray(vel, dtype=np.float64)
    names = [ENGINE_TYPES[int(t)] for t in np.asarray(typ)]
    sim = h.Simulation(device=_device(h, device), seed=plan.seed)
    sim.create_state_from_snapshot(_snapshot(h, plan, pos, vel, names, _box4(box)))
    nl = _nlist(h, plan)
    forces = _stage_forces(h, plan, st, nl, 0.0)
    integ = h.md.Integrator(dt=plan.dt)
    integ.forces.extend(forces)
    integ.methods.append(h.md.methods.ConstantVolume(filter=h.filter.All(), thermostat=None))
    sim.operations.integrator = integ
    sim.always_compute_pressure = True
    sim.run(0)
    F = np.zeros((n, 3))
    W = np.zeros(6)
    for f in forces:
        F += np.asarray(f.forces, dtype=np.float64)
        v = f.virials
        if v is not None:
            W += np.asarray(v, dtype=np.float64).sum(axis=0)
    return F, W


# ---------------------------------------------------------------------- executor
class _Output:
    """gelnet's own trajectory/log writer for a HOOMD run: the embedded engine's frames and log keys.

    HOOMD's ``write.GSD`` on the authors' build writes no ``particles/diameter`` (measured), and its
    ``pressure_tensor`` keeps the streaming velocity under shear; this writer takes HOOMD's state and
    virial and writes what the embedded engine writes: types in gelnet's order (S, L[, W]), diameters 2a, the
    kinetic part of the pressure tensor and the temperature from v - rate y x (3N - 3 degrees of freedom).
    """

    def __init__(self, plan: HoomdPlan, scene: Scene, sim, thermo, sysd, out: Path, mode: str):
        self.plan, self.scene, self.sim, self.thermo, self.sysd = plan, scene, sim, thermo, sysd
        self.bounds = np.cumsum([0] + [s.n_steps for s in plan.stages])
        self.gsd = open_gsd(out / scene.output.gsd, mode)
        self.log = open_gsd(out / scene.output.log, mode)
        self.last_frame = self.last_log = -1
        # the authors' DPDMorse leaves its contact force out of the virial (measured, docs/sim.md): the writer adds
        # it back, computed from the same positions by the embedded engine's kernels (the contact term is a
        # function of the positions alone, so this is the virial HOOMD's own forces have)
        self.add_contact = plan.backend == "authors-DPDMorse" and scene.interactions.contact
        self.gstages = {s.name: s for s in stages(scene)}

    def stage_index(self, step):
        k = int(np.searchsorted(self.bounds, step, side="right") - 1)
        return min(max(k, 0), len(self.plan.stages) - 1)

    def strain(self, step):
        total = 0.0
        for k, s in enumerate(self.plan.stages):
            lo, hi = self.bounds[k], self.bounds[k + 1]
            total += s.rate * self.plan.dt * max(0, min(step, hi) - lo)
        return total

    def _frame(self, with_particles: bool):
        step = int(self.sim.timestep)
        snap = self.sim.state.get_snapshot()
        box = np.asarray(snap.configuration.box, dtype=np.float64)
        pos = np.asarray(snap.particles.position, dtype=np.float64)
        vel = np.asarray(snap.particles.velocity, dtype=np.float64)
        m = self.sysd["mass"]
        k = self.stage_index(step)
        # a step that ends a stage belongs to it (the embedded engine logs its last frame with that stage)
        if k and step == self.bounds[k]:
            k -= 1
        st = self.plan.stages[k]
        rate = st.rate
        V = float(box[0] * box[1] * box[2])
        kin_h = np.einsum("i,ia,ib->ab", m, vel, vel)
        u = vel.copy()
        u[:, 0] -= rate * pos[:, 1]
        kin_g = np.einsum("i,ia,ib->ab", m, u, u)
        six = lambda t: np.array([t[0, 0], t[0, 1], t[0, 2], t[1, 1], t[1, 2], t[2, 2]])  # noqa: E731
        P_h = np.asarray(self.thermo.pressure_tensor, dtype=np.float64)
        P = P_h + (six(kin_g) - six(kin_h)) / V  # HOOMD's virial, gelnet's kinetic part
        if self.add_contact:
            P = P + self.contact_virial(st.name, pos, box) / V
        T = float(np.einsum("i,ia,ia->", m, u, u) / max(3 * len(m) - 3, 1))
        log = log_entries(P=P, T=T, potential_energy=float(self.thermo.potential_energy), strain=self.strain(step),
                          rate=rate, stage=k, kappa=st.kappa, time=step * self.plan.dt,
                          momentum=(m[:, None] * vel).sum(axis=0))
        if not with_particles:
            return gsd_frame(step, [float(b) for b in box], log)
        return gsd_frame(step, [float(b) for b in box], log, sysd=self.sysd, pos=pos, vel=vel,
                         image=np.asarray(snap.particles.image, dtype=np.int32))

    def contact_virial(self, stage_name, pos, box):
        """The contact repulsion's virial (6,) over the colloid pairs of ``pos`` (HOOMD order, not divided by V)."""
        from ...box import Box
        from .embedded import pair_forces_on as embedded_forces

        typ = np.asarray(self.sysd["typ"])
        col = typ < 2  # S, L: the contact term acts between colloids only
        b = Box(float(box[0]), float(box[1]), float(box[2]), xy=float(box[3]))
        _, W = embedded_forces(self.scene, self.gstages[stage_name], pos[col], typ[col], b, terms="contact")
        return W

    def write(self, *, frame: bool, log: bool):
        step = int(self.sim.timestep)
        frame = frame and step != self.last_frame
        log = log and step != self.last_log
        if not (frame or log):
            return
        fr = self._frame(with_particles=frame)
        if frame:
            self.gsd.append(fr)
            self.last_frame = step
        if log:
            self.log.append(gsd_frame(fr.configuration.step, fr.configuration.box, fr.log))
            self.last_log = step

    def flush(self):
        self.gsd.flush()
        self.log.flush()

    def close(self):
        self.gsd.close()
        self.log.close()


def _checkpoint(h, sim, out: Path) -> None:
    """HOOMD's own restart file, written to a temporary name and moved into place (a kill leaves one whole file)."""
    tmp = out / (RESTART + ".tmp")
    h.write.GSD.write(state=sim.state, filename=str(tmp), filter=h.filter.All(), mode="wb")
    os.replace(tmp, out / RESTART)


def _restore_diameters(sim, plan: HoomdPlan, typ_names) -> None:
    """Put the diameters back after ``create_state_from_gsd``: HOOMD's GSD files on the authors' build carry none
    (measured), and their ``DPDMorse`` reads the radii from the diameters."""
    snap = sim.state.get_snapshot()
    if not hasattr(snap.particles, "diameter"):
        return
    d = np.array([2 * plan.radii[t] for t in typ_names])
    if plan.backend == "authors-DPDMorse":
        d = np.where(d == 0, 1.0, d)
    snap.particles.diameter[:] = d
    sim.state.set_snapshot(snap)


def _advance(sim, n: int) -> None:
    """``n`` steps, the virial computed on the last one only (the writers need it; HOOMD skips it otherwise)."""
    if n > 1:
        sim.always_compute_pressure = False
        sim.run(n - 1)
    sim.always_compute_pressure = True
    sim.run(1)


class _HoomdRun:
    """One HOOMD-blue run: the Simulation, gelnet's writer and the stage loop (HOOMD owns the step counter)."""

    def __init__(self, h, scene: Scene, plan: HoomdPlan, out: Path, *, device: str, progress: bool):
        self.h, self.scene, self.plan, self.out, self.progress = h, scene, plan, out, progress
        self.sysd = build_system(scene)  # the embedded engine's types, masses and placement
        self.typ_names = [ENGINE_TYPES[int(t)] for t in self.sysd["typ"]]
        self.sim = h.Simulation(device=_device(h, device), seed=plan.seed)
        self.output = None
        self.shear_updaters = []

    def start(self, resume: bool) -> tuple[int, bool]:
        """A fresh state from gelnet's placement, or HOOMD's restart file; returns (step, resumed)."""
        h, sim, out, scene = self.h, self.sim, self.out, self.scene
        restart = out / RESTART
        if begin(out, scene, resume, restart, out / STATUS_FILE):
            sim.create_state_from_gsd(filename=str(restart))
            _restore_diameters(sim, self.plan, self.typ_names)
            step0 = int(sim.timestep)
            truncate_after(out / scene.output.gsd, step0)
            truncate_after(out / scene.output.log, step0)
            mode, resumed = "a", True
        else:
            scene.write(out / SCENE_FILE)
            L = scene.system.L
            pos, vel = initial_state(scene, self.sysd)
            sim.create_state_from_snapshot(_snapshot(h, self.plan, pos, vel, self.typ_names, np.array([L, L, L, 0.0])))
            step0, mode, resumed = 0, "w", False
        thermo = h.md.compute.ThermodynamicQuantities(filter=h.filter.All())
        sim.operations.computes.append(thermo)
        self.output = _Output(self.plan, scene, sim, thermo, self.sysd, out, mode)
        self.nl = _nlist(h, self.plan)
        return step0, resumed

    def enter_stage(self, k: int) -> None:
        """The stage's integrator, forces, method and shear updater (also on resuming inside the stage)."""
        h, sim, plan = self.h, self.sim, self.plan
        st = plan.stages[k]
        entering = sim.timestep == int(self.output.bounds[k])
        if entering and st.rate and not (k and plan.stages[k - 1].rate == st.rate):
            # the solvent is taken to be in steady shear from the start (as the embedded engine)
            snap = sim.state.get_snapshot()
            prev = plan.stages[k - 1].rate if k else 0.0
            snap.particles.velocity[:, 0] += (st.rate - prev) * snap.particles.position[:, 1]
            sim.state.set_snapshot(snap)
        integ = _integrator(h, plan, st)
        integ.forces.extend(_stage_forces(h, plan, st, self.nl, st.kT))
        integ.methods.append(_method(h, plan, st, st.kT))
        sim.operations.integrator = integ
        for u in self.shear_updaters:
            sim.operations.updaters.remove(u)
        self.shear_updaters = [u for u in (_box_shear(h, plan, st),) if u is not None]
        for u in self.shear_updaters:
            sim.operations.updaters.append(u)
        if sim.timestep == 0:
            sim.always_compute_pressure = True
            sim.run(0)
            self.output.write(frame=True, log=True)

    def loop(self, step0: int) -> float:
        """Every stage to its end: output and checkpoint periods as :func:`.base.stage_loop`; returns wall s."""
        sim, output, o = self.sim, self.output, self.scene.output
        t0 = time.perf_counter()
        bounds = output.bounds
        total = int(bounds[-1])
        last_print = t0
        for k, st in enumerate(self.plan.stages):
            hi = int(bounds[k + 1])
            if sim.timestep >= hi:
                continue
            self.enter_stage(k)
            fp = o.shear_frame_period if (st.rate and o.shear_frame_period) else o.frame_period
            lp = o.shear_log_period if (st.rate and o.shear_log_period) else o.log_period
            cp = o.checkpoint_period
            while sim.timestep < hi:
                step = int(sim.timestep)
                nxt = min(hi, next_multiple(step, fp), next_multiple(step, lp), next_multiple(step, cp),
                          step + 5000)
                _advance(sim, nxt - step)
                output.write(frame=nxt % fp == 0, log=nxt % lp == 0)
                if nxt % cp == 0 and nxt < hi:
                    output.flush()
                    _checkpoint(self.h, sim, self.out)
                now = time.perf_counter()
                if self.progress and now - last_print > 2.0:
                    last_print = now
                    rate = (sim.timestep - step0) / max(now - t0, 1e-9)
                    eta = (total - sim.timestep) / max(rate, 1e-9)
                    who = f"gelnet simulate hoomd {self.scene.name} seed {self.scene.protocol.seed}"
                    print(f"[{who}] {st.name:<11s} step {sim.timestep:>9d}/{total} "
                          f"{rate:8.0f} steps/s ETA {int(eta) // 60}:{int(eta) % 60:02d}", file=sys.stderr,
                          flush=True)
            output.write(frame=True, log=True)  # every stage end, as the embedded engine
            output.flush()
            _checkpoint(self.h, sim, self.out)
        return time.perf_counter() - t0


class HoomdEngine(Engine):
    """The HOOMD-blue engine (conda-forge, or the authors' build with ``DPDMorse``)."""

    name = "hoomd"
    checkpoint = RESTART
    options = ("device", "backend")
    missing = f"HOOMD-blue is missing. {INSTALL_HINT}"

    def require(self) -> None:
        import_hoomd()

    def prepare(self, scene: Scene, *, device: str = "auto", backend: str = "auto"):
        h = import_hoomd()
        plan = hoomd_plan(scene, features=detect_features(h), backend=backend)
        if plan.problems:
            raise MissingDependencyError(" ".join(plan.problems))
        if plan.backend == "authors-DPDMorse" and scene.interactions.lubrication and any(s.kT > 0 for s in plan.stages):
            warnings.warn(AUTHORS_NOTE, GelnetWarning, stacklevel=4)  # their lubrication noise breaks FDT
        if any(s.deformer and s.deformer.get("kind") == "BoxShear" and not s.deformer.get("requested")
               for s in plan.stages):
            warnings.warn(BOXSHEAR_NOTE, GelnetWarning, stacklevel=4)  # Lees-Edwards asked for, BoxShear given
        return {"h": h, "plan": plan, "device": device}

    def execute(self, scene: Scene, out: Path, setup, *, resume: bool, progress: bool):
        r = _HoomdRun(setup["h"], scene, setup["plan"], out, device=setup["device"], progress=progress)
        step0, resumed = r.start(resume)
        write_status(out, scene, "running", step0)
        try:
            wall = r.loop(step0)
        finally:
            r.output.close()
        step = int(r.sim.timestep)
        write_status(out, scene, "complete", step, wall=wall)
        return result(scene, out, n_particles=len(r.typ_names), n_colloids=r.sysd["n_colloids"], n_steps=step,
                      wall=wall, steps_run=step - step0, resumed=resumed)

    def pair_forces_on(self, scene, stage, pos, typ, box, *, vel=None, **options):
        return pair_forces_on(scene, stage, pos, typ, box, vel=vel, **options)


def run_hoomd(scene, *, out, resume: bool = False, progress: bool = False, device: str = "auto",
              backend: str = "auto"):
    """Run a scene with HOOMD-blue: same protocol, run directory and GSD files as the embedded engine.

    Parameters
    ----------
    scene : Scene, dict, shipped scene name or TOML path
    out : path
        Run directory: scene.toml, trajectory.gsd / log.gsd (written by gelnet from HOOMD's state, the embedded
        engine's schema: types S, L[, W], diameters, ``md/compute/ThermodynamicQuantities/{pressure_tensor,
        pressure, kinetic_temperature, potential_energy}`` and ``gelnet/{strain, shear_rate, shear_stress, stage,
        kappa, time, momentum}``), restart.gsd (HOOMD's own, rewritten every ``checkpoint_period`` and at each
        stage end) and run.json.
    resume : bool
        Continue from restart.gsd (``Simulation.create_state_from_gsd``); frames after its step are dropped.
    progress : bool
        Progress and ETA on stderr.
    device : {"auto", "cpu", "gpu"}
    backend : {"auto", "authors", "stock"}
        As :func:`hoomd_plan` (default: the authors' ``DPDMorse`` where their build is installed).

    Returns
    -------
    SimulationResult

    Raises
    ------
    MissingDependencyError
        HOOMD-blue is missing (it is not on PyPI), or the scene needs what the installed HOOMD cannot do
        (lubrication without the authors' build; shear without a Lees-Edwards deformer or ``BoxShear``; shear of
        the implicit solvent).
    SimulationError
        Existing output without ``resume``.

    Warns
    -----
    GelnetWarning
        On the authors' build: a lubricated scene at kT > 0 (their lubrication noise breaks
        fluctuation-dissipation) and a shear stage (their ``BoxShear`` is not Lees-Edwards); both measured.

    Notes
    -----
    The start is gelnet's own :func:`~gelnet.sim.random_placement` with the embedded engine's random stream, so
    both engines start from the same configuration. HOOMD's noise differs (its own counter-based RNG, seed
    reduced to 16 bits). Frames and logs fall on the same steps as the embedded engine's (multiples of the
    periods, every stage end, step 0). The pressure tensor is HOOMD's virial with gelnet's kinetic part (the
    streaming velocity removed); which pair forces HOOMD's virial holds is in docs/sim.md.
    """
    return HoomdEngine().run(scene, out=out, resume=resume, progress=progress, device=device, backend=backend)
