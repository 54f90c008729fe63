"""Plain numpy references of the engine kernels (same signatures), for tests and ``method="python"``.

Independent of numba: the force law is written out again from the formulas, vectorised over pairs,
and the counter-based noise is re-implemented with numpy uint64 arrays (bit-identical streams).
"""

from __future__ import annotations

import numpy as np

from ._kernels_meta import (
    P_CRANGE, P_DT, P_HMIN, P_KAPPA, P_KT, T_A, T_FC, T_GAMMA, T_LUB, T_LUBCUT, T_MCUT, T_MORSE, T_RCC, T_RCD,
    T_RCUT,
)

_C1 = np.uint64(0x9E3779B97F4A7C15)
_C2 = np.uint64(0xBF58476D1CE4E5B9)
_C3 = np.uint64(0x94D049BB133111EB)


def _mix(z):
    z = (z ^ (z >> np.uint64(30))) * _C2
    z = (z ^ (z >> np.uint64(27))) * _C3
    return z ^ (z >> np.uint64(31))


def _hash(seed, step, a, b):
    one = np.ones(np.shape(a), dtype=np.uint64)
    z = _mix(np.uint64(seed) * one * _C1 + np.uint64(1))
    z = _mix(z ^ (np.uint64(step) * one * _C1))
    z = _mix(z ^ (np.asarray(a, dtype=np.uint64) + _C2))
    z = _mix(z ^ (np.asarray(b, dtype=np.uint64) + _C3))
    return z


def _u32(z):
    return np.sqrt(3.0) * (2.0 * ((z.astype(np.int64)).astype(np.float64) + 0.5) / 4294967296.0 - 1.0)


def pair_noise(seed, step, i, j):
    """Vectorised twin of _kernels.pair_noise."""
    i = np.atleast_1d(np.asarray(i, dtype=np.int64))
    j = np.atleast_1d(np.asarray(j, dtype=np.int64))
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return _u32(_hash(seed, step, lo, hi + 1) >> np.uint64(32))


def particle_noise(seed, step, n):
    """(n, 3) twin of _kernels.particle_noise for particles 0..n-1."""
    i = np.arange(n, dtype=np.int64)
    z1 = _hash(seed, step, i, np.zeros(n, dtype=np.int64))
    z2 = _mix(z1 ^ _C1)
    return np.stack([_u32(z1 >> np.uint64(32)), _u32(z1 & np.uint64(0xFFFFFFFF)), _u32(z2 >> np.uint64(32))], axis=1)


def pair_scalar(h, r, evij, theta, ti, tj, tab, prm):
    """Vectorised scalar force and energy of the CM-DPD pair law (see _kernels.pair_scalar)."""
    h = np.asarray(h, dtype=np.float64)
    f = np.zeros_like(h)
    u = np.zeros_like(h)
    kap, dc, hmin, kT, dt = prm[P_KAPPA], prm[P_CRANGE], prm[P_HMIN], prm[P_KT], prm[P_DT]
    u0 = tab[T_MORSE, ti, tj]
    m = (u0 != 0) & (h < tab[T_MCUT, ti, tj])
    with np.errstate(over="ignore"):
        e1 = np.where(m, np.exp(-kap * np.where(m, h, 0.0)), 0.0)
    u = u + np.where(m, u0 * (e1**2 - 2 * e1), 0.0)
    f = f + np.where(m, 2 * kap * u0 * (e1**2 - e1), 0.0)
    fc = tab[T_FC, ti, tj]
    x = 1 - h / dc
    over = (fc != 0) & (h <= 0)
    near = (fc != 0) & (h > 0) & (h < dc)
    f = f + np.where(over, fc * (1 - h), 0.0) + np.where(near, fc * x**3, 0.0)
    u = u + np.where(over, fc * (dc / 4 - h + h * h / 2), 0.0) + np.where(near, fc * dc / 4 * x**4, 0.0)
    A, rcc = tab[T_A, ti, tj], tab[T_RCC, ti, tj]
    mc = (A != 0) & (h < rcc)
    w = np.where(mc, 1 - h / np.where(rcc > 0, rcc, 1.0), 0.0)
    f = f + np.where(mc, A * w, 0.0)
    u = u + np.where(mc, 0.5 * A * rcc * w * w, 0.0)
    g, rcd = tab[T_GAMMA, ti, tj], tab[T_RCD, ti, tj]
    md = (g != 0) & (h < rcd)
    wd = np.where(md, 1 - h / np.where(rcd > 0, rcd, 1.0), 0.0)
    drag = np.where(md, g * wd * wd, 0.0)
    lm = tab[T_LUB, ti, tj]
    ml = (lm != 0) & (h < tab[T_LUBCUT, ti, tj])
    drag = drag + np.where(ml, lm / np.maximum(h, hmin), 0.0)
    f = f + np.where(drag != 0, -drag * evij + np.sqrt(2 * kT * drag / dt) * theta, 0.0)
    return f, u


def min_image(d, box):
    """Minimum images of separations ``d`` (M, 3) in the sheared box (Lx, Ly, Lz, xy, ...), modified in place,
    and the y image shifts ``ny`` (the Lees-Edwards velocity offset needs them)."""
    Lx, Ly, Lz, xy = box[:4]
    d[:, 2] -= np.rint(d[:, 2] / Lz) * Lz
    ny = np.rint(d[:, 1] / Ly)
    d[:, 1] -= ny * Ly
    d[:, 0] -= ny * xy * Ly
    d[:, 0] -= np.rint(d[:, 0] / Lx) * Lx
    return d, ny


def all_pairs(pos, box):
    """Every pair i < j and its minimum-image separation pos[i] - pos[j] (O(N^2))."""
    i, j = np.triu_indices(len(pos), 1)
    return i, j, min_image(pos[i] - pos[j], box)[0]


def pair_forces(pos, vel, typ, radii, pi, pj, box, tab, prm, seed, step, force, virial, rate=0.0):
    """numpy twin of _kernels.pair_forces (same arguments, same outputs)."""
    d, ny = min_image(pos[pi] - pos[pj], box)
    r = np.sqrt(np.sum(d * d, axis=1))
    ti, tj = typ[pi], typ[pj]
    h = r - radii[pi] - radii[pj]
    keep = (h < tab[T_RCUT, ti, tj]) & (r > 0)
    pi, pj, d, r, h, ti, tj, ny = pi[keep], pj[keep], d[keep], r[keep], h[keep], ti[keep], tj[keep], ny[keep]
    e = d / r[:, None]
    dv = vel[pi] - vel[pj]
    dv[:, 0] -= ny * rate * box[1]  # Lees-Edwards: the image of j (x_j + ny a2) streams at v_j + ny rate Ly
    evij = np.sum(e * dv, axis=1)
    noisy = (tab[T_GAMMA, ti, tj] != 0) | (tab[T_LUB, ti, tj] != 0)
    theta = np.where(noisy, pair_noise(seed, step, pi, pj), 0.0)
    f, u = pair_scalar(h, r, evij, theta, ti, tj, tab, prm)
    fv = f[:, None] * e
    force[:] = 0.0
    np.add.at(force, pi, fv)
    np.add.at(force, pj, -fv)
    virial[:] = [np.sum(d[:, 0] * fv[:, 0]), np.sum(d[:, 0] * fv[:, 1]), np.sum(d[:, 0] * fv[:, 2]),
                 np.sum(d[:, 1] * fv[:, 1]), np.sum(d[:, 1] * fv[:, 2]), np.sum(d[:, 2] * fv[:, 2])]
    return float(np.sum(u))


def build_pairs(pos, typ, radii, box, tab, skin):
    """O(N^2) twin of _kernels.build_pairs (pairs sorted by i, then j)."""
    i, j, d = all_pairs(pos, box)
    h = np.sqrt(np.sum(d * d, axis=1)) - radii[i] - radii[j]
    keep = h < tab[T_RCUT, typ[i], typ[j]] + skin
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


def langevin_forces(pos, vel, zeta, kT, dt, rate, seed, step, force):
    """numpy twin of _kernels.langevin_forces (adds to ``force``)."""
    xi = particle_noise(seed, step, len(pos))
    u = vel.copy()
    u[:, 0] -= rate * pos[:, 1]
    s = np.sqrt(2.0 * zeta * kT / dt)
    act = zeta != 0
    force[act] += -zeta[act, None] * u[act] + s[act, None] * xi[act]
