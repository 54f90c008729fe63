"""Make the small reference files in tests/data (run from anywhere: ``python tests/data/make_data.py``).

Every file holds the same analytic system so that tests can recompute what they must read:

* a 3 x 3 x 3 lattice at fractional coordinates s = (i + 1/2)/3 - 1/2 in the HOOMD box
  [6, 6, 6, xy, 0.1, -0.2] (xy = 0.5 in frame 0, 0.6 in frame 1), particle p = 9 i + 3 j + k;
* type "S" (diameter 1) where i + j + k is even, "L" (diameter 2) where it is odd;
* GSD only: five solvent particles "W" (diameter 0.5) appended at s = (k/5 - 0.4, 0.1, 0.1), and
  log/particles/id = 100 + index, log/strain = [0.0, 0.1];
* positions of frame 1 = the same fractional coordinates in the sheared box.

The writers are independent of gelnet: gsd.hoomd (single precision, as HOOMD-blue writes), pandas
(trackpy and TrackMate CSV) and plain text (LAMMPS data).
"""

from __future__ import annotations

import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
BOX = (6.0, 6.0, 6.0, 0.5, 0.1, -0.2)


def box_matrix(Lx, Ly, Lz, xy, xz, yz):
    return np.array([[Lx, xy * Ly, xz * Lz], [0.0, Ly, yz * Lz], [0.0, 0.0, Lz]])


def lattice():
    g = (np.arange(3) + 0.5) / 3 - 0.5
    s = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    ijk = np.stack(np.meshgrid(np.arange(3), np.arange(3), np.arange(3), indexing="ij"), -1).reshape(-1, 3)
    typeid = ijk.sum(1) % 2  # 0 = S, 1 = L
    return s, typeid


def frames():
    s, typeid = lattice()
    out = []
    for k, xy in enumerate((0.5, 0.6)):
        box = (*BOX[:3], xy, *BOX[4:])
        out.append((box, s @ box_matrix(*box).T, typeid, 0.1 * k))
    return out


def write_gsd(path):
    import gsd.hoomd

    ws = np.array([[k / 5 - 0.4, 0.1, 0.1] for k in range(5)])
    with gsd.hoomd.open(path, "w") as f:
        for step, (box, pos, typeid, strain) in enumerate(frames()):
            g = gsd.hoomd.Frame()
            g.configuration.step = 1000 * step
            g.configuration.box = list(box)
            n = len(pos) + len(ws)
            g.particles.N = n
            g.particles.types = ["S", "L", "W"]
            g.particles.typeid = np.concatenate([typeid, np.full(len(ws), 2)])
            g.particles.position = np.concatenate([pos, ws @ box_matrix(*box).T])
            g.particles.diameter = np.concatenate([np.where(typeid, 2.0, 1.0), np.full(len(ws), 0.5)])
            g.log["particles/id"] = 100 + np.arange(n)
            g.log["strain"] = [strain]
            f.append(g)


def write_trackpy(path):
    import pandas as pd

    rows = []
    for t, (box, pos, typeid, _) in enumerate(frames()):
        rows.append(pd.DataFrame({"y": pos[:, 1], "x": pos[:, 0], "z": pos[:, 2], "mass": 10.0, "size": 1.2,
                                  "ecc": 0.0, "signal": 5.0, "raw_mass": 12.0, "ep": 0.01, "frame": t,
                                  "particle": np.arange(len(pos))}))
    pd.concat(rows).to_csv(path, index=False, float_format="%.10f")


def write_trackmate(path):
    import pandas as pd

    box, pos, typeid, _ = frames()[0]
    df = pd.DataFrame({"LABEL": [f"ID{p}" for p in range(len(pos))], "ID": np.arange(len(pos)) + 500,
                       "TRACK_ID": np.arange(len(pos)), "QUALITY": 1.0, "POSITION_X": pos[:, 0],
                       "POSITION_Y": pos[:, 1], "POSITION_Z": pos[:, 2], "POSITION_T": 0.0, "FRAME": 0,
                       "RADIUS": np.where(typeid, 1.0, 0.5)})
    head = pd.DataFrame([
        ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "Z", "T", "Frame", "Radius"],
        ["Label", "Spot ID", "Track ID", "Quality", "X", "Y", "Z", "T", "Frame", "R"],
        ["", "", "", "(quality)", "(micron)", "(micron)", "(micron)", "(sec)", "", "(micron)"],
    ], columns=df.columns)
    pd.concat([head, df.astype(object)]).to_csv(path, index=False, float_format="%.10f")


def write_lammps_data(path):
    box, pos, typeid, _ = frames()[0]
    m = box_matrix(*box)
    lo = -m.sum(axis=1) / 2
    Lx, Ly, Lz, xy, xz, yz = box
    lines = ["LAMMPS data file: gelnet tests/data (3x3x3 lattice, tilted box)", "", f"{len(pos)} atoms",
             "2 atom types", "", f"{lo[0]:.10f} {lo[0] + Lx:.10f} xlo xhi", f"{lo[1]:.10f} {lo[1] + Ly:.10f} ylo yhi",
             f"{lo[2]:.10f} {lo[2] + Lz:.10f} zlo zhi", f"{xy * Ly:.10f} {xz * Lz:.10f} {yz * Lz:.10f} xy xz yz", "",
             "Masses", "", "1 1.0", "2 8.0", "", "Atoms # atomic", ""]
    lines += [f"{p + 1} {typeid[p] + 1} {x:.10f} {y:.10f} {z:.10f}" for p, (x, y, z) in enumerate(pos)]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def main():
    write_gsd(os.path.join(HERE, "lattice_tilted.gsd"))
    write_trackpy(os.path.join(HERE, "lattice_trackpy.csv"))
    write_trackmate(os.path.join(HERE, "lattice_trackmate_spots.csv"))
    write_lammps_data(os.path.join(HERE, "lattice_tilted.data"))


if __name__ == "__main__":
    main()
