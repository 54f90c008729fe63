"""What every engine derives from a scene: the stages, the particles, the pair table, the start.

One description of the CM-DPD law for all engines: the embedded engine runs :func:`pair_table`, the LAMMPS and
HOOMD translations (:mod:`.engines.lammps_script`, :mod:`.engines.hoomd_plan`) read it, and every engine starts
from :func:`initial_state` (so all engines start from the same configuration). Pure numpy: no engine is imported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kernels_meta import (
    NPRM, NTAB, P_CRANGE, P_DT, P_HMIN, P_KAPPA, P_KT, P_LE, T_A, T_FC, T_GAMMA, T_LUB, T_LUBCUT, T_MCUT, T_MORSE, T_RCC,
    T_RCD, T_RCUT,
)
from ._placement import random_placement
from .scene import Scene

__all__ = ["Stage", "stages", "build_system", "pair_table", "contact_stability", "initial_state", "place_solvent",
           "start_frame"]


@dataclass(frozen=True)
class Stage:
    """One stage of a protocol as the engine runs it."""

    name: str
    n_steps: int
    kT: float
    D0: float
    kappa: float
    rate: float
    #: "lees-edwards" or "boxshear" (the authors' HOOMD BoxShear: see :class:`~gelnet.sim.Shear`)
    deformer: str = "lees-edwards"


def stages(scene: Scene) -> list[Stage]:
    """The protocol as a list of stages: equilibrate (D0 = 0), gelate, [quench], [relax], [shear]."""
    p, ia = scene.protocol, scene.interactions
    dt = p.dt
    kT, kappa = ia.kT, ia.kappa
    D0_kT = ia.D0_kT
    out = [
        Stage("equilibrate", int(round(p.equilibrate / dt)), kT, 0.0, kappa, 0.0),
        Stage("gelate", int(round(p.gelate / dt)), kT, D0_kT * kT, kappa, 0.0),
    ]
    if p.quench is not None:
        kT = p.quench.kT if p.quench.kT is not None else kT
        kappa = p.quench.kappa if p.quench.kappa is not None else kappa
        out.append(Stage("quench", int(round(p.quench.time / dt)), kT, D0_kT * ia.kT, kappa, 0.0))
    if p.shear is not None:
        kappa = p.shear.kappa if p.shear.kappa is not None else kappa
        rate = scene.shear_rate
        if p.shear.relax > 0:
            # the gel re-equilibrates at the shear's kappa before the flow starts (issue 14)
            out.append(Stage("relax", int(round(p.shear.relax / dt)), kT, D0_kT * ia.kT, kappa, 0.0))
        out.append(Stage("shear", int(math.ceil(p.shear.strain / (rate * dt) - 1e-9)), kT, D0_kT * ia.kT, kappa, rate,
                         p.shear.deformer))
    return out


def build_system(scene: Scene) -> dict:
    """Types, radii, masses and Stokes frictions of the scene's particles (before placement).

    Returns a dict with ``types`` (names), ``typ`` (N,) int64, ``radii``, ``mass``, ``zeta`` (N,) float64 and
    ``n_colloids``. Colloids come first (small, then large), solvent beads ("W") last.
    """
    sy, ia = scene.system, scene.interactions
    ns, nl = sy.n_small, sy.n_large
    types = ["S", "L"]
    typ = np.r_[np.zeros(ns, np.int64), np.ones(nl, np.int64)]
    a_type = [sy.a_small, sy.a_large]
    nw = 0
    if scene.fidelity == "explicit":
        types.append("W")
        v_col = 4 / 3 * math.pi * (ns * sy.a_small**3 + nl * sy.a_large**3)
        nw = int(round(sy.rho * (sy.volume - v_col)))
        typ = np.r_[typ, np.full(nw, 2, np.int64)]
        a_type.append(0.0)
    radii = np.asarray(a_type)[typ]
    mass = np.where(typ == 2, sy.solvent_mass, sy.rho * 4 / 3 * np.pi * radii**3)
    if scene.fidelity == "implicit":
        zeta = 6 * np.pi * ia.eta0 * radii
    else:
        zeta = np.zeros(len(typ))
    return {"types": types, "typ": typ, "radii": radii.astype(np.float64), "mass": mass.astype(np.float64),
            "zeta": zeta.astype(np.float64), "n_colloids": ns + nl, "a_type": np.asarray(a_type)}


def pair_table(scene: Scene, stage: Stage) -> tuple[np.ndarray, np.ndarray]:
    """The (NTAB, T, T) pair table and (NPRM,) scalars of a stage (see _kernels for the layout)."""
    sy, ia = scene.system, scene.interactions
    explicit = scene.fidelity == "explicit"
    a = [sy.a_small, sy.a_large] + ([0.0] if explicit else [])
    nt = len(a)
    tab = np.zeros((NTAB, nt, nt))
    rc = ia.dpd_rc
    for ti in range(nt):
        for tj in range(nt):
            ai, aj = a[ti], a[tj]
            colloid_pair = ai > 0 and aj > 0
            cuts = [0.0]
            if colloid_pair:
                if ia.morse and stage.D0 > 0:
                    tab[T_MORSE, ti, tj] = stage.D0 * (ai + aj) / 2
                    tab[T_MCUT, ti, tj] = ia.morse_cutoff / stage.kappa
                    cuts.append(tab[T_MCUT, ti, tj])
                if ia.contact and ia.contact_fc_kT > 0:
                    tab[T_FC, ti, tj] = ia.contact_fc_kT * ia.kT * ((ai + aj) / 2) ** 3
                    cuts.append(ia.contact_range)
                if ia.lubrication:
                    tab[T_LUB, ti, tj] = 3 * np.pi / 8 * ia.eta0 * (ai + aj) ** 2
                    tab[T_LUBCUT, ti, tj] = ia.lubrication_cutoff
                    cuts.append(ia.lubrication_cutoff)
                if ia.dpd and ia.dpd_gamma > 0:
                    tab[T_GAMMA, ti, tj] = ia.dpd_gamma
                    tab[T_RCD, ti, tj] = rc
                    cuts.append(rc)
            elif ia.dpd:
                ac = max(ai, aj)  # 0 for solvent-solvent
                rsc = (rc**3 + ac**3) ** (1 / 3)
                hc = rsc - ac  # cutoff on h: r_c for W-W, r_sc - a for colloid-W
                tab[T_A, ti, tj] = ia.dpd_A_kT * stage.kT / rsc
                tab[T_RCC, ti, tj] = hc
                tab[T_GAMMA, ti, tj] = ia.dpd_gamma
                tab[T_RCD, ti, tj] = hc
                cuts.append(hc)
            tab[T_RCUT, ti, tj] = max(cuts)
    prm = np.zeros(NPRM)
    prm[P_KAPPA] = stage.kappa
    prm[P_CRANGE] = ia.contact_range
    prm[P_HMIN] = ia.lubrication_hmin
    prm[P_KT] = stage.kT
    prm[P_DT] = scene.protocol.dt
    prm[P_LE] = 0.0 if stage.deformer == "boxshear" else 1.0
    return tab, prm


def initial_state(scene: Scene, sysd: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Seeded start of a run: positions (N, 3) and velocities (N, 3), the same for every engine.

    Colloids by :func:`~gelnet.sim.random_placement` (``protocol.seed``), solvent beads on a jittered lattice
    (:func:`place_solvent`), then Maxwell-Boltzmann velocities at the scene's kT with the centre-of-mass
    momentum removed, all from one random stream. With ``protocol.start`` the colloids come from that file
    (:func:`start_frame`), with its velocities where it has them (the beads then carry the opposite momentum).
    """
    sysd = build_system(scene) if sysd is None else sysd
    rng = np.random.default_rng(scene.protocol.seed)
    n = len(sysd["typ"])
    nc = sysd["n_colloids"]
    L = scene.system.L
    pos = np.empty((n, 3))
    start = None
    if scene.protocol.start is not None:
        start = start_frame(scene, sysd)
        pos[:nc] = start.positions
    else:
        pos[:nc] = random_placement(L, sysd["radii"][:nc], min_gap=scene.system.min_gap, seed=rng)
    if n > nc:
        pos[nc:] = place_solvent(pos[:nc], sysd["radii"][:nc], n - nc, L, rng)
    m = sysd["mass"]
    vel = rng.standard_normal((n, 3)) * np.sqrt(scene.interactions.kT / m)[:, None]
    if start is not None and start.velocities is not None:
        # the colloids keep the file's velocities; the new beads (if any) take up the total momentum
        vel[:nc] = start.velocities
        if n > nc:
            vel[nc:] -= (m[:, None] * vel).sum(axis=0) / m[nc:].sum()
        return pos, vel
    vel -= (m[:, None] * vel).sum(axis=0) / m.sum()
    return pos, vel


def start_frame(scene: Scene, sysd: dict | None = None):
    """The colloids a run starts from when ``scene.protocol.start`` names a file: a :class:`gelnet.Frame` with the
    scene's colloids, wrapped into its box, float64; errors say what does not match."""
    from pathlib import Path

    from .. import io
    from ..errors import InvalidInputError

    sysd = build_system(scene) if sysd is None else sysd
    p = scene.protocol
    where = f"protocol.start of scene {scene.name!r}"
    path = Path(p.start)
    if not path.is_file():
        raise InvalidInputError(f"The {where} names {str(path)!r}, which is not a file. Give the path of a "
                                "trajectory (e.g. a gelnet run's trajectory.gsd); a relative path is taken from the "
                                f"current directory ({Path.cwd()}).")
    with io.open(path) as t:
        k = p.start_frame
        if not -len(t) <= k < len(t):
            raise InvalidInputError(f"The {where}: start_frame = {k}, but {path} has {len(t)} frames.")
        fr = t[k]
    nc = sysd["n_colloids"]
    L = scene.system.L
    radii = np.asarray(sysd["radii"][:nc], dtype=np.float64)
    if fr.n_particles != nc:
        raise InvalidInputError(
            f"The {where}: frame {k} of {path} has {fr.n_particles} colloids, the scene {nc} "
            f"({scene.system.n_small} small + {scene.system.n_large} large). Start from a trajectory of the same "
            "system (same L, phi, large_fraction and radii).")
    if fr.radii is None or not np.allclose(fr.radii, radii, rtol=1e-5, atol=1e-6):
        raise InvalidInputError(
            f"The {where}: the radii of frame {k} of {path} are not the scene's colloids in its order "
            f"(small a = {scene.system.a_small:g} first, then large a = {scene.system.a_large:g}). Start from a "
            "trajectory of the same system.")
    b = fr.box
    if not all(b.periodic) or any(abs(x) > 1e-9 for x in (b.xy, b.xz, b.yz)) or not np.allclose(
            [b.Lx, b.Ly, b.Lz], L, rtol=1e-6):
        raise InvalidInputError(
            f"The {where}: frame {k} of {path} is in {b!r}, not the scene's periodic cube of side L = {L:g} "
            "(a sheared frame cannot be a start: its tilt is not zero).")
    x = np.asarray(fr.positions, dtype=np.float64)
    x = x - L * np.floor(x / L + 0.5)
    v = None if fr.velocities is None else np.asarray(fr.velocities, dtype=np.float64)
    return fr.replace(positions=x, velocities=v)


def place_solvent(colloid_pos, colloid_radii, n, L, rng):
    """``n`` solvent beads on a jittered simple-cubic lattice outside every colloid.

    Random (ideal-gas) bead positions carry ~3 kT per bead of excess DPD repulsion at rho = 3 and
    A = 25 kT, which heats the fluid for several time units; lattice sites start near the fluid's
    energy. Sites inside colloids are dropped and ``n`` of the rest chosen at random.
    """
    from scipy.spatial import cKDTree

    free = 1.0 - float(np.sum(4 / 3 * np.pi * colloid_radii**3)) / L**3
    # ~80 % of the sites filled: vacancies and jitter keep it disordered, and its DPD energy is close to the
    # equilibrium fluid's at rho = 3, A = 25 kT (a full lattice is lower and melts slowly, cooling the fluid)
    m = int(np.ceil((n / (0.8 * max(free, 1e-3))) ** (1 / 3)))
    while True:
        g = (np.arange(m) + 0.5) / m * L - L / 2
        sites = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
        ok = np.ones(len(sites), bool)
        if len(colloid_pos):
            tree = cKDTree(np.mod(sites + L / 2, L), boxsize=L)
            for c, a in zip(colloid_pos, colloid_radii):
                for k in tree.query_ball_point(np.mod(c + L / 2, L), a):
                    ok[k] = False
        sites = sites[ok]
        if len(sites) >= n:
            break
        m += 1
    pick = np.sort(rng.choice(len(sites), size=n, replace=False))
    jitter = (rng.random((n, 3)) - 0.5) * 0.3 * (L / m)
    out = sites[pick] + jitter
    return out - L * np.floor(out / L + 0.5)


def contact_stability(scene: Scene) -> float:
    r"""The largest Verlet stability number omega dt of the contact repulsion over the scene's colloid pairs.

    omega = sqrt(k_max / mu) with k_max = 3 f_c s^3 / delta_c (the stiffness just inside the contact range,
    s = (a_i + a_j)/2) and mu the pair's reduced mass. Velocity Verlet is stable for omega dt < 2; the paper's
    dt = 1e-3 gives 0.95 (small-large pairs). Returns 0 when the contact term is off.
    """
    ia, sy = scene.interactions, scene.system
    if not ia.contact or ia.contact_fc_kT == 0:
        return 0.0
    radii = [a for a, n in ((sy.a_small, sy.n_small), (sy.a_large, sy.n_large)) if n]
    worst = 0.0
    for ai in radii:
        for aj in radii:
            k = 3 * ia.contact_fc_kT * ia.kT * ((ai + aj) / 2) ** 3 / ia.contact_range
            mi, mj = sy.colloid_mass(ai), sy.colloid_mass(aj)
            worst = max(worst, math.sqrt(k * (mi + mj) / (mi * mj)) * scene.protocol.dt)
    return worst
