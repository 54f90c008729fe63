"""Force kernels for FIRE: a numba loop over pairs and its numpy reference (same signature).

``pair_forces(x, i, j, radii, matrix, inverse, periodic, terms)`` returns ``(forces (N, 3), energy)``
for E = sum over pairs of sum over terms of U_term(h). ``terms`` is a (m, 6) float64 array of
``(code, p0, p1, p2, p3, range)`` rows (see :mod:`._potentials`): code 0 Morse (D0, kappa,
size_weighted, shift), 1 harmonic spring (k, rest), 2 harmonic repulsion (k).

The numba FIRE driver ``fire_chunk`` runs FIRE 2.0 steps (Guenole et al. 2020, semi-implicit
Euler, unit masses) on a fixed pair list until convergence, a step budget, or a particle
moving more than half the neighbour-list skin.
"""

from __future__ import annotations

import numpy as np

_KERNELS = None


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
    s = d @ inverse.T
    for k in range(3):
        if periodic[k]:
            s[:, k] -= np.rint(s[:, k])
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


def _kernels():
    global _KERNELS
    if _KERNELS is not None:
        return _KERNELS
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def forces(x, i, j, radii, matrix, inverse, periodic, terms, out):
        n = x.shape[0]
        for p in range(n):
            out[p, 0] = 0.0
            out[p, 1] = 0.0
            out[p, 2] = 0.0
        energy = 0.0
        m = terms.shape[0]
        d = np.empty(3)
        s = np.empty(3)
        for b in range(i.shape[0]):
            a = i[b]
            c = j[b]
            for k in range(3):
                d[k] = x[c, k] - x[a, k]
            for k in range(3):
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
            du = 0.0
            for t in range(m):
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
            if du != 0.0:
                g = du / r
                out[a, 0] += g * vx
                out[a, 1] += g * vy
                out[a, 2] += g * vz
                out[c, 0] -= g * vx
                out[c, 1] -= g * vy
                out[c, 2] -= g * vz
        return energy

    @nb.njit(cache=True, nogil=True)
    def fire_chunk(x, v, f, state, i, j, radii, matrix, inverse, periodic, terms, x_ref, half_skin2, fmax2, max_steps, params):
        # state: [dt, alpha, n_pos, steps_done]
        # params: dt_max, dt_min, n_delay, f_inc, f_dec, alpha0, f_alpha, max_move
        dt_max, dt_min, n_delay, f_inc, f_dec, alpha0, f_alpha = (
            params[0], params[1], params[2], params[3], params[4], params[5], params[6])
        max_move2 = params[7] * params[7]
        dt, alpha, n_pos = state[0], state[1], state[2]
        n = x.shape[0]
        energy = forces(x, i, j, radii, matrix, inverse, periodic, terms, f)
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
            energy = forces(x, i, j, radii, matrix, inverse, periodic, terms, f)
            if moved:
                status = 2
                break
        state[0] = dt
        state[1] = alpha
        state[2] = n_pos
        state[3] += steps
        return status, energy, np.sqrt(fm2)

    _KERNELS = {"forces": forces, "fire_chunk": fire_chunk}
    return _KERNELS


def pair_forces_numba(x, i, j, radii, matrix, inverse, periodic, terms):
    """Numba version of :func:`pair_forces_numpy` (same signature and result)."""
    out = np.empty_like(x)
    e = _kernels()["forces"](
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
