"""The stages of :func:`gelnet.analyze`, in pipeline order.

read, quench, contacts, table, ebc, clusters, modulus, yielding.

Cache keys (namespace, input, parameters) are those gelnet has always used, so an existing cache still hits.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._cache import frame_digest
from .._validation import check_float
from ..classes import figure_columns
from ..errors import FrameIndexError, InvalidInputError
from .stage import Stage, arrays_to_df, df_to_arrays

__all__ = ["ReadStage", "QuenchStage", "ContactsStage", "TableStage", "EbcStage", "ClustersStage", "ModulusStage",
           "YieldingStage", "ANALYZE_PRESET", "YIELD_TABLES"]

#: The clustering preset of :func:`analyze` when ``cluster_options`` names none (docs/clusters.md, "Calibration").
ANALYZE_PRESET = "calibrated"
#: The yielding tables, in the order they are computed (and written).
YIELD_TABLES = ("survival", "d2min", "fabric", "bond_strain", "stress")

#: warnings.catch_warnings swaps the process-wide filter list (Python < 3.14), so two threads inside it at once (the
#: dask threads scheduler running several analyses) restore each other's filters mid-block: a warning that one
#: analysis should record then escapes, or raises under an "error" filter. The stages capture under this lock.
_WARNINGS_LOCK = threading.RLock()


@contextlib.contextmanager
def _captured_warnings():
    """Record every warning of the block (a list of WarningMessage), one thread at a time."""
    with _WARNINGS_LOCK, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def _int_seed(seed) -> bool:
    return isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)


def _potential(potential):
    from ..mechanics import Morse

    return Morse() if potential is None else potential


# ---------------------------------------------------------------------------- read, quench, contacts, table
class ReadStage(Stage):
    """The analysed frame (``ctx.frame``) and, for a trajectory past its first frame, the gel's age."""

    name = "read"
    provides = "read"

    def run(self, ctx):
        k = ctx.index
        ctx.frame = ctx.src[k] if ctx.src is not None else ctx.frames[k]
        age = None
        if ctx.src is not None and k > 0:
            (age, notes), _ = _AGE.cached_value(ctx, k)
            ctx.notes.extend(notes)
        ctx.results["age"] = age
        return None


class _AgeValue(Stage):
    """The gel's age at frame k (:func:`_gel_age`, which reads every frame up to k: ≈ 0.5 s per analysis of a
    reduced run, most of a cached rerun), cached by the trajectory file's identity and the scene file's. Not a
    pipeline stage: :class:`ReadStage` asks it for the value."""

    name = "age"

    def cache_key(self, ctx, k):
        if ctx.file_digest is None:
            return None
        from .._cache import file_digest

        scene_file = _scene_file(ctx.source)
        return ctx.file_digest, {"k": int(k), "delta": ctx.delta,
                                 "scene": None if scene_file is None else file_digest(scene_file),
                                 "start": _start_digests(scene_file)}

    def valid(self, a, ctx, k):
        return "age" in a and "notes" in a

    def compute(self, ctx, k):
        notes = []
        return _gel_age(ctx.source, ctx.src, k, ctx.delta, notes), notes

    def to_arrays(self, value):
        age, notes = value
        return {"age": np.array(json.dumps(age)), "notes": np.array(notes, dtype=str)}

    def from_arrays(self, a, ctx, k):
        return json.loads(str(a["age"])), [str(n) for n in a["notes"]]


_AGE = _AgeValue()


def _start_digests(scene_file, depth=0):
    """Digests of the trajectories a continued run started from (``protocol.start``, followed back), [] for none:
    the age of a continued run depends on them (:func:`_continued_age`)."""
    from .._cache import file_digest

    if scene_file is None or depth > 8:
        return []
    try:
        from ..sim import Scene

        start = Scene.from_toml(scene_file).protocol.start
    except Exception:  # a damaged or foreign scene file: _gel_age notes it
        return []
    if start is None or not Path(start).is_file():
        return [None] if start is not None else []
    return [file_digest(Path(start))] + _start_digests(_scene_file(Path(start)), depth + 1)


@dataclass(frozen=True)
class PotentialParams:
    potential: Any = None


class QuenchStage(Stage):
    """The energy-minimised frame (cached by frame content and potential) and a note on the minimum."""

    name = "quench"
    requires = ("read",)
    cached = True
    Params = PotentialParams

    def plan(self, ctx):
        return _potential(self.params.potential)

    def cache_key(self, ctx, pot):
        return frame_digest(ctx.frame), {"potential": pot}

    def valid(self, a, ctx, pot):
        return (a["positions"].shape == ctx.frame.positions.shape and "note" in a
                and bool(np.all(np.isfinite(a["positions"]))))

    def compute(self, ctx, pot):
        from ..mechanics import minimize

        fr = ctx.frame
        res = minimize(fr, potential=pot)
        note = (
            f"quenched with {pot!r}: max force {res.max_force:.3g} after {res.n_steps} FIRE and {res.n_newton} Newton "
            f"steps, {res.n_negative} negative Hessian eigenvalues"
        )
        out = res.frame.replace(images=None) if fr.images is None else res.frame
        return out, note

    def to_arrays(self, value):
        out, note = value
        return {"positions": np.array(out.positions), "note": note}

    def from_arrays(self, a, ctx, pot):
        return ctx.frame.replace(positions=a["positions"]), str(a["note"])

    def apply(self, ctx, value, pot):
        ctx.frame, note = value
        ctx.notes.append(note)


class ContactsStage(Stage):
    """The contact network of the frame (``ctx.network``) and the frame's content digest (the cache input)."""

    name = "contacts"
    requires = ("read",)

    def run(self, ctx):
        from ..topology import contact_network

        ctx.network = contact_network(ctx.frame, delta=ctx.delta)
        ctx.digest = frame_digest(ctx.frame)
        return None


@dataclass(frozen=True)
class TableParams:
    #: The cheap classes computed with the table ("tetrahedra", "bipyramids").
    classes: tuple = ()


class TableStage(Stage):
    """The bond table with the cheap classes (tetrahedra, bipyramids); timed as "tetrahedra" when it has any."""

    requires = ("contacts",)
    provides = "table"
    Params = TableParams

    @property
    def name(self):
        return "tetrahedra" if self.params.classes else "table"

    def run(self, ctx):
        from ..topology import bond_table

        ctx.table = bond_table(ctx.network, classes=self.params.classes, seed=None)
        return None


# ---------------------------------------------------------------------------- ebc, clusters
@dataclass(frozen=True)
class EbcParams:
    fraction: float = 0.1
    k: int | None = None
    backend: str = "local"
    chunks: int | None = None


class EbcStage(Stage):
    """Edge betweenness (÷ n_bonds) and the top ``fraction`` flagged ``high_ebc``; cached unless sampled with a
    non-int seed."""

    name = "ebc"
    requires = ("table",)
    cached = True
    Params = EbcParams

    def cache_key(self, ctx, plan):
        k, seed = self.params.k, ctx.seed
        if not (k is None or _int_seed(seed)):
            return None
        return ctx.digest, {"delta": ctx.delta, "k": k, "seed": None if k is None else int(seed)}

    def valid(self, a, ctx, plan):
        return a["raw"].shape == (ctx.network.n_bonds,) and bool(np.all(np.isfinite(a["raw"])))

    def compute(self, ctx, plan):
        from ..topology import edge_betweenness

        p = self.params
        if p.backend == "dask" and p.k is None:
            from .study import distributed_edge_betweenness

            return distributed_edge_betweenness(ctx.network, chunks=p.chunks)
        return edge_betweenness(ctx.network, k=p.k, seed=ctx.seed)

    def to_arrays(self, raw):
        return {"raw": raw}

    def from_arrays(self, a, ctx, plan):
        return a["raw"]

    def apply(self, ctx, raw, plan):
        from ..topology import top_fraction

        net = ctx.network
        b = raw / net.n_bonds if net.n_bonds else raw.copy()
        ctx.table["ebc"] = b
        ctx.table["high_ebc"] = top_fraction(b, self.params.fraction)


@dataclass(frozen=True)
class ClusterParams:
    #: Keyword options of :func:`gelnet.topology.clusters` (a preset is added when none is named).
    options: Any = None


class ClustersStage(Stage):
    """Cluster labels (cached for int seeds), the bridges and what made them (``results["clusters"]``).

    Warnings raised while the labels are found (or read) are recorded as "clusters: ..." notes after the
    clustering's own notes; only the latter are cached.
    """

    name = "clusters"
    requires = ("table",)
    cached = True
    Params = ClusterParams

    def run(self, ctx):
        with _captured_warnings() as caught:
            plan = self.plan(ctx)
            value, hit = self.cached_value(ctx, plan)
        self.apply(ctx, value, plan)
        ctx.notes.extend(f"clusters: {w.message}" for w in caught)
        return hit

    def plan(self, ctx):
        opts = dict(self.params.options or {})
        opts.setdefault("preset", ANALYZE_PRESET)
        return opts

    def cache_key(self, ctx, opts):
        if not _int_seed(ctx.seed):
            return None
        # n_jobs runs the seeds in parallel with the serial result (tested): not part of the key
        key_opts = {k: v for k, v in opts.items() if k != "n_jobs"}
        # what the preset means today: a preset whose settings change (the calibrated merge, session 9) is a new key
        from ..topology._clusters import MERGE_REFERENCE_BONDS, PRESETS

        resolved = dict(PRESETS.get(opts.get("preset"), {}), merge_reference_bonds=MERGE_REFERENCE_BONDS)
        return ctx.digest, {"delta": ctx.delta, "seed": int(ctx.seed), "options": key_opts, "preset": resolved,
                            "version": 2}

    def valid(self, a, ctx, opts):
        return (a["labels"].shape == (ctx.network.n_particles,)
                and all(n in a for n in ("k", "k_bic", "bic", "notes", "meta", "confidence")))

    def compute(self, ctx, opts):
        """(labels, info, notes, cache arrays); ``info["bridge_confidence"]`` is the per-bond seed agreement."""
        from ..topology import clusters

        res = clusters(ctx.network, seed=ctx.seed, progress=ctx.progress, **opts)
        bic = res.bic_curve
        meta = {"preset": str(opts["preset"]), "method": str(res.params.get("method", "gmm")),
                "n_seeds": int(res.params.get("n_seeds", 1)),
                "seed_agreement": None if res.seed_ari is None else float(res.seed_agreement),
                "mean_particle_agreement": None if res.agreement is None else float(np.nanmean(res.agreement)),
                "options": {k: v for k, v in opts.items() if isinstance(v, (int, float, str, bool))}}
        info = {"k": int(res.k), "k_bic": int(res.k_bic), "bic": bic.tolist(), **meta,
                "bridge_confidence": res.bridge_agreement}
        conf = np.zeros(0) if res.bridge_agreement is None else res.bridge_agreement
        arrays = {"labels": res.labels, "k": res.k, "k_bic": res.k_bic, "bic": bic.reshape(-1, 2),
                  "notes": np.array(list(res.notes), dtype=str), "meta": np.array(json.dumps(meta)),
                  "confidence": conf}
        return res.labels, info, list(res.notes), arrays

    def to_arrays(self, value):
        return value[3]

    def from_arrays(self, a, ctx, opts):
        info = {"k": int(a["k"]), "k_bic": int(a["k_bic"]), "bic": a["bic"].tolist(), **json.loads(str(a["meta"]))}
        conf = a["confidence"]
        info["bridge_confidence"] = conf if len(conf) else None
        return a["labels"], info, [str(s) for s in a["notes"]], None

    def apply(self, ctx, value, opts):
        import pandas as pd

        from ..topology import bridges

        labels, info, notes, _ = value
        net, table = ctx.network, ctx.table
        ctx.notes.extend(notes)
        labels = np.asarray(labels)
        table["cluster_i"] = labels[net.i]
        table["cluster_j"] = labels[net.j]
        table["bridge"] = pd.Categorical(np.asarray(bridges(net, labels)), categories=["none", "SB", "MB"])
        conf = info.pop("bridge_confidence", None)
        table["bridge_confidence"] = np.full(net.n_bonds, np.nan) if conf is None else np.asarray(conf, float)
        ctx.results["clusters"] = info


# ---------------------------------------------------------------------------- modulus
_MODULUS_TOTALS = ("G_A", "G_NA", "G", "sigma_yy", "G_A_full", "G_full")


class ModulusStage(Stage):
    """G = G_A - G_NA with its per-bond split (columns ``G_A``, ``G_NA``) and the per-class table (Fig. 3).

    Warnings of :func:`gelnet.mechanics.shear_modulus` are recorded as "modulus: ..." notes and cached
    with the value.
    """

    name = "modulus"
    requires = ("table",)
    cached = True
    Params = PotentialParams

    def plan(self, ctx):
        return _potential(self.params.potential)

    def cache_key(self, ctx, pot):
        return ctx.digest, {"delta": ctx.delta, "potential": pot}

    def valid(self, a, ctx, pot):
        from ..mechanics import ModulusDiagnostics

        pb = arrays_to_df(a, "per_bond")
        return (len(pb) == ctx.network.n_bonds and a["displacement"].shape[0] == ctx.frame.n_particles
                and "notes" in a
                and all(f"diag:{f.name}" in a for f in dataclasses.fields(ModulusDiagnostics))
                and all(n in a for n in (*_MODULUS_TOTALS, "volume", "xi")))

    def compute(self, ctx, pot):
        from ..mechanics import shear_modulus

        with _captured_warnings() as caught:
            res = shear_modulus(ctx.frame, potential=pot, network=ctx.network)
        return res, [f"modulus: {w.message}" for w in caught]

    def to_arrays(self, value):
        res, notes = value
        arrays = {n: getattr(res, n) for n in (*_MODULUS_TOTALS, "volume")}
        arrays.update(df_to_arrays(res.per_bond, "per_bond"))
        arrays.update(displacement=res.displacement, xi=res.xi, notes=np.array(notes, dtype=str))
        for f in dataclasses.fields(res.diagnostics):
            v = getattr(res.diagnostics, f.name)
            arrays[f"diag:{f.name}"] = np.array(-1 if v is None and f.name == "n_zero_modes" else v)
        return arrays

    def from_arrays(self, a, ctx, pot):
        from ..mechanics import ModulusDiagnostics, ShearModulus

        per_bond = arrays_to_df(a, "per_bond")
        diag = ModulusDiagnostics(**{f.name: a[f"diag:{f.name}"].item() for f in dataclasses.fields(ModulusDiagnostics)})
        res = ShearModulus(*(float(a[n]) for n in _MODULUS_TOTALS), per_bond=per_bond, displacement=a["displacement"],
                           xi=a["xi"], volume=float(a["volume"]), diagnostics=diag)
        return res, [str(s) for s in a["notes"]]

    def apply(self, ctx, value, pot):
        res, notes = value
        net, table = ctx.network, ctx.table
        ctx.notes.extend(notes)
        pb = res.per_bond
        if not (np.array_equal(pb["i"].to_numpy(), net.i) and np.array_equal(pb["j"].to_numpy(), net.j)):
            ctx.unavailable["mechanics"] = "shear_modulus returned bonds in another order than the network"
            return
        if any(c in table for c in ("in_tetrahedron", "high_ebc", "bridge")):
            ctx.results["modulus_by_class"] = res.by_class(
                table, normalize="tetrahedra" if "in_tetrahedron" in table else None)
        d = res.diagnostics
        totals = {"G_A": res.G_A, "G_NA": res.G_NA, "G": res.G, "sigma_yy": res.sigma_yy, "G_A_full": res.G_A_full,
                  "G_full": res.G_full, "solver": d.solver, "residual": float(d.residual),
                  "max_force": float(d.max_force), "n_dangling": int(d.n_dangling)}
        ctx.results["modulus"] = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in totals.items()}
        table["G_A"] = pb["G_A"].to_numpy()
        table["G_NA"] = pb["G_NA"].to_numpy()


# ---------------------------------------------------------------------------- yielding
@dataclass(frozen=True)
class YieldingParams:
    classes: tuple = ()
    d2min_cutoff: float | None = None
    frames: Any = None
    threshold: float | None = None
    backend: str = "serial"
    n_jobs: int | None = None


class YieldingStage(Stage):
    """Bond survival, D²min, fabric and bond strain per class, stress-strain and the overshoot (``results``).

    Cached by the trajectory file's identity (not for in-memory sources). The break threshold and where it
    came from are noted first; warnings inside the yielding functions are recorded as "yielding: ..." notes.
    """

    name = "yielding"
    requires = ("table",)
    cached = True
    Params = YieldingParams

    def plan(self, ctx):
        p, func = self.params, "analyze"
        if p.threshold is None:
            threshold, origin = _scene_break_threshold(ctx.source, ctx.delta)
        else:
            threshold = check_float(p.threshold, "yield_threshold", func, low=0.0, low_inclusive=False)
            origin = "given"
        ctx.notes.append(f"yielding: bond-break threshold h > {threshold:g} ({origin})")
        ctx.results["yield_threshold"] = threshold
        n_frames, ref = ctx.n_frames, ctx.index
        if p.frames is None:
            idx = np.arange(ref, n_frames)
        else:
            idx = np.asarray(p.frames, dtype=np.int64)
            idx = np.where(idx < 0, idx + n_frames, idx)
            if idx.size == 0 or idx.min() < 0 or idx.max() >= n_frames:
                raise FrameIndexError(f"The 'yield_frames' parameter of analyze must index the {n_frames} frames.")
        cutoff = 5.0 * float(np.median(ctx.frame.radii)) if p.d2min_cutoff is None else p.d2min_cutoff
        table = ctx.table
        cls_table = table[[c for c in ("i", "j", *figure_columns()) if c in table]]
        if cls_table.shape[1] == 2:
            cls_table = None
        return {"frames": idx, "cutoff": cutoff, "classes": cls_table, "threshold": threshold}

    def cache_key(self, ctx, plan):
        if ctx.file_digest is None:
            return None
        cls_table = plan["classes"]
        return ctx.file_digest, {
            "ref": ctx.index, "frames": plan["frames"], "delta": ctx.delta, "threshold": plan["threshold"],
            "cutoff": plan["cutoff"], "classes": list(self.params.classes),
            "table": frame_digest(ctx.frame) + str([] if cls_table is None else
                                                   [cls_table[c].astype(str).tolist() for c in cls_table])}

    def valid(self, a, ctx, plan):
        return ([arrays_to_df(a, n) for n in YIELD_TABLES if f"{n}:__order__" in a] is not None
                and "unavailable" in a and "notes" in a)

    def compute(self, ctx, plan):
        """(tables, overshoot, notes, unavailable)."""
        from .. import yielding as Y

        p = self.params
        # the yielding functions open (and close) their own view of the source
        src = ctx.frames if ctx.src is None else ctx.source
        ref, idx, cls_table = ctx.index, plan["frames"], plan["classes"]
        common = dict(reference=ref, network=ctx.network, frames=idx, backend=p.backend, n_jobs=p.n_jobs,
                      progress=ctx.progress)
        out, notes, unavailable, overshoot = {}, [], {}, None
        with _captured_warnings() as caught:
            out["survival"] = Y.bond_survival(src, classes=cls_table, threshold=plan["threshold"], **common)
            out["d2min"] = Y.d2min_series(src, cutoff=plan["cutoff"], classes=cls_table, **common).table
            out["fabric"] = Y.bond_orientation(src, classes=cls_table, **common)
            out["bond_strain"] = Y.bond_strain(src, classes=cls_table, **common)
            try:
                overshoot = _stress(Y, src, ref, idx, out, notes)
            except InvalidInputError as exc:
                unavailable["stress"] = f"no stress-strain: {exc}"
        notes += [f"yielding: {w.message}" for w in caught]
        return out, overshoot, notes, unavailable

    def to_arrays(self, value):
        out, overshoot, notes, unavailable = value
        arrays = {}
        for n, df in out.items():
            arrays.update(df_to_arrays(df, n))
        if overshoot is not None:
            arrays["overshoot"] = np.array(json.dumps(overshoot))
        arrays["unavailable"] = np.array(json.dumps(unavailable))
        arrays["notes"] = np.array(notes, dtype=str)
        return arrays

    def from_arrays(self, a, ctx, plan):
        out = {n: arrays_to_df(a, n) for n in YIELD_TABLES if f"{n}:__order__" in a}
        over = json.loads(str(a["overshoot"])) if "overshoot" in a else None
        return out, over, [str(s) for s in a["notes"]], json.loads(str(a["unavailable"]))

    def apply(self, ctx, value, plan):
        out, overshoot, notes, unavailable = value
        ctx.results["yielding"] = out
        ctx.results["overshoot"] = overshoot
        ctx.notes.extend(notes)
        ctx.unavailable.update(unavailable)


def _stress(Y, src, ref, idx, out, notes):
    """``out["stress"]``: stress vs strain relative to the reference frame; returns the overshoot (None below 5
    frames)."""
    stress = Y.shear_stress(src, frames=idx)
    ref_strain = float(Y.shear_stress(src, frames=[ref])["strain"].iloc[0]) if ref not in idx else \
        float(stress["strain"].to_numpy()[list(idx).index(ref)])
    stress = stress.assign(strain=stress["strain"] - ref_strain)
    out["stress"] = stress
    overshoot = None
    if len(stress) >= 5:
        o = Y.stress_overshoot(stress["strain"].to_numpy(), stress["stress"].to_numpy())
        overshoot = {"found": bool(o.found), "strain": float(o.strain), "stress": float(o.stress),
                     "index": int(o.index), "drop": float(o.drop), "startup_strain": float(o.startup_strain)}
        if o.startup_index >= 0:
            notes.append(f"yielding: the stress maximum at strain {o.startup_strain:.3g} is a start-up "
                         "transient (it decays and the stress rises again to the overshoot); set aside")
    return overshoot


# ---------------------------------------------------------------------------- the scene beside a simulated trajectory
def _scene_file(source):
    """The ``scene.toml`` that ``gelnet simulate`` writes beside its trajectory, or None."""
    path = getattr(source, "path", source)
    if isinstance(path, (str, os.PathLike)):
        scene_file = Path(path).parent / "scene.toml"
        if scene_file.is_file():
            return scene_file
    return None


def _gel_age(source, src, k, delta, notes, depth=0):
    """Age of the gel at frame k in units of its percolation time (frames 0..k), or None if it is not known (the gel
    has not percolated, or percolates from the first frame on: its percolation time is not in this trajectory).

    A run that started from another trajectory (``protocol.start`` in the scene beside it) continues that gel: its
    percolation time is the source's and its age the source's at the start frame plus this run's time."""
    from ..topology import percolation_time

    origin, why, continued = None, "the first frame's time", None
    scene_file = _scene_file(source)
    if scene_file is not None:
        try:
            from ..sim import Scene

            protocol = Scene.from_toml(scene_file).protocol
            origin = float(protocol.equilibrate)
            why = f"the end of equilibration in {scene_file}"
            continued = protocol if protocol.start is not None else None
        except Exception as exc:  # a damaged or foreign scene file: say so and fall back
            notes.append(f"age: {scene_file} could not be read ({exc}); time counted from the first frame")
    if continued is not None:
        return _continued_age(continued, src, k, delta, notes, depth)
    try:
        p = percolation_time(src, delta=delta, stop=k + 1, origin=origin)
    except InvalidInputError as exc:  # e.g. frames without logged times: the age is unknown, the analysis goes on
        notes.append(f"age: unknown ({exc})")
        return None
    t = float(p.table["time"].iloc[-1]) - p.origin
    if not p.found:
        notes.append(f"age: the trajectory does not percolate (3-D) up to frame {k} (age {t:g} from {why})")
        return None
    if p.time <= 0 or int(p.table["dimension"].iloc[0]) == 3:
        notes.append(f"age: the gel percolates from the trajectory's first frame on, so its percolation time is not in "
                     f"this trajectory and its age in units of it is unknown (time {t:g} from {why})")
        return None
    return {"percolation_time": p.time, "stable_time": p.stable_time, "origin": p.origin, "origin_from": why,
            "age": t, "age_over_percolation": t / p.time, "frames": int(len(p.table))}


def _continued_age(protocol, src, k, delta, notes, depth):
    """:func:`_gel_age` of a run started from ``protocol.start``: the source's age at its frame plus this run's time."""
    from .. import io

    path = Path(protocol.start)
    if depth > 8 or not path.is_file():
        notes.append(f"age: the run started from {path} (protocol.start), which "
                     + ("continues a chain too long to follow" if depth > 8 else "is not there")
                     + "; the gel's age is unknown")
        return None
    with io.open(path) as t:
        ks = protocol.start_frame % len(t)
        base = _gel_age(path, t, ks, delta, notes, depth + 1)
    if base is None:
        return None
    # this run's own time: its frames' times (no contact network needed, the source's percolation is the gel's)
    age = base["age"] + float(src[k].time) - float(src[0].time)
    return {"percolation_time": base["percolation_time"], "stable_time": base["stable_time"], "origin": base["origin"],
            "origin_from": f"{base['origin_from']}, continued from frame {ks} of {path} (protocol.start)",
            "age": age, "age_over_percolation": age / base["percolation_time"], "frames": base["frames"] + int(k) + 1}


def _scene_break_threshold(source, delta):
    """(threshold, origin): 3/κ of the shear stage of the scene beside a simulated trajectory, else ``delta``.

    ``gelnet simulate`` writes ``scene.toml`` beside ``trajectory.gsd``; its shear stage's κ (or the
    gelation κ when the shear keeps it) sets the range of the potential the bonds were sheared with.
    """
    scene_file = _scene_file(source)
    if scene_file is not None:
        try:
            from ..sim import Scene

            scene = Scene.from_toml(scene_file)
        except Exception as exc:  # a damaged or foreign scene file: say so and fall back
            return delta, f"the contact delta; {scene_file} could not be read: {exc}"
        shear = scene.protocol.shear
        if shear is not None:
            kappa = shear.kappa if shear.kappa else scene.interactions.kappa
            return 3.0 / kappa, f"3/kappa of the shear stage in {scene_file}, kappa = {kappa:g}"
    return delta, "the contact delta: no scene with a shear stage beside the trajectory"
