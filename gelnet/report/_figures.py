"""The paper's figures (1e, 1f, 2, 3, 4, S1) from analysis directories, and the HTML report."""

from __future__ import annotations

import html
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_directory, atomic_path, check_output_dir, write_table, write_text
from ..classes import FIGURE_CLASSES
from ..errors import InvalidInputError
from ..lib.optional import require

__all__ = ["Run", "Figure", "ReportResult", "load_run", "plot_overlaps", "plot_ebc_ccdf", "plot_composition",
           "plot_moduli", "plot_yielding", "plot_fabric", "plot_clusters", "render"]

COLORS = {"all": "black", "tetrahedra": "tab:blue", "bipyramids": "tab:green", "high_ebc": "tab:orange",
          "SB": "tab:red", "MB": "tab:purple", "bridges": "tab:brown", "other": "tab:gray"}
KIND_COLORS = {"SS": "#4c72b0", "SL": "#dd8452", "LL": "#55a868"}


@dataclass(frozen=True, eq=False)
class Run:
    """One analysed system: its label, summary (summary.json) and tables (name -> DataFrame)."""

    label: str
    summary: dict
    tables: dict = field(repr=False)
    path: Path | None = None


@dataclass(frozen=True, eq=False)
class Figure:
    """A drawn figure and the tidy table behind it (one ``system`` column per run)."""

    name: str
    figure: Any = field(repr=False)
    data: Any = field(repr=False)
    title: str = ""

    def save(self, path, *, dpi: int = 120) -> Path:
        path = Path(path)
        with atomic_path(path, suffix=".tmp.png") as tmp:
            self.figure.savefig(tmp, dpi=dpi)
        return path


@dataclass(frozen=True, eq=False)
class ReportResult:
    """What :func:`render` wrote: figure name -> PNG path, the data, the HTML page and what was not drawn."""

    figures: dict
    data: dict = field(repr=False)
    html: Path | None = None
    missing: dict = field(default_factory=dict)


def _matplotlib():
    return require("matplotlib.figure", "matplotlib", "gelnet.report", extra="plot").Figure


def load_run(source, *, label: str | None = None) -> Run:
    """Load a ``gelnet analyze`` output directory (:meth:`gelnet.Analysis.read`), or wrap an :class:`gelnet.Analysis`.

    Raises MissingFileError (a FileNotFoundError) for a missing directory, InvalidInputError for a
    directory without summary.json, and CorruptFileError for a directory whose ``manifest.json``
    does not match its files (an incomplete or modified output).
    """
    from ..analysis import Analysis

    if isinstance(source, Run):
        return source
    if isinstance(source, Analysis):
        return Run(label or Path(source.source).stem or "system", source.to_dict(), source.tables(), None)
    saved = Analysis.read(source)  # the one definition of the output folder
    return Run(label or saved.path.resolve().name, saved.summary, saved.tables, saved.path)


def _runs(runs) -> list[Run]:
    if isinstance(runs, (str, os.PathLike, Run)) or type(runs).__name__ == "Analysis":
        runs = [runs]
    out = [load_run(r) for r in runs]
    if not out:
        raise InvalidInputError("gelnet.report needs at least one analysis run.")
    return _distinct(out)


def _distinct(runs: list[Run]) -> list[Run]:
    """Make labels distinct (side-by-side panels and the data's ``system`` column must tell runs apart):
    a repeated directory name gets its parent's name in front, then an index."""
    labels = [r.label for r in runs]
    if len(set(labels)) < len(labels):
        labels = [f"{r.path.resolve().parent.name}/{r.label}" if r.path is not None else r.label for r in runs]
    seen = {}
    for k, lab in enumerate(labels):
        if lab in seen:
            labels[k] = f"{lab}-{k}"
        seen[labels[k]] = True
    return [r if r.label == lab else Run(lab, r.summary, r.tables, r.path) for r, lab in zip(runs, labels)]


def _need(run: Run, name: str, what: str):
    t = run.tables.get(name)
    if t is None or len(t) == 0:
        raise InvalidInputError(f"{what} needs the {name} table, which run {run.label!r} does not have.")
    return t


def _grid(n_panels_per_run: int, n_runs: int, *, width=4.0, height=3.2):
    MplFigure = _matplotlib()
    fig = MplFigure(figsize=(width * n_runs, height * n_panels_per_run), layout="constrained")
    axes = fig.subplots(n_panels_per_run, n_runs, squeeze=False)
    return fig, axes


# ---------------------------------------------------------------------------- Fig. 1e
_OVERLAP_PANELS = (("tetrahedra", ("high_ebc", "MB", "SB")), ("high_ebc", ("tetrahedra", "MB", "SB")))


def plot_overlaps(runs) -> Figure:
    """Fig. 1e: fraction of each class's bonds that are tetrahedral (left) and high-EBC (right).

    Data: columns system, in, of, n_of, n_both, fraction (= n_both / n_of).
    """
    import pandas as pd

    runs = _runs(runs)
    rows = []
    for r in runs:
        ov = _need(r, "overlaps", "Fig. 1e")
        for target, sources in _OVERLAP_PANELS:
            sub = ov[(ov["in"] == target) & ov["of"].isin(sources)]
            for _, row in sub.iterrows():
                rows.append({"system": r.label, "in": target, "of": row["of"], "n_of": int(row["n_of"]),
                             "n_both": int(row["n_both"]), "fraction": float(row["fraction"])})
    data = pd.DataFrame(rows, columns=["system", "in", "of", "n_of", "n_both", "fraction"])
    if data.empty:
        raise InvalidInputError("Fig. 1e needs at least two of the classes tetrahedra, ebc and bridges.")
    fig, axes = _grid(1, 2, width=4.5)
    width = 0.8 / len(runs)
    for p, (target, sources) in enumerate(_OVERLAP_PANELS):
        ax = axes[0, p]
        present = [s for s in sources if s in set(data.loc[data["in"] == target, "of"])]
        for k, r in enumerate(runs):
            d = data[(data["system"] == r.label) & (data["in"] == target)].set_index("of")
            vals = [d["fraction"].get(s, np.nan) for s in present]
            ax.bar(np.arange(len(present)) + (k - (len(runs) - 1) / 2) * width, vals, width, label=r.label)
        ax.set_xticks(np.arange(len(present)), [s.replace("_", " ") for s in present])
        ax.set_ylim(0, 1)
        ax.set_ylabel(f"fraction in {target.replace('_', '-')}")
    if len(runs) > 1:
        axes[0, 1].legend(fontsize="small")
    fig.suptitle("Fig. 1e: class overlaps")
    return Figure("fig1e_overlaps", fig, data, "Fig. 1e: overlaps between bond classes")


# ---------------------------------------------------------------------------- Fig. 1f
def plot_ebc_ccdf(runs, *, classes=(*FIGURE_CLASSES, "other", "all")) -> Figure:
    """Fig. 1f: CCDF of the EBC (÷ n_bonds) per class, log-log, one panel per system.

    Data: columns system, class, value, ccdf, n. Within a class the CCDF is non-increasing
    in value, starts at 1 and stays > 0 (inclusive CCDF).
    """
    import pandas as pd

    runs = _runs(runs)
    parts = []
    for r in runs:
        c = _need(r, "ebc_ccdf", "Fig. 1f")
        c = c[c["class"].isin(classes)].assign(system=r.label)
        parts.append(c[["system", "class", "value", "ccdf", "n"]])
    data = pd.concat(parts, ignore_index=True)
    fig, axes = _grid(1, len(runs))
    for k, r in enumerate(runs):
        ax = axes[0, k]
        d = data[data["system"] == r.label]
        for name in classes:
            s = d[d["class"] == name]
            if len(s):
                pos = s["value"] > 0
                ax.step(s["value"][pos], s["ccdf"][pos], where="post", color=COLORS.get(name), label=name,
                        lw=2.2 if name == "all" else 1.5, ls="--" if name == "all" else "-")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("EBC / n_bonds")
        ax.set_ylabel("CCDF")
        ax.set_title(r.label)
        ax.legend(fontsize="x-small")
    fig.suptitle("Fig. 1f: edge-betweenness CCDF by class")
    return Figure("fig1f_ebc_ccdf", fig, data, "Fig. 1f: EBC CCDF by bond class")


# ---------------------------------------------------------------------------- Fig. 2
def plot_composition(runs, *, classes=("all", *FIGURE_CLASSES, "other")) -> Figure:
    """Fig. 2: composition of each class by bond kind (SS / SL / LL), stacked bars summing to 1.

    Data: columns system, class, kind, count, fraction (fractions of a non-empty class sum to 1).
    """
    import pandas as pd

    runs = _runs(runs)
    parts = []
    for r in runs:
        c = _need(r, "composition", "Fig. 2")
        parts.append(c[c["class"].isin(classes)].assign(system=r.label)[["system", "class", "kind", "count",
                                                                          "fraction"]])
    data = pd.concat(parts, ignore_index=True)
    data = data[data.groupby(["system", "class"])["count"].transform("sum") > 0].reset_index(drop=True)
    kinds = sorted(data["kind"].astype(str).unique(), key=lambda s: (len(s), s))
    fig, axes = _grid(1, len(runs))
    for k, r in enumerate(runs):
        ax = axes[0, k]
        d = data[data["system"] == r.label]
        present = [c for c in classes if c in set(d["class"])]
        bottom = np.zeros(len(present))
        for kind in kinds:
            vals = np.array([d.loc[(d["class"] == c) & (d["kind"] == kind), "fraction"].sum() for c in present])
            ax.bar(np.arange(len(present)), vals, 0.7, bottom=bottom, label=kind, color=KIND_COLORS.get(kind))
            bottom += vals
        ax.set_xticks(np.arange(len(present)), [c.replace("_", " ") for c in present], rotation=30)
        ax.set_ylim(0, 1)
        ax.set_ylabel("fraction of bonds")
        ax.set_title(r.label)
        ax.legend(fontsize="small")
    fig.suptitle("Fig. 2: composition by bond kind")
    return Figure("fig2_composition", fig, data, "Fig. 2: SS / SL / LL composition of each bond class")


# ---------------------------------------------------------------------------- Fig. 3
def plot_moduli(runs) -> Figure:
    """Fig. 3: per-bond G_A and G_NA of each class, normalised by the tetrahedral bonds.

    Data: columns system, class, n_bonds, G_A_mean, G_NA_mean, G_A_rel, G_NA_rel
    (``*_rel`` = class mean / tetrahedra mean, so tetrahedra are 1).
    """
    import pandas as pd

    runs = _runs(runs)
    parts = []
    for r in runs:
        m = _need(r, "modulus_by_class", "Fig. 3")
        if "G_A_rel" not in m:
            raise InvalidInputError(f"Fig. 3 normalises by the tetrahedra; run {r.label!r} has no tetrahedra class.")
        parts.append(m.assign(system=r.label)[["system", "class", "n_bonds", "G_A_mean", "G_NA_mean", "G_A_rel",
                                               "G_NA_rel"]])
    data = pd.concat(parts, ignore_index=True)
    fig, axes = _grid(1, 2, width=4.5)
    classes = list(dict.fromkeys(data["class"]))
    width = 0.8 / len(runs)
    for p, col in enumerate(("G_A_rel", "G_NA_rel")):
        ax = axes[0, p]
        for k, r in enumerate(runs):
            d = data[data["system"] == r.label].set_index("class")
            ax.bar(np.arange(len(classes)) + (k - (len(runs) - 1) / 2) * width,
                   [d[col].get(c, np.nan) for c in classes], width, label=r.label)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xticks(np.arange(len(classes)), [c.replace("_", " ") for c in classes], rotation=30)
        ax.set_ylabel(("$G_A$" if p == 0 else "$G_{NA}$") + " per bond / tetrahedra")
    if len(runs) > 1:
        axes[0, 1].legend(fontsize="small")
    fig.suptitle("Fig. 3: affine and non-affine modulus by class")
    return Figure("fig3_moduli", fig, data, "Fig. 3: G_A and G_NA per bond by class, normalised by tetrahedra")


# ---------------------------------------------------------------------------- Fig. 4
def plot_yielding(runs, *, classes=(*FIGURE_CLASSES, "other", "all")) -> Figure:
    """Fig. 4: (top) stress-strain with the overshoot marked and the cumulative broken fraction
    per class; (bottom) mean D²min per class vs strain. One column per system.

    Data: tidy columns system, quantity ("stress", "fraction_broken", "d2min"), class, strain,
    value; the overshoot strain of each system is in ``data.attrs["overshoot"]``.
    """
    import pandas as pd

    runs = _runs(runs)
    parts = []
    overshoot = {}
    for r in runs:
        surv = _need(r, "survival", "Fig. 4")
        s = surv[surv["class"].isin(classes)]
        parts.append(pd.DataFrame({"system": r.label, "quantity": "fraction_broken", "class": s["class"],
                                   "strain": s["strain"], "value": s["fraction_broken"]}))
        d2 = r.tables.get("d2min")
        if d2 is not None and len(d2):
            d2 = d2[d2["class"].isin(classes)]
            parts.append(pd.DataFrame({"system": r.label, "quantity": "d2min", "class": d2["class"],
                                       "strain": d2["strain"], "value": d2["mean"]}))
        st = r.tables.get("stress")
        if st is not None and len(st):
            parts.append(pd.DataFrame({"system": r.label, "quantity": "stress", "class": "all",
                                       "strain": st["strain"], "value": st["stress"]}))
        o = (r.summary.get("yielding") or {}).get("overshoot")
        if o and o.get("found"):
            overshoot[r.label] = float(o["strain"])
    data = pd.concat(parts, ignore_index=True)
    data.attrs["overshoot"] = overshoot
    fig, axes = _grid(2, len(runs))
    for k, r in enumerate(runs):
        d = data[data["system"] == r.label]
        ax = axes[0, k]
        st = d[d["quantity"] == "stress"]
        fb = d[d["quantity"] == "fraction_broken"]
        axb = ax
        if len(st):
            ax.plot(st["strain"], st["value"], color="k", lw=1.2, label="stress")
            ax.set_ylabel("shear stress")
            axb = ax.twinx()
        for name in classes:
            s = fb[fb["class"] == name]
            if len(s):
                axb.plot(s["strain"], s["value"], color=COLORS.get(name), label=name, ls="--" if name == "all" else "-")
        axb.set_ylabel("cumulative fraction broken")
        axb.set_ylim(0, 1.02)
        axb.legend(fontsize="x-small", loc="lower right")
        if r.label in overshoot:
            ax.axvline(overshoot[r.label], color="tab:red", ls=":", lw=1.2)
        ax.set_title(r.label)
        ax.set_xlabel("strain")
        ax2 = axes[1, k]
        dd = d[d["quantity"] == "d2min"]
        for name in classes:
            s = dd[dd["class"] == name]
            if len(s):
                ax2.plot(s["strain"], s["value"], color=COLORS.get(name), label=name, ls="--" if name == "all" else "-")
        if r.label in overshoot:
            ax2.axvline(overshoot[r.label], color="tab:red", ls=":", lw=1.2)
        ax2.set_xlabel("strain")
        ax2.set_ylabel(r"mean $D^2_{min}$")
        if len(dd):
            ax2.legend(fontsize="x-small")
    fig.suptitle("Fig. 4: yielding by bond class")
    return Figure("fig4_yielding", fig, data, "Fig. 4: stress-strain, broken bonds and D²min by class")


# ---------------------------------------------------------------------------- Fig. S1
def plot_fabric(runs, *, classes=(*FIGURE_CLASSES, "other", "all")) -> Figure:
    """Fig. S1: shear component of the fabric tensor a_xy and mean bond strain per class vs strain.

    Data: tidy columns system, quantity ("a_xy", "bond_strain"), class, strain, value.
    """
    import pandas as pd

    runs = _runs(runs)
    parts = []
    for r in runs:
        fab = _need(r, "fabric", "Fig. S1")
        f = fab[fab["class"].isin(classes)]
        parts.append(pd.DataFrame({"system": r.label, "quantity": "a_xy", "class": f["class"], "strain": f["strain"],
                                   "value": f["a_xy"]}))
        bs = r.tables.get("bond_strain")
        if bs is not None and len(bs):
            b = bs[bs["class"].isin(classes)]
            parts.append(pd.DataFrame({"system": r.label, "quantity": "bond_strain", "class": b["class"],
                                       "strain": b["strain"], "value": b["mean_bond_strain"]}))
    data = pd.concat(parts, ignore_index=True)
    fig, axes = _grid(2, len(runs))
    for k, r in enumerate(runs):
        d = data[data["system"] == r.label]
        for row, (q, ylabel) in enumerate((("a_xy", "fabric $a_{xy}$"), ("bond_strain", "mean bond strain"))):
            ax = axes[row, k]
            dq = d[d["quantity"] == q]
            for name in classes:
                s = dq[dq["class"] == name]
                if len(s):
                    ax.plot(s["strain"], s["value"], color=COLORS.get(name), label=name,
                            ls="--" if name == "all" else "-")
            ax.set_xlabel("strain")
            ax.set_ylabel(ylabel)
            if row == 0:
                ax.set_title(r.label)
            if len(dq):
                ax.legend(fontsize="x-small")
    fig.suptitle("Fig. S1: fabric and bond strain by class")
    return Figure("figS1_fabric", fig, data, "Fig. S1: fabric tensor and strain per bond by class")


# ---------------------------------------------------------------------------- clusters
def plot_clusters(runs) -> Figure:
    """The clustering behind the bridges: the BIC curve with the chosen k, and the seed agreement.

    Top: BIC against k (every k the search evaluated), the chosen ``k_bic`` marked; the title names the preset and
    method that made the bridges and, with several seeds, the mean ARI between seeds. Bottom (when the bond table
    has ``bridge_confidence``, i.e. ``n_seeds > 1``): histogram of the bridge confidence of SB and MB bonds.

    Data: columns system, quantity ("bic" or "bridge_confidence"), k, value, class, preset, method, n_seeds,
    seed_agreement.
    """
    import pandas as pd

    runs = _runs(runs)
    parts = []
    for r in runs:
        c = r.summary.get("clusters") or {}
        if not c:
            continue
        meta = {"system": r.label, "preset": c.get("preset"), "method": c.get("method", "gmm"),
                "n_seeds": c.get("n_seeds", 1), "seed_agreement": c.get("seed_agreement")}
        bic = np.asarray(c.get("bic") or [], dtype=np.float64).reshape(-1, 2)
        parts.append(pd.DataFrame({**meta, "quantity": "bic", "k": bic[:, 0].astype(np.int64), "value": bic[:, 1],
                                   "class": "chosen"}).assign(chosen=lambda d: d["k"] == int(c.get("k_bic", -1))))
        b = r.tables.get("bonds")
        if b is not None and "bridge_confidence" in b and b["bridge_confidence"].notna().any():
            sub = b[b["bridge"].astype(str).isin(["SB", "MB"]) & b["bridge_confidence"].notna()]
            parts.append(pd.DataFrame({**meta, "quantity": "bridge_confidence", "k": -1,
                                       "value": sub["bridge_confidence"].to_numpy(float),
                                       "class": sub["bridge"].astype(str).to_numpy(), "chosen": False}))
    if not parts:
        raise InvalidInputError("The clusters figure needs the bridges class (a clustering) in at least one run.")
    data = pd.concat(parts, ignore_index=True)
    has_conf = (data["quantity"] == "bridge_confidence").any()
    fig, axes = _grid(2 if has_conf else 1, len(runs))
    for k, r in enumerate(runs):
        d = data[data["system"] == r.label]
        ax = axes[0, k]
        dq = d[d["quantity"] == "bic"].sort_values("k")
        c = r.summary.get("clusters") or {}
        if len(dq):
            ax.plot(dq["k"], dq["value"], "o-", ms=3, color="black")
            ch = dq[dq["chosen"]]
            ax.plot(ch["k"], ch["value"], "o", ms=8, color="tab:red", label=f"chosen k = {c.get('k_bic')}")
            ax.set_xscale("log")
            ax.legend(fontsize="x-small")
        ax.set_xlabel("k (mixture components)")
        ax.set_ylabel("BIC")
        sa = c.get("seed_agreement")
        ax.set_title(f"{r.label}: preset {c.get('preset')}, {c.get('method', 'gmm')}, k = {c.get('k')}"
                     + (f"\n{c.get('n_seeds')} seeds, ARI between seeds {sa:.2f}" if sa is not None else "\n1 seed"),
                     fontsize="small")
        if has_conf:
            ax = axes[1, k]
            dc = d[d["quantity"] == "bridge_confidence"]
            for name in ("SB", "MB"):
                v = dc.loc[dc["class"] == name, "value"]
                if len(v):
                    ax.hist(v, bins=np.linspace(0, 1, 11), histtype="step", color=COLORS[name], label=name)
            ax.set_xlabel("bridge confidence (fraction of seeds agreeing)")
            ax.set_ylabel("bonds")
            if len(dc):
                ax.legend(fontsize="x-small")
    fig.suptitle("Clusters: BIC over k and seed agreement")
    return Figure("clusters_bic", fig, data, "Clusters: BIC curve with the chosen k; seed agreement of the bridges")


# ---------------------------------------------------------------------------- report
#: What :func:`render` writes (an earlier report holding only these is replaced as a whole).
REPORT_FILES = ("index.html",)
REPORT_SUFFIXES = (".png", ".csv")
_PLOTS = (plot_overlaps, plot_ebc_ccdf, plot_composition, plot_moduli, plot_yielding, plot_fabric, plot_clusters)
_SUMMARY_KEYS = ("particles", "bonds", "mean_coordination", "largest_component_fraction", "fraction_in_tetrahedron",
                 "fraction_in_bipyramid", "fraction_high_ebc", "bridges_SB", "bridges_MB")


def render(dirs, out, *, labels=None, dpi: int = 120) -> ReportResult:
    """Draw every figure the runs have data for; write PNGs, their data (CSV) and ``index.html`` under ``out``.

    Parameters
    ----------
    dirs : path, sequence of paths, or Analysis objects
        ``gelnet analyze`` output directories; several give side-by-side comparisons. A
        ``gelnet reproduce`` directory gives its systems side by side (figures of each system's
        first analysis, the findings table over all of its seeds).
    out : path
        Output directory.
    labels : sequence of str, optional
        System names (default: the directory names).

    Returns
    -------
    ReportResult
        ``figures`` (name -> PNG path), ``data`` (name -> DataFrame), ``html`` and ``missing``
        (figure -> why it was not drawn: e.g. no yielding data).
    """
    if isinstance(dirs, (str, os.PathLike)):
        dirs = [dirs]
    dirs = list(dirs)
    if not dirs:
        raise InvalidInputError("render needs at least one analysis directory (gelnet analyze output). Got none.")
    groups = None
    if len(dirs) == 1 and isinstance(dirs[0], (str, os.PathLike)) and (Path(dirs[0]) / "reproduction.json").is_file():
        # a `gelnet reproduce` directory: the figures of each system's first analysis, the findings over all seeds
        record = json.loads((Path(dirs[0]) / "reproduction.json").read_text())
        groups = {system: [a for run in runs for a in run["analyses"]] for system, runs in record["systems"].items()}
        dirs, labels = [g[0] for g in groups.values()], list(groups)
    if labels is not None and len(labels) != len(dirs):
        raise InvalidInputError(f"render got {len(labels)} labels for {len(dirs)} runs.")
    out = check_output_dir(Path(out), owned=REPORT_FILES, owned_suffixes=REPORT_SUFFIXES)
    runs = [load_run(d, label=None if labels is None else labels[k]) for k, d in enumerate(dirs)]
    runs = _distinct(runs)
    figures, data, missing, titles = {}, {}, {}, {}
    with atomic_directory(out, writer="gelnet report") as tmp:
        for plot in _PLOTS:
            name = plot.__name__
            try:
                fig = plot(runs)
            except InvalidInputError as exc:
                missing[name.removeprefix("plot_")] = str(exc)
                continue
            fig.save(tmp / f"{fig.name}.png", dpi=dpi)
            figures[fig.name] = out / f"{fig.name}.png"
            write_table(fig.data, tmp / f"{fig.name}.csv")
            data[fig.name] = fig.data
            titles[fig.name] = fig.title
        from ._findings import findings

        table = findings({r.label: [r] for r in runs} if groups is None else groups)
        write_table(table, tmp / "findings.csv")
        data["findings"] = table
        write_text(tmp / "index.html", _html(runs, figures, titles, missing, table))
    return ReportResult(figures, data, out / "index.html", missing)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _findings_html(table, runs) -> str:
    """The findings table: one row per statement of the paper, the paper's value, then each system's value and verdict."""
    if table is None or not len(table):
        return ""
    head = "".join(f"<th>{html.escape(r.label)}</th>" for r in runs)
    rows = []
    for key, g in table.groupby("key", sort=False):
        first = g.iloc[0]
        cells = []
        for r in runs:
            row = g[g["system"] == r.label]
            if not len(row) or row.iloc[0]["verdict"] == "no data":
                cells.append("<td>n/a</td>")
                continue
            row = row.iloc[0]
            spread = f" ± {row['std']:.2g}" if row["n"] > 1 else ""
            cells.append(f"<td>{row['mean']:.3g}{spread} <b>{html.escape(row['verdict'])}</b></td>")
        rows.append(f'<tr><td style="text-align:left">{html.escape(first["statement"])} '
                    f'<small>({html.escape(first["where"])}; check {html.escape(first["rule"])})</small></td>'
                    f'<td>{html.escape(first["paper"])}</td>{"".join(cells)}</tr>')
    return (f'<h2>Findings: the paper beside gelnet</h2><p>docs/reproduction.md discusses each verdict '
            f'(<a href="findings.csv">data</a>).</p><table><tr><th>statement</th><th>paper</th>{head}</tr>'
            f'{"".join(rows)}</table>')


def _html(runs, figures, titles, missing, findings_table=None) -> str:
    head = "".join(f"<th>{html.escape(r.label)}</th>" for r in runs)
    rows = []
    for key in _SUMMARY_KEYS + ("G_A", "G_NA", "G", "k", "cluster preset", "cluster method", "seeds",
                                "seed agreement (ARI)", "age / percolation time"):
        cells = []
        for r in runs:
            s = r.summary
            v = s.get(key)
            if key in ("G_A", "G_NA", "G"):
                v = (s.get("modulus") or {}).get(key)
            ckey = {"k": "k", "cluster preset": "preset", "cluster method": "method", "seeds": "n_seeds",
                    "seed agreement (ARI)": "seed_agreement"}.get(key)
            if ckey is not None:
                v = (s.get("clusters") or {}).get(ckey)
            if key == "age / percolation time":
                v = (s.get("age") or {}).get("age_over_percolation")
            cells.append(f"<td>{'' if v is None else _fmt(v)}</td>")
        if any(c != "<td></td>" for c in cells):
            rows.append(f"<tr><th>{key}</th>{''.join(cells)}</tr>")
    figs = "".join(
        f'<figure><img src="{p.name}" alt="{html.escape(titles[n])}"><figcaption>{html.escape(titles[n])} '
        f'(<a href="{n}.csv">data</a>)</figcaption></figure>' for n, p in figures.items())
    miss = "".join(f"<li><b>{html.escape(k)}</b>: {html.escape(v)}</li>" for k, v in missing.items())
    unavailable = "".join(
        f"<li><b>{html.escape(r.label)}</b>: {html.escape(k)}: {html.escape(str(v))}</li>"
        for r in runs for k, v in (r.summary.get("unavailable") or {}).items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gelnet report</title>
<style>body{{font-family:sans-serif;max-width:1400px;margin:auto}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}} img{{max-width:100%}}</style></head>
<body><h1>gelnet report</h1>
<p>Systems: {', '.join(html.escape(r.label) for r in runs)}; gelnet {html.escape(str(runs[0].summary.get('gelnet', '')))}.</p>
{_findings_html(findings_table, runs)}
<h2>Summary</h2><table><tr><th></th>{head}</tr>{''.join(rows)}</table>
<h2>Figures</h2>{figs}
{'<h2>Not drawn</h2><ul>' + miss + '</ul>' if miss else ''}
{'<h2>Unavailable results</h2><ul>' + unavailable + '</ul>' if unavailable else ''}
</body></html>
"""
