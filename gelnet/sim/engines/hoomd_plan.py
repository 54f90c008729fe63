"""The HOOMD-blue translation (pure; HOOMD need not be installed): feature detection and Scene -> HoomdPlan.

:func:`hoomd_plan` gives every number HOOMD gets (rescaled ``md.pair.DPD``, ``md.pair.Morse`` on the surface
gap, a ``md.pair.Table`` for the stiff contact force, the integration method per stage, the Lees-Edwards
deformer), tested against the CM-DPD formulas and :func:`gelnet.sim.protocol.pair_table`;
:func:`detect_features` finds what an installed HOOMD-blue can do. :mod:`.hoomd` builds and runs the objects;
the sources of the HOOMD API used are cited in its docstring.
"""


from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field

import numpy as np

from ..._validation import check_choice
from ..protocol import build_system, stages
from ..scene import load_scene
from .base import require_module

__all__ = ["HoomdFeatures", "HoomdPlan", "StagePlan", "detect_features", "hoomd_plan", "contact_table",
           "import_hoomd", "INSTALL_HINT", "NO_LUBRICATION", "ENGINE_TYPES", "RESTART"]

INSTALL_HINT = "HOOMD-blue is not on PyPI: conda install -c conda-forge hoomd"
NO_LUBRICATION = "CM-DPD without squeeze lubrication"
ENGINE_TYPES = ("S", "L", "W")  # gelnet's engine type order (gelnet.sim.protocol.build_system)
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
    "sqrt(2 kT (gamma w^2 + mu) / dt) theta, which breaks fluctuation-dissipation; its virial omits the contact "
    "and random forces (gelnet adds the contact virial back to the logged stress; the random one, of zero mean, "
    "stays out)."
)
BOXSHEAR_NOTE = (
    "the authors' BoxShear (measured) tilts the box and flips xy -> xy - 1 at +1/2 but does not remap velocities "
    "at the y faces, and the pair forces see v_i - v_j without the image's streaming velocity: it is not "
    "Lees-Edwards. In a sheared DPD fluid (L = 10, rate 1) the layers at the y faces move at ~52 % of the affine "
    "speed and sigma_xy / rate is ~0 instead of the viscosity 0.31 (docs/sim.md): treat sheared stresses from "
    "this build with care, or use engine='embedded'."
)
MAX_TILT = 0.5  # gelnet's (and HOOMD's default) flip point: xy -> xy - 1 beyond 1/2


def import_hoomd():
    """``hoomd`` with ``hoomd.md`` imported, or MissingDependencyError saying how to install HOOMD-blue."""
    return require_module(("hoomd", "hoomd.md"), "The 'hoomd' engine needs HOOMD-blue",
                          f"{INSTALL_HINT} (or use engine='embedded').")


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
    h = import_hoomd() if hoomd_module is None else hoomd_module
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
    scene = load_scene(scene)
    features = HoomdFeatures() if features is None else features
    sy, ia = scene.system, scene.interactions
    explicit = scene.fidelity == "explicit"
    sysd = build_system(scene)
    counts = np.bincount(sysd["typ"], minlength=len(sysd["types"]))
    present = {t for t, c in zip(sysd["types"], counts) if c > 0}
    a = {"S": sy.a_small, "L": sy.a_large, "W": 0.0}
    m = {"S": sy.colloid_mass(sy.a_small), "L": sy.colloid_mass(sy.a_large), "W": sy.solvent_mass}
    check_choice(backend, "backend", "hoomd_plan", BACKENDS)
    backend, types, problems, notes = _backend(scene, features, backend)
    st_list = []
    for st in stages(scene):
        pairs = _stage_pairs(scene, st, types, present, a, backend, table_depth, table_points_inside)
        method, lg = _stage_method(scene, st, types, a, m)
        deformer = _stage_deformer(scene, st, features, problems)
        st_list.append(StagePlan(name=st.name, n_steps=st.n_steps, kT=st.kT, D0=st.D0, kappa=st.kappa, rate=st.rate,
                                 **pairs, method=method, langevin_gamma=lg, deformer=deformer))
    notes += _run_notes(explicit, backend, features, st_list)
    cut_max = max([p["r_cut"] for s in st_list for d in (s.dpd, s.morse, s.table) for p in d.values()] + [0.0])
    cut_min = min([p["r_cut"] for s in st_list for d in (s.dpd, s.morse, s.table) for p in d.values()] + [cut_max])
    nl = "Tree" if (cut_min > 0 and cut_max / cut_min > 2.0 and features.has_tree_nlist) else "Cell"
    return HoomdPlan(types=types, radii={t: a[t] for t in types}, masses={t: m[t] for t in types},
                     dt=scene.protocol.dt, seed=int(scene.protocol.seed) & 0xFFFF, nlist=nl, buffer=0.4,
                     backend=backend, stages=tuple(st_list), problems=tuple(dict.fromkeys(problems)),
                     notes=tuple(notes), features=features, kT_sys=float(ia.kT))


def _backend(scene, features: HoomdFeatures, backend: str):
    """The backend actually used ("authors-DPDMorse" or "stock"), the HOOMD type order, and the problems and notes
    that come with that choice."""
    ia = scene.interactions
    names = ["S", "L", "W"] if scene.fidelity == "explicit" else ["S", "L"]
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
    return backend, tuple(names), problems, notes


def _stage_pairs(scene, st, types, present, a, backend, table_depth, table_points_inside) -> dict:
    """The pair parameters of one stage: ``dpd``, ``morse``, ``table`` (stock) or ``dpdmorse`` (authors')."""
    ia = scene.interactions
    rc = ia.dpd_rc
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
    return {"dpd": dpd, "morse": morse, "table": table, "dpdmorse": dpdm}


def _stage_method(scene, st, types, a, m):
    """The integration method of one stage and its per-type Langevin gamma (see :func:`hoomd_plan`)."""
    ia = scene.interactions
    if scene.fidelity == "implicit":
        return "Langevin", {t: 6 * math.pi * ia.eta0 * a[t] for t in types if a[t] > 0}
    if st.name == "equilibrate":
        return "Langevin", {t: 10.0 * m[t] for t in types}
    return "ConstantVolume", {}


def _box_shear(scene, st, **extra):
    # measured: d(xy)/dt = vinf / L_y with deltaT the time per trigger; flips xy -> xy - 1 at +1/2
    return {"kind": "BoxShear", "shear_rate": st.rate, "vinf": st.rate * scene.system.L, "flip": True,
            "max_tilt": MAX_TILT, **extra}


def _stage_deformer(scene, st, features: HoomdFeatures, problems: list):
    """The shear of one stage (None at rest); appends to ``problems`` what this HOOMD-blue cannot shear."""
    if not st.rate:
        return None
    deformer = None
    if st.deformer == "boxshear":
        # asked for by the scene (Shear.deformer): the authors' own shear, whatever else this build has
        if features.box_shear:
            return _box_shear(scene, st, requested=True)
        problems.append(
            f"Stage {st.name!r} asks for deformer 'boxshear' (the authors' hoomd.update.BoxShear), which this "
            "HOOMD-blue does not have. Use the authors' build, engine='embedded' (which emulates it), or "
            "deformer 'lees-edwards'."
        )
        return None
    if features.lees_edwards:
        deformer = {"kind": "LeesEdwardsBoxDeformer", "shear_rate": st.rate, "max_tilt": MAX_TILT}
    elif features.box_shear:
        deformer = _box_shear(scene, st)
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
    return deformer


def _run_notes(explicit: bool, backend: str, features: HoomdFeatures, st_list) -> list:
    """What the planned run differs in from the CM-DPD law (virial, streaming velocity, BoxShear)."""
    notes = []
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
    return notes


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
