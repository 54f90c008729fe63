"""Pure translation of a gelnet scene and stage into LAMMPS commands (no LAMMPS import; unit-testable).

The CM-DPD law acts on the surface gap h = r - D with D = a_i + a_j. LAMMPS's stock styles act on the centre
distance r, so every term is re-expressed in r:

* Morse on h is ``pair_style morse`` with r0 = D, alpha = kappa, D0 = U0_ij, cutoff D + morse_cutoff / kappa
  (exact).
* DPD on h with cutoff r_c,h is ``pair_style dpd`` with the cutoff R = D + r_c,h: its weight 1 - r/R equals
  (r_c,h / R)(1 - h / r_c,h) = w / s with s = R / r_c,h, so A' = s A, gamma' = s^2 gamma and sigma' = s sigma
  (sigma'^2 = 2 kT gamma' keeps fluctuation-dissipation) reproduce A w, gamma w^2 and sigma w for every r < R
  (exact, overlaps included).
* The stiff contact repulsion is ``pair_style lepton`` with its exact energy
  f_c s^3 [(1 - step(h)) (delta/4 - h + h^2/2) + step(h) (delta/4)(1 - h/delta)^4], cutoff D + delta; lepton
  differentiates it analytically, so the force is exact.
* Squeeze lubrication has no polydisperse pair style in LAMMPS: a scene that asks for it raises, unless the
  caller passes ``drop_lubrication=True`` ("CM-DPD without squeeze lubrication").

Everything is derived from :func:`gelnet.sim.protocol.pair_table`, the table the embedded engine integrates,
so both engines read one description of the law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import InvalidInputError
from .._kernels_meta import P_CRANGE, P_KAPPA, T_A, T_FC, T_GAMMA, T_LUB, T_MCUT, T_MORSE, T_RCC, T_RCD
from ..protocol import build_system, pair_table

__all__ = ["PairTerms", "pair_terms", "pair_commands", "box_commands", "setup_commands", "langevin_damping",
           "stage_fix_commands", "contact_table_text", "NO_LUBRICATION"]

NO_LUBRICATION = "CM-DPD without squeeze lubrication"


class LubricationUnsupportedError(InvalidInputError):
    """The scene asks for squeeze lubrication, which the LAMMPS engine cannot express."""


@dataclass(frozen=True)
class PairTerms:
    """The LAMMPS coefficients of one type pair (LAMMPS type ids are gelnet's + 1).

    ``dpd`` = (A', gamma', R) or None; ``morse`` = (D0, alpha, r0, cutoff) or None; ``contact`` = (lepton
    expression, cutoff) or None. ``rescale`` is s = R / r_c,h of the DPD term (1 without it).
    """

    ti: int
    tj: int
    offset: float
    dpd: tuple | None
    morse: tuple | None
    contact: tuple | None
    rescale: float = 1.0


def _num(x: float) -> str:
    """Shortest round-trip text of a float (LAMMPS parses it with strtod: exact)."""
    return repr(float(x))


def contact_expression(fc: float, offset: float, delta: float) -> str:
    """Lepton energy of the contact repulsion on h = r - offset (exact integral of the force law)."""
    F, D, d = _num(fc), _num(offset), _num(delta)
    h = f"(r-{D})"
    return (f"{F}*((1-step({h}))*({d}/4-{h}+{h}^2/2)+step({h})*({d}/4)*(1-{h}/{d})^4)")


def pair_terms(scene, stage, *, drop_lubrication: bool = False) -> list[PairTerms]:
    """Per type pair (ti <= tj), the LAMMPS terms that reproduce the stage's CM-DPD law.

    Raises
    ------
    LubricationUnsupportedError
        When the stage's law has squeeze lubrication and ``drop_lubrication`` is False.
    InvalidInputError
        When a pair's DPD conservative and dissipative cutoffs differ (one LAMMPS ``dpd`` term has one cutoff).
    """
    tab, prm = pair_table(scene, stage)
    a = build_system(scene)["a_type"]
    nt = tab.shape[1]
    if np.any(tab[T_LUB] != 0) and not drop_lubrication:
        raise LubricationUnsupportedError(
            f"The LAMMPS engine runs {NO_LUBRICATION}: LAMMPS has no pair style for squeeze lubrication between "
            "polydisperse colloids. Set interactions.lubrication = false, pass drop_lubrication=True "
            "(--drop-lubrication) to run without it, or use the embedded engine."
        )
    out = []
    for ti in range(nt):
        for tj in range(ti, nt):
            D = float(a[ti] + a[tj])
            dpd = morse = contact = None
            s = 1.0
            A, g = tab[T_A, ti, tj], tab[T_GAMMA, ti, tj]
            if A != 0 or g != 0:
                rcc, rcd = tab[T_RCC, ti, tj], tab[T_RCD, ti, tj]
                if A != 0 and g != 0 and not math.isclose(rcc, rcd, rel_tol=1e-12):
                    raise InvalidInputError(
                        f"LAMMPS's dpd style has one cutoff per pair; types {ti},{tj} have a conservative cutoff "
                        f"{rcc:g} and a dissipative cutoff {rcd:g} on h."
                    )
                rch = rcd if g != 0 else rcc
                R = D + rch
                s = R / rch
                dpd = (s * A, s * s * g, R)
            if tab[T_MORSE, ti, tj] != 0:
                kap = prm[P_KAPPA]
                morse = (float(tab[T_MORSE, ti, tj]), float(kap), D, D + float(tab[T_MCUT, ti, tj]))
            if tab[T_FC, ti, tj] != 0:
                dc = float(prm[P_CRANGE])
                contact = (contact_expression(tab[T_FC, ti, tj], D, dc), D + dc)
            out.append(PairTerms(ti, tj, D, dpd, morse, contact, s))
    return out


TABLE_POINTS = 120001
TABLE_DEPTH = 0.03


def contact_table_text(scene, stage, *, points: int = TABLE_POINTS, depth: float = TABLE_DEPTH,
                       drop_lubrication: bool = False) -> str | None:
    """LAMMPS ``pair_style table`` file of the contact repulsion (one section per colloid type pair), or None.

    Each section ``CONTACT_i_j`` holds ``points`` entries uniform in r^2 (keyword RSQ) from h = -depth to
    h = delta with the exact energy and force. With ``pair_style table linear points`` and the section's
    outer value as cutoff, LAMMPS uses these numbers as they are (no spline resampling) and interpolates
    linearly in r^2; the interpolation error of the cubic near-contact force is <= 0.75 f_c s^3 (dr/delta)^2
    (dr ~ (depth + delta)/points: 5e-8 relative at the defaults), and the linear overlap branch is exact to
    O(dr^2 / r). Pairs closer than h = -depth stop LAMMPS ("Pair distance < table inner cutoff").
    """
    terms = [t for t in pair_terms(scene, stage, drop_lubrication=drop_lubrication) if t.contact]
    if not terms:
        return None
    tab, prm = pair_table(scene, stage)
    dc = float(prm[P_CRANGE])
    lines = ["# gelnet CM-DPD contact repulsion f_c s^3 (1 - h/delta)^3 (0 < h < delta), f_c s^3 (1 - h) (h <= 0)", ""]
    for t in terms:
        F = float(tab[T_FC, t.ti, t.tj])
        D = t.offset
        rlo, rhi = D - depth, D + dc
        r2 = np.linspace(rlo * rlo, rhi * rhi, points)
        r = np.sqrt(r2)
        r[-1] = rhi
        h = r - D
        x = 1 - h / dc
        near = h > 0
        f = np.where(near, F * x**3, F * (1 - h))
        e = np.where(near, F * dc / 4 * x**4, F * (dc / 4 - h + h * h / 2))
        lines += [f"CONTACT_{t.ti + 1}_{t.tj + 1}", f"N {points} RSQ {_num(rlo)} {_num(rhi)}", ""]
        lines += [f"{k} {a!r} {b!r} {c!r}" for k, a, b, c in zip(range(1, points + 1), r.tolist(), e.tolist(), f.tolist())]
        lines.append("")
    return "\n".join(lines) + "\n"


def pair_commands(scene, stage, *, kT: float | None = None, seed: int = 1, drop_lubrication: bool = False,
                  contact: str = "table", table_file: str = "contact.table", table_points: int = TABLE_POINTS) -> list[str]:
    """``pair_style`` and ``pair_coeff`` commands of a stage.

    ``kT`` is the DPD noise temperature (default the stage's; 0 gives the deterministic forces).
    ``seed`` seeds LAMMPS's DPD noise (a positive int). ``contact``: "table" (``pair_style table``, reading
    ``table_file`` written from :func:`contact_table_text`) or "lepton" (exact expression; LAMMPS 2025 compiles
    lepton expressions on every force call, ~0.3 ms per type pair per step, so it is for checks only).
    A stage without any pair term gets ``pair_style zero``.
    """
    if contact not in ("table", "lepton"):
        raise InvalidInputError(f"The 'contact' parameter of pair_commands must be 'table' or 'lepton'. Got {contact!r}.")
    terms = pair_terms(scene, stage, drop_lubrication=drop_lubrication)
    kT = stage.kT if kT is None else kT
    styles = []
    rmax = {"dpd": 0.0, "morse": 0.0, "contact": 0.0}
    for t in terms:
        if t.dpd:
            rmax["dpd"] = max(rmax["dpd"], t.dpd[2])
        if t.morse:
            rmax["morse"] = max(rmax["morse"], t.morse[3])
        if t.contact:
            rmax["contact"] = max(rmax["contact"], t.contact[1])
    if rmax["dpd"]:
        styles.append(f"dpd {_num(kT)} {_num(rmax['dpd'])} {int(seed)}")
    if rmax["morse"]:
        styles.append(f"morse {_num(rmax['morse'])}")
    if rmax["contact"]:
        styles.append(f"lepton {_num(rmax['contact'])}" if contact == "lepton" else f"table linear {int(table_points)}")
    if not styles:
        cut = max(t.offset for t in terms) + 0.1
        return [f"pair_style zero {_num(cut)}", "pair_coeff * *"]
    cmds = ["pair_style hybrid/overlay " + " ".join(styles)]
    for t in terms:
        i, j = t.ti + 1, t.tj + 1
        any_term = False
        if t.dpd:
            cmds.append(f"pair_coeff {i} {j} dpd {_num(t.dpd[0])} {_num(t.dpd[1])} {_num(t.dpd[2])}")
            any_term = True
        if t.morse:
            D0, al, r0, cut = t.morse
            cmds.append(f"pair_coeff {i} {j} morse {_num(D0)} {_num(al)} {_num(r0)} {_num(cut)}")
            any_term = True
        if t.contact:
            if contact == "lepton":
                cmds.append(f'pair_coeff {i} {j} lepton "{t.contact[0]}" {_num(t.contact[1])}')
            else:
                cmds.append(f'pair_coeff {i} {j} table "{table_file}" CONTACT_{i}_{j} {_num(t.contact[1])}')
            any_term = True
        if not any_term:
            cmds.append(f"pair_coeff {i} {j} none")
    return cmds


def lammps_box(box) -> tuple[float, ...]:
    """(xlo, xhi, ylo, yhi, zlo, zhi, xy, xz, yz) of a gelnet/HOOMD box (tilts as LAMMPS lengths).

    The corner is M (-1/2, -1/2, -1/2), so LAMMPS's fractional coordinates are HOOMD's + 1/2.
    """
    Lx, Ly, Lz = box.Lx, box.Ly, box.Lz
    xy, xz, yz = box.xy * Ly, box.xz * Lz, box.yz * Lz
    xlo = -0.5 * (Lx + xy + xz)
    ylo = -0.5 * (Ly + yz)
    zlo = -0.5 * Lz
    return xlo, xlo + Lx, ylo, ylo + Ly, zlo, zlo + Lz, xy, xz, yz


def box_commands(box, ntypes: int) -> list[str]:
    """``region`` + ``create_box`` for a (possibly tilted) periodic gelnet box."""
    b = lammps_box(box)
    return [
        "region gelbox prism " + " ".join(_num(x) for x in b) + " units box",
        f"create_box {int(ntypes)} gelbox",
    ]


def setup_commands(masses, *, skin: float = 0.3, neighbor: str = "multi") -> list[str]:
    """Units, atom style, per-type masses and neighbour settings (before ``create_box``: the first five)."""
    return [
        "units lj",
        "atom_style atomic",
        "atom_modify map array sort 0 0",
        "boundary p p p",
        "comm_modify vel yes",
    ], [f"mass {k + 1} {_num(m)}" for k, m in enumerate(masses)] + [
        f"neighbor {_num(skin)} {neighbor}",
        "neigh_modify every 1 delay 0 check yes",
    ]


def langevin_damping(scene, stage) -> list[float] | None:
    """LAMMPS ``damp`` = m / zeta per gelnet type for the stage's one-body Langevin bath, or None (no bath).

    Implicit: zeta = 6 pi eta0 a (Stokes) on the colloids. Explicit: zeta = 10 m on every particle while
    equilibrating (as the embedded engine), none afterwards.
    """
    sy, ia = scene.system, scene.interactions
    if scene.fidelity == "implicit":
        out = []
        for a in (sy.a_small, sy.a_large):
            out.append(sy.colloid_mass(a) / (6 * math.pi * ia.eta0 * a))
        return out
    if stage.name == "equilibrate":
        return [0.1] * len(build_system(scene)["types"])
    return None


def stage_fix_commands(scene, stage, *, seed: int, shear: bool) -> list[str]:
    """Integrator, thermostat, Lees-Edwards deformation and the stage's temperature/pressure computes.

    Assumes the fixes and computes of a previous stage were removed. Fix ``lang`` uses LAMMPS's per-type
    ``scale`` keyword: the friction of type t is m_t / (damp_1 ratio_t), so ratio_t = damp_t / damp_1.
    Under shear, ``fix deform ... xy erate rate remap v flip yes`` is Lees-Edwards (the tilt grows at
    rate * Ly, velocities are remapped across the y faces, the box flips at |xy| > Lx/2) and compute
    ``temp/deform`` removes the streaming profile rate (y - ylo) from the kinetic terms and from the bath.
    """
    cmds = ["fix integ all nve"]
    if shear:
        cmds.append(f"fix lees all deform 1 xy erate {_num(stage.rate)} remap v flip yes")
        cmds.append("compute tcur all temp/deform")
    else:
        cmds.append("compute tcur all temp")
    cmds.append("compute pcur all pressure tcur")
    damp = langevin_damping(scene, stage)
    if damp is not None:
        d1 = damp[0]
        scale = "".join(f" scale {k + 1} {_num(d / d1)}" for k, d in enumerate(damp) if k > 0 and d != d1)
        cmds.append(f"fix lang all langevin {_num(stage.kT)} {_num(stage.kT)} {_num(d1)} {int(seed)}{scale}")
        if shear:
            cmds.append("fix_modify lang temp tcur")
    cmds.append("compute pe all pe")
    cmds.append("thermo_style custom step c_tcur c_pe c_pcur[1] c_pcur[2] c_pcur[3] c_pcur[4] c_pcur[5] c_pcur[6]")
    cmds.append("thermo_modify norm no")
    return cmds


def stage_unfix_commands(shear: bool, thermostat: bool) -> list[str]:
    """Remove what :func:`stage_fix_commands` added."""
    cmds = ["thermo_style custom step", "unfix integ"]
    if thermostat:
        cmds.append("unfix lang")
    if shear:
        cmds.append("unfix lees")
    cmds += ["uncompute pe", "uncompute pcur", "uncompute tcur"]
    return cmds
