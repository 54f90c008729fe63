"""The kernel warm-up that ``gelnet demo`` runs beside its simulation."""

import sys

import numpy as np
import pytest

import gelnet
from gelnet import _warmup
from gelnet.topology import contact_network


def _bond_set(net, ids):
    return {tuple(sorted((int(ids[a]), int(ids[b])))) for a, b in zip(net.i, net.j)}


def test_fragment_is_the_induced_subgraph_of_the_demo_gel():
    gel = gelnet.datasets.demo_gel()
    small = _warmup.fragment(gel, side=25.0, gap=4.2)
    assert 100 < small.n_particles < gel.n_particles
    assert small.box.Lx == small.box.Ly == small.box.Lz == 25.0
    # independent reference: the demo gel's own bonds among the kept particles (none crosses the new faces)
    full = contact_network(gel, delta=0.05)
    kept = set(small.ids.tolist())
    want = {b for b in _bond_set(full, gel.ids) if b[0] in kept and b[1] in kept}
    assert _bond_set(contact_network(small, delta=0.05), small.ids) == want
    # across the new periodic faces no pair comes within the gap
    d = small.positions[:, None, :] - small.positions[None, :, :]
    wrapped = np.abs(d - 25.0 * np.rint(d / 25.0))
    across = np.any(np.abs(d) > 12.5, axis=2)
    assert np.linalg.norm(wrapped, axis=2)[across].min() >= 4.2 - 1e-9


def test_start_respects_the_opt_out(monkeypatch):
    monkeypatch.setenv("GELNET_NO_WARMUP", "1")
    assert _warmup.start() is None


def test_start_survives_a_missing_interpreter(monkeypatch):
    monkeypatch.delenv("GELNET_NO_WARMUP", raising=False)
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    assert _warmup.start() is None


def test_warm_runs_every_stage(monkeypatch):
    # the side process swallows errors (the real run then compiles for itself): check here that it has none
    calls = {}
    from gelnet import analysis

    real = analysis.analyze

    def spy(*args, **kw):
        a = real(*args, **kw)
        calls["analysis"] = a
        return a

    monkeypatch.setattr(analysis, "analyze", spy)
    _warmup.warm()
    a = calls["analysis"]
    assert set(a.timings) >= {"quench", "contacts", "tetrahedra", "ebc", "clusters", "modulus"}
    assert not a.unavailable
    assert (a.bond_table["bridge"] != "none").any()


@pytest.mark.slow
def test_side_process_exits_cleanly():
    proc = _warmup.start()
    assert proc is not None and proc.wait(timeout=600) == 0
