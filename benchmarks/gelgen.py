"""Gel-like test networks: sticky tetrahedral aggregation of spheres in a periodic box.

Until the embedded simulation produces real gels, the benchmarks use this generator.
It is documented here so that numbers measured on it can be interpreted.

Model ("sticky face aggregation")
---------------------------------
1. Radii: bimodal like the paper (a_S = 1, a_L = ``ratio``; the large particles hold
   ``large_fraction`` of the solid volume), or monomodal with ``large_fraction=0``.
   The cubic box edge follows from the solid volume fraction ``phi``.
2. ``n_seeds`` seed triangles (three mutually touching spheres) are placed at random.
3. Growth: repeatedly pick an open *face* (three mutually touching particles), put a
   new sphere at one of the two points touching all three (random side), and keep it
   if it overlaps nobody; it then opens three new faces. A face that cannot take a
   sphere on either side is closed. With probability ``1 - branch`` the face is drawn
   from the ``window`` most recently opened faces (a growing tip, which makes strands
   a few particles thick); otherwise from all open faces (branching, thickening).
4. Each new sphere makes three exact contacts, so the mean coordination is ≈ 6, plus
   the contacts that strands make when they meet; the contact network is then taken
   with gelnet's ``contact_network`` (gap <= ``delta``).

The result looks like a gel at the level the topology benchmarks care about: strands
of tetrahedra (many 4-cliques), branching, junctions where strands meet, and a heavy
tail of edge betweenness on the few bonds joining strands. It is not a physical
simulation (no diffusion, no restructuring). Cost: ≈ 0.1 s for 16k particles once
compiled (the numba kernel is cached on disk).

Usage::

    from gelgen import gel_frame
    frame = gel_frame(16000, seed=1)          # gelnet.Frame
    net = gelnet.topology.contact_network(frame, delta=0.05)
"""

from __future__ import annotations

import numpy as np

import gelnet

__all__ = ["gel_frame", "gel_network"]

import numba as nb  # noqa: E402


@nb.njit(cache=True, nogil=True)
def _rand(state):
    # splitmix64 -> uniform in [0, 1)
    state[0] += np.uint64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)

@nb.njit(cache=True, nogil=True)
def _mi(d, L):
    for k in range(3):
        d[k] -= L * np.rint(d[k] / L)

@nb.njit(cache=True, nogil=True)
def _cell(x, L, nc):
    c = np.empty(3, np.int64)
    for k in range(3):
        u = x[k] / L
        u -= np.floor(u)
        ck = np.int64(u * nc)
        c[k] = min(max(ck, 0), nc - 1)
    return c

@nb.njit(cache=True, nogil=True)
def _free(x, a, pos, rad, head, nxt, L, nc):
    c = _cell(x, L, nc)
    d = np.empty(3)
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            for dz in range(-1, 2):
                cx = (c[0] + dx) % nc
                cy = (c[1] + dy) % nc
                cz = (c[2] + dz) % nc
                q = head[(cx * nc + cy) * nc + cz]
                while q >= 0:
                    for k in range(3):
                        d[k] = pos[q, k] - x[k]
                    _mi(d, L)
                    r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                    s = rad[q] + a - 1e-9
                    if r2 < s * s:
                        return False
                    q = nxt[q]
    return True

@nb.njit(cache=True, nogil=True)
def _insert(p, pos, head, nxt, L, nc):
    c = _cell(pos[p], L, nc)
    cid = (c[0] * nc + c[1]) * nc + c[2]
    nxt[p] = head[cid]
    head[cid] = p

@nb.njit(cache=True, nogil=True)
def _apex(p1, p2, p3, d1, d2, d3, side, out):
    # the point at distances d1, d2, d3 from p1, p2, p3 (p2, p3 already unwrapped near p1)
    ex = p2 - p1
    dd = np.sqrt(np.sum(ex * ex))
    ex = ex / dd
    v3 = p3 - p1
    ii = np.sum(ex * v3)
    ey = v3 - ii * ex
    ny = np.sqrt(np.sum(ey * ey))
    if ny < 1e-12:
        return False
    ey = ey / ny
    jj = np.sum(ey * v3)
    ez = np.array([ex[1] * ey[2] - ex[2] * ey[1], ex[2] * ey[0] - ex[0] * ey[2], ex[0] * ey[1] - ex[1] * ey[0]])
    x = (d1 * d1 - d2 * d2 + dd * dd) / (2 * dd)
    y = (d1 * d1 - d3 * d3 + ii * ii + jj * jj) / (2 * jj) - ii * x / jj
    z2 = d1 * d1 - x * x - y * y
    if z2 <= 0:
        return False
    z = np.sqrt(z2) * side
    for k in range(3):
        out[k] = p1[k] + x * ex[k] + y * ey[k] + z * ez[k]
    return True

@nb.njit(cache=True, nogil=True)
def grow(rad, L, n_seeds, window, branch, p_face, seed):
    n = len(rad)
    state = np.array([np.uint64(seed)], dtype=np.uint64)
    amax = rad.max()
    nc = max(3, int(L / (2 * amax + 1e-9)))
    head = np.full(nc * nc * nc, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    pos = np.zeros((n, 3))
    faces = np.empty((3 * n + 3, 3), np.int64)
    nf = 0
    placed = 0
    x = np.empty(3)
    tries = 0
    # seed triangles
    while placed + 3 <= n and placed < 3 * n_seeds and tries < 1000 * n_seeds:
        tries += 1
        a0, a1, a2 = rad[placed], rad[placed + 1], rad[placed + 2]
        c0 = np.array([_rand(state) * L, _rand(state) * L, _rand(state) * L])
        u = np.array([_rand(state) - 0.5, _rand(state) - 0.5, _rand(state) - 0.5])
        u /= np.sqrt(np.sum(u * u))
        c1 = c0 + (a0 + a1) * u
        w = np.array([_rand(state) - 0.5, _rand(state) - 0.5, _rand(state) - 0.5])
        w -= np.sum(w * u) * u
        w /= np.sqrt(np.sum(w * w))
        # third sphere touching both: in the plane (u, w)
        d01 = a0 + a1
        d02 = a0 + a2
        d12 = a1 + a2
        xx = (d02 * d02 - d12 * d12 + d01 * d01) / (2 * d01)
        yy = np.sqrt(max(d02 * d02 - xx * xx, 0.0))
        c2 = c0 + xx * u + yy * w
        if not (_free(c0, a0, pos, rad, head, nxt, L, nc) and _free(c1, a1, pos, rad, head, nxt, L, nc)
                and _free(c2, a2, pos, rad, head, nxt, L, nc)):
            continue
        for q, c in ((placed, c0), (placed + 1, c1), (placed + 2, c2)):
            for k in range(3):
                pos[q, k] = c[k] - L * np.floor(c[k] / L)
            _insert(q, pos, head, nxt, L, nc)
        faces[nf, 0] = placed
        faces[nf, 1] = placed + 1
        faces[nf, 2] = placed + 2
        nf += 1
        placed += 3
    d = np.empty(3)
    p2 = np.empty(3)
    p3 = np.empty(3)
    while placed < n and nf > 0:
        if _rand(state) < branch:
            f = int(_rand(state) * nf)
        else:
            f = nf - 1 - int(_rand(state) * min(window, nf))
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        a = rad[placed]
        p1 = pos[i0]
        for k in range(3):
            d[k] = pos[i1, k] - p1[k]
        _mi(d, L)
        p2[:] = p1 + d
        for k in range(3):
            d[k] = pos[i2, k] - p1[k]
        _mi(d, L)
        p3[:] = p1 + d
        side = 1.0 if _rand(state) < 0.5 else -1.0
        ok = False
        if _rand(state) < p_face:
            # touch all three: a new tetrahedron
            for attempt in range(2):
                if _apex(p1, p2, p3, rad[i0] + a, rad[i1] + a, rad[i2] + a, side, x):
                    if _free(x, a, pos, rad, head, nxt, L, nc):
                        ok = True
                        break
                side = -side
            if not ok:
                faces[f] = faces[nf - 1]
                nf -= 1
                continue
            for k in range(3):
                pos[placed, k] = x[k] - L * np.floor(x[k] / L)
            _insert(placed, pos, head, nxt, L, nc)
            for (u0, u1) in ((i0, i1), (i1, i2), (i0, i2)):
                faces[nf, 0] = u0
                faces[nf, 1] = u1
                faces[nf, 2] = placed
                nf += 1
        else:
            # touch only the face's first edge (i0, i1), at a random angle around it
            for attempt in range(4):
                e = int(_rand(state) * 3)
                j0 = i0 if e < 2 else i1
                j1 = i1 if e == 0 else i2
                q0 = p1 if j0 == i0 else p2
                q1 = p2 if j1 == i1 else p3
                ax = q1 - q0
                dd = np.sqrt(np.sum(ax * ax))
                ax = ax / dd
                r0 = rad[j0] + a
                r1 = rad[j1] + a
                t = (r0 * r0 - r1 * r1 + dd * dd) / (2 * dd)
                h2 = r0 * r0 - t * t
                if h2 <= 0:
                    continue
                w = np.array([_rand(state) - 0.5, _rand(state) - 0.5, _rand(state) - 0.5])
                w -= np.sum(w * ax) * ax
                nw = np.sqrt(np.sum(w * w))
                if nw < 1e-9:
                    continue
                for k in range(3):
                    x[k] = q0[k] + t * ax[k] + np.sqrt(h2) * w[k] / nw
                if _free(x, a, pos, rad, head, nxt, L, nc):
                    ok = True
                    break
            if not ok:
                continue
            for k in range(3):
                pos[placed, k] = x[k] - L * np.floor(x[k] / L)
            _insert(placed, pos, head, nxt, L, nc)
            faces[nf, 0] = j0
            faces[nf, 1] = j1
            faces[nf, 2] = placed
            nf += 1
        placed += 1
    return pos[:placed]


def _kernel():
    return grow


def gel_frame(
    n: int,
    *,
    phi: float = 0.2,
    ratio: float = 2.0,
    large_fraction: float = 0.5,
    n_seeds: int | None = None,
    window: int = 24,
    branch: float = 0.05,
    p_face: float = 0.85,
    seed: int = 0,
) -> gelnet.Frame:
    """A gel-like configuration of ``n`` spheres (see the module docstring for the model).

    Parameters
    ----------
    n : int
        Number of particles (the growth stops early only if every face closes; then
        fewer are returned).
    phi : float
        Solid volume fraction; sets the cubic box edge.
    ratio, large_fraction : float
        Large/small radius ratio and the fraction of the solid volume held by large
        particles (0 gives a monomodal gel of radius 1).
    n_seeds : int, optional
        Number of seed triangles (default 1: one aggregate, so the network is connected).
    window, branch : int, float
        Tip growth window (faces) and branching probability.
    seed : int
        Seeds everything (radii, seeds, growth).
    """
    rng = np.random.default_rng(seed)
    if large_fraction > 0:
        # number fraction of large particles from their volume share
        x = large_fraction / ratio**3 / (large_fraction / ratio**3 + (1 - large_fraction))
        rad = np.where(rng.random(n) < x, float(ratio), 1.0)
    else:
        rad = np.ones(n)
    L = float((np.sum(4.0 / 3.0 * np.pi * rad**3) / phi) ** (1.0 / 3.0))
    n_seeds = 1 if n_seeds is None else int(n_seeds)
    pos = _kernel()(rad, L, n_seeds, int(window), float(branch), float(p_face), int(rng.integers(2**62)))
    m = len(pos)
    typeid = (rad[:m] > 1.0).astype(np.int64)
    return gelnet.Frame(pos, rad[:m], gelnet.Box.cube(L), typeid=typeid, types=("S", "L"))


def gel_network(n: int, *, delta: float = 0.05, seed: int = 0, **options):
    """``contact_network(gel_frame(n, seed=seed, **options), delta=delta)``."""
    return gelnet.topology.contact_network(gel_frame(n, seed=seed, **options), delta=delta)


if __name__ == "__main__":  # pragma: no cover
    import time

    for n in (2000, 8000, 16000):
        t0 = time.perf_counter()
        net = gel_network(n, seed=1)
        z = 2 * net.n_bonds / net.n_particles
        ncomp = len(np.unique(net.components()))
        print(f"N={net.n_particles} bonds={net.n_bonds} z={z:.2f} components={ncomp} ({time.perf_counter() - t0:.2f} s)")
