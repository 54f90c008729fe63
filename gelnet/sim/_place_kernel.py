"""numba cell-list kernel of random sequential addition (imported lazily by _placement)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def rsa_numba(out, radii, placed, trials, L, min_gap, max_attempts, attempts):
    """Same contract as _placement._rsa_python: consume trials in order; return (placed, used, attempts)."""
    n = radii.shape[0]
    amax = radii[0] if n else 1.0  # sorted, largest first
    rc = 2.0 * amax + min_gap
    nc = max(1, int(L / rc))
    ntot = nc * nc * nc
    # linked cells rebuilt from the particles already placed
    head = -np.ones(ntot, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)

    def cell_of(x, y, z):
        cx = int((x / L + 0.5) * nc) % nc
        cy = int((y / L + 0.5) * nc) % nc
        cz = int((z / L + 0.5) * nc) % nc
        return cx, cy, cz

    for p in range(placed):
        cx, cy, cz = cell_of(out[p, 0], out[p, 1], out[p, 2])
        c = (cx * nc + cy) * nc + cz
        nxt[p] = head[c]
        head[c] = p
    used = 0
    span = 1 if nc >= 3 else 0
    for t in range(trials.shape[0]):
        if placed == n or attempts >= max_attempts:
            break
        used += 1
        x, y, z = trials[t, 0], trials[t, 1], trials[t, 2]
        ai = radii[placed]
        cx, cy, cz = cell_of(x, y, z)
        ok = True
        if nc >= 3:
            for a in range(-span, span + 1):
                if not ok:
                    break
                for b in range(-span, span + 1):
                    if not ok:
                        break
                    for e in range(-span, span + 1):
                        c = (((cx + a) % nc) * nc + (cy + b) % nc) * nc + (cz + e) % nc
                        q = head[c]
                        while q >= 0:
                            dx = out[q, 0] - x
                            dy = out[q, 1] - y
                            dz = out[q, 2] - z
                            dx -= L * np.rint(dx / L)
                            dy -= L * np.rint(dy / L)
                            dz -= L * np.rint(dz / L)
                            if np.sqrt(dx * dx + dy * dy + dz * dz) - radii[q] - ai < min_gap:
                                ok = False
                                break
                            q = nxt[q]
                        if not ok:
                            break
        else:
            for q in range(placed):
                dx = out[q, 0] - x
                dy = out[q, 1] - y
                dz = out[q, 2] - z
                dx -= L * np.rint(dx / L)
                dy -= L * np.rint(dy / L)
                dz -= L * np.rint(dz / L)
                if np.sqrt(dx * dx + dy * dy + dz * dz) - radii[q] - ai < min_gap:
                    ok = False
                    break
        if ok:
            out[placed, 0] = x
            out[placed, 1] = y
            out[placed, 2] = z
            c = (cx * nc + cy) * nc + cz
            nxt[placed] = head[c]
            head[c] = placed
            placed += 1
            attempts = 0
        else:
            attempts += 1
    return placed, used, attempts
