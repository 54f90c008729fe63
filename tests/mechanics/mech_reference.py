"""Independent references for the mechanics tests: plain numpy energies, gradients, Hessians and relaxation.

Nothing here calls gelnet.mechanics; energies come from explicit formulas.
"""

from __future__ import annotations

import numpy as np

import gelnet


def morse_u(h, u0, kappa):
    return u0 * (np.exp(-2 * kappa * h) - 2 * np.exp(-kappa * h))


def spring_u(h, k, h0=0.0):
    return 0.5 * k * (h - h0) ** 2


class BondEnergy:
    """E(x) = sum_b u(|r_j - r_i| - a_i - a_j) over fixed bonds in a (sheared) periodic box."""

    def __init__(self, box, radii, i, j, u, du=None):
        self.box, self.radii, self.i, self.j, self.u, self.du = box, np.asarray(radii, float), i, j, u, du

    def _vec(self, x, box):
        return box.minimum_image(x[self.j] - x[self.i])

    def energy(self, x, box=None):
        box = self.box if box is None else box
        v = self._vec(x.reshape(-1, 3), box)
        r = np.linalg.norm(v, axis=1)
        h = r - self.radii[self.i] - self.radii[self.j]
        return float(np.sum(self.u(h, self.i, self.j)))

    def gradient(self, x, box=None):
        box = self.box if box is None else box
        x = x.reshape(-1, 3)
        v = self._vec(x, box)
        r = np.linalg.norm(v, axis=1)
        h = r - self.radii[self.i] - self.radii[self.j]
        du = self.du(h, self.i, self.j)
        g = np.zeros_like(x)
        f = (du / r)[:, None] * v
        np.add.at(g, self.j, f)
        np.add.at(g, self.i, -f)
        return g.ravel()

    def numeric_gradient(self, x, box=None, eps=1e-6):
        g = np.zeros(x.size)
        for k in range(x.size):
            e = np.zeros(x.size)
            e[k] = eps
            g[k] = (self.energy(x + e, box) - self.energy(x - e, box)) / (2 * eps)
        return g

    def numeric_hessian(self, x, box=None, eps=1e-6):
        """Dense Hessian by central differences of the analytic gradient."""
        m = x.size
        H = np.zeros((m, m))
        for k in range(m):
            e = np.zeros(m)
            e[k] = eps
            H[:, k] = (self.gradient(x + e, box) - self.gradient(x - e, box)) / (2 * eps)
        return 0.5 * (H + H.T)


def sheared(box, x, gamma):
    """Affine simple shear F = I + gamma e_x e_y applied to positions and box vectors.

    The box matrix becomes F M: HOOMD's tilt xy -> xy + gamma and, for a box with yz != 0,
    also xz -> xz + gamma yz (changing xy alone is not affine then).
    """
    F = np.eye(3)
    F[0, 1] = gamma
    y = x.reshape(-1, 3) @ F.T
    return gelnet.Box.from_matrix(F @ box.matrix, periodic=box.periodic), y.ravel()


def newton_relax(model, x, box=None, *, gtol=1e-11, maxit=60, hess_eps=1e-6, hessian=None):
    """Newton iterations with a least-squares step (singular Hessians), started near a minimum."""
    x = x.copy()
    for _ in range(maxit):
        g = model.gradient(x, box)
        if np.abs(g).max() < gtol:
            return x
        H = model.numeric_hessian(x, box, hess_eps) if hessian is None else hessian(x, box)
        step = np.linalg.lstsq(H, -g, rcond=1e-12)[0]
        x = x + step
    raise AssertionError(f"Newton did not converge: |g| = {np.abs(model.gradient(x, box)).max():g}")


def lbfgs_relax(model, x, box=None, gtol=1e-9):
    from scipy.optimize import minimize

    res = minimize(
        lambda z: model.energy(z, box),
        x,
        jac=lambda z: model.gradient(z, box),
        method="L-BFGS-B",
        options={"gtol": gtol, "ftol": 0.0, "maxiter": 20000, "maxcor": 30},
    )
    return res.x


def random_spring_network(rng, n=160, L=6.0, radius=0.5, delta=0.12, jitter_rest=0.0):
    """Random points in a periodic box, every pair within gap delta bonded (a rigid, over-constrained network)."""
    box = gelnet.Box(L, L * 1.1, L * 0.95, xy=0.2, xz=-0.1, yz=0.05)
    pos = box.cartesian(rng.random((n, 3)) - 0.5)
    radii = np.full(n, radius)
    frame = gelnet.Frame(pos, radii, box)
    return frame


def fd_second_derivative(fun, eps):
    """5-point central second derivative of a scalar function at 0."""
    f = {k: fun(k * eps) for k in (-2, -1, 0, 1, 2)}
    return (-f[2] + 16 * f[1] - 30 * f[0] + 16 * f[-1] - f[-2]) / (12 * eps * eps)


def fd_first_derivative(fun, eps):
    f = {k: fun(k * eps) for k in (-2, -1, 1, 2)}
    return (f[-2] - 8 * f[-1] + 8 * f[1] - f[2]) / (12 * eps)
