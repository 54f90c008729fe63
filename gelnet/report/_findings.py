r"""The paper's quantitative statements beside gelnet's numbers: the findings table.

Each :class:`Finding` names one statement of the paper (Campbell et al., text and figure captions), the
quantity gelnet measures for it from an analysis (bond table, modulus split, yielding tables), the
paper's value and the rule that turns gelnet's mean over seeds into a verdict. :func:`findings`
evaluates every finding on one or more analyses of each system (several simulation or clustering
seeds) and returns a tidy table: mean, spread (standard deviation over the analyses), n and verdict
("agrees", "differs", or "no data" when the analysis lacks what the finding needs, with the reason).
docs/reproduction.md discusses each verdict and its cause.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Finding", "FINDINGS", "findings", "finding_values", "is_bimodal"]


@dataclass(frozen=True)
class Finding:
    """One quantitative statement of the paper and how gelnet checks it.

    Attributes
    ----------
    key : str
        Short identifier (a row of the table).
    statement : str
        The paper's statement, in its words (figure or paragraph in ``where``).
    where : str
        Where the paper says it.
    paper : str
        The paper's value as it states it.
    measure : callable
        ``measure(run) -> float`` (NaN when the run lacks the data).
    check : callable or None
        ``check(mean) -> bool``: whether gelnet's mean agrees with the statement; None for rows
        shown for comparison without a verdict.
    rule : str
        The check in words (shown in the table).
    scope : {"all", "bimodal"}
        The systems the paper states it for: "bimodal" for Figs. 1b–c, 2, 3 and 4 (the schematic, composition,
        modulus and yielding figures show the bimodal gel only), "all" for Fig. 1e–f. On a monomodal system a
        "bimodal" row is measured and shown with the verdict "bimodal only" (the paper has no value to compare).
    """

    key: str
    statement: str
    where: str
    paper: str
    measure: Callable
    check: Callable | None
    rule: str
    scope: str = "all"


# ------------------------------------------------------------------------------ measures
@dataclass(frozen=True)
class _View:
    """What a measure sees of one analysis: its tables, its summary, and a scratch dict for shared work."""

    tables: dict
    summary: dict
    cache: dict
    store: object = None  # a gelnet Cache for results worth keeping between calls (the Louvain control)

def _bonds(run):
    return run.tables.get("bonds")


def _mask(t, name):
    from ..classes import table_masks

    m = table_masks(t)
    if name not in m:
        raise KeyError(name)
    return m[name]


def _frac(cls, within):
    """P(bond in ``cls`` | bond in ``within``) from the bond table."""

    def f(run):
        t = _bonds(run)
        a, b = _mask(t, cls), _mask(t, within)
        return float(a[b].mean()) if b.any() else np.nan

    return f


def _large_share(cls):
    """Share of the class's bonds with a large particle at one end at least (SL or LL)."""

    def f(run):
        t = _bonds(run)
        kinds = t["kind"].astype(str).to_numpy()
        if not _bimodal_kinds(kinds):
            return np.nan  # monomodal (or not named by size class): no share of large particles to speak of
        m = _mask(t, cls)
        return float(np.isin(kinds[m], ["SL", "LL"]).mean()) if m.any() else np.nan

    return f


def _bimodal_kinds(kinds) -> bool:
    """Whether bond kinds (SS/SL/LL) show two particle sizes: an SL bond, or both SS and LL bonds."""
    kinds = np.asarray(kinds).astype(str)
    return bool(np.isin("SL", kinds) or (np.isin("SS", kinds) and np.isin("LL", kinds)))


def is_bimodal(run) -> bool:
    """Whether an analysis is of a two-size system (its bond table's SS/SL/LL kinds)."""
    t = _bonds(run)
    return t is not None and "kind" in t and _bimodal_kinds(t["kind"].to_numpy())


def _ebc_auc(cls):
    """P(EBC of a random ``cls`` bond > EBC of a random "other" bond) (ties count half): the CCDF ordering."""

    def f(run):
        from scipy.stats import mannwhitneyu

        t = _bonds(run)
        a, b = t["ebc"].to_numpy()[_mask(t, cls)], t["ebc"].to_numpy()[_mask(t, "other")]
        if len(a) == 0 or len(b) == 0:
            return np.nan
        return float(mannwhitneyu(a, b).statistic / (len(a) * len(b)))

    return f


def _modulus_ratio(cls, column="G_A", kind=None):
    """Per-bond mean of ``column`` over the class divided by that of the tetrahedra (optionally SS bonds only)."""

    def f(run):
        t = _bonds(run)
        if column not in t:
            return np.nan
        v = t[column].to_numpy(float)
        sel = np.ones(len(t), dtype=bool) if kind is None else t["kind"].astype(str).to_numpy() == kind
        a, b = _mask(t, cls) & sel, _mask(t, "tetrahedra") & sel
        if not a.any() or not b.any() or v[b].mean() == 0:
            return np.nan
        return float(v[a].mean() / v[b].mean())

    return f


def _final_broken(classes):
    """Final cumulative fraction broken, pooled over ``classes`` (weighted by their bond counts)."""

    def f(run):
        s = run.tables.get("survival")
        if s is None or not len(s):
            return np.nan
        last = s[s["frame"] == s["frame"].max()].set_index("class")
        have = [c for c in classes if c in last.index]
        if not have:
            return np.nan
        n = last.loc[have, "n_bonds"].to_numpy(float)
        k = last.loc[have, "n_broken"].to_numpy(float)
        return float(k.sum() / n.sum()) if n.sum() else np.nan

    return f


def _broken_at_overshoot(run):
    """Fraction of all quiescent bonds already broken at the stress overshoot (NaN without an overshoot)."""
    s = run.tables.get("survival")
    o = (run.summary.get("yielding") or {}).get("overshoot") or {}
    if s is None or not o.get("found"):
        return np.nan
    a = s[s["class"] == "all"].sort_values("strain")
    before = a[a["strain"] <= float(o["strain"]) + 1e-12]
    return float(before["fraction_broken"].iloc[-1]) if len(before) else np.nan


def _d2min_ratio(cls):
    """Mean D²min of the particles of ``cls`` bonds over that of "other" particles, at the last frame."""

    def f(run):
        d = run.tables.get("d2min")
        if d is None or not len(d):
            return np.nan
        last = d[d["frame"] == d["frame"].max()].set_index("class")
        if cls not in last.index or "other" not in last.index or last.loc["other", "mean"] == 0:
            return np.nan
        return float(last.loc[cls, "mean"] / last.loc["other", "mean"])

    return f


def _louvain_at_k(t, k, seed=0):
    """Labels of a networkx Louvain partition of the bond graph with about ``k`` communities (resolution bisected)."""
    import networkx as nx

    g = nx.Graph()
    g.add_edges_from(zip(t["i"].to_numpy().tolist(), t["j"].to_numpy().tolist()))
    lo, hi, best = 0.05, 50.0, None
    for _ in range(14):
        r = float(np.sqrt(lo * hi))
        comms = nx.community.louvain_communities(g, resolution=r, seed=seed)
        if best is None or abs(len(comms) - k) < abs(len(best) - k):
            best = comms
        if len(comms) == k:
            break
        lo, hi = (r, hi) if len(comms) < k else (lo, r)
    n = int(max(t["i"].max(), t["j"].max())) + 1
    labels = np.full(n, -1, dtype=np.int64)
    for c, members in enumerate(best):
        labels[list(members)] = c
    return labels


def _louvain_bridge_mask(t, k: int, store):
    """Per bond-table row: whether the bond is a bridge of the Louvain partition with about ``k`` communities.

    The partition takes seconds per gel (≈ 14 Louvain runs to find the resolution) and the reproduction's table
    has tens of analyses: it is kept in the gelnet cache, keyed by the bond list and k."""
    from .._cache import Cache, content_digest
    from ..topology import ContactNetwork, bridges

    i, j = t["i"].to_numpy(), t["j"].to_numpy()
    key = None
    if store is not None:
        key = Cache.key("louvain-control", input=content_digest({"i": i, "j": j}), params={"k": k, "seed": 0})
        hit = store.get(key)
        if hit is not None and len(hit["mask"]) == len(t):
            return hit["mask"].astype(bool)
    labels = _louvain_at_k(t, k)
    net = ContactNetwork.from_edges(np.minimum(i, j), np.maximum(i, j), n_particles=len(labels))
    # from_edges sorts the bonds: its bond_id maps the table's rows onto them
    mask = np.asarray(bridges(net, labels)).astype(str)[net.bond_id(i, j)] != "none"
    if key is not None:
        store.put(key, {"mask": mask})
    return mask


def _louvain_control(which):
    """Control (issue 14): bridges of a Louvain partition with the GMM partition's k, and their overlap with high EBC."""

    def f(run):
        t = _bonds(run)
        k = (run.summary.get("clusters") or {}).get("k")
        if k is None or "high_ebc" not in t or "bridge" not in t:
            return np.nan
        cache = run.cache
        if "mask" not in cache:
            cache["mask"] = _louvain_bridge_mask(t, int(k), run.store)
        lb, hi = cache["mask"], t["high_ebc"].to_numpy(bool)
        if which == "bridges_in_high_ebc":
            return float(hi[lb].mean()) if lb.any() else np.nan
        if which == "high_ebc_in_bridges":
            return float(lb[hi].mean()) if hi.any() else np.nan
        return float(lb.mean())

    return f


def _between(lo, hi):
    return lambda x: lo <= x <= hi


#: The paper's statements, in the order of the paper (``scope``: the systems the paper states each for).
FINDINGS: tuple[Finding, ...] = (
    Finding("tetrahedra_fraction", "bonds in rigid tetrahedra make up roughly 60 % of all bonds", "Fig. 1b caption",
            "≈ 0.60", _frac("tetrahedra", "all"), _between(0.5, 0.7), "0.5–0.7", scope="bimodal"),
    Finding("bridge_fraction", "inter-cluster bridges make up roughly 10 % of all bonds", "Fig. 1c caption",
            "≈ 0.10", _frac("bridges", "all"), _between(0.05, 0.15), "0.05–0.15", scope="bimodal"),
    Finding("tetrahedra_in_high_ebc", "roughly 40 % of tetrahedra participate in high EBC bonds", "Fig. 1e, text",
            "≈ 0.40", _frac("high_ebc", "tetrahedra"), _between(0.3, 0.5), "0.3–0.5"),
    Finding("high_ebc_in_tetrahedra", "tetrahedral bonds make up less than 10 % of the highest EBC bonds",
            "Fig. 1e, text", "< 0.10", _frac("tetrahedra", "high_ebc"), lambda x: x < 0.10, "< 0.10"),
    Finding("sb_in_tetrahedra", "very few tetrahedra serve as SB contacts (fraction of SB bonds in tetrahedra)",
            "Fig. 1e, text", "few", _frac("tetrahedra", "SB"), lambda x: x < 0.2, "< 0.2"),
    Finding("sb_in_high_ebc", "very high overlap between SB and high EBC bonds (fraction of SB that are high EBC)",
            "Fig. 1e, text", "very high", _frac("high_ebc", "SB"), lambda x: x > 0.6, "> 0.6"),
    Finding("ebc_sb_over_other", "SB contacts have the highest EBC values: P(EBC_SB > EBC_other)", "Fig. 1f",
            "> 0.5", _ebc_auc("SB"), lambda x: x > 0.5, "> 0.5"),
    Finding("ebc_mb_over_other", "MB contacts have the highest EBC values: P(EBC_MB > EBC_other)", "Fig. 1f",
            "> 0.5", _ebc_auc("MB"), lambda x: x > 0.5, "> 0.5"),
    Finding("bridges_in_high_ebc", "bridges and high EBC bonds: each class includes roughly 35 % of the other "
            "(bridges that are high EBC)", "Fig. 2, text", "≈ 0.35", _frac("high_ebc", "bridges"),
            _between(0.25, 0.45), "0.25–0.45", scope="bimodal"),
    Finding("high_ebc_in_bridges", "… (high EBC bonds that are bridges)", "Fig. 2, text", "≈ 0.35",
            _frac("bridges", "high_ebc"), _between(0.25, 0.45), "0.25–0.45", scope="bimodal"),
    Finding("louvain_bridge_fraction", "control (not in the paper): bridge fraction of a Louvain partition with the "
            "GMM partition's k", "—", "—", _louvain_control("fraction"), None, "compare with bridge_fraction"),
    Finding("louvain_bridges_in_high_ebc", "control: Louvain bridges (same k) that are high EBC", "—", "—",
            _louvain_control("bridges_in_high_ebc"), None, "compare with bridges_in_high_ebc"),
    Finding("louvain_high_ebc_in_bridges", "control: high EBC bonds that are Louvain bridges (same k)", "—", "—",
            _louvain_control("high_ebc_in_bridges"), None, "compare with high_ebc_in_bridges"),
    Finding("large_share_all", "bonds that include large particles make up less than 20 % of the network", "Fig. 2a",
            "< 0.20", _large_share("all"), lambda x: x < 0.2, "< 0.20", scope="bimodal"),
    Finding("large_share_high_ebc", "… but roughly 80 % of the high EBC contacts", "Fig. 2d", "≈ 0.80",
            _large_share("high_ebc"), _between(0.7, 0.9), "0.7–0.9", scope="bimodal"),
    Finding("large_share_bridges", "… and roughly 80 % of the bridge contacts", "Fig. 2b", "≈ 0.80",
            _large_share("bridges"), _between(0.7, 0.9), "0.7–0.9", scope="bimodal"),
    Finding("large_share_tetrahedra", "tetrahedral structures follow the bulk composition (large-particle share)",
            "Fig. 2c", "≈ bulk", _large_share("tetrahedra"), None, "compare with large_share_all", scope="bimodal"),
    Finding("GA_sb_over_tet", "SB contacts contribute roughly twice as much to G_A per bond as tetrahedra", "Fig. 3",
            "≈ 2", _modulus_ratio("SB", "G_A"), _between(1.5, 3.0), "1.5–3", scope="bimodal"),
    Finding("GNA_sb_over_tet", "… and to G_NA", "Fig. 3", "≈ 2", _modulus_ratio("SB", "G_NA"), _between(1.5, 3.0),
            "1.5–3", scope="bimodal"),
    Finding("GA_mb_over_tet", "bridges (MB) contribute more per bond than tetrahedra (G_A)", "Fig. 3", "> 1",
            _modulus_ratio("MB", "G_A"), lambda x: x > 1.0, "> 1", scope="bimodal"),
    Finding("GA_high_ebc_over_tet", "high EBC bonds contribute at similar rates to bridges (G_A per bond / tetrahedra)",
            "Fig. 3", "≈ 2", _modulus_ratio("high_ebc", "G_A"), _between(1.5, 3.0), "1.5–3", scope="bimodal"),
    Finding("GA_sb_over_tet_SS", "control (not in the paper): the SB / tetrahedra G_A ratio among SS bonds only "
            "(the stiffness hierarchy removed)", "—", "—", _modulus_ratio("SB", "G_A", kind="SS"), None,
            "≈ 1 if the class ratio comes from the SS/SL/LL mix"),
    Finding("broken_bridges", "roughly 60–70 % of bridges break over the simulation", "Fig. 4a", "0.60–0.70",
            _final_broken(("SB", "MB")), _between(0.5, 0.8), "0.5–0.8", scope="bimodal"),
    Finding("broken_high_ebc", "roughly 60–70 % of high EBC bonds break", "Fig. 4a", "0.60–0.70",
            _final_broken(("high_ebc",)), _between(0.5, 0.8), "0.5–0.8", scope="bimodal"),
    Finding("broken_other", "compared with roughly 40 % of other bonds", "Fig. 4a", "≈ 0.40",
            _final_broken(("other",)), _between(0.3, 0.5), "0.3–0.5", scope="bimodal"),
    Finding("broken_before_overshoot", "bonds begin breaking slightly before the stress overshoot (fraction of all "
            "bonds broken at the overshoot)", "Fig. 4a", "> 0, small", _broken_at_overshoot,
            _between(0.005, 0.5), "0.005–0.5", scope="bimodal"),
    Finding("d2min_sb_over_other", "bridges see roughly 2–3× larger non-affine deformation (D²min, SB particles / "
            "other)", "Fig. 4b", "2–3", _d2min_ratio("SB"), _between(1.5, 4.0), "1.5–4", scope="bimodal"),
    Finding("d2min_high_ebc_over_other", "high EBC bonds see roughly 2–3× larger D²min than other particles",
            "Fig. 4b", "2–3", _d2min_ratio("high_ebc"), _between(1.5, 4.0), "1.5–4", scope="bimodal"),
)


def finding_values(run, *, cache=True) -> dict:
    """Every finding's measured value on one analysis (NaN where it lacks the data); ``cache`` as in
    :func:`findings`."""
    from .._cache import resolve_cache

    return _evaluate(run, resolve_cache(cache, "finding_values"))[0]


def _evaluate(run, store) -> tuple[dict, bool]:
    """(finding_values, whether the analysis is of a two-size system)."""
    from ._figures import load_run

    loaded = load_run(run)
    # a per-call scratch space shared by the measures, and the persistent store (the Louvain control)
    run = _View(loaded.tables, loaded.summary, {}, store)
    out = {}
    for f in FINDINGS:
        try:
            out[f.key] = float(f.measure(run)) if _bonds(run) is not None else np.nan
        except KeyError:  # a class the analysis did not compute
            out[f.key] = np.nan
    return out, is_bimodal(run)


def findings(systems, *, cache=True) -> "pandas.DataFrame":
    """The findings table: each of the paper's statements beside gelnet's value, per system.

    Parameters
    ----------
    systems : mapping of str -> sequence, or sequence
        System label -> its analyses (``gelnet analyze`` output directories, :class:`gelnet.Analysis`
        objects or loaded runs; several seeds give the mean and spread). A plain sequence treats each
        analysis as its own system (labelled by its directory name).
    cache : bool, path or Cache
        Where the Louvain control's partitions are kept between calls (True: the gelnet cache directory,
        ``$GELNET_CACHE_DIR`` or ``~/.cache/gelnet``; False: recomputed each time). They are most of the table's
        time (≈ 1.5 s per analysis of a 2,000-particle gel).

    Returns
    -------
    pandas.DataFrame
        One row per (system, finding): ``system``, ``key``, ``statement``, ``where``, ``paper``,
        ``mean``, ``std`` (over the analyses; 0 for one), ``min``, ``max``, ``n`` (analyses with a
        value), ``rule``, ``scope`` (:attr:`Finding.scope`) and ``verdict`` ("agrees", "differs", "shown" for
        comparison rows, "bimodal only" for a row the paper states for its bimodal gel only, measured here on a
        monomodal system, or "no data" when no analysis has the data). A system is bimodal when any of its
        analyses has bonds of two particle sizes (SL bonds, or both SS and LL).
    """
    import pandas as pd

    from .._cache import resolve_cache
    from ._figures import load_run

    store = resolve_cache(cache, "findings")
    if isinstance(systems, (str, os.PathLike)) or hasattr(systems, "summary"):
        systems = [systems]  # one analysis, not the characters of its path
    if not hasattr(systems, "items"):
        runs = [load_run(s) for s in systems]
        systems = {r.label: [r] for r in runs}
    rows = []
    for label, analyses in systems.items():
        analyses = list(analyses) if isinstance(analyses, (list, tuple)) else [analyses]
        evaluated = [_evaluate(a, store) for a in analyses]
        values = [v for v, _ in evaluated]
        bimodal = any(b for _, b in evaluated)
        for f in FINDINGS:
            v = np.array([d[f.key] for d in values], dtype=float)
            v = v[np.isfinite(v)]
            mean = float(v.mean()) if len(v) else float("nan")
            if not len(v):
                verdict = "no data"
            elif f.check is None:
                verdict = "shown"
            elif f.scope == "bimodal" and not bimodal:
                verdict = "bimodal only"
            else:
                verdict = "agrees" if f.check(mean) else "differs"
            rows.append({"system": str(label), "key": f.key, "statement": f.statement, "where": f.where,
                         "paper": f.paper, "mean": mean, "std": float(v.std()) if len(v) else float("nan"),
                         "min": float(v.min()) if len(v) else float("nan"),
                         "max": float(v.max()) if len(v) else float("nan"), "n": int(len(v)), "rule": f.rule,
                         "scope": f.scope, "verdict": verdict})
    return pd.DataFrame(rows)
