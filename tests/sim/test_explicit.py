"""The explicit CM-DPD fidelity: a DPD fluid holds kT and conserves momentum."""

import gsd.hoomd
import numpy as np
import pytest

import gelnet.sim as gs


def _fluid(seed, **extra):
    d = {
        "name": "dpd", "fidelity": "explicit",
        # one colloid of radius 0.5 in ~1,000 DPD beads
        "system": {"L": 7.0, "phi": 0.0016, "large_fraction": 0.0, "a_small": 0.5, "solvent": True},
        "interactions": {"dpd": True, "lubrication": True},
        # beads start on a jittered lattice near the fluid's energy; equilibration adds a Langevin bath
        "protocol": {"seed": seed % 2**31, "equilibrate": 2.0, "gelate": 1.0},
        "output": {"frame_period": 50, "log_period": 100, "checkpoint_period": 100000},
    }
    for k, v in extra.items():
        d[k].update(v)
    return gs.Scene.from_dict(d)


def _solvent_kT(res):
    with gsd.hoomd.open(str(res.trajectory)) as t:
        frames = list(t)
    m = frames[0].particles.mass.astype(float)
    w = frames[0].particles.typeid == 2
    late = [f for f in frames if f.log["gelnet/stage"][0] == 1]
    return np.mean([np.mean(m[w, None] * f.particles.velocity[w].astype(float) ** 2) for f in late]), w.sum()


def _momentum_is_conserved(res):
    # pairwise forces with symmetric noise, no Langevin after equilibration: momentum is constant to rounding
    with gsd.hoomd.open(str(res.log)) as t:
        p = np.array([f.log["gelnet/momentum"] for f in t if f.log["gelnet/stage"][0] == 1])
        ke = np.array([f.log["md/compute/ThermodynamicQuantities/kinetic_temperature"][0] for f in t])
    scale = np.sqrt(3000 * ke.max())  # ~ sqrt(N m kT): thermal momentum scale
    assert len(p) >= 5
    assert np.abs(p - p[0]).max() < 1e-10 * scale


def test_dpd_fluid_holds_kT_and_conserves_momentum(tmp_path, seed):
    sc = _fluid(seed)
    assert sc.system.n_colloids == 1
    res = gs.run(sc, out=tmp_path / "dpd")
    kT, nw = _solvent_kT(res)
    assert nw == pytest.approx(3 * (7.0**3 - 4 / 3 * np.pi / 8), abs=1)
    # ~1,000 beads over 1 time unit right after equilibration: measured over 42 seeds 0.1008 +- 0.0018, extremes
    # 0.0969 and 0.1061 (the global kinetic energy decorrelates in ~1 time unit; CI drew the 0.1061 seed at the 6 %
    # bound this test had); 9 % is 5 sigma. The 1 % test (20 time units) is slow.
    assert kT == pytest.approx(0.1, rel=0.09)
    _momentum_is_conserved(res)


@pytest.mark.slow
def test_dpd_fluid_holds_kT_within_one_percent(tmp_path, seed):
    sc = _fluid(seed, system={"L": 9.0, "phi": 0.0016 * 343 / 729}, protocol={"equilibrate": 1.0, "gelate": 20.0})
    res = gs.run(sc, out=tmp_path / "dpd")
    kT, _ = _solvent_kT(res)
    assert kT == pytest.approx(0.1, rel=0.01)
    _momentum_is_conserved(res)


def test_explicit_shear_gives_linear_profile_and_positive_stress(tmp_path, seed):
    sc = _fluid(seed, protocol={"equilibrate": 0.5, "gelate": 0.1, "shear": {"strain": 1.0, "rate": 1.0}},
                output={"shear_frame_period": 20, "shear_log_period": 20})
    res = gs.run(sc, out=tmp_path / "dpd")
    with gsd.hoomd.open(str(res.trajectory)) as t:
        frames = [f for f in t if f.log["gelnet/strain"][0] > 0.3]
    y = np.concatenate([f.particles.position[:, 1] for f in frames]).astype(float)
    vx = np.concatenate([f.particles.velocity[:, 0] for f in frames]).astype(float)
    assert np.polyfit(y, vx, 1)[0] == pytest.approx(1.0, rel=0.1)
    with gsd.hoomd.open(str(res.log)) as t:
        s = np.array([f.log["gelnet/shear_stress"][0] for f in t if f.log["gelnet/strain"][0] > 0.3])
    # DPD fluid viscosity ~0.32 (Groot-Warren): sigma_xy = eta * rate; 4 seeds gave 0.22-0.34 (+- ~0.06 each)
    assert 0.05 < s.mean() < 0.7
