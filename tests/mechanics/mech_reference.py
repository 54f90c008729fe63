"""Independent references for the mechanics tests: plain numpy energies, gradients, Hessians and relaxation.

Nothing here calls gelnet.mechanics; energies come from explicit formulas.
"""

from __future__ import annotations

import numpy as np

import gelnet


def morse_u(h, u0, kappa):
    with np.errstate(under="ignore"):  # exp(-kappa h) -> 0 far out (trial steps of the reference relaxations) is right
        return u0 * (np.exp(-2 * kappa * h) - 2 * np.exp(-kappa * h))


def morse_du(h, u0, kappa):
    with np.errstate(under="ignore"):
        return 2 * kappa * u0 * (np.exp(-kappa * h) - np.exp(-2 * kappa * h))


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
        for _ in range(30):  # backtrack until the gradient shrinks (stiff Morse walls overflow otherwise)
            try:
                with np.errstate(over="raise", invalid="raise"):
                    ok = np.abs(model.gradient(x + step, box)).max() < np.abs(g).max()
            except FloatingPointError:
                ok = False
            if ok:
                break
            step = 0.5 * step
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


def sticky_gel(n, *, phi=0.2, ratio=2.0, large_fraction=0.5, seed=0, gap=0.0, contacts=3):
    """A gel-like aggregate by sticky random growth in a periodic cube (no overlaps).

    Particles (radii 1 and ``ratio``, fraction ``large_fraction`` large by number) are added one
    at a time touching a random existing one; each is then rolled into contact with up to
    ``contacts`` - 1 nearby particles (circle / trilateration construction), which gives
    compact strands with tetrahedra, branches and dangling ends. Returns a gelnet.Frame.
    Cost O(n) with a cell grid (about 1 s per 4k particles in pure Python).
    """
    rng = np.random.default_rng(seed)
    radii = np.where(rng.random(n) < large_fraction, ratio, 1.0)
    vol = np.sum(4.0 / 3.0 * np.pi * radii**3) / phi
    L = vol ** (1 / 3)
    box = gelnet.Box.cube(L)
    amax = radii.max()
    cell = 2 * amax + 1e-9
    nc = max(1, int(L // cell))
    grid = {}
    pos = np.zeros((n, 3))

    def key(p):
        s = np.floor((p / L + 0.5) * nc).astype(int) % nc
        return tuple(s)

    def near(p, rcut):
        k = key(p)
        out = []
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                for c in (-1, 0, 1):
                    out.extend(grid.get(((k[0] + a) % nc, (k[1] + b) % nc, (k[2] + c) % nc), ()))
        if not out:
            return np.empty(0, int), np.empty((0, 3))
        idx = np.array(out)
        d = box.minimum_image(pos[idx] - p)
        keep = np.einsum("ij,ij->i", d, d) < rcut**2
        return idx[keep], d[keep]

    def add(q, p):
        pos[q] = box.wrap(p[None])[0]
        grid.setdefault(key(pos[q]), []).append(q)

    n_seeds = max(1, n // 2000)
    for q in range(n_seeds):
        add(q, (rng.random(3) - 0.5) * L)
    q = n_seeds
    while q < n:
        a = radii[q]
        p0 = int(rng.integers(q))
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        x = pos[p0] + (radii[p0] + a + gap) * u
        # roll into contact with close neighbours
        anchors = [(pos[p0], radii[p0] + a + gap)]
        for _ in range(contacts - 1):
            idx, d = near(x, a + amax + 0.5)
            best, bd = None, np.inf
            for m, dm in zip(idx, d):
                if m == p0 or any(np.allclose(pos[m], c) for c, _ in anchors):
                    continue
                dist = np.linalg.norm(dm) - radii[m] - a
                if dist < bd:
                    best, bd = m, dist
            if best is None:
                break
            cand = x + box.minimum_image(pos[best] - x)  # unwrapped near x
            anchors_u = [(x + box.minimum_image(c - x), r) for c, r in anchors] + [(cand, radii[best] + a + gap)]
            y = _trilaterate(anchors_u, x)
            if y is None:
                break
            x = y
            anchors = [(c, r) for c, r in anchors_u]
        idx, d = near(x, a + amax + 1e-6)
        h = np.linalg.norm(d, axis=1) - radii[idx] - a
        if len(h) and h.min() < -1e-9:
            continue
        add(q, x)
        q += 1
    return gelnet.Frame(box.wrap(pos), radii, box)


def _trilaterate(anchors, x):
    """A point at the given distances from 2 or 3 centres, closest to x (None if none exists)."""
    if len(anchors) == 2:
        (c1, r1), (c2, r2) = anchors
        d = c2 - c1
        D = np.linalg.norm(d)
        if D > r1 + r2 or D < abs(r1 - r2) or D == 0:
            return None
        e = d / D
        t = (r1 * r1 - r2 * r2 + D * D) / (2 * D)
        rho = np.sqrt(max(r1 * r1 - t * t, 0.0))
        w = (x - c1) - np.dot(x - c1, e) * e
        nw = np.linalg.norm(w)
        if nw == 0:
            return None
        return c1 + t * e + rho * w / nw
    (c1, r1), (c2, r2), (c3, r3) = anchors[:3]
    ex = c2 - c1
    D = np.linalg.norm(ex)
    ex /= D
    i = np.dot(ex, c3 - c1)
    ey = c3 - c1 - i * ex
    ney = np.linalg.norm(ey)
    if ney < 1e-9:
        return None
    ey /= ney
    ez = np.cross(ex, ey)
    j = np.dot(ey, c3 - c1)
    X = (r1 * r1 - r2 * r2 + D * D) / (2 * D)
    Y = (r1 * r1 - r3 * r3 + i * i + j * j) / (2 * j) - i / j * X
    z2 = r1 * r1 - X * X - Y * Y
    if z2 < 0:
        return None
    Z = np.sqrt(z2)
    p1 = c1 + X * ex + Y * ey + Z * ez
    p2 = c1 + X * ex + Y * ey - Z * ez
    return p1 if np.linalg.norm(p1 - x) <= np.linalg.norm(p2 - x) else p2


def fcc_positions(cells, a_lat):
    """FCC lattice sites of cells^3 conventional cells, lattice constant a_lat, and its cubic box."""
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    g = np.array(np.meshgrid(*[np.arange(cells)] * 3, indexing="ij")).reshape(3, -1).T
    pos = ((g[:, None, :] + base[None]) * a_lat).reshape(-1, 3)
    L = cells * a_lat
    box = gelnet.Box.cube(L)
    return box.wrap(pos - L / 2), box


def morse_model(box, radii, i, j, kappa, D0=1.2):
    u0 = D0 * (radii[i] + radii[j]) / 2
    return BondEnergy(
        box,
        radii,
        i,
        j,
        lambda h, a, b: morse_u(h, u0, kappa),
        lambda h, a, b: morse_du(h, u0, kappa),
    )


def spring_model(box, radii, i, j, k=1.0):
    return BondEnergy(box, radii, i, j, lambda h, a, b: 0.5 * k * h * h, lambda h, a, b: k * h)


def relaxed_modulus(model, x, *, eps=1e-4):
    """(1/V) d^2 E_relaxed / d gamma^2 by 5-point central differences of the energy.

    Each sheared state is relaxed at fixed bonds by quasi-Newton steps with the pseudo-inverse of
    the numerical Hessian at gamma = 0 (x must be a minimum), switching to full Newton steps when
    they stop contracting, to |grad| < 1e-12 (relative).
    """
    H = model.numeric_hessian(x)
    P = np.linalg.pinv(H, rcond=1e-10, hermitian=True)
    g0 = max(np.abs(H).max(), 1.0)

    def energy(gamma):
        box, y = sheared(model.box, x, gamma)
        Pk = P
        g = model.gradient(y, box)
        for _ in range(200):
            if np.abs(g).max() < 1e-12 * g0:
                break
            y_new = y - Pk @ g
            g_new = model.gradient(y_new, box)
            if np.abs(g_new).max() > 0.5 * np.abs(g).max():  # not contracting: a true Newton step
                Pk = np.linalg.pinv(model.numeric_hessian(y, box), rcond=1e-10, hermitian=True)
                y_new = y - Pk @ g
                g_new = model.gradient(y_new, box)
            y, g = y_new, g_new
        else:
            raise AssertionError(f"relaxation at gamma={gamma} stalled at |g|={np.abs(g).max():g}")
        return model.energy(y, box)

    return fd_second_derivative(energy, eps) / model.box.volume
