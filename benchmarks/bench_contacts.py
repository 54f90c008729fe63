"""Time contact-network construction against scipy cKDTree and freud.

Systems: bimodal (a = 1, 2; phi_S = phi_L = 0.1) random configurations at phi = 0.2 with
16k and 100k particles, in a cubic box (all methods) and a tilted box (gelnet, freud).
Ratios are from one run on the same machine. Usage::

    python benchmarks/bench_contacts.py [--quick] [--repeat 3]

gelnet's time includes the float64 gap test and building the sorted arrays and CSR
adjacency; cKDTree's and freud's include only their pair query plus a float64 gap
filter (what a user would write), so the ratios favour the peers.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import gelnet
from gelnet.errors import OverlapWarning
from gelnet.topology import contact_network


def bimodal_frame(n, *, tilt=(0.0, 0.0, 0.0), phi=0.2, seed=0):
    rng = np.random.default_rng(seed)
    # number fractions for equal volume fractions of radii 1 and 2: n_L / n_S = 1/8
    large = rng.random(n) < 1 / 9
    radii = np.where(large, 2.0, 1.0)
    volume = (4 / 3) * np.pi * np.sum(radii**3) / phi
    L = volume ** (1 / 3)
    box = gelnet.Box(L, L, L, *tilt)
    pos = box.cartesian(rng.random((n, 3)) - 0.5)
    return gelnet.Frame(pos, radii, box)


def best_of(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def ckdtree_pairs(frame, delta):
    from scipy.spatial import cKDTree

    box = frame.box
    L = np.array([box.Lx, box.Ly, box.Lz])
    pts = frame.positions + L / 2
    pts = np.mod(pts, L)
    tree = cKDTree(pts, boxsize=L)
    rcut = 2 * frame.radii.max() + delta
    pairs = tree.query_pairs(rcut, output_type="ndarray")
    v = box.minimum_image(frame.positions[pairs[:, 1]] - frame.positions[pairs[:, 0]])
    h = np.linalg.norm(v, axis=1) - frame.radii[pairs[:, 0]] - frame.radii[pairs[:, 1]]
    return int((h <= delta).sum())


def freud_pairs(frame, delta):
    import freud

    box = frame.box
    fbox = freud.box.Box(box.Lx, box.Ly, box.Lz, box.xy, box.xz, box.yz)
    pts = frame.positions.astype(np.float32)
    rcut = 2 * frame.radii.max() + delta
    nq = freud.locality.AABBQuery(fbox, pts)
    nl = nq.query(pts, dict(r_max=float(rcut), exclude_ii=True)).toNeighborList()
    i, j = nl.query_point_indices, nl.point_indices
    keep = i < j
    i, j = i[keep], j[keep]
    v = box.minimum_image(frame.positions[j] - frame.positions[i])
    h = np.linalg.norm(v, axis=1) - frame.radii[i] - frame.radii[j]
    return int((h <= delta).sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="16k only")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    delta = 0.05
    sizes = [16_000] if args.quick else [16_000, 100_000]
    # compile once outside the timings
    contact_network(bimodal_frame(500), delta=delta)
    rows = []
    for n in sizes:
        for label, tilt in (("cubic", (0, 0, 0)), ("tilted", (0.4, -0.2, 0.3))):
            frame = bimodal_frame(n, tilt=tilt)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OverlapWarning)
                t_cell, net = best_of(lambda: contact_network(frame, delta=delta), args.repeat)
            row = {"N": n, "box": label, "bonds": net.n_bonds, "gelnet cell (s)": t_cell}
            if label == "cubic":
                t_kd, nb = best_of(lambda: ckdtree_pairs(frame, delta), args.repeat)
                assert nb == net.n_bonds, (nb, net.n_bonds)
                row["cKDTree (s)"] = t_kd
            try:
                t_fr, nb = best_of(lambda: freud_pairs(frame, delta), args.repeat)
                row["freud AABB (s)"] = t_fr
                row["freud bonds"] = nb
            except ImportError:
                pass
            rows.append(row)
    cols = ["N", "box", "bonds", "gelnet cell (s)", "cKDTree (s)", "freud AABB (s)", "cKDTree / gelnet", "freud / gelnet", "freud bonds"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        if "cKDTree (s)" in r:
            r["cKDTree / gelnet"] = r["cKDTree (s)"] / r["gelnet cell (s)"]
        if "freud AABB (s)" in r:
            r["freud / gelnet"] = r["freud AABB (s)"] / r["gelnet cell (s)"]
        cells = []
        for c in cols:
            v = r.get(c, "")
            cells.append(f"{v:.3f}" if isinstance(v, float) else str(v))
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
