"""Static shear modulus G = G_A - G_NA of a bond network: Born term, non-affine relaxation, per-bond split."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from .._validation import check_choice, check_float, check_int
from ..classes import FIGURE_CLASSES, table_masks
from ..errors import ForceBalanceWarning, GelnetWarning, InvalidInputError, NotConvergedError
from ._elastic import BondTerms, _blocks, assemble_hessian, bond_terms, forces_from_terms, resolve_network, xi_vector
from ._sparse import factorize

__all__ = ["shear_modulus", "ShearModulus", "ModulusDiagnostics", "prune_dangling"]

_SOLVERS = ("direct", "minres", "cg", "dense")


@dataclass(frozen=True)
class ModulusDiagnostics:
    """How the non-affine solve went.

    Attributes
    ----------
    solver : str
        "direct" (SuperLU, COLAMD, on H + shift I with iterative refinement), "minres",
        "cg" or "dense" (eigendecomposition pseudo-inverse).
    n_isolated : int
        Particles without bonds (no degrees of freedom in the solve).
    n_dangling : int
        Particles removed by iterative leaf pruning (dangling chains and trees:
        degree <= 1, repeated until none is left). Their bonds are condensed exactly
        (G_NA_b = c_b^2 / U''_b), not dropped; see Notes of :func:`shear_modulus`.
    n_core : int
        Particles in the linear solve.
    n_components : int
        Connected components of the core network; 3 translations are projected out of
        each.
    shift : float
        Diagonal shift sigma of the direct solver (absolute; 0 for the others).
    iterations : int
        Refinement steps (direct) or Krylov iterations (minres/cg); 0 for dense.
    residual : float
        True relative residual ||H u - Xi|| / ||Xi|| of the core system, always computed.
        Components of Xi on exact zero modes cannot be solved for and stay in it.
    n_zero_modes : int or None
        Eigenvalues with |lambda| <= rcond * max|lambda| (dense solver only, includes
        the translations).
    rcond : float
        The dense pseudo-inverse cut-off (relative).
    max_force : float
        Largest net force |F_i| from the bonds: 0 at mechanical equilibrium. G_NA assumes
        force balance (Xi is then the exact mixed derivative).
    n_soft_dangling : int
        Dangling bonds with U'' <= 0 (beyond the inflection point: no restoring force);
        their particles are not displaced and their G_NA is set to 0.
    seconds : float
        Wall time of the whole call.
    """

    solver: str
    n_isolated: int
    n_dangling: int
    n_core: int
    n_components: int
    shift: float
    iterations: int
    residual: float
    n_zero_modes: int | None
    rcond: float
    max_force: float
    n_soft_dangling: int
    seconds: float


@dataclass(frozen=True, eq=False)
class ShearModulus:
    r"""Result of :func:`shear_modulus`. Moduli in energy / length^3.

    Attributes
    ----------
    G_A : float
        The paper's Born term :math:`V^{-1}\sum_b (U''-U'/r) r^2 n_x^2 n_y^2`.
    G_NA : float
        Non-affine term :math:`\Xi\cdot H^{+}\Xi / V` (>= 0 at a stable minimum).
    G : float
        ``G_A - G_NA`` (the paper's G).
    sigma_yy : float
        Stress term :math:`V^{-1}\sum_b U' r n_y^2`.
    G_A_full : float
        ``G_A + sigma_yy``, :math:`V^{-1} d^2E/d\gamma^2` of the affine xy shear.
    G_full : float
        ``G_A_full - G_NA``, :math:`V^{-1} d^2E/d\gamma^2` of the relaxed shear: what a
        quasi-static simulation measures as d sigma_xy / d gamma. Equals G for stress-free bonds.
    per_bond : pandas.DataFrame
        One row per bond: i, j, h, G_A, G_NA, sigma_yy (each divided by V, so the columns sum
        to the totals) and G = G_A - G_NA.
    displacement : (N, 3) ndarray
        Non-affine displacement field u = H^+ Xi per unit strain (0 for isolated particles).
    xi : (N, 3) ndarray
        Affine force field.
    volume : float
    diagnostics : ModulusDiagnostics
    classes : pandas.DataFrame or None
        :meth:`by_class` of the ``classes`` argument, if one was given.
    """

    G_A: float
    G_NA: float
    G: float
    sigma_yy: float
    G_A_full: float
    G_full: float
    per_bond: object = field(repr=False)
    displacement: np.ndarray = field(repr=False)
    xi: np.ndarray = field(repr=False)
    volume: float = field(repr=False)
    diagnostics: ModulusDiagnostics = field(repr=False)
    classes: object = field(default=None, repr=False)

    def to_dataframe(self):
        """One row with the totals and the main diagnostics."""
        import pandas as pd

        d = self.diagnostics
        return pd.DataFrame(
            [
                {
                    "G_A": self.G_A,
                    "G_NA": self.G_NA,
                    "G": self.G,
                    "sigma_yy": self.sigma_yy,
                    "G_A_full": self.G_A_full,
                    "G_full": self.G_full,
                    "n_bonds": len(self.per_bond),
                    "solver": d.solver,
                    "residual": d.residual,
                    "n_dangling": d.n_dangling,
                    "max_force": d.max_force,
                }
            ]
        )

    def by_class(self, classes, *, normalize: str | None = "tetrahedra", statistic: str = "mean"):
        """Per-class contributions to G_A and G_NA (the paper's Fig. 3a and 3c).

        Parameters
        ----------
        classes : pandas.DataFrame or mapping of name -> (n_bonds,) bool mask
            A bond table (``gelnet.topology.bond_table``): its boolean column
            ``in_tetrahedron`` gives class "tetrahedra", ``high_ebc`` gives "high_ebc" and
            ``bridge`` in {"none", "SB", "MB"} gives "SB" and "MB". Rows are matched to
            bonds by (i, j) when the table has those columns, otherwise by position.
            A mapping gives classes by name. Classes may overlap; "other" holds the bonds
            in none of them.
        normalize : str or None, default "tetrahedra"
            Class whose ``statistic`` divides the others (columns ``G_A_rel``, ``G_NA_rel``).
        statistic : {"mean", "sum"}, default "mean"
            Normalise per-bond means (default: the paper's "bridges contribute about twice as
            much as tetrahedral bonds" holds per bond, since SB bonds are < 1 % of all bonds)
            or class sums.

        Returns
        -------
        pandas.DataFrame
            Columns class, n_bonds, fraction, G_A_sum, G_NA_sum, G_A_mean, G_NA_mean, and
            G_A_rel, G_NA_rel when ``normalize`` is given.
        """
        import pandas as pd

        check_choice(statistic, "statistic", "ShearModulus.by_class", ("mean", "sum"))
        masks = class_masks(classes, self.per_bond)
        nb = len(self.per_bond)
        ga = self.per_bond["G_A"].to_numpy()
        gna = self.per_bond["G_NA"].to_numpy()
        rows = []
        for name, m in masks.items():
            k = int(m.sum())
            rows.append(
                {
                    "class": name,
                    "n_bonds": k,
                    "fraction": k / nb if nb else np.nan,
                    "G_A_sum": float(ga[m].sum()),
                    "G_NA_sum": float(gna[m].sum()),
                    "G_A_mean": float(ga[m].mean()) if k else np.nan,
                    "G_NA_mean": float(gna[m].mean()) if k else np.nan,
                }
            )
        df = pd.DataFrame(rows)
        if normalize is not None:
            if normalize not in masks:
                raise InvalidInputError(
                    f"The 'normalize' parameter of ShearModulus.by_class must name a class ({', '.join(masks)}) or be "
                    f"None. Got {normalize!r} instead."
                )
            ref = df.set_index("class").loc[normalize]
            with np.errstate(divide="ignore", invalid="ignore"):
                df["G_A_rel"] = df[f"G_A_{statistic}"] / ref[f"G_A_{statistic}"]
                df["G_NA_rel"] = df[f"G_NA_{statistic}"] / ref[f"G_NA_{statistic}"]
        return df


def class_masks(classes, per_bond) -> dict:
    """Normalise a bond table or a mapping of masks into {name: (n_bonds,) bool}."""
    import pandas as pd

    nb = len(per_bond)
    if isinstance(classes, pd.DataFrame):
        tab = classes
        if {"i", "j"} <= set(tab.columns):
            key = per_bond["i"].to_numpy() * (int(max(per_bond["j"].max(), tab["j"].max())) + 1) + per_bond["j"].to_numpy()
            n = int(max(per_bond["j"].max(), tab["j"].max())) + 1
            lo = np.minimum(tab["i"].to_numpy(), tab["j"].to_numpy())
            hi = np.maximum(tab["i"].to_numpy(), tab["j"].to_numpy())
            tkey = lo * n + hi
            order = np.argsort(tkey)
            pos = np.searchsorted(tkey[order], key)
            pos = np.minimum(pos, len(tkey) - 1)
            found = tkey[order][pos] == key
            if not found.all():
                raise InvalidInputError(
                    f"The bond table given to ShearModulus.by_class lacks {int((~found).sum())} of the {nb} bonds "
                    "(matched by i, j); build it from the same network."
                )
            rows = order[pos]
        else:
            if len(tab) != nb:
                raise InvalidInputError(
                    f"The bond table given to ShearModulus.by_class has {len(tab)} rows but there are {nb} bonds and "
                    "no i, j columns to match them."
                )
            rows = np.arange(nb)
        # the registry's masks (one meaning of "other": in no registered class); the Fig. 3 rows
        out = table_masks(tab, rows=rows, names=(*FIGURE_CLASSES, "other"))
        if not out:
            raise InvalidInputError(
                "The bond table given to ShearModulus.by_class has none of the class columns in_tetrahedron, high_ebc, bridge."
            )
        return out
    try:
        items = dict(classes).items()
    except (TypeError, ValueError):
        raise InvalidInputError(
            "The 'classes' parameter of ShearModulus.by_class must be a bond table DataFrame or a mapping "
            f"name -> bool mask. Got {type(classes).__name__} instead."
        ) from None
    out = {}
    for name, m in items:
        m = np.asarray(m)
        if m.shape != (nb,) or m.dtype != bool:
            raise InvalidInputError(
                f"The mask {name!r} given to ShearModulus.by_class must be a bool array of shape ({nb},). "
                f"Got {m.dtype} of shape {m.shape} instead."
            )
        out[str(name)] = m
    # a mapping of the caller's own classes: "other" is the bonds in none of them
    out["other"] = ~np.logical_or.reduce(list(out.values())) if out else np.ones(nb, dtype=bool)
    return out


def prune_dangling(i, j, n_nodes):
    """Iteratively remove degree-1 particles (dangling chains and trees).

    Returns ``(order, core_bond_mask, degree)``: ``order`` is a list of
    (particle, neighbour, bond) in removal order, ``core_bond_mask`` marks the bonds
    left, ``degree`` the degrees left (0 for removed and isolated particles).
    """
    nb = len(i)
    deg = np.bincount(np.concatenate([i, j]), minlength=n_nodes).astype(np.int64)
    src = np.concatenate([i, j])
    dst = np.concatenate([j, i])
    bid = np.concatenate([np.arange(nb), np.arange(nb)])
    o = np.argsort(src, kind="stable")
    indptr = np.zeros(n_nodes + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n_nodes), out=indptr[1:])
    nbr, bonds = dst[o].tolist(), bid[o].tolist()
    ip = indptr.tolist()
    alive = np.ones(nb, dtype=bool)
    degl = deg.tolist()
    stack = [p for p in range(n_nodes) if degl[p] == 1]
    order = []
    while stack:
        p = stack.pop()
        if degl[p] != 1:
            continue
        for t in range(ip[p], ip[p + 1]):
            b = bonds[t]
            if alive[b]:
                q = nbr[t]
                break
        alive[b] = False
        degl[p] = 0
        degl[q] -= 1
        order.append((p, q, b))
        if degl[q] == 1:
            stack.append(q)
    return order, alive, np.asarray(degl, dtype=np.int64)


def _component_labels(i, j, n):
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import connected_components

    a = coo_array((np.ones(len(i)), (i, j)), shape=(n, n))
    return connected_components(a, directed=False)[1]


def _project_translations(v, labels):
    """Remove the mean of v (n, 3) per component label (in place, returns v)."""
    ncomp = int(labels.max()) + 1 if len(labels) else 0
    cnt = np.bincount(labels, minlength=ncomp).astype(np.float64)
    for a in range(3):
        mean = np.bincount(labels, weights=v[:, a], minlength=ncomp) / cnt
        v[:, a] -= mean[labels]
    return v


#: Largest net force, relative to the bonds' force scale (median U'' x median radius), that shear_modulus takes as
#: force balance without a ForceBalanceWarning (a quenched demo gel: 1e-12; the raw thermal one: 3e-2).
FORCE_BALANCE_TOL = 1e-4


def _modulus_volume(frame, volume, func):
    """V of the moduli: ``volume``, else the box's; open axes are checked and warned about (see shear_modulus)."""
    if volume is not None:
        return check_float(volume, "volume", func, low=0.0, low_inclusive=False)
    box = frame.box
    V = float(box.volume)
    open_axes = [ax for ax, per in zip("xyz", box.periodic) if not per]
    if not open_axes:
        return V
    widths = dict(zip("xyz", (box.Lx, box.Ly, box.Lz)))
    diameter = 2.0 * float(frame.radii.max()) if frame.n_particles else 0.0
    thin = [ax for ax in open_axes if widths[ax] < diameter]
    if thin:
        raise InvalidInputError(
            f"The frame's box is open along {', '.join(open_axes)} and only "
            f"{', '.join(f'{widths[ax]:.3g}' for ax in thin)} wide along {', '.join(thin)}, less than a particle "
            f"diameter ({diameter:.3g}): its volume ({V:.3g}) is not the sample's, and a modulus per volume would be "
            f"meaningless. Pass volume= (the imaged region's volume, in the positions' units cubed)."
        )
    warnings.warn(
        f"The frame's box is open along {', '.join(open_axes)}: the moduli are per V = {V:.6g}, the volume of the "
        f"bounding region of the particle centres. Pass volume= (e.g. the imaged volume) to choose it.",
        GelnetWarning, stacklevel=3,
    )
    return V


def shear_modulus(
    frame,
    *,
    potential,
    network=None,
    delta: float | None = None,
    solver: str = "direct",
    tol: float = 1e-10,
    shift: float = 1e-10,
    rcond: float = 1e-9,
    maxiter: int | None = None,
    classes=None,
    check: bool = True,
    volume: float | None = None,
) -> ShearModulus:
    r"""Static shear modulus G = G_A - G_NA of the bond network of a frame, with per-bond split.

    .. math::

        G_A = \frac1V \sum_b (U_b'' - U_b'/r_b)\, r_b^2 n_x^2 n_y^2,\qquad
        \Xi_i = -\sum_j (U'' - U'/r)\, r\, n_x n_y\, \hat n_{ij},\qquad
        G_{NA} = \frac1V\, \Xi\cdot H^{+}\Xi

    with H the Hessian (blocks :math:`U''\hat n\hat n + (U'/r)(I-\hat n\hat n)`) and the
    shear the xy tilt (``x -> x + gamma y``). Also returned: the stress term
    :math:`\sigma_{yy} = V^{-1}\sum_b U' r n_y^2`, ``G_A_full = G_A + sigma_yy`` and
    ``G_full = G_A_full - G_NA``, which is the relaxed :math:`V^{-1} d^2E/d\gamma^2`.

    Parameters
    ----------
    frame : Frame
        Positions should be a mechanical equilibrium of the bond energy (see
        :func:`minimize`); ``diagnostics.max_force`` says how far it is.
    potential : PairPotential, keyword-only
        E.g. ``Morse()``. Bonds beyond its cutoff contribute nothing.
    network : ContactNetwork, optional
        Bonds (i, j); geometry is recomputed from ``frame`` (minimum image in its box,
        bonds across periodic faces included).
    delta : float, optional
        Contact threshold when ``network`` is None; default the potential's range (3/kappa
        for ``Morse()``), so that bonds are the pairs that interact.
    solver : {"direct", "minres", "cg", "dense"}
        "direct": SuperLU (COLAMD ordering) of ``H + shift * mean|diag H| * I`` with
        iterative refinement against the unshifted H until the residual reaches ``tol``.
        "minres"/"cg": Jacobi-preconditioned Krylov solves to relative tolerance ``tol``.
        "dense": eigendecomposition with pseudo-inverse cut-off ``rcond`` (reference;
        O(N^3), up to a few thousand particles).
    tol : float, default 1e-10
        Target relative residual.
    shift : float, default 1e-10
        Relative diagonal shift of the direct solver.
    rcond : float, default 1e-9
        Relative eigenvalue cut-off of the dense pseudo-inverse.
    maxiter : int, optional
        Krylov iteration cap (default 20 * 3N).
    classes : bond table DataFrame or mapping of masks, optional
        If given, ``result.classes = result.by_class(classes)``.
    check : bool, default True
        Raise NotConvergedError when a Krylov solver stops before ``tol``.
    volume : float, optional
        V of the moduli (they are per volume). Default: the box's volume. For a box with
        open axes (confocal data) that is the bounding region of the particle centres, so
        a ``GelnetWarning`` says which V was used (pass the imaged volume to silence it),
        and a box thinner than a particle diameter along an open axis is refused.

    Returns
    -------
    ShearModulus

    Raises
    ------
    EmptyNetworkError
        No bonds.
    NotConvergedError
        A Krylov solver did not converge (``check=True``).

    Warns
    -----
    ForceBalanceWarning
        When the frame is far from force balance: the largest net force exceeds
        ``FORCE_BALANCE_TOL`` (1e-4) times the bonds' force scale (median contact stiffness
        U''(h=0) times the median radius). A thermal or perturbed frame must be minimised first.
        (A negative G alone does not warn: G = G_A - G_NA leaves out the stress term, so a
        prestressed network at a stable minimum can have G < 0 with ``G_full`` > 0.)
    GelnetWarning
        When the true residual stays above ``max(1e3 tol, 1e-6)``: Xi has weight on
        (near-)zero modes of H, which happens away from force balance or at a saddle.

    Notes
    -----
    *Zero modes.* The three translations of every connected component are projected out
    of Xi and u. Particles without bonds carry no degrees of freedom. Dangling chains and
    trees (particles left with one bond, removed iteratively) are condensed out exactly:
    a leaf p on bond b has ``u_p - u_q = (Xi_p . n / U''_b) n`` and contributes
    ``G_NA_b = c_b^2 / (U''_b V)`` with ``c_b = (U'' - U'/r) r n_x n_y``, so dangling
    bonds keep their G_A and G_NA (for stress-free ones the two cancel and G is that of
    the network without them). Other floppy modes (two-bond particles, hinges, clusters
    hanging by one bond, rotations of finite clusters) stay in the solve: Xi is
    orthogonal to exact mechanisms (the energy is invariant along them at every strain),
    so they are harmless to the pseudo-inverse; the shift + refinement of "direct",
    the Krylov solvers started from 0 and the dense cut-off all return u on the range of
    H, and the residual tells whether Xi had weight elsewhere.

    *Per bond*: ``G_NA_b = c_b n_b . (u_j - u_i) / V`` (that is Xi_b . u / V), so the
    column sums to G_NA.

    Cost: assembly O(n_bonds); SuperLU about 4 s at 16k particles (docs/mechanics.md).

    Examples
    --------
    >>> import numpy as np, gelnet
    >>> from gelnet.mechanics import HarmonicSpring, shear_modulus
    >>> f = gelnet.Frame([[0, 0, 0], [1.4142135623730951, 1.4142135623730951, 0]], 1.0, gelnet.Box.cube(10))
    >>> res = shear_modulus(f, potential=HarmonicSpring(k=1.0), delta=0.1)
    >>> round(res.G_A * 1000, 6), round(res.G, 12)
    (1.0, 0.0)
    """
    t0 = time.perf_counter()
    func = "shear_modulus"
    check_choice(solver, "solver", func, _SOLVERS)
    tol = check_float(tol, "tol", func, low=0.0, low_inclusive=False)
    shift = check_float(shift, "shift", func, low=0.0)
    rcond = check_float(rcond, "rcond", func, low=0.0)
    maxiter = check_int(maxiter, "maxiter", func, low=1, allow_none=True)
    frame, i, j = resolve_network(frame, potential, network, delta, func)
    n = frame.n_particles
    t = bond_terms(frame, i, j, potential)
    V = _modulus_volume(frame, volume, func)
    t = replace(t, volume=V)
    c = t.c
    xi = xi_vector(t, n)
    forces = forces_from_terms(t, n)
    max_force = _max_norm(forces)

    order, core_bonds, deg = prune_dangling(i, j, n)
    touched = np.zeros(n, dtype=bool)
    touched[i] = True
    touched[j] = True
    n_isolated = int((~touched).sum())
    core_nodes = np.flatnonzero(deg > 0)
    u = np.zeros((n, 3))
    core = _solve_core(t, i, j, core_nodes, core_bonds, n, u, (solver, tol, shift, rcond, maxiter, check, func))
    residual, iterations, n_zero, sigma, ncomp = core
    n_soft = _condense_dangling(u, order, t, i, c)
    g_na_b = c * np.einsum("bk,bk->b", t.n, u[j] - u[i]) / V
    born_b = t.born / V
    stress_b = t.stress_yy / V
    _warn_unbalanced(frame, potential, t, i, j, max_force, float(born_b.sum() - g_na_b.sum()), residual, tol)
    import pandas as pd

    per_bond = pd.DataFrame(
        {"i": i, "j": j, "h": t.h, "G_A": born_b, "G_NA": g_na_b, "G": born_b - g_na_b, "sigma_yy": stress_b}
    )
    G_A = float(born_b.sum())
    G_NA = float(g_na_b.sum())
    s_yy = float(stress_b.sum())
    diag = ModulusDiagnostics(
        solver=solver,
        n_isolated=n_isolated,
        n_dangling=int(touched.sum()) - int(len(core_nodes)),
        n_core=int(len(core_nodes)),
        n_components=ncomp,
        shift=float(sigma),
        iterations=int(iterations),
        residual=residual,
        n_zero_modes=n_zero,
        rcond=rcond,
        max_force=max_force,
        n_soft_dangling=n_soft,
        seconds=time.perf_counter() - t0,
    )
    u.setflags(write=False)
    xi.setflags(write=False)
    res = ShearModulus(
        G_A=G_A,
        G_NA=G_NA,
        G=G_A - G_NA,
        sigma_yy=s_yy,
        G_A_full=G_A + s_yy,
        G_full=G_A + s_yy - G_NA,
        per_bond=per_bond,
        displacement=u,
        xi=xi,
        volume=V,
        diagnostics=diag,
    )
    if classes is not None:
        object.__setattr__(res, "classes", res.by_class(classes))
    return res


def _solve_core(t, i, j, core_nodes, core_bonds, n, u, options):
    """The non-affine displacements of the core (dangling trees pruned) into ``u``: H u = Xi on the range of H.

    Returns (residual, iterations, zero modes, shift used, components)."""
    solver, tol, shift, rcond, maxiter, check, func = options
    if not len(core_nodes):
        return 0.0, 0, None, 0.0, 0
    remap = np.full(n, -1, dtype=np.int64)
    remap[core_nodes] = np.arange(len(core_nodes))
    ci, cj = remap[i[core_bonds]], remap[j[core_bonds]]
    nc = len(core_nodes)
    sub = _subterms(t, core_bonds)
    H = assemble_hessian(ci, cj, _blocks(sub), nc)
    b = xi_vector(sub, nc, ci, cj)
    labels = _component_labels(ci, cj, nc)
    ncomp = int(labels.max()) + 1
    b = _project_translations(b, labels).ravel()
    uc, iterations, sigma, n_zero = _solve(H, b, solver, tol, shift, rcond, maxiter, check, func)
    uc = _project_translations(uc.reshape(nc, 3), labels)
    bn = np.linalg.norm(b)
    residual = float(np.linalg.norm(H @ uc.ravel() - b) / bn) if bn > 0 else 0.0
    u[core_nodes] = uc
    return residual, iterations, n_zero, sigma, ncomp


def _condense_dangling(u, order, t, i, c):
    """Displacements of the dangling particles, in reverse removal order: u_p = u_q + (Xi_p . n / U'') n.

    Returns how many dangling bonds are soft (U'' <= 0: not displaced, G_NA 0)."""
    n_soft = 0
    for p, q, bnd in reversed(order):
        k = t.d2U[bnd]
        nb_ = t.n[bnd]
        xp = (-c[bnd]) if p == i[bnd] else c[bnd]  # Xi_p . n for this bond alone
        if k > 0:
            u[p] = u[q] + (xp / k) * nb_
        else:
            n_soft += 1
            u[p] = u[q]
    return n_soft


def _warn_unbalanced(frame, potential, t, i, j, max_force, G_total, residual, tol):
    """ForceBalanceWarning away from force balance; GelnetWarning when the non-affine residual stays high."""
    # force balance: the net force against the bonds' force scale (contact stiffness x particle size; taken at
    # h = 0, not at the frame's gaps, which a deep overlap makes arbitrarily stiff)
    with np.errstate(all="ignore"):
        stiff = np.abs(np.asarray(potential.derivatives(np.zeros(len(i)), frame.radii[i], frame.radii[j])[2],
                                  dtype=np.float64))
    stiff = stiff[np.isfinite(stiff) & (stiff > 0)]
    if not stiff.size:
        stiff = np.abs(t.d2U[t.d2U != 0])
    f_ref = float(np.median(stiff)) * float(np.median(frame.radii)) if stiff.size else 0.0
    imbalance = max_force / f_ref if f_ref > 0 else 0.0
    # force balance only: a negative G = G_A - G_NA alone is no sign of it (G leaves out the stress term, so a
    # prestressed network at a stable minimum can have G < 0 and G_full > 0)
    if imbalance > FORCE_BALANCE_TOL:
        warnings.warn(
            f"shear_modulus: the frame is far from force balance (max net force {max_force:.3g} = {imbalance:.2g} x "
            f"the bonds' force scale {f_ref:.3g}; G = {G_total:.4g}{', negative' if G_total < 0 else ''}), so G is "
            "not the athermal modulus of a minimum. Minimise it first (gelnet.mechanics.minimize; gelnet analyze "
            "--quench).",
            ForceBalanceWarning,
            stacklevel=3,
        )
    if residual > max(1e3 * tol, 1e-6):
        warnings.warn(
            f"shear_modulus: the non-affine solve left a relative residual {residual:.3g} (max net force "
            f"{max_force:.3g}): the affine force field has weight on (near-)zero modes of the Hessian. The frame is "
            "probably not at a mechanical equilibrium of this potential; minimize it first (gelnet.mechanics.minimize).",
            GelnetWarning,
            stacklevel=3,
        )


def _max_norm(v) -> float:
    """Largest row norm of (n, 3) ``v`` without overflowing where |v|^2 would (forces of deep overlaps)."""
    if not len(v):
        return 0.0
    m = np.abs(v).max(axis=1)
    scale = np.where(m > 0, m, 1.0)
    with np.errstate(over="ignore"):
        return float((m * np.sqrt(((v / scale[:, None]) ** 2).sum(axis=1))).max())


def _subterms(t, mask):
    return BondTerms(
        t.i[mask], t.j[mask], t.vectors[mask], t.r[mask], t.n[mask], t.h[mask], t.U[mask], t.dU[mask], t.d2U[mask], t.volume
    )


def _solve(H, b, solver, tol, shift, rcond, maxiter, check, func):
    """Solve H u = b on the range of H. Returns (u, iterations, shift_used, n_zero_modes)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    m = H.shape[0]
    bn = np.linalg.norm(b)
    if bn == 0:
        return np.zeros(m), 0, 0.0, None
    diag = H.diagonal()
    scale = float(np.abs(diag).mean()) or 1.0
    if solver == "dense":
        w, vecs = np.linalg.eigh(H.toarray())
        cut = rcond * float(np.abs(w).max())
        keep = np.abs(w) > cut
        coef = (vecs.T @ b)[keep] / w[keep]
        return vecs[:, keep] @ coef, 0, 0.0, int((~keep).sum())
    if solver == "direct":
        sigma = shift * scale
        K = (H + sigma * sp.eye_array(m, format="csr")).tocsc()
        lu = factorize(K)  # symmetric-mode SuperLU (14x faster than COLAMD at 16k); general LU as the fallback

        def refined():
            u = lu.solve(b)
            it = 0
            for it in range(1, 21):
                r = b - H @ u
                rn = np.linalg.norm(r)
                if rn <= tol * bn:
                    it -= 1
                    break
                du = lu.solve(r)
                u_new = u + du
                new = np.linalg.norm(H @ u_new - b)
                if new > 0.5 * rn:  # stagnation: what is left lies on (near-)zero modes
                    if new < rn:
                        u = u_new
                    break
                u = u_new
            return u, it

        u, it = refined()
        if lu.method == "symmetric" and not np.linalg.norm(H @ u - b) <= max(1e3 * tol, 1e-6) * bn:
            # an indefinite H (a frame away from a minimum) can defeat diagonal pivots: the general LU decides
            lu.use_general()
            u2, it2 = refined()
            if np.linalg.norm(H @ u2 - b) < np.linalg.norm(H @ u - b):
                u, it = u2, it2
        return u, it, sigma, None
    # Krylov: Jacobi preconditioner (|diag|, SPD as MINRES requires)
    d = np.abs(diag)
    d[d == 0] = 1.0
    M = sp.diags_array(1.0 / d)
    maxiter = 20 * m if maxiter is None else maxiter
    counter = [0]

    def cb(_x):
        counter[0] += 1

    if solver == "minres":
        u, info = spla.minres(H, b, rtol=tol, maxiter=maxiter, M=M, callback=cb)
    else:
        u, info = spla.cg(H, b, rtol=tol, atol=0.0, maxiter=maxiter, M=M, callback=cb)
    if info != 0 and check:
        true = np.linalg.norm(H @ u - b) / bn
        raise NotConvergedError(
            f"{func}: solver={solver!r} stopped after {counter[0]} iterations (info={info}) with true relative "
            f"residual {true:.3g} > tol={tol:g}. Raise maxiter, loosen tol, or use solver='direct'."
        )
    return u, counter[0], 0.0, None
