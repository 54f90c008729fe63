"""Bond-level elastic quantities: Born terms, the affine force field Xi and the sparse Hessian.

Conventions (used everywhere in gelnet.mechanics)
-------------------------------------------------
* A bond (i, j) has the minimum-image vector ``r = r_j - r_i`` (Lees-Edwards / tilt aware:
  taken in the frame's own box), length r and unit vector ``n = r / r``.
* Simple shear is HOOMD's xy tilt: the box tilt ``xy -> xy + gamma`` and the affine map
  ``x -> x + gamma y``, so ``dr/dgamma = r_y e_x``, ``d|r|/dgamma = r n_x n_y`` and
  ``d^2|r|/dgamma^2 = r n_y^2 - r n_x^2 n_y^2``.
* ``c_b = (U'' - U'/r) r n_x n_y`` per bond.

Then, for E = sum_b U(r_b) and volume V:

* Born term (the paper's G_A): ``(1/V) sum_b (U'' - U'/r) r^2 n_x^2 n_y^2``.
* Stress term: ``sigma_yy = (1/V) sum_b U' r n_y^2`` (virial, tension positive).
* Full affine modulus ``G_A_full = (1/V) d^2E/dgamma^2`` at fixed fractional
  coordinates ``= G_A + sigma_yy``.
* Affine force field ``Xi_i = -sum_j c_ij n_ij`` (the paper's). The exact mixed derivative is
  ``d^2E / dx_i dgamma = Xi_i - F_i,y e_x`` with ``F = -grad E``; the two agree at force
  balance, where the relaxed modulus is ``(1/V) d^2E/dgamma^2 = G_A_full - Xi.H^+.Xi / V``.
* Hessian block per bond ``K_b = U'' n n + (U'/r)(I - n n)``: ``H_ii += K, H_jj += K, H_ij = H_ji = -K``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import check_float
from ..errors import EmptyNetworkError, InvalidInputError
from ..frame import require_particles
from ..io import as_frame
from ..topology import contact_network
from ._potentials import check_potential, finite_derivatives

__all__ = ["BondTerms", "bond_terms", "hessian", "affine_force_field", "born_modulus", "resolve_network"]


def resolve_network(frame, potential, network, delta, func):
    """Return (frame, i, j) for the bonds to use: a given network, or contacts within ``delta`` / the potential's range."""
    frame = as_frame(frame, func)
    require_particles(frame, func)
    check_potential(potential, func)
    if network is not None:
        if delta is not None:
            raise InvalidInputError(f"{func} takes either 'network' or 'delta', not both.")
        if network.n_particles != frame.n_particles:
            raise InvalidInputError(
                f"The 'network' parameter of {func} has {network.n_particles} particles but the frame has "
                f"{frame.n_particles}; build the network from this frame."
            )
        i, j = np.asarray(network.i, dtype=np.int64), np.asarray(network.j, dtype=np.int64)
    else:
        if delta is None:
            delta = potential.range
            if delta is None:
                raise InvalidInputError(
                    f"{func} needs bonds: pass network= or delta=, or use a potential with a finite range "
                    f"(e.g. Morse, or HarmonicSpring(cutoff=...)). Got {potential!r}."
                )
        delta = check_float(delta, "delta", func, low=0.0)
        net = contact_network(frame, delta=delta)
        i, j = np.asarray(net.i, dtype=np.int64), np.asarray(net.j, dtype=np.int64)
    if len(i) == 0:
        raise EmptyNetworkError(
            f"{func} found no bonds (the network is empty); check delta, the radii and the units."
        )
    return frame, i, j


@dataclass(frozen=True, eq=False)
class BondTerms:
    """Per-bond geometry and potential derivatives (arrays of length n_bonds)."""

    i: np.ndarray
    j: np.ndarray
    vectors: np.ndarray  # (nb, 3) r_j - r_i, minimum image
    r: np.ndarray
    n: np.ndarray  # (nb, 3)
    h: np.ndarray
    U: np.ndarray
    dU: np.ndarray
    d2U: np.ndarray
    volume: float

    @property
    def c(self) -> np.ndarray:
        """(U'' - U'/r) r n_x n_y per bond."""
        return (self.d2U - self.dU / self.r) * self.r * self.n[:, 0] * self.n[:, 1]

    @property
    def born(self) -> np.ndarray:
        """Per-bond Born term times V: (U'' - U'/r) r^2 n_x^2 n_y^2."""
        nx, ny = self.n[:, 0], self.n[:, 1]
        return (self.d2U - self.dU / self.r) * self.r**2 * nx**2 * ny**2

    @property
    def stress_yy(self) -> np.ndarray:
        """Per-bond stress term times V: U' r n_y^2."""
        return self.dU * self.r * self.n[:, 1] ** 2


def bond_terms(frame, i, j, potential) -> BondTerms:
    """Geometry and (U, U', U'') per bond from the frame's positions (minimum image in its box)."""
    pos = frame.positions
    vec = frame.box.minimum_image(pos[j] - pos[i])
    r = np.sqrt(np.einsum("bk,bk->b", vec, vec))
    if np.any(r <= 0):
        raise InvalidInputError("Two bonded particles sit at the same position (r = 0); the bond direction is undefined.")
    n = vec / r[:, None]
    ai, aj = frame.radii[i], frame.radii[j]
    h = r - ai - aj
    U, dU, d2U = finite_derivatives(potential, h, ai, aj, i, j, "gelnet.mechanics")
    return BondTerms(i, j, vec, r, n, h, U, dU, d2U, float(frame.box.volume))


def _blocks(t: BondTerms) -> np.ndarray:
    """(nb, 3, 3) central-force blocks U'' nn + (U'/r)(I - nn)."""
    nn = t.n[:, :, None] * t.n[:, None, :]
    t_over_r = t.dU / t.r
    return t.d2U[:, None, None] * nn + t_over_r[:, None, None] * (np.eye(3)[None] - nn)


def assemble_hessian(i, j, blocks, n_nodes):
    """Sparse symmetric (3 n_nodes)^2 CSR Hessian from per-bond blocks (vectorised COO -> CSR)."""
    from scipy.sparse import coo_array

    nb = len(i)
    a = np.arange(3)
    ri = (3 * i)[:, None, None] + a[None, :, None]
    rj = (3 * j)[:, None, None] + a[None, :, None]
    ci = (3 * i)[:, None, None] + a[None, None, :]
    cj = (3 * j)[:, None, None] + a[None, None, :]
    shape = (nb, 3, 3)
    rows = np.concatenate([np.broadcast_to(x, shape).ravel() for x in (ri, rj, ri, rj)])
    cols = np.concatenate([np.broadcast_to(x, shape).ravel() for x in (ci, cj, cj, ci)])
    b = blocks.ravel()
    data = np.concatenate([b, b, -b, -b])
    m = 3 * n_nodes
    return coo_array((data, (rows, cols)), shape=(m, m)).tocsr()


def xi_vector(t: BondTerms, n_nodes: int, i=None, j=None) -> np.ndarray:
    """(n_nodes, 3) affine force field Xi_p = -sum_q c_pq n_pq (paper's sign)."""
    i = t.i if i is None else i
    j = t.j if j is None else j
    cn = t.c[:, None] * t.n
    xi = np.zeros((n_nodes, 3))
    np.add.at(xi, i, -cn)
    np.add.at(xi, j, cn)
    return xi


def hessian(frame, *, potential, network=None, delta=None):
    r"""The sparse 3N x 3N Hessian of E = sum_bonds U_ij with full central-force blocks.

    .. math:: H_{ij} = -\left[U''\,\hat n\hat n + \frac{U'}{r}(I - \hat n\hat n)\right],\quad
              H_{ii} = -\sum_{j \ne i} H_{ij}

    Row/column ``3 p + a`` is coordinate a of particle p. Bonds across periodic faces
    (and in tilted or sheared boxes) use the frame's minimum-image vectors.

    Parameters
    ----------
    frame : Frame
    potential : PairPotential, keyword-only
    network : ContactNetwork, optional
        Bonds to use (only i, j are read; geometry comes from ``frame``).
    delta : float, optional
        Contact threshold when ``network`` is None (default: the potential's range).

    Returns
    -------
    scipy.sparse.csr_array, shape (3N, 3N), float64, symmetric

    Notes
    -----
    Cost O(n_bonds) to assemble (36 entries per bond, COO -> CSR).

    Examples
    --------
    >>> import gelnet
    >>> from gelnet.mechanics import HarmonicSpring, hessian
    >>> f = gelnet.Frame([[0, 0, 0], [2, 0, 0]], 1.0, gelnet.Box.cube(10))
    >>> H = hessian(f, potential=HarmonicSpring(k=2.0), delta=0.1)
    >>> H.toarray()[0, [0, 3]]
    array([ 2., -2.])
    """
    frame, i, j = resolve_network(frame, potential, network, delta, "hessian")
    t = bond_terms(frame, i, j, potential)
    return assemble_hessian(i, j, _blocks(t), frame.n_particles)


def affine_force_field(frame, *, potential, network=None, delta=None, force_term: bool = False) -> np.ndarray:
    r"""The affine force field Xi (N, 3) of simple xy shear, analytically.

    .. math:: \Xi_i = -\sum_j (U''_{ij} - U'_{ij}/r_{ij})\, r_{ij}\, n_x n_y\, \hat n_{ij},
              \qquad \hat n_{ij} = (\mathbf r_j - \mathbf r_i)/r_{ij}

    (the paper's expression). It equals the mixed derivative d^2E / dx_i dgamma at force
    balance. With ``force_term=True`` the exact mixed derivative away from force balance
    is returned, ``Xi_i - F_{i,y} e_x`` with F the force on i.

    Returns
    -------
    (N, 3) float64
    """
    frame, i, j = resolve_network(frame, potential, network, delta, "affine_force_field")
    t = bond_terms(frame, i, j, potential)
    xi = xi_vector(t, frame.n_particles)
    if force_term:
        xi[:, 0] -= forces_from_terms(t, frame.n_particles)[:, 1]
    return xi


def forces_from_terms(t: BondTerms, n_nodes: int) -> np.ndarray:
    """(n_nodes, 3) forces F = -grad E: F_i = sum_j U' n_ij."""
    fn = t.dU[:, None] * t.n
    f = np.zeros((n_nodes, 3))
    np.add.at(f, t.i, fn)
    np.add.at(f, t.j, -fn)
    return f


def born_modulus(frame, *, potential, network=None, delta=None, full: bool = False) -> float:
    r"""The affine (Born) shear modulus.

    ``full=False`` (default): the paper's Born term
    :math:`G_A = V^{-1}\sum_b (U'' - U'/r)\, r^2 n_x^2 n_y^2`.
    ``full=True``: :math:`G_A + \sigma_{yy}` with :math:`\sigma_{yy} = V^{-1}\sum_b U' r n_y^2`,
    which is :math:`V^{-1} d^2E/d\gamma^2` for an affine xy shear (HOOMD tilt convention).
    The two agree for stress-free bonds (U' = 0).
    """
    frame, i, j = resolve_network(frame, potential, network, delta, "born_modulus")
    t = bond_terms(frame, i, j, potential)
    total = t.born.sum() + (t.stress_yy.sum() if full else 0.0)
    return float(total / t.volume)
