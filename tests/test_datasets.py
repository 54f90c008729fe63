"""gelnet.datasets: the shipped demo gel is what the current demo scene makes, and a real gel."""

import gsd.hoomd
import numpy as np

import gelnet
import gelnet.sim as gs
from gelnet.datasets import demo_gel, demo_gel_info


def test_demo_gel_is_the_current_demo_scene():
    info = demo_gel_info()
    scene = gs.load_scene("demo")
    # changing the demo scene without re-making the data (tools/make_demo_gel.py) fails here
    assert info["run_id"] == scene.run_id
    assert gs.Scene.from_dict(info["scene"]).run_id == scene.run_id
    total = sum(s.n_steps for s in gs.stages(scene))
    assert info["step"] == total
    frame = demo_gel()
    assert frame.n_particles == info["particles"] == scene.system.n_small + scene.system.n_large
    assert frame.step == total and frame.strain == 0.0
    np.testing.assert_allclose([frame.box.Lx, frame.box.Ly, frame.box.Lz], [scene.system.L] * 3)
    radii, counts = np.unique(frame.radii, return_counts=True)
    np.testing.assert_array_equal(radii, [scene.system.a_small, scene.system.a_large])
    np.testing.assert_array_equal(counts, [scene.system.n_small, scene.system.n_large])


def test_demo_gel_file_is_hoomd_schema():
    path = demo_gel(as_path=True)
    with gsd.hoomd.open(str(path)) as t:
        assert len(t) == 1
        snap = t[0]
    assert snap.particles.types == ["S", "L"]
    np.testing.assert_allclose(snap.particles.diameter / 2, demo_gel().radii, rtol=0)
    assert "md/compute/ThermodynamicQuantities/pressure_tensor" in snap.log
    f = gelnet.io.read_frame(path)
    np.testing.assert_array_equal(f.positions, demo_gel().positions)


def test_demo_gel_is_a_percolating_gel():
    frame = demo_gel()
    s = gs.gel_summary(frame, delta=0.05)
    # issue 7's demo contract: percolates with mean coordination 4-8
    assert s.percolation_dimension == 3
    assert 4 <= s.mean_coordination <= 8
    assert s.largest_cluster_fraction > 0.95
    # bonds sit in the Morse well held off overlap by the contact term (kappa a_S = 60: well width ~ 0.017)
    net = gelnet.topology.contact_network(frame, delta=0.05)
    assert np.median(net.h) < 0.01 and net.h.min() > -0.001
