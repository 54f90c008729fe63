"""The whole study of one gel in one call: :func:`analyze` (and its scale-out helpers).

``gelnet.analyze(source)`` reads one frame, builds its contact network and bond table
(tetrahedra, bipyramids, EBC, clusters and bridges), the paper's summaries (class
overlaps, Fig. 1e; EBC CCDF per class, Fig. 1f; composition, Fig. 2), the shear modulus
split by class (Fig. 3) and, for a sheared trajectory, the yielding results (Fig. 4, S1).
Only what was asked for is computed; the expensive steps (EBC, clusters, modulus, yielding)
are cached on disk (:mod:`gelnet._cache`), so a second call is instant and identical.

Scale-out: :func:`analyze_frames` (many frames of one trajectory, through the frame backends
of :mod:`gelnet.analysis.base`), :func:`analyze_many` (many trajectories) and
:func:`distributed_edge_betweenness` (one large graph's EBC split by sources over dask workers).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._atomic import atomic_directory, check_output_dir, write_table, write_text
from ._cache import Cache, file_digest, frame_digest, resolve_cache
from ._validation import check_choice, check_float, check_int
from .classes import FIGURE_CLASSES, figure_columns
from ._version import __version__
from .errors import FrameIndexError, InvalidInputError, MissingDependencyError
from .frame import Frame

__all__ = ["Analysis", "analyze", "analyze_frames", "analyze_many", "distributed_edge_betweenness", "CLASSES"]

CLASSES = ("tetrahedra", "bipyramids", "ebc", "bridges")
#: Names of the files :meth:`Analysis.write` may write (an earlier output holding only these is replaced).
OUTPUT_FILES = ("bonds.csv", "bonds.parquet", "summary.json", "labels.gsd", "overlaps.csv", "composition.csv",
                "ebc_ccdf.csv", "modulus_by_class.csv", "survival.csv", "d2min.csv", "fabric.csv", "bond_strain.csv",
                "stress.csv")
_COLUMN_ORDER = ("i", "j", "kind", "h", "in_tetrahedron", "in_bipyramid", "ebc", "high_ebc", "cluster_i", "cluster_j",
                 "bridge", "bridge_confidence", "G_A", "G_NA")


# ---------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class Analysis:
    """Result of :func:`analyze`: one frame's bond table, the paper's summaries and, for a trajectory, yielding.

    Attributes
    ----------
    bond_table : pandas.DataFrame
        One row per bond: ``i``, ``j``, ``kind``, ``h``, then the class columns asked for
        (``in_tetrahedron``, ``in_bipyramid``, ``ebc`` (÷ n_bonds), ``high_ebc``,
        ``cluster_i``, ``cluster_j``, ``bridge``) and, with mechanics, ``G_A`` and ``G_NA``
        (each bond's contribution, energy / length^3; the columns sum to the totals).
    overlaps : pandas.DataFrame
        :func:`gelnet.topology.class_overlaps` (Fig. 1e).
    composition : pandas.DataFrame
        :func:`gelnet.topology.class_composition`: SS / SL / LL fractions per class (Fig. 2).
    ebc_ccdf : pandas.DataFrame or None
        :func:`gelnet.topology.ccdf` of the EBC per class (Fig. 1f); None without "ebc".
    modulus : dict or None
        Totals G_A, G_NA, G, sigma_yy, G_A_full, G_full and the solver diagnostics.
    modulus_by_class : pandas.DataFrame or None
        ``ShearModulus.by_class`` of the bond table, normalised by the tetrahedra's per-bond
        mean (Fig. 3) when "tetrahedra" was computed.
    clusters : dict or None
        What made the bridges: ``preset``, ``method``, ``n_seeds``, ``options``; ``k``,
        ``k_bic``, the BIC curve ``bic`` (pairs k, BIC) and, with several seeds,
        ``seed_agreement`` (mean ARI between seeds) and ``mean_particle_agreement``.
    yielding : dict of pandas.DataFrame
        For a trajectory with ``yielding=True``: "survival" (cumulative broken fraction per
        class vs strain, Fig. 4a), "d2min" (per class, Fig. 4b), "fabric" and "bond_strain"
        (Fig. S1), "stress" (stress vs strain relative to the reference). Empty otherwise.
    overshoot : dict or None
        The stress overshoot (strain, stress, found) when the stress was logged.
    unavailable : dict
        Name -> reason for every result asked for that this installation or input could not give.
    frame : Frame
        The analysed frame (the reference frame with yielding).
    network : ContactNetwork
    frame_index : int
    source : str
    params : dict
    timings : dict
        Seconds per stage (near 0 for a cache hit).
    cached : dict
        Stage -> whether it came from the cache.
    notes : tuple of str
        Warnings raised inside the steps, recorded.
    age : dict or None
        For a trajectory of several frames: the gel's age at the analysed frame in units of its
        percolation time (:func:`gelnet.topology.percolation_time` over the frames up to it):
        ``percolation_time``, ``stable_time``, ``origin``, ``age`` and ``age_over_percolation``
        (None when the trajectory does not percolate by then). None for a single frame.
    """

    bond_table: Any
    overlaps: Any
    composition: Any
    ebc_ccdf: Any
    modulus: dict | None
    modulus_by_class: Any
    clusters: dict | None
    yielding: dict
    overshoot: dict | None
    unavailable: dict
    frame: Frame = field(repr=False)
    network: Any = field(repr=False)
    frame_index: int = 0
    source: str = ""
    params: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict, repr=False)
    cached: dict = field(default_factory=dict, repr=False)
    notes: tuple = ()
    age: dict | None = None

    @property
    def classes(self) -> list[str]:
        """The bond classes computed (in the order of :data:`CLASSES`)."""
        t = self.bond_table
        col = {"tetrahedra": "in_tetrahedron", "bipyramids": "in_bipyramid", "ebc": "high_ebc", "bridges": "bridge"}
        return [c for c in CLASSES if col[c] in t]

    def to_dataframe(self):
        """The bond table (a copy)."""
        return self.bond_table.copy()

    def particle_labels(self) -> dict:
        """Per-particle labels for OVITO: degree, cluster, and whether a particle touches each bond class."""
        from .topology import class_masks

        net = self.network
        n = net.n_particles
        out = {"degree": net.degree.astype(np.int32)}
        if "cluster_i" in self.bond_table:
            lab = np.full(n, -1, dtype=np.int32)
            lab[net.i] = self.bond_table["cluster_i"].to_numpy()
            lab[net.j] = self.bond_table["cluster_j"].to_numpy()
            out["cluster"] = lab
        for name, m in class_masks(self.bond_table).items():
            if name == "all":
                continue
            touch = np.zeros(n, dtype=bool)
            touch[net.i[m]] = True
            touch[net.j[m]] = True
            out[f"in_{name}"] = touch
        return out

    def to_dict(self) -> dict:
        """The JSON summary (what ``gelnet analyze`` writes to summary.json)."""
        t = self.bond_table
        net = self.network
        f = self.frame
        n = f.n_particles
        d = {
            "gelnet": __version__,
            "source": self.source,
            "frame": self.frame_index,
            "step": int(f.step),
            "strain": float(f.strain),
            "particles": int(n),
            "bonds": int(net.n_bonds),
            "mean_coordination": 2 * net.n_bonds / max(n, 1),
            "delta": float(net.delta),
            "box": list(map(float, f.box.to_hoomd())),
            "periodic": list(map(bool, f.box.periodic)),
            "largest_component_fraction": float(np.bincount(net.components()).max() / n) if n else 0.0,
            "classes": self.classes,
        }
        for col in ("in_tetrahedron", "in_bipyramid", "high_ebc"):
            if col in t:
                d[f"fraction_{col}"] = float(t[col].mean()) if len(t) else 0.0
        if "bridge" in t:
            counts = t["bridge"].astype(str).value_counts()
            d["bridges_SB"] = int(counts.get("SB", 0))
            d["bridges_MB"] = int(counts.get("MB", 0))
        if self.clusters is not None:
            d["clusters"] = {k: v for k, v in self.clusters.items() if k != "bridge_confidence"}
        d["overlaps"] = _records(self.overlaps)
        d["composition"] = _records(self.composition)
        if self.modulus is not None:
            d["modulus"] = dict(self.modulus)
        if self.modulus_by_class is not None:
            d["modulus_by_class"] = _records(self.modulus_by_class)
        if self.yielding:
            y = {}
            surv = self.yielding.get("survival")
            if surv is not None and len(surv):
                last = surv[surv["frame"] == surv["frame"].max()]
                y["final_fraction_broken"] = {str(r["class"]): float(r["fraction_broken"]) for _, r in last.iterrows()}
                y["frames"] = int(surv["frame"].nunique())
            if self.overshoot is not None:
                y["overshoot"] = dict(self.overshoot)
            d["yielding"] = y
        if self.age is not None:
            d["age"] = dict(self.age)
        d["unavailable"] = dict(self.unavailable)
        d["params"] = _jsonable(self.params)
        d["timings"] = {k: float(v) for k, v in self.timings.items()}
        d["cached"] = dict(self.cached)
        d["notes"] = list(self.notes)
        d["seconds"] = float(sum(self.timings.values()))
        return d

    def write(self, out, *, gsd: bool = True, parquet: bool = True) -> dict:
        """Write the analysis under directory ``out``; returns name -> path.

        Files: bonds.csv and bonds.parquet (the bond table), summary.json (:meth:`to_dict`),
        labels.gsd (the frame with per-particle and per-bond labels for OVITO, via
        :func:`gelnet.io.write_gsd`), and the tables behind the figures: overlaps.csv,
        composition.csv, ebc_ccdf.csv, modulus_by_class.csv, and for yielding
        survival.csv, d2min.csv, fabric.csv, bond_strain.csv, stress.csv; and manifest.json (every file's size
        and SHA-256, written last).

        The directory is all-or-nothing (:func:`gelnet._atomic.atomic_directory`): the files are written into a
        hidden sibling directory that replaces ``out`` only when complete, so an interrupted write leaves the
        earlier output (or none), never a partial directory or a mix of two runs. ``out`` may be absent, empty,
        or an earlier output of this method; anything else raises :class:`~gelnet.errors.OutputError` before
        anything is written.
        """
        out = Path(out)
        check_output_dir(out, owned=OUTPUT_FILES)
        names = []
        with atomic_directory(out, writer="gelnet analyze") as tmp:
            write_table(self.bond_table, tmp / "bonds.csv")
            names.append("bonds.csv")
            if parquet:
                try:
                    write_table(self.bond_table, tmp / "bonds.parquet")
                    names.append("bonds.parquet")
                except ImportError as exc:  # pyarrow missing
                    warnings.warn(f"bonds.parquet not written: {exc}", stacklevel=2)
            tables = {"overlaps": self.overlaps, "composition": self.composition, "ebc_ccdf": self.ebc_ccdf,
                      "modulus_by_class": self.modulus_by_class, **self.yielding}
            for name, df in tables.items():
                if df is not None:
                    write_table(df, tmp / f"{name}.csv")
                    names.append(f"{name}.csv")
            if gsd:
                from .io import write_gsd

                write_gsd(tmp / "labels.gsd", self.frame, particle_properties=self.particle_labels(),
                          bond_properties=self.bond_table.drop(columns=["i", "j"]), network=self.network)
                names.append("labels.gsd")
            write_text(tmp / "summary.json", json.dumps(self.to_dict(), indent=2, default=str))
            names.append("summary.json")
        return {n: out / n for n in names}

    def __repr__(self) -> str:
        return (f"Analysis(source={self.source!r}, frame={self.frame_index}, n_particles={self.frame.n_particles}, "
                f"n_bonds={self.network.n_bonds}, classes={self.classes}, mechanics={self.modulus is not None}, "
                f"yielding={sorted(self.yielding)})")


def _records(df):
    if df is None:
        return None
    return json.loads(df.to_json(orient="records"))


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=str))


# ---------------------------------------------------------------------------- cache <-> tables
def _df_to_arrays(df, prefix: str) -> dict:
    out = {}
    for c in df.columns:
        s = df[c]
        if str(s.dtype) in ("category", "object", "string", "str"):
            out[f"{prefix}:s:{c}"] = s.astype(str).to_numpy().astype(str)
        else:
            out[f"{prefix}:n:{c}"] = s.to_numpy()
    out[f"{prefix}:__order__"] = np.array([str(c) for c in df.columns])
    return out


def _arrays_to_df(arrays: dict, prefix: str):
    import pandas as pd

    order = [str(c) for c in arrays[f"{prefix}:__order__"]]
    cols = {}
    for c in order:
        if f"{prefix}:s:{c}" in arrays:
            cols[c] = arrays[f"{prefix}:s:{c}"].astype(object)
        else:
            cols[c] = arrays[f"{prefix}:n:{c}"]
    return pd.DataFrame(cols, columns=order)


# ---------------------------------------------------------------------------- inputs
def _resolve_source(source, func, open_options):
    """(FrameSource or None, frames list or None, description, file digest or None)."""
    from .analysis.base import as_source

    if isinstance(source, Frame):
        return None, [source], "<Frame>", None
    if isinstance(source, (str, os.PathLike)):
        from .io._registry import check_input_file

        p = Path(source)
        check_input_file(p)
        src = as_source(source, func, open_options=open_options)
        return src, None, str(source), file_digest(p)
    src = as_source(source, func, open_options=open_options)
    path = getattr(source, "path", None)
    digest = None
    if path is not None and Path(path).exists() and getattr(source, "indices", None) is None:
        digest = file_digest(path)
    return src, None, str(path) if path else f"<{type(source).__name__}>", digest


def _check_index(k, n, name, func, what):
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise InvalidInputError(f"The {name!r} parameter of {func} must be an int. Got {k!r} instead.")
    if not -n <= int(k) < n:
        raise FrameIndexError(
            f"The {name!r} parameter of {func} is {int(k)}, but {what} has {n} frame(s): use -{n}..{n - 1}."
        )
    return int(k) % n


def _check_classes(classes, func):
    if isinstance(classes, str):
        classes = (classes,)
    classes = tuple(classes)
    for c in classes:
        if c not in CLASSES:
            raise InvalidInputError(
                f"The 'classes' parameter of {func} must name bond classes among {', '.join(CLASSES)}. "
                f"Got unknown class {c!r}."
            )
    return tuple(c for c in CLASSES if c in classes)


# ---------------------------------------------------------------------------- steps
class _Stages:
    def __init__(self, progress, total, desc):
        self.timings = {}
        self.cached = {}
        self.bar = None
        if progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step")

    def done(self, name, t0, cached=None):
        self.timings[name] = time.perf_counter() - t0
        if cached is not None:
            self.cached[name] = bool(cached)
        if self.bar is not None:
            self.bar.set_postfix_str(name)
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


#: The clustering preset of :func:`analyze` when ``cluster_options`` names none (docs/clusters.md, "Calibration").
ANALYZE_PRESET = "calibrated"


def _cluster_labels(net, cache, digest, seed, cluster_options, progress, delta):
    """Cluster labels (cached for int seeds); returns labels, info dict, cached flag, notes.

    ``info`` records what made the bridges: preset, method, seeds, k, k_bic, the BIC curve and, with several seeds,
    the seed agreement; ``info["bridge_confidence"]`` is the per-bond agreement (None with one seed)."""
    from .topology import clusters

    opts = dict(cluster_options or {})
    opts.setdefault("preset", ANALYZE_PRESET)
    cacheable = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
    key = cache.key("clusters", input=digest, params={"delta": delta, "seed": int(seed) if cacheable else None,
                                                       "options": opts, "version": 2})
    hit = cache.get(key, check=lambda a: a["labels"].shape == (net.n_particles,) and
                    all(n in a for n in ("k", "k_bic", "bic", "notes", "meta", "confidence"))) if cacheable else None
    if hit is not None:
        info = {"k": int(hit["k"]), "k_bic": int(hit["k_bic"]), "bic": hit["bic"].tolist(),
                **json.loads(str(hit["meta"]))}
        conf = hit["confidence"]
        info["bridge_confidence"] = conf if len(conf) else None
        return hit["labels"], info, True, [str(s) for s in hit["notes"]]
    res = clusters(net, seed=seed, progress=progress, **opts)
    bic = res.bic_curve
    meta = {"preset": str(opts["preset"]), "method": str(res.params.get("method", "gmm")),
            "n_seeds": int(res.params.get("n_seeds", 1)),
            "seed_agreement": None if res.seed_ari is None else float(res.seed_agreement),
            "mean_particle_agreement": None if res.agreement is None else float(np.nanmean(res.agreement)),
            "options": {k: v for k, v in opts.items() if isinstance(v, (int, float, str, bool))}}
    info = {"k": int(res.k), "k_bic": int(res.k_bic), "bic": bic.tolist(), **meta,
            "bridge_confidence": res.bridge_agreement}
    if cacheable:
        conf = np.zeros(0) if res.bridge_agreement is None else res.bridge_agreement
        cache.put(key, {"labels": res.labels, "k": res.k, "k_bic": res.k_bic, "bic": bic.reshape(-1, 2),
                        "notes": np.array(list(res.notes), dtype=str), "meta": np.array(json.dumps(meta)),
                        "confidence": conf})
    return res.labels, info, False, list(res.notes)


def distributed_edge_betweenness(
    network,
    *,
    chunks: int | None = None,
    backend: str = "dask",
    normalized: str = "none",
    n_jobs: int | None = 1,
    dask_scheduler: Any = None,
) -> np.ndarray:
    r"""Exact edge betweenness with the sources split into chunks computed as separate tasks.

    Each task returns :func:`gelnet.topology.edge_betweenness` ``(network, sources=chunk)``, the
    partial sum :math:`\tfrac12\sum_{s\in S}\delta_s(e)` over its sources; the chunks partition
    the particles, so the parts add up to the exact result (to rounding: the summation order
    differs from one process's). Use it when one graph is too slow for one machine: with a
    ``dask.distributed.Client`` active (e.g. on a dask-jobqueue cluster, docs/analysis.md)
    the tasks run on its workers.

    Parameters
    ----------
    network : ContactNetwork
    chunks : int, optional
        Number of source chunks (tasks); default 4 per dask worker if a Client is active,
        else 8.
    backend : {"dask", "serial"}
        "serial" computes the same chunks in this process (the reference).
    normalized : {"none", "bonds", "pairs"}
        As in :func:`gelnet.topology.edge_betweenness` (applied to the sum).
    n_jobs : int, optional
        numba threads per task (1: one core per task, as dask workers expect).
    dask_scheduler : optional
        Passed to ``dask.compute(scheduler=...)`` (default: the active Client, else dask's default).

    Returns
    -------
    (n_bonds,) float64

    Notes
    -----
    Cost: the same O(N n_bonds) work as the exact EBC, divided over the workers, plus
    shipping the network (O(N + n_bonds)) once per worker.
    """
    from .topology import edge_betweenness

    func = "distributed_edge_betweenness"
    check_choice(backend, "backend", func, ("dask", "serial"))
    check_choice(normalized, "normalized", func, ("none", "bonds", "pairs"))
    n = network.n_particles
    client = None
    if backend == "dask":
        try:
            import dask
        except ImportError as exc:
            raise MissingDependencyError(
                f"{func} needs the optional package 'dask' ({exc}). Install it with: pip install 'gelnet[dask]'."
            ) from exc
        try:
            from distributed import get_client

            client = get_client()
        except (ImportError, ValueError):
            client = None
    if chunks is None:
        chunks = 4 * len(client.scheduler_info()["workers"]) if client is not None else 8
    chunks = check_int(chunks, "chunks", func, low=1)
    parts_src = [c for c in np.array_split(np.arange(n, dtype=np.int64), min(chunks, max(n, 1))) if len(c)]
    if backend == "serial":
        parts = [edge_betweenness(network, sources=c, n_jobs=n_jobs) for c in parts_src]
    else:
        net_d = dask.delayed(network, traverse=False)
        tasks = [dask.delayed(edge_betweenness, pure=True)(net_d, sources=c, n_jobs=n_jobs) for c in parts_src]
        kwargs = {} if dask_scheduler is None else {"scheduler": dask_scheduler}
        parts = list(dask.compute(*tasks, **kwargs))
    out = np.sum(parts, axis=0) if parts else np.zeros(network.n_bonds)
    if normalized == "bonds" and network.n_bonds:
        out = out / network.n_bonds
    elif normalized == "pairs" and n > 1:
        out = out / (n * (n - 1) / 2.0)
    return out


# ---------------------------------------------------------------------------- analyze
def analyze(
    source,
    *,
    frame: int = -1,
    classes=CLASSES,
    mechanics: bool = True,
    potential=None,
    quench: bool = False,
    reference: int | None = None,
    yielding: bool = False,
    seed=None,
    cache=True,
    progress: bool = False,
    delta: float = 0.05,
    fraction: float = 0.1,
    ebc_k: int | None = None,
    ebc_backend: str = "local",
    ebc_chunks: int | None = None,
    cluster_options: dict | None = None,
    d2min_cutoff: float | None = None,
    yield_frames=None,
    yield_threshold: float | None = None,
    backend: str = "serial",
    n_jobs: int | None = None,
    open_options: dict | None = None,
) -> Analysis:
    r"""Analyse one gel: bond classes, the paper's summaries, the modulus split and (optionally) yielding.

    Parameters
    ----------
    source : path, gelnet.io.Trajectory, Frame, or sequence of Frame
        Anything :func:`gelnet.io.open` reads (GSD, MDAnalysis/mdtraj formats, particle tables).
    frame : int, default -1
        Frame to analyse (negative counts from the end). Ignored with yielding, where the
        reference frame is analysed.
    classes : sequence of {"tetrahedra", "bipyramids", "ebc", "bridges"}
        Bond classes to compute (see :func:`gelnet.topology.bond_table`); only these are paid
        for. "bridges" runs the clustering (node2vec + UMAP + GMM/BIC, the slow step).
    mechanics : bool, default True
        Shear modulus G = G_A - G_NA with its per-bond split (:func:`gelnet.mechanics.shear_modulus`
        on the contact network) and the per-class table normalised by the tetrahedra (Fig. 3).
        The frame is taken as it is (not minimised): a frame far from force balance gives a
        residual warning, recorded in ``notes``.
    potential : gelnet.mechanics.PairPotential, optional
        Default ``Morse()`` (D0 = 12 kT, kappa a_S = 60, size weighted).
    quench : bool, default False
        Energy-minimise the frame first (:func:`gelnet.mechanics.minimize` under ``potential``,
        FIRE + Newton to max force 1e-8, bonds free) and analyse the quenched frame: the
        modulus decomposition of the paper is athermal, so a thermal simulation frame
        should be quenched. The quenched frame is cached like the other steps. Ignored
        with yielding (the trajectory is analysed as recorded).
    reference : int, optional
        Reference (quiescent) frame for yielding; giving it turns ``yielding`` on. Default 0.
    yielding : bool, default False
        Follow the reference bonds through the later frames: bond survival per class,
        D²min per class, fabric tensor and bond strain per class, stress-strain with the
        overshoot (when the trajectory logs the stress).
    seed : None, int or numpy.random.Generator
        Seeds the clustering (and EBC source sampling with ``ebc_k``). Results of random
        steps are cached only for an int seed.
    cache : bool, path or gelnet._cache.Cache, default True
        True: ``$GELNET_CACHE_DIR`` or ``~/.cache/gelnet``; a path: that directory; False: off.
        Cached: EBC, clusters, modulus, yielding. Keys hash the frame's content (or the
        trajectory file's path, size and mtime for yielding) and every parameter.
    progress : bool
        tqdm bars over the stages (and inside clustering and yielding).
    delta : float, default 0.05
        Contact threshold on the surface gap.
    fraction : float, default 0.1
        Top fraction of EBC flagged high.
    ebc_k : int, optional
        Sampled EBC sources (default exact).
    ebc_backend : {"local", "dask"}
        "dask": exact EBC split by sources over dask workers
        (:func:`distributed_edge_betweenness`, ``ebc_chunks`` tasks).
    cluster_options : dict, optional
        Keyword options of :func:`gelnet.topology.clusters` (e.g. ``{"preset": "fast"}``,
        ``{"n_seeds": 5}`` for a consensus with ``bridge_confidence``). Without a
        ``preset`` the "calibrated" one is used (``ANALYZE_PRESET``; it won on the
        planted-gel benchmark, docs/clusters.md), not :func:`clusters`' own "paper".
    d2min_cutoff : float, optional
        Neighbour cutoff of D²min (centre distance). Default 2.5 small-particle diameters
        (5 × the median radius).
    yield_frames : sequence of int, optional
        Frames followed for yielding (default every frame after the reference).
    yield_threshold : float, optional
        Gap beyond which a quiescent bond counts as broken (:func:`gelnet.yielding.bond_survival`).
        Default: the interaction range 3/κ of the potential the trajectory was sheared with, read
        from the ``scene.toml`` that ``gelnet simulate`` writes beside its trajectory (κ a = 10
        gives 0.3); without a scene, ``delta``. The value used and its origin are in ``notes``.
    backend, n_jobs :
        Frame backend of the yielding analyses ("serial", "processes", "dask").
    open_options : dict, optional
        Reader options when ``source`` is a path (e.g. ``{"radius": 1.0}``).

    Returns
    -------
    Analysis

    Raises
    ------
    FileNotFoundError
        ``source`` is a path that does not exist.
    FrameIndexError
        ``frame`` or ``reference`` outside the trajectory.
    InvalidInputError
        Unknown class name or bad parameter.

    Notes
    -----
    Cost (16k particles, 2 cores; docs/performance.md): contacts and tetrahedra < 1 s, exact
    EBC ≈ 8 s, clustering minutes (UMAP and the BIC search), G_A and G_NA ≈ 5 s.

    Examples
    --------
    >>> import gelnet
    >>> a = gelnet.analyze("gel.gsd", classes=("tetrahedra", "ebc"), cache=False)  # doctest: +SKIP
    >>> a.modulus_by_class[["class", "G_A_rel", "G_NA_rel"]]                       # doctest: +SKIP
    """
    func = "analyze"
    from . import topology

    classes = _check_classes(classes, func)
    delta = check_float(delta, "delta", func, low=0.0, low_inclusive=False)
    fraction = check_float(fraction, "fraction", func, low=0.0, high=1.0)
    check_choice(ebc_backend, "ebc_backend", func, ("local", "dask"))
    check_choice(backend, "backend", func, ("serial", "processes", "dask"))
    store = resolve_cache(cache, func)
    if reference is not None:
        yielding = True
    src, frames, desc, fdigest = _resolve_source(source, func, open_options)
    t_total = time.perf_counter()
    stages = _Stages(progress, 2 + len(classes) + bool(mechanics) + bool(yielding) + bool(quench and not yielding), "analyze")
    notes: list[str] = []
    unavailable: dict = {}
    try:
        n_frames = len(src) if src is not None else len(frames)
        what = f"'{desc}'" if src is not None else "the input"
        if n_frames == 0:
            raise FrameIndexError(f"{func}: {what} has no frames.")
        if yielding:
            ref = _check_index(0 if reference is None else reference, n_frames, "reference", func, what)
            k = ref
        else:
            k = _check_index(frame, n_frames, "frame", func, what)
        t0 = time.perf_counter()
        fr = src[k] if src is not None else frames[k]
        age = _gel_age(source, src, k, delta, notes) if src is not None and k > 0 else None
        stages.done("read", t0)

        if quench and not yielding:
            t0 = time.perf_counter()
            fr, qnote, qhit = _quench(fr, potential, store)
            notes.append(qnote)
            stages.done("quench", t0, qhit)

        t0 = time.perf_counter()
        net = topology.contact_network(fr, delta=delta)
        digest = frame_digest(fr)
        stages.done("contacts", t0)

        cheap = tuple(c for c in classes if c in ("tetrahedra", "bipyramids"))
        t0 = time.perf_counter()
        table = topology.bond_table(net, classes=cheap, seed=None)
        stages.done("tetrahedra" if cheap else "table", t0)

        if "ebc" in classes:
            t0 = time.perf_counter()
            cacheable = ebc_k is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool))
            key = store.key("ebc", input=digest, params={"delta": delta, "k": ebc_k,
                                                         "seed": None if ebc_k is None else int(seed) if cacheable else None})
            hit = store.get(key, check=lambda a: a["raw"].shape == (net.n_bonds,)
                            and bool(np.all(np.isfinite(a["raw"])))) if cacheable else None
            if hit is not None:
                raw = hit["raw"]
            else:
                if ebc_backend == "dask" and ebc_k is None:
                    raw = distributed_edge_betweenness(net, chunks=ebc_chunks)
                else:
                    raw = topology.edge_betweenness(net, k=ebc_k, seed=seed)
                if cacheable:
                    store.put(key, {"raw": raw})
            b = raw / net.n_bonds if net.n_bonds else raw.copy()
            table["ebc"] = b
            table["high_ebc"] = topology.top_fraction(b, fraction)
            stages.done("ebc", t0, hit is not None)

        cluster_info = None
        if "bridges" in classes:
            t0 = time.perf_counter()
            if not (hasattr(topology, "clusters") and hasattr(topology, "bridges")):
                unavailable["bridges"] = "gelnet.topology.clusters/bridges are not available in this installation"
                stages.done("clusters", t0)
            else:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    labels, cluster_info, hit, cnotes = _cluster_labels(net, store, digest, seed, cluster_options,
                                                                        progress, delta)
                notes += cnotes + [f"clusters: {w.message}" for w in caught]
                labels = np.asarray(labels)
                table["cluster_i"] = labels[net.i]
                table["cluster_j"] = labels[net.j]
                import pandas as pd

                table["bridge"] = pd.Categorical(np.asarray(topology.bridges(net, labels)),
                                                 categories=["none", "SB", "MB"])
                conf = cluster_info.pop("bridge_confidence", None)
                table["bridge_confidence"] = np.full(net.n_bonds, np.nan) if conf is None else np.asarray(conf, float)
                stages.done("clusters", t0, hit)

        table = table[[c for c in _COLUMN_ORDER if c in table] + [c for c in table if c not in _COLUMN_ORDER]]

        modulus = by_class = None
        if mechanics:
            t0 = time.perf_counter()
            modulus, per_bond, by_class, hit, mnotes, reason = _modulus(fr, net, table, potential, store, digest,
                                                                         delta)
            notes += mnotes
            if reason is not None:
                unavailable["mechanics"] = reason
            else:
                table["G_A"] = per_bond[0]
                table["G_NA"] = per_bond[1]
            stages.done("modulus", t0, hit)

        import pandas as pd

        masks = topology.class_masks(table)
        overlaps = topology.class_overlaps(table)
        composition = topology.class_composition(table)
        ccdf_df = None
        if "ebc" in table:
            want = {k2: m for k2, m in masks.items() if k2 in ("all", *FIGURE_CLASSES, "other")}
            ccdf_df = topology.ccdf(table["ebc"].to_numpy(), want)

        ydict, overshoot = {}, None
        if yielding:
            t0 = time.perf_counter()
            # the yielding functions open (and close) their own view of the source
            frames_src = frames if src is None else source
            if yield_threshold is None:
                yield_threshold, origin = _scene_break_threshold(source, delta)
            else:
                yield_threshold = check_float(yield_threshold, "yield_threshold", func, low=0.0, low_inclusive=False)
                origin = "given"
            notes.append(f"yielding: bond-break threshold h > {yield_threshold:g} ({origin})")
            ydict, overshoot, yhit, ynotes, yun = _yielding(
                frames_src, n_frames, k, net, table, fr, fdigest, store, d2min_cutoff, yield_frames, backend, n_jobs,
                progress, delta, classes, yield_threshold)
            notes += ynotes
            unavailable.update(yun)
            stages.done("yielding", t0, yhit)
    finally:
        stages.close()
        if src is not None:
            src.close()
    params = {"frame": k, "classes": list(classes), "mechanics": bool(mechanics), "quench": bool(quench and not yielding),
              "reference": k if yielding else None,
              "yielding": bool(yielding), "seed": seed if not isinstance(seed, np.random.Generator) else "Generator",
              "delta": delta, "fraction": fraction, "ebc_k": ebc_k, "cluster_options": cluster_options or {},
              "yield_threshold": yield_threshold if yielding else None,
              "potential": repr(potential) if potential is not None else "Morse()",
              "cache": str(store.path) if store.enabled else None}
    del t_total
    return Analysis(
        bond_table=table, overlaps=overlaps, composition=composition, ebc_ccdf=ccdf_df, modulus=modulus,
        modulus_by_class=by_class, clusters=cluster_info, yielding=ydict, overshoot=overshoot,
        unavailable=unavailable, frame=fr, network=net, frame_index=k, source=desc, params=params,
        timings=stages.timings, cached=stages.cached, notes=tuple(notes), age=age,
    )


def _quench(fr, potential, store):
    """The energy-minimised frame (cached by frame content and potential) and a note on the minimum."""
    from .mechanics import Morse, minimize

    pot = Morse() if potential is None else potential
    key = store.key("quench", input=frame_digest(fr), params={"potential": pot})
    hit = store.get(key, check=lambda a: a["positions"].shape == fr.positions.shape and "note" in a
                    and bool(np.all(np.isfinite(a["positions"]))))
    if hit is not None:
        return fr.replace(positions=hit["positions"]), str(hit["note"]), True
    res = minimize(fr, potential=pot)
    note = (
        f"quenched with {pot!r}: max force {res.max_force:.3g} after {res.n_steps} FIRE and {res.n_newton} Newton steps, "
        f"{res.n_negative} negative Hessian eigenvalues"
    )
    out = res.frame.replace(images=None) if fr.images is None else res.frame
    store.put(key, {"positions": np.array(out.positions), "note": note})
    return out, note, False


def _modulus(fr, net, table, potential, store, digest, delta):
    """(totals dict, (G_A, G_NA) per bond, by_class table, cached, notes, unavailable reason)."""
    try:
        from .mechanics import Morse, ShearModulus, shear_modulus
        from .mechanics._modulus import ModulusDiagnostics
    except ImportError as exc:
        return None, None, None, False, [], f"gelnet.mechanics is not available: {exc}"
    import pandas as pd

    pot = Morse() if potential is None else potential
    key = store.key("modulus", input=digest, params={"delta": delta, "potential": pot})

    def fits(a):
        pb = _arrays_to_df(a, "per_bond")
        return (len(pb) == net.n_bonds and a["displacement"].shape[0] == fr.n_particles and "notes" in a
                and all(f"diag:{f.name}" in a for f in dataclasses.fields(ModulusDiagnostics))
                and all(n in a for n in ("G_A", "G_NA", "G", "sigma_yy", "G_A_full", "G_full", "volume", "xi")))

    hit = store.get(key, check=fits)
    notes = []
    if hit is not None:
        per_bond = _arrays_to_df(hit, "per_bond")
        diag_fields = [f.name for f in dataclasses.fields(ModulusDiagnostics)]
        diag = ModulusDiagnostics(**{f: hit[f"diag:{f}"].item() for f in diag_fields})
        res = ShearModulus(*(float(hit[n]) for n in ("G_A", "G_NA", "G", "sigma_yy", "G_A_full", "G_full")),
                           per_bond=per_bond, displacement=hit["displacement"], xi=hit["xi"],
                           volume=float(hit["volume"]), diagnostics=diag)
        notes = [str(s) for s in hit["notes"]]
    else:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = shear_modulus(fr, potential=pot, network=net)
        notes = [f"modulus: {w.message}" for w in caught]
        arrays = {n: getattr(res, n) for n in ("G_A", "G_NA", "G", "sigma_yy", "G_A_full", "G_full", "volume")}
        arrays.update(_df_to_arrays(res.per_bond, "per_bond"))
        arrays.update(displacement=res.displacement, xi=res.xi, notes=np.array(notes, dtype=str))
        for f in dataclasses.fields(res.diagnostics):
            v = getattr(res.diagnostics, f.name)
            arrays[f"diag:{f.name}"] = np.array(-1 if v is None and f.name == "n_zero_modes" else v)
        store.put(key, arrays)
    pb = res.per_bond
    if not (np.array_equal(pb["i"].to_numpy(), net.i) and np.array_equal(pb["j"].to_numpy(), net.j)):
        return None, None, None, hit is not None, notes, "shear_modulus returned bonds in another order than the network"
    by_class = None
    class_cols = [c for c in ("in_tetrahedron", "high_ebc", "bridge") if c in table]
    if class_cols:
        by_class = res.by_class(table, normalize="tetrahedra" if "in_tetrahedron" in table else None)
    d = res.diagnostics
    totals = {"G_A": res.G_A, "G_NA": res.G_NA, "G": res.G, "sigma_yy": res.sigma_yy, "G_A_full": res.G_A_full,
              "G_full": res.G_full, "solver": d.solver, "residual": float(d.residual), "max_force": float(d.max_force),
              "n_dangling": int(d.n_dangling)}
    totals = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in totals.items()}
    _ = pd
    return totals, (pb["G_A"].to_numpy(), pb["G_NA"].to_numpy()), by_class, hit is not None, notes, None


_YIELD_TABLES = ("survival", "d2min", "fabric", "bond_strain", "stress")


def _scene_file(source):
    """The ``scene.toml`` that ``gelnet simulate`` writes beside its trajectory, or None."""
    path = getattr(source, "path", source)
    if isinstance(path, (str, os.PathLike)):
        scene_file = Path(path).parent / "scene.toml"
        if scene_file.is_file():
            return scene_file
    return None


def _gel_age(source, src, k, delta, notes):
    """Age of the gel at frame k in units of its percolation time (frames 0..k), or None if it has not percolated."""
    from .topology import percolation_time

    origin, why = None, "the first frame's time"
    scene_file = _scene_file(source)
    if scene_file is not None:
        try:
            from .sim import Scene

            origin = float(Scene.from_toml(scene_file).protocol.equilibrate)
            why = f"the end of equilibration in {scene_file}"
        except Exception as exc:  # a damaged or foreign scene file: say so and fall back
            notes.append(f"age: {scene_file} could not be read ({exc}); time counted from the first frame")
    p = percolation_time(src, delta=delta, stop=k + 1, origin=origin)
    t = float(p.table["time"].iloc[-1]) - p.origin
    if not p.found:
        notes.append(f"age: the trajectory does not percolate (3-D) up to frame {k} (age {t:g} from {why})")
        return None
    return {"percolation_time": p.time, "stable_time": p.stable_time, "origin": p.origin, "origin_from": why,
            "age": t, "age_over_percolation": t / p.time if p.time > 0 else float("inf"),
            "frames": int(len(p.table))}


def _scene_break_threshold(source, delta):
    """(threshold, origin): 3/κ of the shear stage of the scene beside a simulated trajectory, else ``delta``.

    ``gelnet simulate`` writes ``scene.toml`` beside ``trajectory.gsd``; its shear stage's κ (or the
    gelation κ when the shear keeps it) sets the range of the potential the bonds were sheared with.
    """
    scene_file = _scene_file(source)
    if scene_file is not None:
        try:
            from .sim import Scene

            scene = Scene.from_toml(scene_file)
        except Exception as exc:  # a damaged or foreign scene file: say so and fall back
            return delta, f"the contact delta; {scene_file} could not be read: {exc}"
        shear = scene.protocol.shear
        if shear is not None:
            kappa = shear.kappa if shear.kappa else scene.interactions.kappa
            return 3.0 / kappa, f"3/kappa of the shear stage in {scene_file}, kappa = {kappa:g}"
    return delta, "the contact delta: no scene with a shear stage beside the trajectory"


def _yielding(src, n_frames, ref, net, table, fr, fdigest, store, d2min_cutoff, yield_frames, backend, n_jobs,
              progress, delta, classes, threshold):
    """Yielding tables; returns (dict, overshoot, cached, notes, unavailable)."""
    unavailable = {}
    notes = []
    try:
        from . import yielding as Y
    except ImportError as exc:
        return {}, None, False, [], {"yielding": f"gelnet.yielding is not available: {exc}"}
    if yield_frames is None:
        idx = np.arange(ref, n_frames)
    else:
        idx = np.asarray(yield_frames, dtype=np.int64)
        idx = np.where(idx < 0, idx + n_frames, idx)
        if idx.size == 0 or idx.min() < 0 or idx.max() >= n_frames:
            raise FrameIndexError(f"The 'yield_frames' parameter of analyze must index the {n_frames} frames.")
    if d2min_cutoff is None:
        d2min_cutoff = 5.0 * float(np.median(fr.radii))
    cls_table = table[[c for c in ("i", "j", *figure_columns()) if c in table]]
    if cls_table.shape[1] == 2:
        cls_table = None
    key = None
    if fdigest is not None:
        key = store.key("yielding", input=fdigest, params={"ref": ref, "frames": idx, "delta": delta,
                                                           "threshold": threshold,
                                                           "cutoff": d2min_cutoff, "classes": list(classes),
                                                           "table": frame_digest(fr) + str(
                                                               [] if cls_table is None else
                                                               [cls_table[c].astype(str).tolist() for c in cls_table])})
        hit = store.get(key, check=lambda a: [_arrays_to_df(a, n) for n in _YIELD_TABLES if f"{n}:__order__" in a]
                        is not None and "unavailable" in a and "notes" in a)
        if hit is not None:
            out = {n: _arrays_to_df(hit, n) for n in _YIELD_TABLES if f"{n}:__order__" in hit}
            over = json.loads(str(hit["overshoot"])) if "overshoot" in hit else None
            un = json.loads(str(hit["unavailable"]))
            return out, over, True, [str(s) for s in hit["notes"]], un
    common = dict(reference=ref, network=net, frames=idx, backend=backend, n_jobs=n_jobs, progress=progress)
    out = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out["survival"] = Y.bond_survival(src, classes=cls_table, threshold=threshold, **common)
        out["d2min"] = Y.d2min_series(src, cutoff=d2min_cutoff, classes=cls_table, **common).table
        out["fabric"] = Y.bond_orientation(src, classes=cls_table, **common)
        out["bond_strain"] = Y.bond_strain(src, classes=cls_table, **common)
        overshoot = None
        try:
            stress = Y.shear_stress(src, frames=idx)
            ref_strain = float(Y.shear_stress(src, frames=[ref])["strain"].iloc[0]) if ref not in idx else \
                float(stress["strain"].to_numpy()[list(idx).index(ref)])
            stress = stress.assign(strain=stress["strain"] - ref_strain)
            out["stress"] = stress
            if len(stress) >= 5:
                o = Y.stress_overshoot(stress["strain"].to_numpy(), stress["stress"].to_numpy())
                overshoot = {"found": bool(o.found), "strain": float(o.strain), "stress": float(o.stress),
                             "index": int(o.index), "drop": float(o.drop), "startup_strain": float(o.startup_strain)}
                if o.startup_index >= 0:
                    notes.append(f"yielding: the stress maximum at strain {o.startup_strain:.3g} is a start-up "
                                 "transient (it decays and the stress rises again to the overshoot); set aside")
        except InvalidInputError as exc:
            unavailable["stress"] = f"no stress-strain: {exc}"
    notes += [f"yielding: {w.message}" for w in caught]
    if key is not None:
        arrays = {}
        for n, df in out.items():
            arrays.update(_df_to_arrays(df, n))
        if overshoot is not None:
            arrays["overshoot"] = np.array(json.dumps(overshoot))
        arrays["unavailable"] = np.array(json.dumps(unavailable))
        arrays["notes"] = np.array(notes, dtype=str)
        store.put(key, arrays)
    return out, overshoot, False, notes, unavailable


# ---------------------------------------------------------------------------- scale-out
def _analyze_worker(frame: Frame, ctx: dict, k: int):
    a = analyze(frame, **ctx["options"])
    return dataclasses.replace(a, frame_index=int(k), source=ctx["source"])


def analyze_frames(
    source,
    *,
    start=None,
    stop=None,
    step=None,
    frames=None,
    backend: str = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    dask_scheduler: Any = None,
    open_options: dict | None = None,
    **options,
) -> list[Analysis]:
    """:func:`analyze` of many frames of one trajectory, frame-parallel.

    Frames are independent, so they go through the frame backends of gelnet's multi-frame
    analyses (:func:`gelnet.analysis.FrameAnalysis.run`): "serial", "processes" (spawned
    workers that open the file themselves) or "dask" (tasks on the active
    ``dask.distributed.Client``, e.g. a LocalCluster or a dask-jobqueue cluster).

    Parameters
    ----------
    source : path, Trajectory or sequence of Frame
    start, stop, step, frames :
        Frame selection (default every frame).
    backend : {"serial", "processes", "dask"}
    n_jobs : int, optional
        Worker processes for "processes".
    options :
        Keyword options of :func:`analyze` (not ``frame``, ``reference`` or ``yielding``).
        Give ``cache`` as a path (or False) so that the workers share it.

    Returns
    -------
    list of Analysis, in frame order (``frame_index`` set to each frame's index).
    """
    from .analysis.base import as_source, map_frames, select_frames

    func = "analyze_frames"
    for bad in ("frame", "reference", "yielding"):
        if bad in options:
            raise InvalidInputError(f"{func} analyses every selected frame on its own; it takes no {bad!r} option.")
    _check_classes(options.get("classes", CLASSES), func)
    if options.get("cache", True) is True:
        options["cache"] = str(resolve_cache(True, func).path)
    src = as_source(source, func, open_options=open_options)
    try:
        idx = select_frames(len(src), func, start=start, stop=stop, step=step, frames=frames)
        desc = str(getattr(src, "spec", None)[0]) if getattr(src, "spec", None) else f"<{type(source).__name__}>"
        ctx = {"options": options, "source": desc}
        return map_frames(_analyze_worker, src, idx, ctx, backend=backend, n_jobs=n_jobs, progress=progress,
                          desc=func, func=func, chunk_size=1, dask_scheduler=dask_scheduler)
    finally:
        src.close()


def analyze_many(
    sources,
    *,
    backend: str = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    dask_scheduler: Any = None,
    **options,
) -> list[Analysis]:
    """:func:`analyze` of many trajectories (one task each), in the order given.

    Parameters
    ----------
    sources : sequence of paths (or Frames)
    backend : {"serial", "processes", "dask"}
        "processes": a spawn-based process pool of ``n_jobs`` workers; "dask": one
        ``dask.delayed`` task per source (the active distributed Client, if any).
    options :
        Keyword options of :func:`analyze`, the same for every source.
    """
    func = "analyze_many"
    check_choice(backend, "backend", func, ("serial", "processes", "dask"))
    sources = list(sources)
    _check_classes(options.get("classes", CLASSES), func)
    if options.get("cache", True) is True:
        options["cache"] = str(resolve_cache(True, func).path)
    for s in sources:
        if isinstance(s, (str, os.PathLike)):
            from .io._registry import check_input_file

            check_input_file(s)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(sources), desc=func, unit="trajectory")
    try:
        if backend == "serial":
            out = []
            for s in sources:
                out.append(analyze(s, **options))
                if bar is not None:
                    bar.update(1)
            return out
        if backend == "processes":
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=n_jobs or os.cpu_count() or 1,
                                     mp_context=mp.get_context("spawn")) as pool:
                futs = [pool.submit(_analyze_kw, s, options) for s in sources]
                out = []
                for f in futs:
                    out.append(f.result())
                    if bar is not None:
                        bar.update(1)
                return out
        try:
            import dask
        except ImportError as exc:
            raise MissingDependencyError(
                f"The 'dask' backend of {func} needs the optional package 'dask' ({exc}). "
                "Install it with: pip install 'gelnet[dask]'."
            ) from exc
        tasks = [dask.delayed(_analyze_kw, pure=False)(s, options) for s in sources]
        kwargs = {} if dask_scheduler is None else {"scheduler": dask_scheduler}
        out = list(dask.compute(*tasks, **kwargs))
        if bar is not None:
            bar.update(len(sources))
        return out
    finally:
        if bar is not None:
            bar.close()


def _analyze_kw(source, options):
    return analyze(source, **options)
