"""Scenes: one declarative, hashable description of a simulation run.

A :class:`Scene` is a frozen tree of dataclasses (system, interactions, protocol,
output) plus the engine and fidelity. It loads from TOML or a dict, validates every
field on construction, hashes its canonical dict to a run id, and writes itself back
as ``scene.toml`` beside a run's output.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .._validation import check_choice, check_float, check_int
from ..errors import InvalidInputError, NotAFileError
from .engines import ENGINES  # the one engine registry

__all__ = [
    "System",
    "Interactions",
    "Quench",
    "Shear",
    "Protocol",
    "Output",
    "Scene",
    "load_scene",
    "list_scenes",
    "mason_to_shear_rate",
    "shear_rate_to_mason",
    "ENGINES",
    "FIDELITIES",
]

FIDELITIES = ("implicit", "explicit")
_SCENE_DIR = Path(__file__).parent / "scenes"


def _pos(value, name, owner, *, zero=False):
    return check_float(value, name, owner, low=0.0, low_inclusive=zero)


#: Most colloids a scene may hold (any engine; beyond, counts and memory overflow).
MAX_PARTICLES = 2e8
#: Most steps one stage may take (1e12 steps are years of any engine's time).
MAX_STEPS = 1e12


@dataclass(frozen=True)
class System:
    """What is in the box.

    Parameters
    ----------
    L : float
        Edge of the cubic box, in units of a_S (the paper: 70).
    phi : float
        Total colloid volume fraction (the paper: 0.2).
    large_fraction : float
        Share of ``phi`` carried by large colloids: 0 (small only), 0.5 (the paper's
        bimodal gel, phi_S = phi_L = 0.1) or 1 (large only).
    a_small, a_large : float
        Radii (1 and 2).
    solvent : bool
        Explicit DPD solvent beads at number density ``rho`` outside the colloids
        (the explicit fidelity only).
    rho : float
        DPD number density; sets the colloid mass rho (4/3) pi a^3 in both fidelities.
    solvent_mass : float
        Mass of a solvent bead (1).
    min_gap : float
        Smallest surface gap allowed by the random placement (> the contact range so
        that no pair starts inside the stiff contact repulsion).
    """

    L: float = 42.0
    phi: float = 0.2
    large_fraction: float = 0.5
    a_small: float = 1.0
    a_large: float = 2.0
    solvent: bool = False
    rho: float = 3.0
    solvent_mass: float = 1.0
    min_gap: float = 0.002

    def __post_init__(self):
        o = "System"
        object.__setattr__(self, "L", _pos(self.L, "L", o))
        object.__setattr__(self, "phi", check_float(self.phi, "phi", o, low=0.0, high=0.45, low_inclusive=False))
        object.__setattr__(self, "large_fraction", check_float(self.large_fraction, "large_fraction", o, low=0, high=1))
        object.__setattr__(self, "a_small", _pos(self.a_small, "a_small", o))
        object.__setattr__(self, "a_large", _pos(self.a_large, "a_large", o))
        if not isinstance(self.solvent, bool):
            raise InvalidInputError(f"The 'solvent' parameter of System must be a bool. Got {self.solvent!r} instead.")
        object.__setattr__(self, "rho", _pos(self.rho, "rho", o))
        object.__setattr__(self, "solvent_mass", _pos(self.solvent_mass, "solvent_mass", o))
        object.__setattr__(self, "min_gap", check_float(self.min_gap, "min_gap", o, low=0.0))
        # what any engine can hold: L^3 finite, and at most MAX_PARTICLES colloids (and solvent beads)
        if self.L > 1e6:
            raise InvalidInputError(f"The 'L' parameter of System ({self.L:g}) is beyond any simulation box (L <= 1e6 "
                                    f"in units of a_S). Check the units.")
        n_est = self.phi * self.L**3 / (4 / 3 * math.pi * self.a_small**3)
        if n_est > MAX_PARTICLES:
            raise InvalidInputError(f"The System (L = {self.L:g}, phi = {self.phi:g}, a_small = {self.a_small:g}) would "
                                    f"hold about {n_est:.3g} colloids, more than {MAX_PARTICLES:.0e}. Check L and the "
                                    f"radii (they are in units of a_S).")
        if self.a_large < self.a_small:
            raise InvalidInputError(
                f"The 'a_large' parameter of System must be >= a_small ({self.a_small:g}). Got {self.a_large!r} instead."
            )

    @property
    def volume(self) -> float:
        return self.L**3

    @property
    def n_small(self) -> int:
        """Number of small colloids: round(phi_S V / (4/3 pi a_S^3))."""
        return int(round((1 - self.large_fraction) * self.phi * self.volume / (4 / 3 * math.pi * self.a_small**3)))

    @property
    def n_large(self) -> int:
        """Number of large colloids: round(phi_L V / (4/3 pi a_L^3))."""
        return int(round(self.large_fraction * self.phi * self.volume / (4 / 3 * math.pi * self.a_large**3)))

    @property
    def n_colloids(self) -> int:
        return self.n_small + self.n_large

    def colloid_mass(self, a: float) -> float:
        """Density-matched colloid mass rho (4/3) pi a^3."""
        return self.rho * 4 / 3 * math.pi * a**3


@dataclass(frozen=True)
class Interactions:
    r"""The CM-DPD force law (issue 7), every term switchable. Energies in kT units where named ``*_kT``.

    Parameters
    ----------
    kT : float
        Thermal energy (0.1).
    morse : bool
        Morse on the surface gap, U = U0_ij [e^{-2 kappa h} - 2 e^{-kappa h}], U0_ij = D0 (a_i + a_j)/2.
    D0_kT : float
        Morse depth scale D0 in units of kT (12). Equilibration runs with D0 = 0.
    kappa : float
        Morse inverse range in 1/a_S (60 for gelation).
    morse_cutoff : float
        Morse truncation in units of 1/kappa on h (6: the energy there is 0.5 % of U0; not shifted).
    contact : bool
        Stiff contact repulsion f_c (1 - h/delta_c)^3 ((a_i+a_j)/2)^3 for 0 < h <= delta_c,
        f_c (1 - h) ((a_i+a_j)/2)^3 for h <= 0.
    contact_fc_kT : float
        f_c in kT units (1e4).
    contact_range : float
        delta_c (0.001).
    lubrication : bool
        Squeeze lubrication -mu_ij (e.v_ij) e, mu_ij = (3 pi / 8) eta0 (a_i+a_j)^2 / max(h, h_min), with its
        fluctuation-consistent pair noise (sigma^2 = 2 kT mu).
    eta0 : float
        Solvent viscosity (0.3): lubrication, the implicit Stokes friction 6 pi eta0 a and the Mason number.
    lubrication_hmin, lubrication_cutoff : float
        h_min (0.001) and the cutoff on h (1.0 = r_c).
    dpd : bool
        DPD terms (conservative between solvent-solvent and colloid-solvent; dissipative and random for every pair
        with weight on h). Explicit fidelity only.
    dpd_A_kT, dpd_gamma, dpd_rc : float
        A = 25 kT / r_c (solvent-solvent), gamma = 4.5, r_c = 1.
    """

    kT: float = 0.1
    morse: bool = True
    D0_kT: float = 12.0
    kappa: float = 60.0
    morse_cutoff: float = 6.0
    contact: bool = True
    contact_fc_kT: float = 1.0e4
    contact_range: float = 0.001
    lubrication: bool = False
    eta0: float = 0.3
    lubrication_hmin: float = 0.001
    lubrication_cutoff: float = 1.0
    dpd: bool = False
    dpd_A_kT: float = 25.0
    dpd_gamma: float = 4.5
    dpd_rc: float = 1.0

    def __post_init__(self):
        o = "Interactions"
        for name in ("morse", "contact", "lubrication", "dpd"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInputError(f"The {name!r} parameter of {o} must be a bool. Got {getattr(self, name)!r} instead.")
        for name in ("kT", "kappa", "morse_cutoff", "contact_range", "eta0", "lubrication_hmin",
                     "lubrication_cutoff", "dpd_rc"):
            object.__setattr__(self, name, _pos(getattr(self, name), name, o))
        for name in ("D0_kT", "contact_fc_kT", "dpd_A_kT", "dpd_gamma"):
            object.__setattr__(self, name, _pos(getattr(self, name), name, o, zero=True))

    @property
    def D0(self) -> float:
        """D0 in energy units (D0_kT * kT)."""
        return self.D0_kT * self.kT

    def U0(self, a_i: float, a_j: float) -> float:
        """Size-weighted Morse depth U0_ij = D0 (a_i + a_j)/2."""
        return self.D0 * (a_i + a_j) / 2


#: (section, subsection) -> {field: default} of fields added after the first release (not hashed at their default)
_LATER_FIELDS = {("protocol", "shear"): {"relax": 0.0, "deformer": "lees-edwards"},
                 ("protocol", None): {"start": None, "start_frame": -1}}
#: How the flow enters a shear stage (:class:`Shear`).
DEFORMERS = ("lees-edwards", "boxshear")


@dataclass(frozen=True)
class Quench:
    """An optional stage after gelation: run ``time`` at ``kT`` (None keeps kT) with ``kappa`` (None keeps it)."""

    time: float = 0.0
    kT: float | None = None
    kappa: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "time", _pos(self.time, "time", "Quench", zero=True))
        object.__setattr__(self, "kT", check_float(self.kT, "kT", "Quench", low=0, low_inclusive=False, allow_none=True))
        object.__setattr__(self, "kappa", check_float(self.kappa, "kappa", "Quench", low=0, low_inclusive=False,
                                                      allow_none=True))


@dataclass(frozen=True)
class Shear:
    """Steady simple shear (flow x, gradient y) to ``strain`` at Mason number ``mason`` or shear rate ``rate`` (one).

    ``kappa`` switches the Morse range for yielding (the paper: kappa a = 10); None keeps the gelation kappa.
    ``relax`` runs that long at the shear's kappa without shear first (a "relax" stage: the gel re-equilibrates
    after the switch; see docs/sim.md, "Shearing a gel").

    ``deformer``: ``"lees-edwards"`` (default; simple shear: images across the y faces stream at +-rate L_y,
    velocities are remapped when a particle crosses, the dissipative terms see the image's streaming velocity and
    the implicit solvent streams with the affine profile) or ``"boxshear"``, the paper authors' HOOMD-blue
    ``hoomd.update.BoxShear``, which only tilts the box (no remap, no image velocity, an implicit solvent at
    rest): not simple shear, offered to run and compare the authors' own protocol (docs/sim.md). Both start
    from the affine velocity profile. HOOMD: the authors' build runs either (Lees-Edwards only where a
    deformer exists); the embedded engine both; LAMMPS Lees-Edwards only.
    """

    strain: float = 1.0
    mason: float | None = None
    rate: float | None = None
    kappa: float | None = None
    relax: float = 0.0
    deformer: str = "lees-edwards"

    def __post_init__(self):
        o = "Shear"
        object.__setattr__(self, "strain", check_float(self.strain, "strain", o, low=0, low_inclusive=False))
        if (self.mason is None) == (self.rate is None):
            raise InvalidInputError(
                f"Shear takes exactly one of 'mason' and 'rate'. Got mason={self.mason!r}, rate={self.rate!r}."
            )
        object.__setattr__(self, "mason", check_float(self.mason, "mason", o, low=0, low_inclusive=False, allow_none=True))
        object.__setattr__(self, "rate", check_float(self.rate, "rate", o, low=0, low_inclusive=False, allow_none=True))
        object.__setattr__(self, "kappa", check_float(self.kappa, "kappa", o, low=0, low_inclusive=False,
                                                      allow_none=True))
        object.__setattr__(self, "relax", _pos(self.relax, "relax", o, zero=True))
        object.__setattr__(self, "deformer", check_choice(self.deformer, "deformer", o, DEFORMERS))


@dataclass(frozen=True)
class Protocol:
    """Placement -> equilibration (D0 = 0) -> gelation -> optional quench -> optional shear.

    Times are in simulation time units (the step count is ``round(time / dt)``).

    Parameters
    ----------
    seed : int
        Seeds placement, initial velocities and every thermal noise (counter-based).
    dt : float
        Timestep (1e-3; see docs/sim.md for why the contact repulsion needs it).
    equilibrate, gelate : float
        Durations of the two first stages (0: the stage is skipped, as when continuing from ``start``).
    quench : Quench or None
    shear : Shear or None
    start : str or None
        Start from a trajectory instead of placing the colloids: the colloids' positions (and velocities, where
        the file has them) come from frame ``start_frame`` of this file (any format :func:`gelnet.io.open` reads;
        solvent beads in it are ignored), which must hold the scene's colloids in its order (same count and radii:
        a gelnet trajectory of the same system) in the scene's cubic box. An explicit scene places its solvent
        beads around them (:func:`~gelnet.sim.protocol.place_solvent`). With ``equilibrate = gelate = 0`` the
        run continues the gel: e.g. solvate an implicit gel and shear it in explicit solvent, or age it further.
        A relative path is taken from the current directory.
    start_frame : int
        Frame index of ``start`` (-1, the last, by default).
    """

    seed: int = 0
    dt: float = 1.0e-3
    equilibrate: float = 5.0
    gelate: float = 100.0
    quench: Quench | None = None
    shear: Shear | None = None
    start: str | None = None
    start_frame: int = -1

    def __post_init__(self):
        o = "Protocol"
        object.__setattr__(self, "seed", check_int(self.seed, "seed", o, low=0, high=2**63 - 1))
        object.__setattr__(self, "dt", check_float(self.dt, "dt", o, low=0, low_inclusive=False, high=0.01))
        object.__setattr__(self, "equilibrate", _pos(self.equilibrate, "equilibrate", o, zero=True))
        object.__setattr__(self, "gelate", _pos(self.gelate, "gelate", o, zero=True))
        if isinstance(self.quench, Mapping):
            object.__setattr__(self, "quench", _build(Quench, self.quench, "protocol.quench"))
        if isinstance(self.shear, Mapping):
            object.__setattr__(self, "shear", _build(Shear, self.shear, "protocol.shear"))
        if self.quench is not None and not isinstance(self.quench, Quench):
            raise InvalidInputError(f"The 'quench' parameter of Protocol must be a Quench or None. Got {self.quench!r}.")
        if self.shear is not None and not isinstance(self.shear, Shear):
            raise InvalidInputError(f"The 'shear' parameter of Protocol must be a Shear or None. Got {self.shear!r}.")
        if self.start is not None:
            if isinstance(self.start, os.PathLike):
                object.__setattr__(self, "start", os.fspath(self.start))
            if not isinstance(self.start, str) or not self.start:
                raise InvalidInputError(
                    f"The 'start' parameter of Protocol must be a file path or None. Got {self.start!r} instead.")
        object.__setattr__(self, "start_frame", check_int(self.start_frame, "start_frame", o))


#: Files of a run directory that the output names must not take (rundir.SCENE_FILE, STATUS_FILE, the checkpoints).
_RESERVED_RUN_FILES = ("scene.toml", "run.json", "checkpoint.npz", "restart.gsd")


@dataclass(frozen=True)
class Output:
    """Where and how often a run writes.

    ``frame_period`` (GSD frames of trajectory.gsd), ``log_period`` (log.gsd rows) and
    ``checkpoint_period`` are in steps; ``shear_frame_period`` and ``shear_log_period`` (None: the
    quiescent periods) replace them during the shear stage, where yielding analyses want dense frames. ``gsd`` and ``log`` are file names inside the run directory.
    """

    gsd: str = "trajectory.gsd"
    log: str = "log.gsd"
    frame_period: int = 10_000
    log_period: int = 1_000
    checkpoint_period: int = 50_000
    shear_frame_period: int | None = None
    shear_log_period: int | None = None

    def __post_init__(self):
        o = "Output"
        for name in ("frame_period", "log_period", "checkpoint_period"):
            object.__setattr__(self, name, check_int(getattr(self, name), name, o, low=1))
        for name in ("shear_frame_period", "shear_log_period"):
            object.__setattr__(self, name, check_int(getattr(self, name), name, o, low=1, allow_none=True))
        for name in ("gsd", "log"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v or "/" in v or "\\" in v or v in (".", ".."):
                raise InvalidInputError(f"The {name!r} parameter of {o} must be a plain file name. Got {v!r} instead.")
            if not v.endswith(".gsd"):
                raise InvalidInputError(f"The {name!r} parameter of {o} names a GSD file, so it must end in .gsd. "
                                        f"Got {v!r} instead.")
            if v in _RESERVED_RUN_FILES or v.startswith("lammps-"):
                raise InvalidInputError(f"The {name!r} parameter of {o} cannot be {v!r}: the run directory keeps its "
                                        f"own files under that name ({', '.join(_RESERVED_RUN_FILES)}, lammps-*).")
        if self.gsd == self.log:
            raise InvalidInputError(f"The 'gsd' and 'log' parameters of {o} name the same file {self.gsd!r}; the "
                                    f"trajectory and the log need two files.")


@dataclass(frozen=True)
class Scene:
    """A complete, hashable simulation description.

    Parameters
    ----------
    name : str
        A label (not part of the run id).
    system, interactions, protocol, output : dataclasses above (or dicts of their fields)
    engine : {"embedded", "lammps", "hoomd"}
    fidelity : {"implicit", "explicit"}
        "implicit": Langevin colloids in a continuum solvent (no solvent beads, no DPD terms);
        "explicit": CM-DPD with DPD solvent beads (requires ``system.solvent`` and ``interactions.dpd``).
    description : str
        Free text (not part of the run id).

    Examples
    --------
    >>> scene = Scene.from_dict({"name": "tiny", "system": {"L": 14.0}, "protocol": {"gelate": 1.0}})
    >>> scene.system.n_small, scene.system.n_large
    (66, 8)
    >>> len(scene.run_id)
    12
    """

    name: str = "scene"
    system: System = field(default_factory=System)
    interactions: Interactions = field(default_factory=Interactions)
    protocol: Protocol = field(default_factory=Protocol)
    output: Output = field(default_factory=Output)
    engine: str = "embedded"
    fidelity: str = "implicit"
    description: str = ""

    def __post_init__(self):
        for name, cls in (("system", System), ("interactions", Interactions), ("protocol", Protocol), ("output", Output)):
            value = getattr(self, name)
            if isinstance(value, Mapping):
                object.__setattr__(self, name, _build(cls, value, name))
            elif not isinstance(value, cls):
                raise InvalidInputError(
                    f"The {name!r} parameter of Scene must be a {cls.__name__} or a dict. Got {type(value).__name__}."
                )
        check_choice(self.engine, "engine", "Scene", ENGINES)
        check_choice(self.fidelity, "fidelity", "Scene", FIDELITIES)
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(f"The 'name' parameter of Scene must be a non-empty str. Got {self.name!r} instead.")
        if ("/" in self.name or "\\" in self.name or self.name in (".", "..")
                or any(ord(c) < 32 or ord(c) == 127 for c in self.name)):
            raise InvalidInputError(
                f"The 'name' parameter of Scene names the run directory (runs/<name>-<id>), so it must be a plain name "
                f"without path separators, '..' or control characters. Got {self.name!r} instead."
            )
        if self.fidelity == "explicit" and not (self.system.solvent and self.interactions.dpd):
            raise InvalidInputError(
                "Scene fidelity 'explicit' needs system.solvent = true and interactions.dpd = true (CM-DPD with solvent "
                f"beads). Got solvent={self.system.solvent}, dpd={self.interactions.dpd}."
            )
        if self.fidelity == "implicit" and (self.system.solvent or self.interactions.dpd):
            raise InvalidInputError(
                "Scene fidelity 'implicit' has no solvent beads and no DPD terms: set system.solvent = false and "
                f"interactions.dpd = false, or use fidelity = 'explicit'. Got solvent={self.system.solvent}, "
                f"dpd={self.interactions.dpd}."
            )
        if self.system.n_colloids < 1:
            raise InvalidInputError(f"Scene {self.name!r} holds no colloids (L={self.system.L:g}, phi={self.system.phi:g}).")
        self._check_step_counts()
        a_max = self.system.a_large if self.system.n_large else self.system.a_small
        rmax = 2 * a_max + self.max_cutoff
        if self.system.L < 3 * rmax:
            raise InvalidInputError(
                f"The 'L' parameter of System must be >= 3 x the largest pair range ({3 * rmax:g}) for minimum images "
                f"and cell lists. Got {self.system.L:g} instead."
            )

    # ------------------------------------------------------------------ derived
    @property
    def max_cutoff(self) -> float:
        """The largest cutoff on the surface gap h of any term any stage uses."""
        ia = self.interactions
        kappas = [ia.kappa]
        if self.protocol.quench is not None and self.protocol.quench.kappa:
            kappas.append(self.protocol.quench.kappa)
        if self.protocol.shear is not None and self.protocol.shear.kappa:
            kappas.append(self.protocol.shear.kappa)
        cuts = [ia.contact_range]
        if ia.morse:
            cuts.append(ia.morse_cutoff / min(kappas))
        if ia.lubrication:
            cuts.append(ia.lubrication_cutoff)
        if ia.dpd:
            cuts.append(ia.dpd_rc)
        return max(cuts)

    @property
    def shear_rate(self) -> float | None:
        """The shear stage's rate (from ``mason`` via :func:`mason_to_shear_rate` when given so)."""
        sh = self.protocol.shear
        if sh is None:
            return None
        if sh.rate is not None:
            return sh.rate
        return mason_to_shear_rate(sh.mason, D0=self.interactions.D0, eta=self.interactions.eta0,
                                   a_small=self.system.a_small)

    def _check_step_counts(self) -> None:
        """Every stage a whole number of steps an engine can run: at most MAX_STEPS, and a shear of >= 1 step."""
        p = self.protocol
        times = {"equilibrate": p.equilibrate, "gelate": p.gelate}
        if p.quench is not None:
            times["quench.time"] = p.quench.time
        for name, t in times.items():
            if t / p.dt > MAX_STEPS:
                raise InvalidInputError(f"Scene {self.name!r}: protocol.{name} = {t:g} at dt = {p.dt:g} is "
                                        f"{t / p.dt:.3g} steps, more than {MAX_STEPS:.0e}. Check the times and dt.")
        if p.shear is not None:
            steps = p.shear.strain / (self.shear_rate * p.dt)
            if not 1.0 <= steps <= MAX_STEPS:
                raise InvalidInputError(
                    f"Scene {self.name!r}: a shear to strain {p.shear.strain:g} at rate {self.shear_rate:g} and dt = "
                    f"{p.dt:g} is {steps:.3g} steps; it must be 1 to {MAX_STEPS:.0e} (a rate this "
                    f"{'high reaches the strain within one step' if steps < 1 else 'low never ends'}). Check the rate "
                    f"(or mason) and dt.")

    def to_dict(self) -> dict:
        """The canonical nested dict (None values dropped), as written to scene.toml."""
        return _drop_none(dataclasses.asdict(self))

    @property
    def run_id(self) -> str:
        """12 hex digits of the SHA-256 of the canonical JSON of :meth:`to_dict` without name and description.

        Floats are written with ``repr`` (shortest round-trip), keys sorted, so equal scenes give equal ids on
        every machine and Python version.
        """
        d = self.to_dict()
        d.pop("name", None)
        d.pop("description", None)
        # fields added later are hashed only when they differ from their default, so that the run ids of
        # earlier scenes (and their --resume) stay the same
        for (section, sub), defaults in _LATER_FIELDS.items():
            node = d.get(section, {}).get(sub) if sub else d.get(section)
            if isinstance(node, dict):
                for key, default in defaults.items():
                    if key in node and node[key] == default:
                        del node[key]
        text = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def replace(self, **changes: Any) -> "Scene":
        """A copy with top-level fields replaced; nested ones by ``"protocol.seed": 3`` style keys."""
        d = self.to_dict()
        for key, value in changes.items():
            parts = key.split(".")
            node = d
            for p in parts[:-1]:
                node = node.setdefault(p, {})
                if not isinstance(node, dict):
                    raise InvalidInputError(f"Scene.replace: {key!r} goes inside {p!r}, which is a value, not a section.")
            node[parts[-1]] = dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value
        return Scene.from_dict(d)

    # ------------------------------------------------------------------ io
    @classmethod
    def from_dict(cls, data: Mapping) -> "Scene":
        """Build from a nested mapping; unknown keys raise InvalidInputError naming them."""
        return _build(cls, data, "scene")

    @classmethod
    def from_toml(cls, path) -> "Scene":
        """Load a TOML file (``[system]``, ``[interactions]``, ``[protocol]``, ``[protocol.shear]``, ``[output]``)."""
        path = Path(path)
        if path.is_dir():
            raise NotAFileError(f"The scene file {str(path)!r} is a directory; give a .toml file.")
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise InvalidInputError(f"The scene file {str(path)!r} is not valid TOML: {exc}.") from None
        except UnicodeDecodeError as exc:
            raise InvalidInputError(f"The scene file {str(path)!r} is not valid TOML: it is not UTF-8 text ({exc.reason} "
                                    f"at byte {exc.start}).") from None
        data.setdefault("name", path.stem)
        return cls.from_dict(data)

    def to_toml(self) -> str:
        """The scene as TOML text (round-trips through :meth:`from_toml`)."""
        return _dump_toml(self.to_dict())

    def write(self, path) -> Path:
        """Write :meth:`to_toml` to ``path`` atomically; returns the path."""
        import os

        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(f"# gelnet scene, run id {self.run_id}\n" + self.to_toml())
        os.replace(tmp, path)
        return path


# ---------------------------------------------------------------------- helpers
def _build(cls, data, where):
    if not isinstance(data, Mapping):
        raise InvalidInputError(f"The {where!r} section of a scene must be a table/dict. Got {type(data).__name__}.")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InvalidInputError(
            f"Unknown key(s) {unknown} in the {where!r} section of a scene. Known keys: {sorted(names)}."
        )
    kwargs = dict(data)
    # TOML has integers where floats are meant; the validators accept both.
    return cls(**kwargs)


def _drop_none(d):
    if isinstance(d, dict):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    raise InvalidInputError(f"Cannot write {v!r} to TOML.")


def _dump_toml(d: dict, prefix: str = "") -> str:
    lines = []
    tables = []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables:
        name = f"{prefix}{k}"
        out += f"\n[{name}]\n" + _dump_toml(v, prefix=name + ".")
    return out


def mason_to_shear_rate(mason: float, *, D0: float = 1.2, eta: float = 0.3, a_small: float = 1.0) -> float:
    r"""Shear rate of a Mason number: :math:`\dot\gamma = Mn\, U_0^{SS} / (6 \pi \eta a_S^3)`.

    :math:`U_0^{SS} = D_0 (a_S + a_S)/2 = D_0 a_S` (size-weighted Morse depth, a_S in units of a_S).

    Parameters
    ----------
    mason : float
        Mn_SS (the paper: 5.9).
    D0 : float
        Morse depth scale in energy units (12 kT = 1.2 at kT = 0.1).
    eta : float
        Solvent viscosity. Default 0.3 = eta0 of the CM-DPD law; the DPD solvent it stands for
        (rho = 3, gamma = 4.5, r_c = 1, kT = 0.1) has the Groot-Warren estimate
        45 kT/(2 pi gamma r_c^3) + 2 pi gamma rho^2 r_c^5 / 1575 = 0.32.
    a_small : float
        Small radius (1).

    Examples
    --------
    >>> round(mason_to_shear_rate(5.9), 4)
    1.252
    """
    mason = check_float(mason, "mason", "mason_to_shear_rate", low=0.0)
    return mason * D0 * a_small / (6 * math.pi * eta * a_small**3)


def shear_rate_to_mason(rate: float, *, D0: float = 1.2, eta: float = 0.3, a_small: float = 1.0) -> float:
    """Inverse of :func:`mason_to_shear_rate`: Mn = 6 pi eta rate a_S^3 / U0_SS."""
    rate = check_float(rate, "rate", "shear_rate_to_mason", low=0.0)
    return 6 * math.pi * eta * rate * a_small**3 / (D0 * a_small)


def list_scenes() -> list[str]:
    """Names of the scenes shipped in gelnet/sim/scenes/."""
    return sorted(p.stem for p in _SCENE_DIR.glob("*.toml"))


def load_scene(name_or_path) -> Scene:
    """A shipped scene by name (``"demo"``), a path to a TOML file, a dict or a Scene.

    A bare name of a shipped scene (a str without ``.toml`` or ``/``) is the shipped scene even when a file of that
    name sits in the working directory; pass a Path (or ``./demo``) for the file."""
    if isinstance(name_or_path, Scene):
        return name_or_path
    if isinstance(name_or_path, Mapping):
        return Scene.from_dict(name_or_path)
    text = str(name_or_path)
    path = Path(text)
    shipped = _SCENE_DIR / f"{text}.toml"
    if shipped.exists() and not isinstance(name_or_path, Path) and path.suffix != ".toml" and "/" not in text:
        return Scene.from_toml(shipped)  # a shipped name wins over a stray local file of that name
    if path.suffix == ".toml" or path.is_file():
        if not path.exists():
            raise InvalidInputError(f"The scene file {text!r} does not exist.")
        return Scene.from_toml(path)
    shipped = _SCENE_DIR / f"{text}.toml"
    if shipped.exists():
        return Scene.from_toml(shipped)
    raise InvalidInputError(
        f"Unknown scene {text!r}. Shipped scenes: {', '.join(list_scenes())}; or give a path to a .toml file."
    )
