"""The whole study of one gel in one call: :func:`analyze`, its scale-out helpers, and its output folder.

``gelnet.analyze(source)`` reads one frame, builds its contact network and bond table
(tetrahedra, bipyramids, EBC, clusters and bridges), the paper's summaries (class
overlaps, Fig. 1e; EBC CCDF per class, Fig. 1f; composition, Fig. 2), the shear modulus
split by class (Fig. 3) and, for a sheared trajectory, the yielding results (Fig. 4, S1).
Only what was asked for is computed: :func:`stages_for` lists the stages
(:mod:`gelnet.analysis._stages`) and a :class:`~gelnet.analysis.pipeline.Pipeline` runs them; the
expensive ones (EBC, clusters, modulus, yielding) are cached on disk (:mod:`gelnet._cache`), so a
second call is instant and identical.

:meth:`Analysis.write` writes the output folder and :meth:`Analysis.read` reads it back (one
definition of its files: :data:`TABLES`, :data:`OUTPUT_FILES`); ``gelnet report`` reads folders
through it.

Scale-out: :func:`analyze_frames` (many frames of one trajectory, a
:class:`~gelnet.analysis.FrameAnalysis`), :func:`analyze_many` (many trajectories) and
:func:`distributed_edge_betweenness` (one large graph's EBC split by sources over dask workers).
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_directory, check_manifest, check_output_dir, write_table, write_text
from .._cache import file_digest, resolve_cache
from .._validation import check_choice, check_float, check_int, check_rng
from .._version import __version__
from ..classes import FIGURE_CLASSES
from ..errors import CorruptFileError, FrameIndexError, InvalidInputError, MissingFileError
from ..lib.optional import require
from ..frame import Frame
from ._stages import (YIELD_TABLES, ClusterParams, ClustersStage, ContactsStage, EbcParams, EbcStage, ModulusStage,
                      PotentialParams, QuenchStage, ReadStage, TableParams, TableStage, YieldingParams, YieldingStage)
from .base import FrameAnalysis
from .pipeline import Context, Pipeline
from .stage import Stage

__all__ = ["Analysis", "SavedAnalysis", "analyze", "analyze_frames", "analyze_many", "distributed_edge_betweenness",
           "stages_for", "CLASSES", "TABLES", "OUTPUT_FILES"]

CLASSES = ("tetrahedra", "bipyramids", "ebc", "bridges")
#: The tables behind the figures (one CSV each in the output folder), after the bond table.
FIGURE_TABLES = ("overlaps", "composition", "ebc_ccdf", "modulus_by_class")
#: Every table of an output folder, by name (``NAME.csv``; the bond table is also ``bonds.parquet``).
TABLES = ("bonds", *FIGURE_TABLES, *YIELD_TABLES)
#: Names of the files :meth:`Analysis.write` may write (an earlier output holding only these is replaced).
OUTPUT_FILES = ("bonds.csv", "bonds.parquet", "summary.json", "labels.gsd",
                *(f"{name}.csv" for name in (*FIGURE_TABLES, *YIELD_TABLES)))
_COLUMN_ORDER = ("i", "j", "kind", "h", "in_tetrahedron", "in_bipyramid", "ebc", "high_ebc", "cluster_i", "cluster_j",
                 "bridge", "bridge_confidence")
#: Columns the modulus adds after the others.
_MODULUS_COLUMNS = ("G_A", "G_NA")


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
        from ..topology import class_masks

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
            for name, df in self.tables().items():
                if name != "bonds":
                    write_table(df, tmp / f"{name}.csv")
                    names.append(f"{name}.csv")
            if gsd:
                from ..io import write_gsd

                write_gsd(tmp / "labels.gsd", self.frame, particle_properties=self.particle_labels(),
                          bond_properties=self.bond_table.drop(columns=["i", "j"]), network=self.network)
                names.append("labels.gsd")
            write_text(tmp / "summary.json", json.dumps(self.to_dict(), indent=2, default=str))
            names.append("summary.json")
        return {n: out / n for n in names}

    def tables(self) -> dict:
        """Name -> DataFrame of every table this analysis has (the bond table as "bonds"; see :data:`TABLES`)."""
        tables = {"bonds": self.bond_table, "overlaps": self.overlaps, "composition": self.composition,
                  "ebc_ccdf": self.ebc_ccdf, "modulus_by_class": self.modulus_by_class, **self.yielding}
        return {k: v for k, v in tables.items() if v is not None}

    @staticmethod
    def read(path) -> "SavedAnalysis":
        """Read an output folder written by :meth:`write` (``gelnet analyze --out``): its summary and tables.

        Returns a :class:`SavedAnalysis` (the folder holds the summary and the tables, not the frame and network).

        Raises
        ------
        MissingFileError
            (a FileNotFoundError) ``path`` does not exist.
        InvalidInputError
            ``path`` is not a directory with a summary.json.
        CorruptFileError
            The folder's ``manifest.json`` does not match its files (an incomplete or modified output), or
            summary.json is damaged.
        """
        import pandas as pd

        p = Path(path)
        if not p.exists():
            raise MissingFileError(f"No such analysis directory: '{p}'. Run `gelnet analyze TRAJ --out {p}` first.")
        if not p.is_dir() or not (p / "summary.json").is_file():
            raise InvalidInputError(
                f"'{p}' is not a gelnet analyze output directory (no summary.json); run `gelnet analyze TRAJ --out {p}` first."
            )
        check_manifest(p)
        try:
            summary = json.loads((p / "summary.json").read_text())
        except (ValueError, UnicodeDecodeError) as exc:
            raise CorruptFileError(f"'{p / 'summary.json'}' is damaged ({exc}). Rerun gelnet analyze with --out {p}.") from None
        if not isinstance(summary, dict):
            raise CorruptFileError(f"'{p / 'summary.json'}' holds a JSON {type(summary).__name__}, not gelnet's summary "
                                   f"object. Rerun gelnet analyze with --out {p}.")
        tables = {}
        for name in TABLES:
            f = p / f"{name}.csv"
            if f.is_file():
                tables[name] = pd.read_csv(f)
        return SavedAnalysis(summary, tables, p)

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


@dataclass(frozen=True, eq=False)
class SavedAnalysis:
    """An output folder of :meth:`Analysis.write`, read back by :meth:`Analysis.read`.

    Attributes
    ----------
    summary : dict
        summary.json (:meth:`Analysis.to_dict`).
    tables : dict
        Name -> DataFrame for each table of :data:`TABLES` in the folder (read from its CSV).
    path : Path
    """

    summary: dict
    tables: dict = field(repr=False)
    path: Path | None = None


# ---------------------------------------------------------------------------- inputs
def _resolve_source(source, func, open_options):
    """(FrameSource or None, frames list or None, description, file digest or None)."""
    from .base import as_source

    if isinstance(source, Frame):
        return None, [source], "<Frame>", None
    if isinstance(source, (str, os.PathLike)):
        from ..io._registry import check_input_file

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



# ---------------------------------------------------------------------------- EBC over dask workers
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
    from ..topology import edge_betweenness

    func = "distributed_edge_betweenness"
    check_choice(backend, "backend", func, ("dask", "serial"))
    check_choice(normalized, "normalized", func, ("none", "bonds", "pairs"))
    n = network.n_particles
    client = None
    if backend == "dask":
        dask = require("dask", "dask", func, extra="dask")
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
def analyze(  # over 120 lines: the docstring documents 22 parameters; the body is a short composition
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
    classes = _check_classes(classes, func)
    delta = check_float(delta, "delta", func, low=0.0, low_inclusive=False)
    fraction = check_float(fraction, "fraction", func, low=0.0, high=1.0)
    check_choice(ebc_backend, "ebc_backend", func, ("local", "dask"))
    check_choice(backend, "backend", func, ("serial", "processes", "dask"))
    store = resolve_cache(cache, func)
    check_rng(seed, func)  # checked before any work (a Generator is not consumed)
    cluster_options = _check_cluster_options(cluster_options, func)
    if reference is not None:
        yielding = True
    quench = bool(quench and not yielding)  # with yielding the trajectory is analysed as recorded
    src, frames, desc, fdigest = _resolve_source(source, func, open_options)
    try:
        n_frames = len(src) if src is not None else len(frames)
        what = f"'{desc}'" if src is not None else "the input"
        if n_frames == 0:
            raise FrameIndexError(f"{func}: {what} has no frames.")
        if yielding:
            k = _check_index(0 if reference is None else reference, n_frames, "reference", func, what)
        else:
            k = _check_index(frame, n_frames, "frame", func, what)
        ctx = Context(source=source, src=src, frames=frames, description=desc, file_digest=fdigest, n_frames=n_frames,
                      index=k, cache=store, delta=delta, seed=seed, progress=progress)
        stages = stages_for(classes, mechanics=mechanics, potential=potential, quench=quench, yielding=yielding,
                            fraction=fraction, ebc_k=ebc_k, ebc_backend=ebc_backend, ebc_chunks=ebc_chunks,
                            cluster_options=cluster_options, d2min_cutoff=d2min_cutoff, yield_frames=yield_frames,
                            yield_threshold=yield_threshold, backend=backend, n_jobs=n_jobs)
        Pipeline(stages, progress=progress, desc=func).run(ctx)
    finally:
        if src is not None:
            src.close()
    params = {"frame": k, "classes": list(classes), "mechanics": bool(mechanics), "quench": quench,
              "reference": k if yielding else None,
              "yielding": bool(yielding), "seed": seed if not isinstance(seed, np.random.Generator) else "Generator",
              "delta": delta, "fraction": fraction, "ebc_k": ebc_k, "cluster_options": cluster_options or {},
              "yield_threshold": ctx.results.get("yield_threshold") if yielding else None,
              "potential": repr(potential) if potential is not None else "Morse()",
              "cache": str(store.path) if store.enabled else None}
    return _analysis(ctx, params)


#: Parameters of :func:`gelnet.topology.clusters` that :func:`analyze` sets itself (not in ``cluster_options``).
_CLUSTER_OWN = ("network", "seed", "progress")


def _check_cluster_options(options, func):
    """``cluster_options`` as a dict of :func:`gelnet.topology.clusters` keywords, checked before any work."""
    import inspect

    from ..topology import clusters

    if options is None:
        return None
    if not isinstance(options, dict):
        raise InvalidInputError(f"The 'cluster_options' parameter of {func} must be a dict of keyword arguments of "
                                f"gelnet.topology.clusters. Got {type(options).__name__} instead.")
    allowed = [p for p in inspect.signature(clusters).parameters if p not in _CLUSTER_OWN]
    own = sorted(set(options) & set(_CLUSTER_OWN))
    if own:
        raise InvalidInputError(f"The 'cluster_options' parameter of {func} cannot set {own}: {func} passes them "
                                f"itself (seed: its 'seed' parameter, --seed on the command line).")
    unknown = sorted(str(k) for k in options if k not in allowed)
    if unknown:
        raise InvalidInputError(f"The 'cluster_options' parameter of {func} has unknown keys {unknown}. Allowed: "
                                f"{', '.join(allowed)} (gelnet.topology.clusters).")
    from ..topology._clusters import METHODS, PRESETS

    if "n_seeds" in options:
        check_int(options["n_seeds"], "n_seeds", f"{func} (cluster_options)", low=1)
    if "preset" in options:
        check_choice(options["preset"], "preset", f"{func} (cluster_options)", tuple(PRESETS))
    if "method" in options:
        check_choice(options["method"], "method", f"{func} (cluster_options)", METHODS)
    return dict(options)


def stages_for(classes=CLASSES, *, mechanics: bool = True, potential=None, quench: bool = False,
               yielding: bool = False, fraction: float = 0.1, ebc_k: int | None = None, ebc_backend: str = "local",
               ebc_chunks: int | None = None, cluster_options: dict | None = None, d2min_cutoff: float | None = None,
               yield_frames=None, yield_threshold: float | None = None, backend: str = "serial",
               n_jobs: int | None = None) -> list[Stage]:
    """The stages :func:`analyze` runs for these options, in order (parameters as for :func:`analyze`).

    read, [quench], contacts, the bond table ("tetrahedra" with the cheap classes), [ebc], [clusters],
    [modulus], [yielding].
    """
    cheap = tuple(c for c in classes if c in ("tetrahedra", "bipyramids"))
    stages: list[Stage] = [ReadStage()]
    if quench:
        stages.append(QuenchStage(PotentialParams(potential)))
    stages += [ContactsStage(), TableStage(TableParams(cheap))]
    if "ebc" in classes:
        stages.append(EbcStage(EbcParams(fraction=fraction, k=ebc_k, backend=ebc_backend, chunks=ebc_chunks)))
    if "bridges" in classes:
        stages.append(ClustersStage(ClusterParams(cluster_options)))
    if mechanics:
        stages.append(ModulusStage(PotentialParams(potential)))
    if yielding:
        stages.append(YieldingStage(YieldingParams(classes=tuple(classes), d2min_cutoff=d2min_cutoff,
                                                   frames=yield_frames, threshold=yield_threshold, backend=backend,
                                                   n_jobs=n_jobs)))
    return stages


def _ordered(table):
    """The bond table's columns in the order of the outputs: the class columns, any others, then the modulus split."""
    first = [c for c in _COLUMN_ORDER if c in table]
    last = [c for c in _MODULUS_COLUMNS if c in table]
    return table[first + [c for c in table if c not in first and c not in last] + last]


def _analysis(ctx: Context, params: dict) -> Analysis:
    """The :class:`Analysis` of a finished pipeline: the bond table in output order and the paper's summaries."""
    from ..topology import ccdf, class_composition, class_masks, class_overlaps

    table = _ordered(ctx.table)
    masks = class_masks(table)
    ccdf_df = None
    if "ebc" in table:
        want = {k2: m for k2, m in masks.items() if k2 in ("all", *FIGURE_CLASSES, "other")}
        ccdf_df = ccdf(table["ebc"].to_numpy(), want)
    r = ctx.results
    return Analysis(
        bond_table=table, overlaps=class_overlaps(table), composition=class_composition(table), ebc_ccdf=ccdf_df,
        modulus=r.get("modulus"), modulus_by_class=r.get("modulus_by_class"), clusters=r.get("clusters"),
        yielding=r.get("yielding", {}), overshoot=r.get("overshoot"), unavailable=ctx.unavailable, frame=ctx.frame,
        network=ctx.network, frame_index=ctx.index, source=ctx.description, params=params, timings=ctx.timings,
        cached=ctx.cached, notes=tuple(ctx.notes), age=r.get("age"),
    )


# ---------------------------------------------------------------------------- scale-out
class AnalyzeFrames(FrameAnalysis):
    """:func:`analyze` of each selected frame on its own, as a :class:`~gelnet.analysis.FrameAnalysis`.

    ``results`` is the list of :class:`Analysis`, in frame order. One frame per task (a frame's analysis
    takes seconds, far more than a task's overhead).
    """

    func = "analyze_frames"
    chunk_size = 1

    def __init__(self, source, *, open_options: dict | None = None, **options):
        func = self.func
        for bad in ("frame", "reference", "yielding"):
            if bad in options:
                raise InvalidInputError(f"{func} analyses every selected frame on its own; it takes no {bad!r} option.")
        _check_classes(options.get("classes", CLASSES), func)
        if options.get("cache", True) is True:
            options["cache"] = str(resolve_cache(True, func).path)
        super().__init__(source, open_options=open_options)
        self.options = options

    def _prepare(self, source, frames):
        spec = getattr(source, "spec", None)
        desc = str(spec[0]) if spec else f"<{type(self._trajectory).__name__}>"
        return {"options": self.options, "source": desc}

    @staticmethod
    def _single_frame(frame: Frame, context: dict, index: int):
        a = analyze(frame, **context["options"])
        return dataclasses.replace(a, frame_index=int(index), source=context["source"])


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
    analyses (:class:`AnalyzeFrames`, a :class:`~gelnet.analysis.FrameAnalysis`): "serial", "processes" (spawned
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
    return AnalyzeFrames(source, open_options=open_options, **options).run(
        start=start, stop=stop, step=step, frames=frames, backend=backend, n_jobs=n_jobs, progress=progress,
        dask_scheduler=dask_scheduler).results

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
            from ..io._registry import check_input_file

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
        dask = require("dask", "dask", f"The 'dask' backend of {func}", extra="dask")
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
