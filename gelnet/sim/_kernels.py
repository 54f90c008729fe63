"""numba kernels of the embedded engine: counter-based noise, pair list, CM-DPD pair forces, Verlet steps.

Imported only when a simulation runs (``gelnet.sim`` itself does not import numba). Every kernel
compiles lazily on first call and is cached on disk.

Conventions
-----------
Box: orthorhombic (Lx, Ly, Lz) with the Lees-Edwards tilt xy in [-1/2, 1/2] (HOOMD). Positions are
Cartesian, wrapped, box centred at 0. Pair separation r_ij = x_i - x_j (minimum image by fractional
rounding), e = r_ij / r, force on i = f e (f > 0 repulsive). Virial W_ab = sum_pairs r_ij,a F_i,b.

Pair table ``tab[k, ti, tj]`` (float64), k:
  0 rcut   largest cutoff on h for this pair (pair-list range)
  1 morse  U0_ij (0: no Morse)
  2 mcut   Morse cutoff on h
  3 fc     contact prefactor f_c ((a_i+a_j)/2)^3 (0: none)
  4 lubmu  lubrication prefactor (3 pi/8) eta0 (a_i+a_j)^2 (0: none)
  5 lubcut lubrication cutoff on h
  6 A      DPD conservative amplitude (0: none)
  7 rcc    DPD conservative cutoff on h
  8 gamma  DPD dissipative gamma (0: none)
  9 rcd    DPD dissipative cutoff on h
Scalars ``prm``: 0 kappa, 1 contact_range, 2 lub_hmin, 3 kT, 4 dt.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernels_meta import (  # noqa: F401
    NPRM, NTAB, P_CRANGE, P_DT, P_HMIN, P_KAPPA, P_KT, T_A, T_FC, T_GAMMA, T_LUB, T_LUBCUT, T_MCUT, T_MORSE, T_RCC,
    T_RCD, T_RCUT,
)

_C1 = np.uint64(0x9E3779B97F4A7C15)
_C2 = np.uint64(0xBF58476D1CE4E5B9)
_C3 = np.uint64(0x94D049BB133111EB)


# ---------------------------------------------------------------------- counter-based noise
@njit(cache=True, inline="always")
def _mix(z):
    z = (z ^ (z >> np.uint64(30))) * _C2
    z = (z ^ (z >> np.uint64(27))) * _C3
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def _hash(seed, step, a, b):
    z = _mix(np.uint64(seed) * _C1 + np.uint64(1))
    z = _mix(z ^ (np.uint64(step) * _C1))
    z = _mix(z ^ (np.uint64(a) + _C2))
    z = _mix(z ^ (np.uint64(b) + _C3))
    return z


_SQRT3 = np.sqrt(3.0)
_TWO32 = 1.0 / 4294967296.0


@njit(cache=True, inline="always")
def _u32(z):
    """Uniform noise of unit variance on [-sqrt 3, sqrt 3) from 32 bits (HOOMD-blue uses uniform noise too)."""
    return _SQRT3 * (2.0 * (np.float64(np.int64(z)) + 0.5) * _TWO32 - 1.0)


@njit(cache=True)
def pair_noise(seed, step, i, j):
    """Zero-mean, unit-variance uniform noise for the unordered pair (i, j) at ``step`` (symmetric in i, j)."""
    lo = i if i < j else j
    hi = j if i < j else i
    z = _hash(seed, step, lo, hi + 1)
    return _u32(z >> np.uint64(32))


@njit(cache=True)
def particle_noise(seed, step, i, out):
    """Three zero-mean, unit-variance uniform numbers for particle i at ``step`` (stream distinct from pairs)."""
    z1 = _hash(seed, step, i, 0)
    z2 = _mix(z1 ^ _C1)
    out[0] = _u32(z1 >> np.uint64(32))
    out[1] = _u32(z1 & np.uint64(0xFFFFFFFF))
    out[2] = _u32(z2 >> np.uint64(32))


# ---------------------------------------------------------------------- the pair law
@njit(cache=True)
def pair_scalar(h, r, evij, theta, ti, tj, tab, prm):
    """Scalar pair force along e (force on i = f e), the conservative energy, and the total drag coefficient.

    ``evij`` = e . (v_i - v_j); ``theta`` unit-variance noise. Returns (f, u).
    """
    f = 0.0
    u = 0.0
    dt = prm[P_DT]
    kT = prm[P_KT]
    # Morse on h
    u0 = tab[T_MORSE, ti, tj]
    if u0 != 0.0 and h < tab[T_MCUT, ti, tj]:
        kap = prm[P_KAPPA]
        e1 = np.exp(-kap * h)
        e2 = e1 * e1
        u += u0 * (e2 - 2.0 * e1)
        f += 2.0 * kap * u0 * (e2 - e1)
    # stiff contact
    fc = tab[T_FC, ti, tj]
    if fc != 0.0:
        dc = prm[P_CRANGE]
        if h <= 0.0:
            f += fc * (1.0 - h)
            u += fc * (0.25 * dc - h + 0.5 * h * h)
        elif h < dc:
            x = 1.0 - h / dc
            f += fc * x * x * x
            u += fc * 0.25 * dc * x * x * x * x
    # DPD conservative on h
    A = tab[T_A, ti, tj]
    if A != 0.0:
        rcc = tab[T_RCC, ti, tj]
        if h < rcc:
            w = 1.0 - h / rcc
            f += A * w
            u += 0.5 * A * rcc * w * w
    # dissipative + random: DPD gamma w^2 and lubrication mu share one fluctuation-consistent noise
    drag = 0.0
    g = tab[T_GAMMA, ti, tj]
    if g != 0.0:
        rcd = tab[T_RCD, ti, tj]
        if h < rcd:
            w = 1.0 - h / rcd
            drag += g * w * w
    lm = tab[T_LUB, ti, tj]
    if lm != 0.0 and h < tab[T_LUBCUT, ti, tj]:
        hh = h if h > prm[P_HMIN] else prm[P_HMIN]
        drag += lm / hh
    if drag != 0.0:
        f += -drag * evij + np.sqrt(2.0 * kT * drag / dt) * theta
    return f, u


@njit(cache=True, inline="always")
def _minimg_n(dx, dy, dz, Lx, Ly, Lz, xy):
    """Minimum image and the y image shift ny (the image of j is x_j + ny a2 + ...)."""
    nz = np.rint(dz / Lz)
    dz -= nz * Lz
    ny = np.rint(dy / Ly)
    dy -= ny * Ly
    dx -= ny * xy * Ly
    nx = np.rint(dx / Lx)
    dx -= nx * Lx
    return dx, dy, dz, ny


@njit(cache=True, inline="always")
def _minimg(dx, dy, dz, Lx, Ly, Lz, xy):
    dx, dy, dz, ny = _minimg_n(dx, dy, dz, Lx, Ly, Lz, xy)
    return dx, dy, dz


@njit(cache=True)
def pair_forces(pos, vel, typ, radii, pi, pj, box, tab, prm, seed, step, force, virial, rate):
    """Accumulate pair forces of the pair list into ``force`` (N, 3) and ``virial`` (6,); return the energy.

    ``box`` = (Lx, Ly, Lz, xy). ``force`` and ``virial`` are overwritten (zeroed first). Under Lees-Edwards
    shear at ``rate`` the image of j across a y face moves with v_j + ny rate Ly x: relative velocities of
    dissipative terms use it.
    """
    n = pos.shape[0]
    for p in range(n):
        force[p, 0] = 0.0
        force[p, 1] = 0.0
        force[p, 2] = 0.0
    for k in range(6):
        virial[k] = 0.0
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    epot = 0.0
    for q in range(pi.shape[0]):
        i = pi[q]
        j = pj[q]
        ti = typ[i]
        tj = typ[j]
        dx, dy, dz, ny = _minimg_n(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], pos[i, 2] - pos[j, 2],
                                   Lx, Ly, Lz, xy)
        r2 = dx * dx + dy * dy + dz * dz
        r = np.sqrt(r2)
        h = r - radii[i] - radii[j]
        if h >= tab[T_RCUT, ti, tj] or r == 0.0:
            continue
        ex = dx / r
        ey = dy / r
        ez = dz / r
        evij = ex * (vel[i, 0] - vel[j, 0] - ny * rate * Ly) + ey * (vel[i, 1] - vel[j, 1]) + ez * (vel[i, 2] - vel[j, 2])
        theta = 0.0
        if tab[T_GAMMA, ti, tj] != 0.0 or tab[T_LUB, ti, tj] != 0.0:
            theta = pair_noise(seed, step, i, j)
        f, u = pair_scalar(h, r, evij, theta, ti, tj, tab, prm)
        epot += u
        fx = f * ex
        fy = f * ey
        fz = f * ez
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        force[j, 0] -= fx
        force[j, 1] -= fy
        force[j, 2] -= fz
        virial[0] += dx * fx
        virial[1] += dx * fy
        virial[2] += dx * fz
        virial[3] += dy * fy
        virial[4] += dy * fz
        virial[5] += dz * fz
    return epot


@njit(cache=True)
def langevin_forces(pos, vel, zeta, kT, dt, rate, seed, step, force):
    """Add -zeta_i (v_i - u(y_i)) + sqrt(2 zeta_i kT / dt) xi_i with streaming velocity u = (rate y, 0, 0)."""
    xi = np.empty(3)
    for i in range(pos.shape[0]):
        z = zeta[i]
        if z == 0.0:
            continue
        particle_noise(seed, step, i, xi)
        s = np.sqrt(2.0 * z * kT / dt)
        force[i, 0] += -z * (vel[i, 0] - rate * pos[i, 1]) + s * xi[0]
        force[i, 1] += -z * vel[i, 1] + s * xi[1]
        force[i, 2] += -z * vel[i, 2] + s * xi[2]


# ---------------------------------------------------------------------- pair list
@njit(cache=True)
def build_pairs(pos, typ, radii, box, tab, skin):
    """Every pair with h < rcut(ti, tj) + skin, by a cell list in fractional coordinates (sorted by i then cell order)."""
    n = pos.shape[0]
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    amax = 0.0
    for p in range(n):
        if radii[p] > amax:
            amax = radii[p]
    rmax = 0.0
    nt = tab.shape[1]
    for a in range(nt):
        for b in range(nt):
            if tab[T_RCUT, a, b] > rmax:
                rmax = tab[T_RCUT, a, b]
    rlist = 2.0 * amax + rmax + skin
    # perpendicular widths of the tilted box: along x it is Lx / sqrt(1 + xy^2)
    wx = Lx / np.sqrt(1.0 + xy * xy)
    n0 = max(1, int(wx / rlist))
    n1 = max(1, int(Ly / rlist))
    n2 = max(1, int(Lz / rlist))
    ncell = np.array([n0, n1, n2])
    cid = np.empty((n, 3), dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for p in range(n):
        sz = pos[p, 2] / Lz
        sy = pos[p, 1] / Ly
        sx = (pos[p, 0] - xy * pos[p, 1]) / Lx
        for k in range(3):
            u = (sx if k == 0 else (sy if k == 1 else sz)) + 0.5
            u -= np.floor(u)
            c = int(u * ncell[k])
            if c >= ncell[k]:
                c = ncell[k] - 1
            cid[p, k] = c
        cell_of[p] = (cid[p, 0] * n1 + cid[p, 1]) * n2 + cid[p, 2]
    ntot = n0 * n1 * n2
    start = np.zeros(ntot + 1, dtype=np.int64)
    for p in range(n):
        start[cell_of[p] + 1] += 1
    for c in range(ntot):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for p in range(n):
        c = cell_of[p]
        order[fill[c]] = p
        fill[c] += 1
    cap = 16 * n + 16
    out_i = np.empty(cap, dtype=np.int64)
    out_j = np.empty(cap, dtype=np.int64)
    m = 0
    seen = np.empty(27, dtype=np.int64)
    small = n0 < 3 or n1 < 3 or n2 < 3
    for p in range(n):
        nseen = 0
        for a in range(-1, 2):
            ca = (cid[p, 0] + a) % n0
            for b in range(-1, 2):
                cb = (cid[p, 1] + b) % n1
                for e in range(-1, 2):
                    ce = (cid[p, 2] + e) % n2
                    c = (ca * n1 + cb) * n2 + ce
                    if small:
                        dup = False
                        for t in range(nseen):
                            if seen[t] == c:
                                dup = True
                                break
                        if dup:
                            continue
                        seen[nseen] = c
                        nseen += 1
                    for t in range(start[c], start[c + 1]):
                        q = order[t]
                        if q <= p:
                            continue
                        dx, dy, dz = _minimg(pos[p, 0] - pos[q, 0], pos[p, 1] - pos[q, 1], pos[p, 2] - pos[q, 2],
                                             Lx, Ly, Lz, xy)
                        r = np.sqrt(dx * dx + dy * dy + dz * dz)
                        if r - radii[p] - radii[q] < tab[T_RCUT, typ[p], typ[q]] + skin:
                            if m == cap:
                                cap *= 2
                                ni = np.empty(cap, dtype=np.int64)
                                nj = np.empty(cap, dtype=np.int64)
                                ni[:m] = out_i[:m]
                                nj[:m] = out_j[:m]
                                out_i = ni
                                out_j = nj
                            out_i[m] = p
                            out_j[m] = q
                            m += 1
    return out_i[:m].copy(), out_j[:m].copy()


# ---------------------------------------------------------------------- wrapping and Lees-Edwards
@njit(cache=True)
def wrap_all(pos, vel, image, box, rate):
    """Wrap into the tilted box; crossing a y face shifts x by xy Ly and v_x by rate Ly (velocity remap)."""
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    for p in range(pos.shape[0]):
        while pos[p, 2] >= 0.5 * Lz:
            pos[p, 2] -= Lz
            image[p, 2] += 1
        while pos[p, 2] < -0.5 * Lz:
            pos[p, 2] += Lz
            image[p, 2] -= 1
        while pos[p, 1] >= 0.5 * Ly:
            pos[p, 1] -= Ly
            pos[p, 0] -= xy * Ly
            vel[p, 0] -= rate * Ly
            image[p, 1] += 1
        while pos[p, 1] < -0.5 * Ly:
            pos[p, 1] += Ly
            pos[p, 0] += xy * Ly
            vel[p, 0] += rate * Ly
            image[p, 1] -= 1
        while pos[p, 0] - xy * pos[p, 1] >= 0.5 * Lx:
            pos[p, 0] -= Lx
            image[p, 0] += 1
        while pos[p, 0] - xy * pos[p, 1] < -0.5 * Lx:
            pos[p, 0] += Lx
            image[p, 0] -= 1


@njit(cache=True)
def flip_tilt(image, box):
    """HOOMD flip: xy > 1/2 -> xy - 1 (a2' = a2 - a1, so n_x' = n_x + n_y); xy < -1/2 -> xy + 1. Returns flipped?"""
    if box[3] > 0.5:
        box[3] -= 1.0
        for p in range(image.shape[0]):
            image[p, 0] += image[p, 1]
        return True
    if box[3] < -0.5:
        box[3] += 1.0
        for p in range(image.shape[0]):
            image[p, 0] -= image[p, 1]
        return True
    return False


@njit(cache=True)
def compute_forces(pos, vel, typ, radii, zeta, pi, pj, box, tab, prm, rate, seed, step, force, virial):
    e = pair_forces(pos, vel, typ, radii, pi, pj, box, tab, prm, seed, step, force, virial, rate)
    langevin_forces(pos, vel, zeta, prm[P_KT], prm[P_DT], rate, seed, step, force)
    return e


@njit(cache=True)
def run_steps(pos, vel, force, image, typ, radii, mass, zeta, pi, pj, disp, box, tab, prm, state, seed, step0,
              nsteps, skin, virial):
    """Advance ``nsteps`` velocity-Verlet steps in place.

    ``state`` = [strain, rate, strain_at_build, rebuilds, epot, flips]. Forces at entry must be those of the
    current configuration (from the previous step or :func:`compute_forces`). Returns the (possibly rebuilt)
    pair list.
    """
    n = pos.shape[0]
    dt = prm[P_DT]
    rate = state[1]
    Ly = box[1]
    hdt = 0.5 * dt
    for s in range(nsteps):
        step = step0 + s + 1
        dmax2 = 0.0
        for p in range(n):
            im = hdt / mass[p]
            for k in range(3):
                vel[p, k] += im * force[p, k]
                d = dt * vel[p, k]
                pos[p, k] += d
                disp[p, k] += d
            d2 = disp[p, 0] ** 2 + disp[p, 1] ** 2 + disp[p, 2] ** 2
            if d2 > dmax2:
                dmax2 = d2
        if rate != 0.0:
            state[0] += rate * dt
            box[3] += rate * dt
            if flip_tilt(image, box):
                state[5] += 1
        wrap_all(pos, vel, image, box, rate)
        if 2.0 * np.sqrt(dmax2) + abs(state[0] - state[2]) * Ly >= skin:
            pi, pj = build_pairs(pos, typ, radii, box, tab, skin)
            for p in range(n):
                disp[p, 0] = 0.0
                disp[p, 1] = 0.0
                disp[p, 2] = 0.0
            state[2] = state[0]
            state[3] += 1
        state[4] = compute_forces(pos, vel, typ, radii, zeta, pi, pj, box, tab, prm, rate, seed, step, force, virial)
        for p in range(n):
            im = hdt / mass[p]
            for k in range(3):
                vel[p, k] += im * force[p, k]
    return pi, pj
