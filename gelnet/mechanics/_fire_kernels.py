"""Force kernels for FIRE: a numba loop over pairs and its numpy reference (same signature).

``pair_forces(x, i, j, radii, matrix, inverse, periodic, terms)`` returns ``(forces (N, 3), energy)``
for E = sum over pairs of sum over terms of U_term(h). ``terms`` is a (m, 6) float64 array of
``(code, p0, p1, p2, p3, range)`` rows (see :mod:`._potentials`): code 0 Morse (D0, kappa,
size_weighted, shift), 1 harmonic spring (k, rest), 2 harmonic repulsion (k).

The numba FIRE driver ``fire_chunk`` runs FIRE 2.0 steps (Guenole et al. 2020, semi-implicit
Euler, unit masses) on a fixed pair list until convergence, a step budget, or a particle
moving more than half the neighbour-list skin; its pair list comes from the serial cell list
:func:`gelnet.lib.neighbours.gap_pairs`. ``max_force`` is the largest force norm. All kernels are module-level ``njit(cache=True)`` functions:
importing this module compiles nothing, and the on-disk cache is reused across processes.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..lib.neighbours import minus_partner_forces, pair_csr
from ..lib.pbc import minimum_image_fractional_numpy



def _pair_term_numpy(code, p, h, ai, aj):
    if code == 0:
        D0, kappa, sw, shift, rng = p
        u0 = D0 * (ai + aj) / 2.0 if sw else np.full(h.shape, D0)
        inside = h <= rng
        hh = np.where(inside, h, rng)
        e1 = np.exp(-kappa * hh)
        e2 = e1 * e1
        U = u0 * (e2 - 2 * e1)
        if shift:
            ec = np.exp(-kappa * rng)
            U = U - u0 * (ec * ec - 2 * ec)
        dU = 2 * kappa * u0 * (e1 - e2)
        return np.where(inside, U, 0.0), np.where(inside, dU, 0.0)
    if code == 1:
        k, rest, _, _, rng = p
        inside = h <= rng
        x = h - rest
        return np.where(inside, 0.5 * k * x * x, 0.0), np.where(inside, k * x, 0.0)
    k = p[0]
    hn = np.minimum(h, 0.0)
    return 0.5 * k * hn * hn, k * hn


def pair_forces_numpy(x, i, j, radii, matrix, inverse, periodic, terms):
    """Numpy reference of the pair force loop."""
    d = x[j] - x[i]
    s = minimum_image_fractional_numpy(d @ inverse.T, periodic)
    v = s @ matrix.T
    r = np.sqrt(np.einsum("bk,bk->b", v, v))
    ai, aj = radii[i], radii[j]
    h = r - ai - aj
    U = np.zeros(len(h))
    dU = np.zeros(len(h))
    for row in terms:
        u, du = _pair_term_numpy(int(row[0]), tuple(row[1:]), h, ai, aj)
        U += u
        dU += du
    f = (dU / r)[:, None] * v
    out = np.zeros_like(x)
    np.add.at(out, i, f)
    np.add.at(out, j, -f)
    return out, float(U.sum())


@nb.njit(cache=True, nogil=True)
def forces(x, i, j, radii, matrix, inverse, periodic, terms, out):
    n = x.shape[0]
    for p in range(n):
        out[p, 0] = 0.0
        out[p, 1] = 0.0
        out[p, 2] = 0.0
    energy = 0.0
    d = np.empty(3)
    s = np.empty(3)
    for b in range(i.shape[0]):
        a = i[b]
        c = j[b]
        for k in range(3):
            d[k] = x[c, k] - x[a, k]
        for k in range(3):  # minimum image as in gelnet.lib.pbc, written into the hot loop
            s[k] = inverse[k, 0] * d[0] + inverse[k, 1] * d[1] + inverse[k, 2] * d[2]
            if periodic[k]:
                s[k] -= np.rint(s[k])
        vx = matrix[0, 0] * s[0] + matrix[0, 1] * s[1] + matrix[0, 2] * s[2]
        vy = matrix[1, 0] * s[0] + matrix[1, 1] * s[1] + matrix[1, 2] * s[2]
        vz = matrix[2, 0] * s[0] + matrix[2, 1] * s[1] + matrix[2, 2] * s[2]
        r = np.sqrt(vx * vx + vy * vy + vz * vz)
        ai = radii[a]
        aj = radii[c]
        h = r - ai - aj
        e, du = _pair_du(h, ai, aj, terms)
        energy += e
        if du != 0.0:
            g = du / r
            out[a, 0] += g * vx
            out[a, 1] += g * vy
            out[a, 2] += g * vz
            out[c, 0] -= g * vx
            out[c, 1] -= g * vy
            out[c, 2] -= g * vz
    return energy

#: Finders per block of the parallel force kernel. Blocks are fixed (independent of the number of
#: threads), so the parallel kernel gives the same bits for any thread count.
PARTICLE_BLOCK = 256


@nb.njit(cache=True, nogil=True, inline="always")
def _pair_du(h, ai, aj, terms):
    """(U, dU/dr) of one pair summed over the potential terms (0, 0 outside every range)."""
    energy = 0.0
    du = 0.0
    for t in range(terms.shape[0]):
        code = terms[t, 0]
        rng = terms[t, 5]
        if code == 0.0:
            if h > rng:
                continue
            u0 = terms[t, 1] * (ai + aj) / 2.0 if terms[t, 3] != 0.0 else terms[t, 1]
            kap = terms[t, 2]
            e1 = np.exp(-kap * h)
            e2 = e1 * e1
            energy += u0 * (e2 - 2.0 * e1)
            if terms[t, 4] != 0.0:
                ec = np.exp(-kap * rng)
                energy -= u0 * (ec * ec - 2.0 * ec)
            du += 2.0 * kap * u0 * (e1 - e2)
        elif code == 1.0:
            if h > rng:
                continue
            xx = h - terms[t, 2]
            energy += 0.5 * terms[t, 1] * xx * xx
            du += terms[t, 1] * xx
        else:
            if h < 0.0:
                energy += 0.5 * terms[t, 1] * h * h
                du += terms[t, 1] * h
    return energy, du


@nb.njit(cache=True, nogil=True, parallel=True)
def forces_parallel(x, pj, fstart, pstart, inc, radii, matrix, inverse, periodic, terms, out, pf, blk):
    """Forces into ``out`` and the energy, on numba threads, the same bits for any thread count.

    Pass 1 (parallel over fixed blocks of ``PARTICLE_BLOCK`` finders): the force of pair q on its
    finder into ``pf[q]`` and, in pair order, into ``out[finder]``; the energy per block into
    ``blk``. Pass 2 (parallel over particles): ``out[p] -= pf[q]`` over the pairs where p is the
    partner, in increasing q. The block energies are added in block order. ``pf`` is (M, 3),
    ``blk`` (ceil(N / PARTICLE_BLOCK),) scratch. Pairs as :func:`pair_csr` describes them.
    """
    n = x.shape[0]
    nb_ = (n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK
    for bk in nb.prange(nb_):
        ep = 0.0
        for a in range(bk * PARTICLE_BLOCK, min(n, (bk + 1) * PARTICLE_BLOCK)):
            ai = radii[a]
            sx = 0.0
            sy = 0.0
            sz = 0.0
            for q in range(fstart[a], fstart[a + 1]):
                c = pj[q]
                d0 = x[c, 0] - x[a, 0]
                d1 = x[c, 1] - x[a, 1]
                d2 = x[c, 2] - x[a, 2]
                s0 = inverse[0, 0] * d0 + inverse[0, 1] * d1 + inverse[0, 2] * d2
                s1 = inverse[1, 0] * d0 + inverse[1, 1] * d1 + inverse[1, 2] * d2
                s2 = inverse[2, 0] * d0 + inverse[2, 1] * d1 + inverse[2, 2] * d2
                # minimum image as in gelnet.lib.pbc, unrolled in the hot loop
                if periodic[0]:
                    s0 -= np.rint(s0)
                if periodic[1]:
                    s1 -= np.rint(s1)
                if periodic[2]:
                    s2 -= np.rint(s2)
                vx = matrix[0, 0] * s0 + matrix[0, 1] * s1 + matrix[0, 2] * s2
                vy = matrix[1, 0] * s0 + matrix[1, 1] * s1 + matrix[1, 2] * s2
                vz = matrix[2, 0] * s0 + matrix[2, 1] * s1 + matrix[2, 2] * s2
                r = np.sqrt(vx * vx + vy * vy + vz * vz)
                u, du = _pair_du(r - ai - radii[c], ai, radii[c], terms)
                ep += u
                g = du / r if du != 0.0 else 0.0
                pf[q, 0] = g * vx
                pf[q, 1] = g * vy
                pf[q, 2] = g * vz
                sx += g * vx
                sy += g * vy
                sz += g * vz
            out[a, 0] = sx
            out[a, 1] = sy
            out[a, 2] = sz
        blk[bk] = ep
    for p in nb.prange(n):
        fx, fy, fz = minus_partner_forces(out[p, 0], out[p, 1], out[p, 2], p, pstart, inc, pf)
        out[p, 0] = fx
        out[p, 1] = fy
        out[p, 2] = fz
    energy = 0.0
    for bk in range(nb_):
        energy += blk[bk]
    return energy


@nb.njit(cache=True, nogil=True)
def _forces_any(x, i, j, radii, matrix, inverse, periodic, terms, out, fstart, pstart, inc, pf, blk):
    """The serial kernel when ``fstart`` is empty, else the parallel one."""
    if fstart.shape[0] == 0:
        return forces(x, i, j, radii, matrix, inverse, periodic, terms, out)
    return forces_parallel(x, j, fstart, pstart, inc, radii, matrix, inverse, periodic, terms, out, pf, blk)


@nb.njit(cache=True, nogil=True)
def fire_chunk(x, v, f, state, i, j, radii, matrix, inverse, periodic, terms, x_ref, half_skin2, fmax2, max_steps, params,
               fstart, pstart, inc, pf, blk):
    # fstart, pstart, inc, pf, blk: the parallel kernel's pair layout and scratch (empty: serial kernel)
    # state: [dt, alpha, n_pos, steps_done]
    # params: dt_max, dt_min, n_delay, f_inc, f_dec, alpha0, f_alpha, max_move
    dt_max, dt_min, n_delay, f_inc, f_dec, alpha0, f_alpha = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6])
    max_move2 = params[7] * params[7]
    dt, alpha, n_pos = state[0], state[1], state[2]
    n = x.shape[0]
    energy = _forces_any(x, i, j, radii, matrix, inverse, periodic, terms, f, fstart, pstart, inc, pf, blk)
    status = 0  # 0 budget, 1 converged, 2 rebuild needed
    steps = 0
    while True:
        fm2 = 0.0
        for p in range(n):
            q = f[p, 0] ** 2 + f[p, 1] ** 2 + f[p, 2] ** 2
            if q > fm2:
                fm2 = q
        if fm2 <= fmax2:
            status = 1
            break
        if steps >= max_steps:
            break
        P = 0.0
        for p in range(n):
            P += f[p, 0] * v[p, 0] + f[p, 1] * v[p, 1] + f[p, 2] * v[p, 2]
        if P > 0.0:
            n_pos += 1
            if n_pos > n_delay:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        else:
            n_pos = 0
            dt = max(dt * f_dec, dt_min)
            alpha = alpha0
            for p in range(n):
                for k in range(3):
                    x[p, k] -= 0.5 * dt * v[p, k]
                    v[p, k] = 0.0
        vn2 = 0.0
        fn2 = 0.0
        for p in range(n):
            for k in range(3):
                v[p, k] += dt * f[p, k]
                vn2 += v[p, k] * v[p, k]
                fn2 += f[p, k] * f[p, k]
        mix = alpha * np.sqrt(vn2 / fn2) if fn2 > 0.0 else 0.0
        vmax2 = 0.0
        for p in range(n):
            q = 0.0
            for k in range(3):
                v[p, k] = (1.0 - alpha) * v[p, k] + mix * f[p, k]
                q += v[p, k] * v[p, k]
            if q > vmax2:
                vmax2 = q
        step = dt
        if vmax2 * dt * dt > max_move2:
            step = np.sqrt(max_move2 / vmax2)
        moved = False
        for p in range(n):
            dd = 0.0
            for k in range(3):
                x[p, k] += step * v[p, k]
                e = x[p, k] - x_ref[p, k]
                dd += e * e
            if dd > half_skin2:
                moved = True
        steps += 1
        energy = _forces_any(x, i, j, radii, matrix, inverse, periodic, terms, f, fstart, pstart, inc, pf, blk)
        if moved:
            status = 2
            break
    state[0] = dt
    state[1] = alpha
    state[2] = n_pos
    state[3] += steps
    return status, energy, np.sqrt(fm2)


@nb.njit(cache=True, nogil=True)
def max_force(f):
    """max_p |f_p| of an (N, 3) array."""
    m = 0.0
    for p in range(f.shape[0]):
        q = f[p, 0] * f[p, 0] + f[p, 1] * f[p, 1] + f[p, 2] * f[p, 2]
        if q > m:
            m = q
    return np.sqrt(m)


def pair_forces_numba(x, i, j, radii, matrix, inverse, periodic, terms):
    """Numba version of :func:`pair_forces_numpy` (same signature and result)."""
    out = np.empty_like(x)
    e = forces(
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(i, dtype=np.int64),
        np.ascontiguousarray(j, dtype=np.int64),
        np.ascontiguousarray(radii, dtype=np.float64),
        np.ascontiguousarray(matrix, dtype=np.float64),
        np.ascontiguousarray(inverse, dtype=np.float64),
        np.asarray(periodic, dtype=np.bool_),
        np.ascontiguousarray(terms, dtype=np.float64),
        out,
    )
    return out, float(e)


def parallel_layout(i, j, n):
    """Pairs ordered by finder (stable) and the layout of :func:`forces_parallel`.

    Returns ``(i, j, fstart, pstart, inc, pf, blk)`` with i, j reordered (non-decreasing i) and
    the scratch arrays.
    """
    i = np.ascontiguousarray(i, dtype=np.int64)
    j = np.ascontiguousarray(j, dtype=np.int64)
    if len(i) > 1 and np.any(i[1:] < i[:-1]):
        o = np.argsort(i, kind="stable")
        i, j = i[o], j[o]
    fstart, pstart, inc = pair_csr(i, j, n)
    pf = np.empty((len(i), 3))
    blk = np.empty((n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK)
    return i, j, fstart, pstart, inc, pf, blk


def pair_forces_parallel(x, i, j, radii, matrix, inverse, periodic, terms):
    """Thread-parallel version of :func:`pair_forces_numpy` (same signature and result)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    i, j, fstart, pstart, inc, pf, blk = parallel_layout(i, j, len(x))
    out = np.empty_like(x)
    e = forces_parallel(
        x, j, fstart, pstart, inc,
        np.ascontiguousarray(radii, dtype=np.float64),
        np.ascontiguousarray(matrix, dtype=np.float64),
        np.ascontiguousarray(inverse, dtype=np.float64),
        np.asarray(periodic, dtype=np.bool_),
        np.ascontiguousarray(terms, dtype=np.float64),
        out, pf, blk,
    )
    return out, float(e)
