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

Parallelism and determinism
---------------------------
The loops over pairs and particles run on numba threads (``prange``) and give the same bits for any
number of threads and any scheduling, because no result depends on which thread did what:

* the pair list is a half list grouped by its *finder* (pi non-decreasing), built per particle (count
  pass, prefix sum, fill pass): its order is fixed by particle indices and cells;
* pair forces: fixed blocks of ``PARTICLE_BLOCK`` finders; each pair's force (on its finder) is computed
  once into its own slot ``pf[q]`` and summed into the finder's ``fself`` in pair order; the virial and the
  energy are summed per block and the block sums added in block order;
* the partner side is gathered by each particle alone from its partner pairs in increasing pair index
  (``pair_csr``): force[p] = fself[p] - sum pf[q]. The two sides of a pair are exact negatives, so momentum
  changes only by the rounding of these sums (~1e-16 relative per step);
* integrator loops are per particle; the only reduction, the largest displacement, is a max (exact).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..lib.neighbours import counting_sort, minus_partner_forces, pair_csr
from ._kernels_meta import (  # noqa: F401
    NPRM, NTAB, P_CRANGE, P_DT, P_HMIN, P_KAPPA, P_KT, P_LE, T_A, T_FC, T_GAMMA, T_LUB, T_LUBCUT, T_MCUT, T_MORSE, T_RCC,
    T_RCD, T_RCUT,
)

_C1 = np.uint64(0x9E3779B97F4A7C15)
_C2 = np.uint64(0xBF58476D1CE4E5B9)
_C3 = np.uint64(0x94D049BB133111EB)

#: finders per block of the pair pass (its virial/energy partial sums): fixed, so that the sums do not depend
#: on the number of threads
PARTICLE_BLOCK = 64


# ---------------------------------------------------------------------- counter-based noise
@njit(cache=True, inline="always")
def _mix(z):
    z = (z ^ (z >> np.uint64(30))) * _C2
    z = (z ^ (z >> np.uint64(27))) * _C3
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def _step_key(seed, step):
    """The (seed, step) part of the hash, shared by every pair and particle of a step."""
    z = _mix(np.uint64(seed) * _C1 + np.uint64(1))
    return _mix(z ^ (np.uint64(step) * _C1))


@njit(cache=True, inline="always")
def _hash_key(key, a, b):
    z = _mix(key ^ (np.uint64(a) + _C2))
    return _mix(z ^ (np.uint64(b) + _C3))


@njit(cache=True, inline="always")
def _hash(seed, step, a, b):
    return _hash_key(_step_key(seed, step), a, b)


_SQRT3 = np.sqrt(3.0)
_TWO32 = 1.0 / 4294967296.0


@njit(cache=True, inline="always")
def _u32(z):
    """Uniform noise of unit variance on [-sqrt 3, sqrt 3) from 32 bits (HOOMD-blue uses uniform noise too)."""
    return _SQRT3 * (2.0 * (np.float64(np.int64(z)) + 0.5) * _TWO32 - 1.0)


@njit(cache=True, inline="always")
def _pair_noise_key(key, i, j):
    lo = i if i < j else j
    hi = j if i < j else i
    return _u32(_hash_key(key, lo, hi + 1) >> np.uint64(32))


@njit(cache=True)
def pair_noise(seed, step, i, j):
    """Zero-mean, unit-variance uniform noise for the unordered pair (i, j) at ``step`` (symmetric in i, j)."""
    return _pair_noise_key(_step_key(seed, step), i, j)


@njit(cache=True)
def particle_noise(seed, step, i, out):
    """Three zero-mean, unit-variance uniform numbers for particle i at ``step`` (stream distinct from pairs)."""
    z1 = _hash(seed, step, i, 0)
    z2 = _mix(z1 ^ _C1)
    out[0] = _u32(z1 >> np.uint64(32))
    out[1] = _u32(z1 & np.uint64(0xFFFFFFFF))
    out[2] = _u32(z2 >> np.uint64(32))


# ---------------------------------------------------------------------- the pair law
@njit(cache=True, inline="always")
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
def _minimg_n(dx, dy, dz, Lx, Ly, Lz, xy, iLx, iLy, iLz):
    """Minimum image and the y image shift ny (the image of j is x_j + ny a2 + ...); iL* = 1 / L*."""
    nz = np.rint(dz * iLz)
    dz -= nz * Lz
    ny = np.rint(dy * iLy)
    dy -= ny * Ly
    dx -= ny * xy * Ly
    nx = np.rint(dx * iLx)
    dx -= nx * Lx
    return dx, dy, dz, ny


# ---------------------------------------------------------------------- pair forces (parallel, deterministic)


@njit(cache=True)
def _pair_kinds(tab, prm):
    """Per type pair: 1 for a pure DPD pair (conservative + dissipative + random with one cutoff, nothing
    else: solvent-solvent, colloid-solvent), else 0; with 1/rc, A, gamma and sigma = sqrt(2 kT gamma / dt)."""
    nt = tab.shape[1]
    kind = np.zeros((nt, nt), dtype=np.int64)
    cst = np.zeros((4, nt, nt))
    for a in range(nt):
        for b in range(nt):
            rc = tab[T_RCUT, a, b]
            if (tab[T_MORSE, a, b] == 0.0 and tab[T_FC, a, b] == 0.0 and tab[T_LUB, a, b] == 0.0 and rc > 0.0
                    and tab[T_A, a, b] != 0.0 and tab[T_GAMMA, a, b] != 0.0
                    and tab[T_RCC, a, b] == rc and tab[T_RCD, a, b] == rc):
                kind[a, b] = 1
                cst[0, a, b] = 1.0 / rc
                cst[1, a, b] = tab[T_A, a, b]
                cst[2, a, b] = tab[T_GAMMA, a, b]
                cst[3, a, b] = np.sqrt(2.0 * prm[P_KT] * tab[T_GAMMA, a, b] / prm[P_DT])
    return kind, cst


@njit(cache=True, parallel=True)
def _pair_pass(pos, vel, typ, radii, pj, fstart, box, tab, prm, key, rate, pf, fself, blk, acc):
    """Pair forces by finder: force on the finder p of pair q into ``pf[q]`` (0 beyond the cutoff) and their
    sum into ``fself[p]``; with ``acc``, virial (6) and energy per block of ``PARTICLE_BLOCK`` finders into ``blk``
    (only the last step of :func:`run_steps` needs them: they are logged, not integrated).

    Blocks are fixed (independent of the threads); the sums inside a block run in pair order.
    """
    n = pos.shape[0]
    nb = (n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    iLx, iLy, iLz = 1.0 / Lx, 1.0 / Ly, 1.0 / Lz
    nt = tab.shape[1]
    noisy = np.zeros((nt, nt), dtype=np.bool_)
    rc = np.empty((nt, nt))
    for a in range(nt):
        for b in range(nt):
            noisy[a, b] = tab[T_GAMMA, a, b] != 0.0 or tab[T_LUB, a, b] != 0.0
            rc[a, b] = tab[T_RCUT, a, b]
    kind, cst = _pair_kinds(tab, prm)
    vshift = rate * Ly
    for bk in prange(nb):
        v0 = 0.0
        v1 = 0.0
        v2 = 0.0
        v3 = 0.0
        v4 = 0.0
        v5 = 0.0
        ep = 0.0
        for i in range(bk * PARTICLE_BLOCK, min(n, (bk + 1) * PARTICLE_BLOCK)):
            ti = typ[i]
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            ai = radii[i]
            vxi = vel[i, 0]
            vyi = vel[i, 1]
            vzi = vel[i, 2]
            sx = 0.0
            sy = 0.0
            sz = 0.0
            for q in range(fstart[i], fstart[i + 1]):
                j = pj[q]
                tj = typ[j]
                dx, dy, dz, ny = _minimg_n(xi - pos[j, 0], yi - pos[j, 1], zi - pos[j, 2], Lx, Ly, Lz, xy,
                                           iLx, iLy, iLz)
                r2 = dx * dx + dy * dy + dz * dz
                rcij = rc[ti, tj]
                if kind[ti, tj] == 1 and r2 > 0.0:
                    # pure DPD pair (the bulk of an explicit solvent): the law of pair_scalar written out, and
                    # branch-free over the skin shell (w = 0 there gives exactly zero force and energy): half
                    # the listed pairs are outside the cutoff, and a mispredicted branch costs more than the
                    # arithmetic (13.7 vs 18.0 ns per pair)
                    r = np.sqrt(r2)
                    h = r - ai - radii[j]
                    ir = 1.0 / r
                    ex = dx * ir
                    ey = dy * ir
                    ez = dz * ir
                    evij = ex * (vxi - vel[j, 0] - ny * vshift) + ey * (vyi - vel[j, 1]) + ez * (vzi - vel[j, 2])
                    w = 1.0 - h * cst[0, ti, tj]
                    w = w if h < rcij else 0.0
                    A = cst[1, ti, tj]
                    theta = _pair_noise_key(key, i, j)
                    f = A * w + w * (cst[3, ti, tj] * theta - cst[2, ti, tj] * w * evij)
                    if acc:
                        ep += 0.5 * A * rcij * w * w
                else:
                    reach = rcij + ai + radii[j]
                    # cheap rejection of listed pairs in the skin shell before the square root; the slack leaves
                    # the decision to the exact test on h below
                    if r2 > reach * reach * (1.0 + 1e-9) or r2 == 0.0:
                        pf[q, 0] = 0.0
                        pf[q, 1] = 0.0
                        pf[q, 2] = 0.0
                        continue
                    r = np.sqrt(r2)
                    h = r - ai - radii[j]
                    if h >= rcij:
                        pf[q, 0] = 0.0
                        pf[q, 1] = 0.0
                        pf[q, 2] = 0.0
                        continue
                    ir = 1.0 / r
                    ex = dx * ir
                    ey = dy * ir
                    ez = dz * ir
                    evij = ex * (vxi - vel[j, 0] - ny * vshift) + ey * (vyi - vel[j, 1]) + ez * (vzi - vel[j, 2])
                    theta = 0.0
                    if noisy[ti, tj]:
                        theta = _pair_noise_key(key, i, j)
                    f, u = pair_scalar(h, r, evij, theta, ti, tj, tab, prm)
                    ep += u
                fx = f * ex
                fy = f * ey
                fz = f * ez
                pf[q, 0] = fx
                pf[q, 1] = fy
                pf[q, 2] = fz
                sx += fx
                sy += fy
                sz += fz
                if acc:
                    v0 += dx * fx
                    v1 += dx * fy
                    v2 += dx * fz
                    v3 += dy * fy
                    v4 += dy * fz
                    v5 += dz * fz
            fself[i, 0] = sx
            fself[i, 1] = sy
            fself[i, 2] = sz
        blk[bk, 0] = v0
        blk[bk, 1] = v1
        blk[bk, 2] = v2
        blk[bk, 3] = v3
        blk[bk, 4] = v4
        blk[bk, 5] = v5
        blk[bk, 6] = ep


@njit(cache=True)
def _sum_blocks(blk, virial):
    """Virial and energy from the block partial sums, added in block order."""
    for k in range(6):
        virial[k] = 0.0
    ep = 0.0
    for b in range(blk.shape[0]):
        for k in range(6):
            virial[k] += blk[b, k]
        ep += blk[b, 6]
    return ep


@njit(cache=True, inline="always")
def _langevin_one(pos, vel, z, kT, dt, rate, key, i):
    z1 = _hash_key(key, i, 0)
    z2 = _mix(z1 ^ _C1)
    s = np.sqrt(2.0 * z * kT / dt)
    lx = -z * (vel[i, 0] - rate * pos[i, 1]) + s * _u32(z1 >> np.uint64(32))
    ly = -z * vel[i, 1] + s * _u32(z1 & np.uint64(0xFFFFFFFF))
    lz = -z * vel[i, 2] + s * _u32(z2 >> np.uint64(32))
    return lx, ly, lz


@njit(cache=True, parallel=True)
def _finish(pstart, inc, pf, fself, force, pos, vel, zeta, mass, kT, dt, rate, key, kick):
    """force[p] = its finder sum minus its partner pairs (in pair order) plus the Langevin force; with ``kick``
    the second half kick of velocity Verlet."""
    n = force.shape[0]
    hdt = 0.5 * dt
    for p in prange(n):
        fx, fy, fz = minus_partner_forces(fself[p, 0], fself[p, 1], fself[p, 2], p, pstart, inc, pf)
        z = zeta[p]
        if z != 0.0:
            lx, ly, lz = _langevin_one(pos, vel, z, kT, dt, rate, key, p)
            fx += lx
            fy += ly
            fz += lz
        force[p, 0] = fx
        force[p, 1] = fy
        force[p, 2] = fz
        if kick:
            im = hdt / mass[p]
            vel[p, 0] += im * fx
            vel[p, 1] += im * fy
            vel[p, 2] += im * fz


@njit(cache=True)
def _grouped(pi, pj):
    """The pair list reordered (stably) so that pi is non-decreasing, when it is not already."""
    for q in range(1, pi.shape[0]):
        if pi[q] < pi[q - 1]:
            o = np.argsort(pi, kind="mergesort")
            return pi[o], pj[o]
    return pi, pj


@njit(cache=True)
def pair_forces(pos, vel, typ, radii, pi, pj, box, tab, prm, seed, step, force, virial, rate):
    """Pair forces of the pair list into ``force`` (N, 3) and ``virial`` (6,); return the energy.

    ``box`` = (Lx, Ly, Lz, xy). ``force`` and ``virial`` are overwritten. The pairs may come in any order
    (they are grouped by pi first, stably). The result does not depend on the number of threads. Under
    Lees-Edwards shear at ``rate`` the image of j across a y face moves with v_j + ny rate Ly x: relative
    velocities of dissipative terms use it.
    """
    n = pos.shape[0]
    zero = np.zeros(n)
    return _forces(pos, vel, typ, radii, zero, zero, pi, pj, box, tab, prm, rate, seed, step, force, virial)


@njit(cache=True)
def _forces(pos, vel, typ, radii, zeta, mass, pi, pj, box, tab, prm, rate, seed, step, force, virial):
    n = pos.shape[0]
    pi, pj = _grouped(pi, pj)
    fstart, pstart, inc = pair_csr(pi, pj, n)
    pf = np.empty((pi.shape[0], 3))
    fself = np.empty((n, 3))
    blk = np.empty(((n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK, 7))
    key = _step_key(seed, step)
    _pair_pass(pos, vel, typ, radii, pj, fstart, box, tab, prm, key, rate, pf, fself, blk, True)
    _finish(pstart, inc, pf, fself, force, pos, vel, zeta, mass, prm[P_KT], prm[P_DT], rate, key, False)
    return _sum_blocks(blk, virial)


@njit(cache=True, parallel=True)
def langevin_forces(pos, vel, zeta, kT, dt, rate, seed, step, force):
    """Add -zeta_i (v_i - u(y_i)) + sqrt(2 zeta_i kT / dt) xi_i with streaming velocity u = (rate y, 0, 0)."""
    key = _step_key(seed, step)
    for i in prange(pos.shape[0]):
        z = zeta[i]
        if z != 0.0:
            lx, ly, lz = _langevin_one(pos, vel, z, kT, dt, rate, key, i)
            force[i, 0] += lx
            force[i, 1] += ly
            force[i, 2] += lz


# ---------------------------------------------------------------------- pair list
@njit(cache=True, inline="always")
def _wrap_cell(c, n):
    """c mod n for -n <= c < 2n (no integer division)."""
    if c < 0:
        return c + n
    if c >= n:
        return c - n
    return c


@njit(cache=True)
def _scan(p, out, off, cap, pos, typ, radii, box, tab, skin, cid, ncell, full, mst, cstart, order, present, spos):
    """Partners q of p on p's side (type(q) > type(p); same type: a half stencil, or q > p where the stencil
    wraps); the first ``cap`` go to ``out[off:]``. Returns their number.

    Each type pair has its own stencil: ``mst[tp, tq, k]`` cells either way along axis k. Same-type pairs use
    the half stencil (offsets lexicographically >= 0, and q > p in p's own cell) unless it wraps round the box.
    """
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    iLx, iLy, iLz = 1.0 / Lx, 1.0 / Ly, 1.0 / Lz
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    ntot = n0 * n1 * n2
    nt = tab.shape[1]
    tp = typ[p]
    ap = radii[p]
    xp = pos[p, 0]
    yp = pos[p, 1]
    zp = pos[p, 2]
    cnt = 0
    for tq in range(tp, nt):
        if not present[tq]:
            continue
        rl = tab[T_RCUT, tp, tq] + skin
        f0, f1, f2 = full[tp, tq, 0], full[tp, tq, 1], full[tp, tq, 2]
        m0, m1, m2 = mst[tp, tq, 0], mst[tp, tq, 1], mst[tp, tq, 2]
        same = tq == tp
        half = same and not (f0 or f1 or f2)
        k0 = n0 if f0 else 2 * m0 + 1
        k1 = n1 if f1 else 2 * m1 + 1
        k2 = n2 if f2 else 2 * m2 + 1
        for a in range(k0):
            da = a - m0
            if half and da < 0:
                continue
            ca = a if f0 else _wrap_cell(cid[p, 0] + da, n0)
            for b in range(k1):
                db = b - m1
                if half and da == 0 and db < 0:
                    continue
                cb = b if f1 else _wrap_cell(cid[p, 1] + db, n1)
                for e in range(k2):
                    de = e - m2
                    if half and da == 0 and db == 0 and de < 0:
                        continue
                    ce = e if f2 else _wrap_cell(cid[p, 2] + de, n2)
                    need_gt = same and (not half or (da == 0 and db == 0 and de == 0))
                    c = tq * ntot + (ca * n1 + cb) * n2 + ce
                    # spos: positions and radii in cell order (contiguous reads; a cell holds its particles
                    # in increasing index, order[t] is needed only for accepted partners and the q > p test)
                    for t in range(cstart[c], cstart[c + 1]):
                        if need_gt and order[t] <= p:
                            continue
                        dx, dy, dz, ny = _minimg_n(xp - spos[t, 0], yp - spos[t, 1], zp - spos[t, 2], Lx, Ly, Lz,
                                                   xy, iLx, iLy, iLz)
                        r2 = dx * dx + dy * dy + dz * dz
                        aq = spos[t, 3]
                        rr = rl + ap + aq
                        # h < rl  <=>  r < rl + a_p + a_q; the square root only near the boundary
                        if r2 < rr * rr * (1.0 - 1e-9) or (r2 <= rr * rr * (1.0 + 1e-9)
                                                           and np.sqrt(r2) - ap - aq < rl):
                            if cnt < cap:
                                out[off + cnt] = order[t]
                            cnt += 1
    return cnt


_SCRATCH = 32  # partners per particle kept from the count pass (beads find ~9 at rho = 3, skin 0.4)


@njit(cache=True, parallel=True)
def build_pairs(pos, typ, radii, box, tab, skin):
    """Every pair with h < rcut(ti, tj) + skin, as (pi, pj) int64 grouped by pi (non-decreasing).

    Multi-type cell list ("multi" binning, like LAMMPS' ``neighbor multi``): cells of the tilted box in
    fractional coordinates as small as the shortest list range of any type pair present (solvent-solvent
    in an explicit solvent), one cell list per type, and for each type pair a stencil reaching its own
    range a_i,max + a_j,max + rcut_ij + skin, so beads scan 14 small cells of beads (a half stencil) and
    colloids reach further only where they must. A pair of different types is found by the lower type,
    (pi, pj) = (finder, partner). Deterministic: the order depends on particle indices and cells only (a
    count pass that keeps up to 32 partners per particle, a prefix sum, a fill pass; both parallel over
    particles). Cost O(N) for a homogeneous system.
    """
    n = pos.shape[0]
    nt = tab.shape[1]
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    amax = np.full(nt, -1.0)
    for p in range(n):
        t = typ[p]
        if radii[p] > amax[t]:
            amax[t] = radii[p]
    present = amax >= 0.0
    rmin = np.inf
    for a in range(nt):
        for b in range(nt):
            if present[a] and present[b]:
                rr = amax[a] + amax[b] + tab[T_RCUT, a, b] + skin
                if rr < rmin:
                    rmin = rr
    if not rmin > 0.0:
        rmin = 1.0
    # perpendicular widths of the tilted box: along x it is Lx / sqrt(1 + xy^2)
    width = np.array([Lx / np.sqrt(1.0 + xy * xy), Ly, Lz])
    ncell = np.empty(3, dtype=np.int64)
    w = rmin * (1.0 + 1e-6)  # cells a hair wider than the shortest range: its stencil is +-1 cell
    while True:
        for k in range(3):
            ncell[k] = max(1, int(width[k] / w))
        if ncell[0] * ncell[1] * ncell[2] <= 4 * n + 64:
            break
        w *= 1.25
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    ntot = n0 * n1 * n2
    mst = np.zeros((nt, nt, 3), dtype=np.int64)
    full = np.zeros((nt, nt, 3), dtype=np.bool_)
    for a in range(nt):
        for b in range(nt):
            rr = amax[a] + amax[b] + tab[T_RCUT, a, b] + skin
            for k in range(3):
                cw = width[k] / ncell[k]
                mk = int(np.ceil(rr / cw + 1e-8))
                if mk < 1:
                    mk = 1
                mst[a, b, k] = mk
                full[a, b, k] = 2 * mk + 1 >= ncell[k]
    cid = np.empty((n, 3), dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    for p in prange(n):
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
        key[p] = typ[p] * ntot + (cid[p, 0] * n1 + cid[p, 1]) * n2 + cid[p, 2]
    cstart, order = counting_sort(key, nt * ntot)
    spos = np.empty((n, 4))
    for t in prange(n):
        q = order[t]
        spos[t, 0] = pos[q, 0]
        spos[t, 1] = pos[q, 1]
        spos[t, 2] = pos[q, 2]
        spos[t, 3] = radii[q]
    counts = np.empty(n, dtype=np.int64)
    scratch = np.empty(n * _SCRATCH, dtype=np.int64)
    for p in prange(n):
        counts[p] = _scan(p, scratch, p * _SCRATCH, _SCRATCH, pos, typ, radii, box, tab, skin, cid, ncell, full, mst,
                          cstart, order, present, spos)
    offs = np.zeros(n + 1, dtype=np.int64)
    for p in range(n):
        offs[p + 1] = offs[p] + counts[p]
    m = offs[n]
    out_i = np.empty(m, dtype=np.int64)
    out_j = np.empty(m, dtype=np.int64)
    for p in prange(n):
        o = offs[p]
        c = counts[p]
        if c <= _SCRATCH:
            for t in range(c):
                out_j[o + t] = scratch[p * _SCRATCH + t]
        else:
            _scan(p, out_j, o, c, pos, typ, radii, box, tab, skin, cid, ncell, full, mst, cstart, order, present, spos)
        for t in range(o, o + c):
            out_i[t] = p
    return out_i, out_j


# ---------------------------------------------------------------------- wrapping and Lees-Edwards
@njit(cache=True, inline="always")
def _wrap_one(p, pos, vel, image, Lx, Ly, Lz, xy, rate):
    # a blown-up particle (NaN, inf, or many boxes away) is left alone: the loops below would never end, and
    # run_steps stops on the displacement it reports (the caller raises SimulationError)
    if not (abs(pos[p, 0]) + abs(pos[p, 1]) + abs(pos[p, 2]) < 16.0 * (Lx + Ly + Lz)):
        return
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


@njit(cache=True, parallel=True)
def wrap_all(pos, vel, image, box, rate):
    """Wrap into the tilted box; crossing a y face shifts x by xy Ly and v_x by rate Ly (velocity remap)."""
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    for p in prange(pos.shape[0]):
        _wrap_one(p, pos, vel, image, Lx, Ly, Lz, xy, rate)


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


@njit(cache=True, parallel=True)
def _kick_drift_wrap(pos, vel, force, image, mass, disp, box, rate, dt):
    """First half kick, drift, wrap; returns the largest squared displacement since the last pair-list build."""
    Lx, Ly, Lz, xy = box[0], box[1], box[2], box[3]
    hdt = 0.5 * dt
    dmax2 = 0.0
    for p in prange(pos.shape[0]):
        im = hdt / mass[p]
        for k in range(3):
            vel[p, k] += im * force[p, k]
            d = dt * vel[p, k]
            pos[p, k] += d
            disp[p, k] += d
        d2 = disp[p, 0] ** 2 + disp[p, 1] ** 2 + disp[p, 2] ** 2
        _wrap_one(p, pos, vel, image, Lx, Ly, Lz, xy, rate)
        dmax2 = max(dmax2, d2)
    return dmax2


@njit(cache=True)
def compute_forces(pos, vel, typ, radii, zeta, pi, pj, box, tab, prm, rate, seed, step, force, virial):
    """Pair plus Langevin forces of the current configuration (the same arithmetic as inside :func:`run_steps`)."""
    return _forces(pos, vel, typ, radii, zeta, zeta, pi, pj, box, tab, prm, rate, seed, step, force, virial)


@njit(cache=True)
def run_steps(pos, vel, force, image, typ, radii, mass, zeta, pi, pj, disp, box, tab, prm, state, seed, step0,
              nsteps, skin, virial):
    """Advance ``nsteps`` velocity-Verlet steps in place.

    ``state`` = [strain, rate, strain_at_build, rebuilds, epot, flips]. The tilt grows at ``rate``; the velocities
    see the flow at ``rate * prm[P_LE]`` (1: Lees-Edwards remap, image velocity and implicit profile; 0: the
    authors' BoxShear, where only the box moves). Forces at entry must be those of the
    current configuration (from the previous step or :func:`compute_forces`). Returns the (possibly rebuilt)
    pair list. Each step: half kick + drift + wrap (parallel over particles), [pair-list rebuild], pair
    pass (parallel over blocks of finders), partner gather + Langevin + half kick (parallel over particles).
    """
    n = pos.shape[0]
    dt = prm[P_DT]
    kT = prm[P_KT]
    rate = state[1]
    # the velocities' view of the flow: rate (Lees-Edwards) or 0 (BoxShear: only the tilt moves, P_LE = 0)
    vrate = rate * prm[P_LE]
    Ly = box[1]
    pi, pj = _grouped(pi, pj)
    fstart, pstart, inc = pair_csr(pi, pj, n)
    pf = np.empty((pi.shape[0], 3))
    fself = np.empty((n, 3))
    blk = np.empty(((n + PARTICLE_BLOCK - 1) // PARTICLE_BLOCK, 7))
    for s in range(nsteps):
        step = step0 + s + 1
        if rate != 0.0:
            # the tilt moves before the wrap (the drift does not read the box); images flip with it
            state[0] += rate * dt
            box[3] += rate * dt
            if flip_tilt(image, box):
                state[5] += 1
        dmax2 = _kick_drift_wrap(pos, vel, force, image, mass, disp, box, vrate, dt)
        if not (dmax2 < 0.0625 * min(box[0], Ly, box[2]) ** 2):
            # unstable: a particle moved a quarter box since the last pair-list build (or to NaN); stop here,
            # the energy NaN tells the caller (SimulationError), before a pair list is built from such positions
            state[4] = np.nan
            return pi, pj
        if 2.0 * np.sqrt(dmax2) + abs(state[0] - state[2]) * Ly >= skin:
            pi, pj = build_pairs(pos, typ, radii, box, tab, skin)
            disp[:] = 0.0
            state[2] = state[0]
            state[3] += 1
            fstart, pstart, inc = pair_csr(pi, pj, n)
            pf = np.empty((pi.shape[0], 3))
        key = _step_key(seed, step)
        last = s == nsteps - 1
        _pair_pass(pos, vel, typ, radii, pj, fstart, box, tab, prm, key, vrate, pf, fself, blk, last)
        _finish(pstart, inc, pf, fself, force, pos, vel, zeta, mass, kT, dt, vrate, key, True)
        if last:
            state[4] = _sum_blocks(blk, virial)
    return pi, pj
