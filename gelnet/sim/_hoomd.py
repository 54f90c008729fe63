"""The HOOMD-blue runner: a scene translated to HOOMD-blue 4.x-7.x objects, and run.

Two layers:

- :func:`hoomd_plan` (pure, no HOOMD needed): Scene -> :class:`HoomdPlan`, every number HOOMD gets (rescaled
  ``md.pair.DPD``, ``md.pair.Morse`` on the surface gap, a ``md.pair.Table`` for the stiff contact force, the
  integration method per stage, the Lees-Edwards deformer), tested here against the CM-DPD formulas and
  :func:`gelnet.sim._engine.pair_table`.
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

import inspect
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._validation import check_choice
from ..errors import GelnetWarning, MissingDependencyError
from ._scene import Scene, load_scene

__all__ = ["HoomdFeatures", "HoomdPlan", "StagePlan", "detect_features", "hoomd_plan", "contact_table",
           "run_hoomd", "pair_forces_on", "INSTALL_HINT", "NO_LUBRICATION"]

INSTALL_HINT = "HOOMD-blue is not on PyPI: conda install -c conda-forge hoomd"
NO_LUBRICATION = "CM-DPD without squeeze lubrication"
ENGINE_TYPES = ("S", "L", "W")  # gelnet's engine type order (gelnet.sim._engine.build_system)
RESTART = "restart.gsd"
BACKENDS = ("auto", "authors", "stock")
AUTHORS_FIXED_RANGE = 0.001  # their contact range and lubrication floor (measured, not parameters)
# their squeeze coefficient is mu = 1.178225 eta (a_i + a_j)^2 / max(h, 0.001) (measured): 3 pi / 8 rounded to
# 1.178225 (1.09e-4 high); gelnet passes eta = eta0 (3 pi / 8) / 1.178225 so that mu is exactly gelnet's
AUTHORS_LUB_PREFACTOR = 1.178225
ETA_MAP = (3 * math.pi / 8) / AUTHORS_LUB_PREFACTOR
AUTHORS_NOTE = (
    "authors' DPDMorse (measured on their build 9ba0ee7): one surface cutoff rcut per pair for every term (so "
    "Morse reaches the lubrication/DPD range, not 6/kappa); at h <= 0 only the contact force acts (no Morse, drag, "
    "lubrication or noise); the random force of a lubricated pair is sqrt(2 kT (gamma + mu) / dt) w theta, not "
    "sqrt(2 kT (gamma w^2 + mu) / dt) theta, which breaks fluctuation-dissipation; the virial omits the contact "
    "and random forces."
)
BOXSHEAR_NOTE = (
    "the authors' BoxShear (measured) tilts the box and flips xy -> xy - 1 at +1/2 but does not remap velocities "
    "at the y faces, and the pair forces see v_i - v_j without the image's streaming velocity: it is not "
    "Lees-Edwards. In a sheared DPD fluid (L = 10, rate 1) the layers at the y faces move at ~52 % of the affine "
    "speed and sigma_xy / rate is ~0 instead of the viscosity 0.31 (docs/sim.md): treat sheared stresses from "
    "this build with care, or use engine='embedded'."
)
MAX_TILT = 0.5  # gelnet's (and HOOMD's default) flip point: xy -> xy - 1 beyond 1/2


def _import_hoomd():
    try:
        import hoomd  # noqa: F401
        import hoomd.md  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(
            f"The 'hoomd' engine needs HOOMD-blue ({exc}). {INSTALL_HINT} (or use engine='embedded')."
        ) from None
    return sys.modules["hoomd"]


# ---------------------------------------------------------------------- feature detection
@dataclass(frozen=True)
class HoomdFeatures:
    """What the installed HOOMD-blue can do, found by feature (attributes), not by version number.

    Attributes
    ----------
    version : str or None
        ``hoomd.version.version`` or ``hoomd.__version__`` (informative only).
    deformer : str or None
        Dotted name of the Lees-Edwards deformer class (``hoomd.md.deform.LeesEdwardsBoxDeformer``,
        ``hoomd.md.deformer.LeesEdwardsBoxDeformer`` (7.2) or ``hoomd.md.box_deformer.LeesEdwardsBoxDeformer``),
        None when there is none (then shearing is refused: ``hoomd.update.BoxResize`` is not Lees-Edwards).
    deformer_tilt_kwarg : str or None
        Its flip-point argument: ``max_tilt`` or ``max_xy_tilt``.
    deformer_attach : str or None
        ``"integrator_kwarg"`` (``Integrator(dt, deformer=...)``) or ``"integrator_attr"``
        (``integrator.box_deformer = ...``).
    authors_dpdmorse : bool
        ``hoomd.md.pair.DPDMorse`` exists (the authors' modified build with squeeze lubrication).
    has_tree_nlist : bool
    box_shear : bool
        ``hoomd.update.BoxShear`` exists (the authors' build: the tilt grows at ``vinf / L_y`` and flips to -1/2
        on reaching +1/2; measured: no velocity remap at the y faces, see docs/sim.md).
    morse_keys : tuple of str
        The parameter names ``hoomd.md.pair.Morse`` takes (the authors' build adds ``f_contact`` and
        ``scaled_D0``; stock takes ``D0, alpha, r0``).
    """

    version: str | None = None
    deformer: str | None = None
    deformer_tilt_kwarg: str | None = None
    deformer_attach: str | None = None
    authors_dpdmorse: bool = False
    has_tree_nlist: bool = True
    box_shear: bool = False
    morse_keys: tuple = ("D0", "alpha", "r0")

    @property
    def lees_edwards(self) -> bool:
        return self.deformer is not None

    def describe(self) -> str:
        le = (f"Lees-Edwards via {self.deformer} ({self.deformer_attach}, {self.deformer_tilt_kwarg})"
              if self.deformer else "no Lees-Edwards deformer (shear refused; BoxResize is not Lees-Edwards)")
        if self.deformer is None and self.box_shear:
            le = "shear via the authors' hoomd.update.BoxShear (no velocity remap at the y faces)"
        lub = ("authors' build: hoomd.md.pair.DPDMorse (squeeze lubrication)" if self.authors_dpdmorse
               else f"stock pair forces: {NO_LUBRICATION}")
        return f"HOOMD-blue {self.version or '?'}; {le}; {lub}"


def _accepts(fn, name) -> bool:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    return name in sig.parameters or any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())


def detect_features(hoomd_module=None) -> HoomdFeatures:
    """Detect the Lees-Edwards deformer and the authors' lubrication pair force of an installed HOOMD-blue.

    Parameters
    ----------
    hoomd_module : module or None
        The ``hoomd`` package (default: import it; :class:`~gelnet.errors.MissingDependencyError` if absent).

    Returns
    -------
    HoomdFeatures

    Notes
    -----
    Checks, in order, ``hoomd.md.deform``, ``hoomd.md.deformer`` and ``hoomd.md.box_deformer`` for a
    ``LeesEdwardsBoxDeformer``; the flip-point keyword from its signature (``max_tilt`` or ``max_xy_tilt``);
    how it attaches (``hoomd.md.Integrator`` accepting ``deformer=`` or else the ``box_deformer`` attribute);
    and ``hoomd.md.pair.DPDMorse`` for the authors' build.
    """
    h = _import_hoomd() if hoomd_module is None else hoomd_module
    md = getattr(h, "md", None)
    version = None
    ver = getattr(h, "version", None)
    if ver is not None and isinstance(getattr(ver, "version", None), str):
        version = ver.version
    elif isinstance(getattr(h, "__version__", None), str):
        version = h.__version__
    deformer = tilt = attach = None
    if md is not None:
        for modname in ("deform", "deformer", "box_deformer"):
            mod = getattr(md, modname, None)
            if mod is None:
                try:  # submodules need not be imported by hoomd.md's __init__
                    import importlib

                    mod = importlib.import_module(f"{h.__name__}.md.{modname}")
                except ImportError:
                    mod = None
            cls = getattr(mod, "LeesEdwardsBoxDeformer", None) if mod is not None else None
            if cls is not None:
                deformer = f"hoomd.md.{modname}.LeesEdwardsBoxDeformer"
                tilt = "max_xy_tilt" if _accepts(cls, "max_xy_tilt") and not _accepts(cls, "max_tilt") else "max_tilt"
                integ = getattr(md, "Integrator", None)
                attach = "integrator_kwarg" if integ is not None and _accepts(integ, "deformer") else "integrator_attr"
                break
    pair = getattr(md, "pair", None) if md is not None else None
    nlist = getattr(md, "nlist", None) if md is not None else None
    update = getattr(h, "update", None)
    return HoomdFeatures(version=version, deformer=deformer, deformer_tilt_kwarg=tilt, deformer_attach=attach,
                         authors_dpdmorse=pair is not None and hasattr(pair, "DPDMorse"),
                         has_tree_nlist=nlist is not None and hasattr(nlist, "Tree"),
                         box_shear=update is not None and hasattr(update, "BoxShear"),
                         morse_keys=_morse_keys(pair))


def _morse_keys(pair) -> tuple:
    """Parameter names of ``hoomd.md.pair.Morse``, read from a detached instance's type parameter."""
    cls = getattr(pair, "Morse", None) if pair is not None else None
    if cls is None or not hasattr(cls, "_cpp_class_name"):  # not a real HOOMD pair class
        return ("D0", "alpha", "r0")
    try:
        import hoomd as _h  # a real install: build a detached instance (no Simulation needed)

        m = cls(nlist=_h.md.nlist.Cell(buffer=0.4))
        default = getattr(getattr(m, "params", None), "default", None)
    except (ImportError, AttributeError, TypeError, ValueError, KeyError):
        default = None  # a package without type parameters (e.g. the tests' fake): assume stock arguments
    return tuple(default) if isinstance(default, dict) else ("D0", "alpha", "r0")


# ---------------------------------------------------------------------- plan
def contact_table(fc: float, D: float, dc: float, *, depth: float = 0.05, n_inside: int = 100):
    r"""``md.pair.Table`` arrays of the contact repulsion on the centre distance r = D + h.

    f(h) = fc (1 - h/dc)^3 for 0 < h < dc and fc (1 - h) for h <= 0 (``fc`` already holds
    f_c ((a_i + a_j)/2)^3), with its exact energy U = fc dc/4 (1 - h/dc)^4 and fc (dc/4 - h + h^2/2).

    The grid is HOOMD's ``numpy.linspace(r_min, r_cut, N, endpoint=False)`` with r_cut = D + dc and spacing
    dc / n_inside, so h = 0 is a grid point (the stiffness changes there); it starts ``depth`` below contact
    (HOOMD's table gives no force for r < r_min). Linear interpolation is exact on the overlap branch and within
    dr^2 max|f''|/8 = 0.75 (100/n_inside)^2 * 1e-4 fc inside the range.

    Returns
    -------
    r_min, r_cut : float
    U, F : (N,) float64
    r : (N,) float64
        The grid (for tests).
    """
    dr = dc / n_inside
    n_over = int(math.ceil(depth / dr))
    r_min = D - n_over * dr
    r_cut = D + dc
    n = n_over + n_inside
    r = r_min + dr * np.arange(n)
    h = r - D
    x = 1.0 - h / dc
    over = h <= 0
    F = np.where(over, fc * (1.0 - h), fc * x**3)
    U = np.where(over, fc * (dc / 4.0 - h + 0.5 * h * h), fc * dc / 4.0 * x**4)
    return float(r_min), float(r_cut), U.astype(np.float64), F.astype(np.float64), r


@dataclass(frozen=True)
class StagePlan:
    """One protocol stage as HOOMD objects see it (pair keys are type-name tuples, ``("S", "L")``)."""

    name: str
    n_steps: int
    kT: float
    D0: float
    kappa: float
    rate: float
    dpd: dict = field(default_factory=dict)
    morse: dict = field(default_factory=dict)
    table: dict = field(default_factory=dict)
    dpdmorse: dict = field(default_factory=dict)
    method: str = "Langevin"
    langevin_gamma: dict = field(default_factory=dict)
    deformer: dict | None = None


@dataclass(frozen=True)
class HoomdPlan:
    """A scene translated to HOOMD-blue parameters.

    Attributes
    ----------
    types : tuple of str
        HOOMD type names in type-id order.
    radii, masses : dict
        Per type name.
    dt : float
    seed : int
        ``protocol.seed`` reduced to HOOMD's 16-bit ``Simulation.seed`` (seed & 0xFFFF).
    nlist : {"Cell", "Tree"}
    buffer : float
    backend : {"stock", "authors-DPDMorse"}
    stages : tuple of StagePlan
    problems : tuple of str
        Reasons :func:`run_hoomd` refuses this plan with the detected features (empty = runnable).
    kT_sys : float
        ``sys_kT`` of the authors' ``DPDMorse`` (the scene's kT): their overlap Morse uses D0 = 10 sys_kT
        where D0 = 0 and f_contact = 0 (measured).
    notes : tuple of str
        What the run differs in from the CM-DPD law (e.g. the conservative-only DPD virial).
    """

    types: tuple
    radii: dict
    masses: dict
    dt: float
    seed: int
    nlist: str
    buffer: float
    backend: str
    stages: tuple
    problems: tuple
    notes: tuple
    features: HoomdFeatures
    kT_sys: float = 0.1

    def to_dataframe(self):
        """One row per (stage, HOOMD object, pair or type) with its parameters (arrays summarised by length)."""
        import pandas as pd

        rows = []
        for st in self.stages:
            for obj in ("dpd", "morse", "table", "dpdmorse"):
                for key, prm in getattr(st, obj).items():
                    row = {"stage": st.name, "object": obj, "pair": "-".join(key)}
                    for k, v in prm.items():
                        row[k] = (f"array[{len(v)}]" if isinstance(v, np.ndarray) else v)
                    rows.append(row)
            for t, g in st.langevin_gamma.items():
                rows.append({"stage": st.name, "object": "Langevin.gamma", "pair": t, "gamma": g})
            if st.deformer:
                rows.append({"stage": st.name, "object": "LeesEdwardsBoxDeformer", **st.deformer})
        return pd.DataFrame(rows)


def _pairs(types):
    return [(types[i], types[j]) for i in range(len(types)) for j in range(i, len(types))]


def hoomd_plan(scene, *, features: HoomdFeatures | None = None, backend: str = "auto", table_depth: float = 0.05,
               table_points_inside: int = 100) -> HoomdPlan:
    r"""Translate a scene to HOOMD-blue parameters (pure; HOOMD need not be installed).

    Parameters
    ----------
    scene : Scene, dict, shipped scene name or TOML path
    features : HoomdFeatures or None
        What the target HOOMD can do (default: stock HOOMD without a Lees-Edwards deformer, the most
        conservative assumption; :func:`run_hoomd` passes the detected ones).
    backend : {"auto", "authors", "stock"}
        ``"authors"``: every pair term in the authors' ``hoomd.md.pair.DPDMorse`` (needs their build);
        ``"stock"``: rescaled ``md.pair.DPD`` + ``md.pair.Morse`` + ``md.pair.Table`` (any HOOMD-blue 4.x; no
        squeeze lubrication); ``"auto"`` (default): ``"authors"`` where ``DPDMorse`` exists, else ``"stock"``.
    table_depth, table_points_inside : float, int
        Contact table extent below contact and resolution (see :func:`contact_table`).

    Returns
    -------
    HoomdPlan

    Notes
    -----
    CM-DPD puts its DPD weights on the surface gap h = r - D (D = a_i + a_j, beads a = 0) with cutoff r_c,h;
    stock ``md.pair.DPD`` has w = 1 - r / r_cut on the centre distance. With R = D + r_c,h, s = R / r_c,h:
    A' = s A, gamma' = s^2 gamma, r_cut = R reproduce A w_h, gamma w_h^2 and sqrt(2 kT gamma) w_h exactly
    (for every r < R, overlaps included). Morse: r0 = a_i + a_j, alpha = kappa, D0 = U0_ij, r_cut =
    r0 + morse_cutoff / kappa, mode "none" (truncated, not shifted, like the embedded engine).
    The contact force is a table (:func:`contact_table`). Implicit fidelity: ``Langevin`` with
    gamma_i = 6 pi eta0 a_i; explicit: ``ConstantVolume`` without thermostat (the DPD thermostat), with a
    ``Langevin`` bath of gamma = 10 m during "equilibrate" (as the embedded engine).

    The authors' backend puts every pair term in one ``DPDMorse`` entry per type pair (``_dpdmorse_params``):
    gelnet's parameters mapped to their measured law (docs/sim.md, "The authors' HOOMD-blue build, measured"),
    ``problems`` where a scene needs what their law fixes (contact range, lubrication floor 0.001).

    Examples
    --------
    >>> plan = hoomd_plan({"system": {"L": 16.0}, "protocol": {"gelate": 1.0}})
    >>> plan.stages[1].morse[("S", "S")]["alpha"], plan.stages[1].morse[("S", "S")]["r0"]
    (60.0, 2.0)
    """
    from ._engine import build_system, stages

    scene = load_scene(scene)
    features = HoomdFeatures() if features is None else features
    sy, ia = scene.system, scene.interactions
    explicit = scene.fidelity == "explicit"
    sysd = build_system(scene)
    counts = np.bincount(sysd["typ"], minlength=len(sysd["types"]))
    present = {t for t, c in zip(sysd["types"], counts) if c > 0}
    names = ["S", "L", "W"] if explicit else ["S", "L"]
    a = {"S": sy.a_small, "L": sy.a_large, "W": 0.0}
    m = {"S": sy.colloid_mass(sy.a_small), "L": sy.colloid_mass(sy.a_large), "W": sy.solvent_mass}
    check_choice(backend, "backend", "hoomd_plan", BACKENDS)
    problems, notes = [], []
    if backend == "authors" and not features.authors_dpdmorse:
        problems.append("backend='authors' needs the authors' modified HOOMD-blue (hoomd.md.pair.DPDMorse), which "
                        "this HOOMD-blue does not have. Use backend='stock' or install their build (README).")
    use_authors = features.authors_dpdmorse and backend in ("auto", "authors")
    backend = "authors-DPDMorse" if use_authors else "stock"
    if use_authors:
        # their evaluator zeroes the radius of type id 0 (the solvent) and reads every other radius from the
        # diameters: W must be type 0 even without beads, or the small colloids would be taken for solvent
        names = ["W", "S", "L"]
        notes.append(AUTHORS_NOTE)
        for what, val, used in (("contact_range", ia.contact_range, ia.contact),
                                ("lubrication_hmin", ia.lubrication_hmin, ia.lubrication)):
            if used and abs(val - AUTHORS_FIXED_RANGE) > 1e-15:
                problems.append(
                    f"interactions.{what} = {val:g}, but the authors' DPDMorse fixes it at "
                    f"{AUTHORS_FIXED_RANGE:g} (measured); use {AUTHORS_FIXED_RANGE:g}, backend='stock' or the "
                    "embedded engine.")
    elif ia.lubrication:
        problems.append(
            f"The scene asks for squeeze lubrication (interactions.lubrication = true), which stock HOOMD-blue "
            f"cannot express: it runs {NO_LUBRICATION}. Set interactions.lubrication = false to run "
            f"{NO_LUBRICATION} on HOOMD, use engine='embedded', or use the authors' modified build "
            "(hoomd.md.pair.DPDMorse)."
        )
    types = tuple(names)
    rc = ia.dpd_rc
    st_list = []
    for st in stages(scene):
        dpd, morse, table, dpdm = {}, {}, {}, {}
        for ti, tj in _pairs(types):
            if ti not in present or tj not in present:
                continue  # no such particles: r_cut 0 (HOOMD's neighbour list would size itself by the pair)
            ai, aj = a[ti], a[tj]
            colloid = ai > 0 and aj > 0
            D = ai + aj
            key = (ti, tj)
            if backend == "authors-DPDMorse":
                prm = _dpdmorse_params(scene, st, ai, aj, colloid)
                if prm is not None:
                    dpdm[key] = prm
                continue
            if colloid:
                if ia.morse and st.D0 > 0:
                    U0 = st.D0 * (ai + aj) / 2
                    morse[key] = {"D0": U0, "alpha": st.kappa, "r0": D, "r_cut": D + ia.morse_cutoff / st.kappa}
                if ia.contact and ia.contact_fc_kT > 0:
                    fc = ia.contact_fc_kT * ia.kT * ((ai + aj) / 2) ** 3
                    r_min, r_cut, U, F, _ = contact_table(fc, D, ia.contact_range, depth=table_depth,
                                                          n_inside=table_points_inside)
                    table[key] = {"r_min": r_min, "U": U, "F": F, "r_cut": r_cut}
                if ia.dpd and ia.dpd_gamma > 0:
                    R = D + rc
                    s = R / rc
                    dpd[key] = {"A": 0.0, "gamma": s * s * ia.dpd_gamma, "r_cut": R, "D": D, "h_cut": rc, "s": s,
                                "A_h": 0.0, "gamma_h": ia.dpd_gamma}
            elif ia.dpd:
                ac = max(ai, aj)
                rsc = (rc**3 + ac**3) ** (1 / 3)
                hc = rsc - ac
                A = ia.dpd_A_kT * st.kT / rsc
                R = D + hc
                s = R / hc
                dpd[key] = {"A": s * A, "gamma": s * s * ia.dpd_gamma, "r_cut": R, "D": D, "h_cut": hc, "s": s,
                            "A_h": A, "gamma_h": ia.dpd_gamma}
        if scene.fidelity == "implicit":
            method = "Langevin"
            lg = {t: 6 * math.pi * ia.eta0 * a[t] for t in types if a[t] > 0}
        elif st.name == "equilibrate":
            method = "Langevin"
            lg = {t: 10.0 * m[t] for t in types}
        else:
            method, lg = "ConstantVolume", {}
        deformer = None
        if st.rate:
            if features.lees_edwards:
                deformer = {"kind": "LeesEdwardsBoxDeformer", "shear_rate": st.rate, "max_tilt": MAX_TILT}
            elif features.box_shear:
                # measured: d(xy)/dt = vinf / L_y with deltaT the time per trigger; flips xy -> xy - 1 at +1/2
                deformer = {"kind": "BoxShear", "shear_rate": st.rate, "vinf": st.rate * sy.L, "flip": True,
                            "max_tilt": MAX_TILT}
            else:
                problems.append(
                    f"Stage {st.name!r} shears at rate {st.rate:.4g}, but this HOOMD-blue has neither a Lees-Edwards "
                    "box deformer (a LeesEdwardsBoxDeformer in hoomd.md.deform/deformer/box_deformer; which release "
                    "ships one is unverified here) nor the authors' hoomd.update.BoxShear. hoomd.update.BoxResize "
                    "is not Lees-Edwards (it neither remaps velocities across the y faces nor flips the tilt), so "
                    "gelnet refuses to shear with it. Use the authors' build, drop protocol.shear, or use "
                    "engine='embedded'."
                )
            if scene.fidelity == "implicit":
                problems.append(
                    f"Stage {st.name!r} shears the implicit solvent: HOOMD-blue's Langevin drag is -gamma v (a solvent "
                    "at rest), not -gamma (v - rate y x) (the streaming solvent of gelnet's implicit model), so the "
                    "colloids would be dragged back to rest. Use the explicit fidelity (the DPD thermostat acts on "
                    "relative velocities) or engine='embedded'."
                )
        st_list.append(StagePlan(name=st.name, n_steps=st.n_steps, kT=st.kT, D0=st.D0, kappa=st.kappa, rate=st.rate,
                                 dpd=dpd, morse=morse, table=table, dpdmorse=dpdm, method=method, langevin_gamma=lg,
                                 deformer=deformer))
    if explicit and backend == "stock" and not features.authors_dpdmorse:
        notes.append(
            "stock md.pair.DPD: which pair forces its virial holds is unverified for stock releases (on the authors' "
            "build, measured: conservative + dissipative, see docs/sim.md); the embedded engine puts every pair "
            "force in the virial."
        )
    if any(s.rate for s in st_list):
        notes.append(
            "under shear HOOMD's ThermodynamicQuantities keeps the streaming velocity in the kinetic part of "
            "pressure_tensor (the embedded engine removes it)."
        )
        if any(s.deformer and s.deformer["kind"] == "BoxShear" for s in st_list):
            notes.append(BOXSHEAR_NOTE)
    cut_max = max([p["r_cut"] for s in st_list for d in (s.dpd, s.morse, s.table) for p in d.values()] + [0.0])
    cut_min = min([p["r_cut"] for s in st_list for d in (s.dpd, s.morse, s.table) for p in d.values()] + [cut_max])
    nl = "Tree" if (cut_min > 0 and cut_max / cut_min > 2.0 and features.has_tree_nlist) else "Cell"
    return HoomdPlan(types=types, radii={t: a[t] for t in types}, masses={t: m[t] for t in types},
                     dt=scene.protocol.dt, seed=int(scene.protocol.seed) & 0xFFFF, nlist=nl, buffer=0.4,
                     backend=backend, stages=tuple(st_list), problems=tuple(dict.fromkeys(problems)),
                     notes=tuple(notes), features=features, kT_sys=float(ia.kT))


def _dpdmorse_params(scene, st, ai, aj, colloid):
    """Parameters of the authors' DPDMorse for one pair (all on h; their law as measured, docs/sim.md).

    Colloid pairs: one surface cutoff ``rcut`` for every term (their evaluator has no other), the largest of the
    active terms' cutoffs (DPD r_c, lubrication cutoff, Morse 6/kappa); D0 = U0_ij already size-weighted
    (``scaled_D0`` off); ``f_contact`` = f_c (their evaluator multiplies by ((a_i + a_j)/2)^3). Bead pairs:
    A0 = 25 kT / r_sc, rcut = r_sc - a on h (their radius of type 0 is zero).
    """
    ia = scene.interactions
    rc = ia.dpd_rc
    if colloid:
        morse = ia.morse and st.D0 > 0
        U0 = st.D0 * (ai + aj) / 2 if morse else 0.0
        cuts = [rc if (ia.dpd and ia.dpd_gamma > 0) else 0.0, ia.lubrication_cutoff if ia.lubrication else 0.0,
                ia.morse_cutoff / st.kappa if morse else 0.0,
                ia.contact_range if (ia.contact and ia.contact_fc_kT > 0) else 0.0]
        rcut = max(cuts)
        if rcut <= 0:
            return None
        return {"A0": 0.0, "gamma": ia.dpd_gamma if ia.dpd else 0.0, "D0": U0, "alpha": st.kappa, "r0": 0.0,
                "eta": ia.eta0 * ETA_MAP if ia.lubrication else 0.0,
                "f_contact": ia.contact_fc_kT * ia.kT if ia.contact else 0.0, "a1": ai, "a2": aj,
                "rcut": rcut, "r_cut": ai + aj + rcut}
    if not ia.dpd:
        return None
    ac = max(ai, aj)
    rsc = (rc**3 + ac**3) ** (1 / 3)
    return {"A0": ia.dpd_A_kT * st.kT / rsc, "gamma": ia.dpd_gamma, "D0": 0.0, "alpha": st.kappa, "r0": 0.0,
            "eta": 0.0, "f_contact": 0.0, "a1": ai, "a2": aj, "rcut": rsc - ac, "r_cut": ai + aj + rsc - ac}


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
    h = _import_hoomd()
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
        from ._engine import _open_gsd

        self.plan, self.scene, self.sim, self.thermo, self.sysd = plan, scene, sim, thermo, sysd
        self.bounds = np.cumsum([0] + [s.n_steps for s in plan.stages])
        self.gsd = _open_gsd(out / scene.output.gsd, mode)
        self.log = _open_gsd(out / scene.output.log, mode)
        self.last_frame = self.last_log = -1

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
        import gsd.hoomd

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
        T = float(np.einsum("i,ia,ia->", m, u, u) / max(3 * len(m) - 3, 1))
        f = gsd.hoomd.Frame()
        f.configuration.step = step
        f.configuration.box = [float(b) for b in box]
        if with_particles:
            f.particles.N = len(m)
            f.particles.types = list(self.sysd["types"])
            f.particles.typeid = self.sysd["typ"].astype(np.uint32)
            f.particles.diameter = (2 * self.sysd["radii"]).astype(np.float32)
            f.particles.mass = m.astype(np.float32)
            f.particles.position = pos.astype(np.float32)
            f.particles.velocity = vel.astype(np.float32)
            f.particles.image = np.asarray(snap.particles.image, dtype=np.int32)
        f.log = {
            "md/compute/ThermodynamicQuantities/pressure_tensor": P,
            "md/compute/ThermodynamicQuantities/pressure": np.array([(P[0] + P[3] + P[5]) / 3]),
            "md/compute/ThermodynamicQuantities/kinetic_temperature": np.array([T]),
            "md/compute/ThermodynamicQuantities/potential_energy":
                np.array([float(self.thermo.potential_energy)]),
            "gelnet/strain": np.array([self.strain(step)]),
            "gelnet/shear_rate": np.array([rate]),
            "gelnet/shear_stress": np.array([-P[1]]),
            "gelnet/stage": np.array([k], dtype=np.int64),
            "gelnet/kappa": np.array([st.kappa]),
            "gelnet/time": np.array([step * self.plan.dt]),
            "gelnet/momentum": (m[:, None] * vel).sum(axis=0),
        }
        return f

    def write(self, *, frame: bool, log: bool):
        step = int(self.sim.timestep)
        frame = frame and step != self.last_frame
        log = log and step != self.last_log
        if not (frame or log):
            return
        import gsd.hoomd

        fr = self._frame(with_particles=frame)
        if frame:
            self.gsd.append(fr)
            self.last_frame = step
        if log:
            lf = gsd.hoomd.Frame()
            lf.configuration.step = fr.configuration.step
            lf.configuration.box = fr.configuration.box
            lf.log = fr.log
            self.log.append(lf)
            self.last_log = step

    def flush(self):
        self.gsd.flush()
        self.log.flush()

    def close(self):
        self.gsd.close()
        self.log.close()


def _truncate_after(path: Path, step: int) -> None:
    """Drop frames of a GSD file written after ``step`` (a resumed run rewrites them)."""
    import gsd.hoomd

    if not path.exists():
        return
    with gsd.hoomd.open(str(path), "r") as src:
        keep = [k for k in range(len(src)) if int(src[k].configuration.step) <= step]
        if len(keep) == len(src):
            return
        tmp = path.with_name(path.name + ".tmp")
        with gsd.hoomd.open(str(tmp), "w") as dst:
            for k in keep:
                dst.append(src[k])
    os.replace(tmp, path)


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


def _next_multiple(step, period):
    return (step // period + 1) * period


def _advance(sim, n: int) -> None:
    """``n`` steps, the virial computed on the last one only (the writers need it; HOOMD skips it otherwise)."""
    if n > 1:
        sim.always_compute_pressure = False
        sim.run(n - 1)
    sim.always_compute_pressure = True
    sim.run(1)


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
    from ._engine import SCENE_FILE, STATUS_FILE, SimulationResult, _Run, _write_status, check_fresh_out

    h = _import_hoomd()
    scene = load_scene(scene)
    features = detect_features(h)
    plan = hoomd_plan(scene, features=features, backend=backend)
    if plan.problems:
        raise MissingDependencyError(" ".join(plan.problems))
    if plan.backend == "authors-DPDMorse" and scene.interactions.lubrication and any(s.kT > 0 for s in plan.stages):
        warnings.warn(AUTHORS_NOTE, GelnetWarning, stacklevel=2)  # their lubrication noise breaks FDT
    if any(s.deformer and s.deformer.get("kind") == "BoxShear" for s in plan.stages):
        warnings.warn(BOXSHEAR_NOTE, GelnetWarning, stacklevel=2)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    restart = out / RESTART
    r = _Run(scene, out, progress=False)  # the embedded engine's set-up: same types, masses, placement
    typ_names = [ENGINE_TYPES[int(t)] for t in r.sysd["typ"]]
    sim = h.Simulation(device=_device(h, device), seed=plan.seed)
    if resume and restart.exists():
        sim.create_state_from_gsd(filename=str(restart))
        _restore_diameters(sim, plan, typ_names)
        step0 = int(sim.timestep)
        _truncate_after(out / scene.output.gsd, step0)
        _truncate_after(out / scene.output.log, step0)
        mode, resumed = "a", True
    else:
        if not resume:
            check_fresh_out(out, scene, restart, out / STATUS_FILE)
        scene.write(out / SCENE_FILE)
        r.place()
        sim.create_state_from_snapshot(_snapshot(h, plan, r.pos, r.vel, typ_names, r.box))
        step0, mode, resumed = 0, "w", False
    thermo = h.md.compute.ThermodynamicQuantities(filter=h.filter.All())
    sim.operations.computes.append(thermo)
    output = _Output(plan, scene, sim, thermo, r.sysd, out, mode)
    nl = _nlist(h, plan)
    _write_status(out, scene, "running", step0)
    t0 = time.perf_counter()
    bounds = output.bounds
    total = int(bounds[-1])
    last_print = t0
    shear_updaters = []
    o = scene.output
    try:
        for k, st in enumerate(plan.stages):
            lo, hi = int(bounds[k]), int(bounds[k + 1])
            if sim.timestep >= hi:
                continue
            entering = sim.timestep == lo
            if entering and st.rate and not (k and plan.stages[k - 1].rate == st.rate):
                # the solvent is taken to be in steady shear from the start (as the embedded engine)
                snap = sim.state.get_snapshot()
                prev = plan.stages[k - 1].rate if k else 0.0
                snap.particles.velocity[:, 0] += (st.rate - prev) * snap.particles.position[:, 1]
                sim.state.set_snapshot(snap)
            integ = _integrator(h, plan, st)
            integ.forces.extend(_stage_forces(h, plan, st, nl, st.kT))
            integ.methods.append(_method(h, plan, st, st.kT))
            sim.operations.integrator = integ
            for u in shear_updaters:
                sim.operations.updaters.remove(u)
            shear_updaters = [u for u in (_box_shear(h, plan, st),) if u is not None]
            for u in shear_updaters:
                sim.operations.updaters.append(u)
            if sim.timestep == 0:
                sim.always_compute_pressure = True
                sim.run(0)
                output.write(frame=True, log=True)
            fp = o.shear_frame_period if (st.rate and o.shear_frame_period) else o.frame_period
            lp = o.shear_log_period if (st.rate and o.shear_log_period) else o.log_period
            cp = o.checkpoint_period
            while sim.timestep < hi:
                step = int(sim.timestep)
                nxt = min(hi, _next_multiple(step, fp), _next_multiple(step, lp), _next_multiple(step, cp),
                          step + 5000)
                _advance(sim, nxt - step)
                output.write(frame=nxt % fp == 0, log=nxt % lp == 0)
                if nxt % cp == 0 and nxt < hi:
                    output.flush()
                    _checkpoint(h, sim, out)
                now = time.perf_counter()
                if progress and now - last_print > 2.0:
                    last_print = now
                    rate = (sim.timestep - step0) / max(now - t0, 1e-9)
                    eta = (total - sim.timestep) / max(rate, 1e-9)
                    print(f"[gelnet simulate] hoomd {st.name:<11s} step {sim.timestep:>9d}/{total} "
                          f"{rate:8.0f} steps/s ETA {int(eta) // 60}:{int(eta) % 60:02d}", file=sys.stderr,
                          flush=True)
            output.write(frame=True, log=True)  # every stage end, as the embedded engine
            output.flush()
            _checkpoint(h, sim, out)
    finally:
        output.close()
    wall = time.perf_counter() - t0
    _write_status(out, scene, "complete", int(sim.timestep), wall=wall)
    n = len(typ_names)
    return SimulationResult(
        run_id=scene.run_id, directory=out, trajectory=out / scene.output.gsd, log=out / scene.output.log,
        scene_file=out / SCENE_FILE, n_particles=n, n_colloids=r.sysd["n_colloids"], n_steps=int(sim.timestep),
        wall_time=wall, particle_steps_per_second=n * (int(sim.timestep) - step0) / max(wall, 1e-12),
        resumed=resumed,
    )


def plan_summary(plan: HoomdPlan) -> str:
    """A short human-readable account of a plan (used by ``gelnet selftest --engine hoomd``)."""
    lines = [plan.features.describe(), f"types {plan.types}, backend {plan.backend}, nlist {plan.nlist}"]
    lines += [f"problem: {p}" for p in plan.problems]
    lines += [f"note: {n}" for n in plan.notes]
    return "\n".join(lines)

