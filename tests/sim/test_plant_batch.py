"""Batch simulation: determinism, the resumable single-run simulator, stalls, the paper's scenario space."""

import numba
import numpy as np
import pytest
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError


def test_same_seed_bit_identical_whatever_the_threads_or_batch():
    sc = S.validation_test_set(seed=3, n_runs=8)
    a = plant.simulate_batch(sc.table)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        b = plant.simulate_batch(sc.table)
    finally:
        numba.set_num_threads(threads)
    c = plant.simulate_batch(sc.table[5:7])  # a run does not depend on its neighbours
    for name in ("y1", "y2", "theta"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
        assert np.array_equal(getattr(a, name)[5:7], getattr(c, name))


def test_seeds_change_the_noise():
    a = plant.simulate_batch(S.named("fig3-healthy", seed=0).table)
    b = plant.simulate_batch(S.named("fig3-healthy", seed=1).table)
    assert not np.array_equal(a.y2, b.y2)
    assert abs(a.y2.mean() - b.y2.mean()) < 1.0


def test_simulator_blocks_equal_the_batch():
    sc = S.named("fig3-faulty")
    b = plant.simulate_batch(sc.table, keep_truth=True, t_keep=0.0)
    sim = plant.Simulator(sc.table[0])
    parts = [sim.advance(n) for n in (1, 399, 1000, 22600)]
    y1 = np.concatenate([p["y1"] for p in parts])
    tfd = np.concatenate([p["tfd"] for p in parts])
    assert np.array_equal(y1, b.y1[0])
    assert np.array_equal(tfd, b.tfd[0])
    assert sim.k == 24000 and sim.t == pytest.approx(120.0)


def test_simulator_runtime_injection_matches_a_scheduled_fault():
    scheduled = S.from_args(cold=0.5, valve_fault_at=10.0, duration=20.0)
    b = plant.simulate_batch(scheduled.table, t_keep=0.0)
    sim = plant.Simulator(S.from_args(cold=0.5, duration=20.0).table[0])
    first = sim.advance(2000)
    sim.set_valve_fault(True)
    second = sim.advance(2000)
    assert np.array_equal(np.concatenate([first["theta"], second["theta"]]), b.theta[0])


def test_runtime_load_moves_pressure_and_command():
    sim = plant.Simulator(S.from_args(cold=0.0, noise=0.0, duration=60.0).table[0])
    before = sim.advance(2000)
    sim.set_load(10.0)
    after = sim.advance(2000)
    assert after["load"][-1] == 10.0
    assert after["pm"][-200:].mean() - before["pm"][-200:].mean() == pytest.approx(2.878, rel=0.02)


def test_stall_is_reported():
    sc = S.from_args(cold=0.0, noise=0.0, duration=10.0, load_pulses=[(3.0, 10.0)], load_nm=30.0)
    b = plant.simulate_batch(sc.table)
    assert b.stalled[0] and 3.0 < b.stall_t[0] < 4.0
    ok = plant.simulate_batch(S.from_args(cold=0.0, duration=10.0).table)
    assert not ok.stalled[0]


def test_whole_validation_test_set_no_stall_and_model_validity():
    sc = S.validation_test_set(seed=0, n_runs=2000)
    # every run, a slice of 250 at a time (the runs are independent, bit-identical whatever the batch: the first
    # test): the truth of all 2000 at once is 1.9 GB, whose allocation took more time than the simulation
    stalled, theta, pm, n = [], [], [], []
    for i in range(0, len(sc.table), 250):
        b = plant.simulate_batch(sc.table[i : i + 250], keep_truth=True)
        stalled.append(b.stalled.any())
        theta.append(b.theta.max())
        pm.append(b.pm.max())
        n.append(b.n.max())
    assert len(stalled) == 8 and not any(stalled)
    assert max(theta) < 15.0
    assert max(pm) < 52.7  # choked throttle flow holds below 0.528 P0
    assert max(n) < 1400.0  # the simulator's stated validity range


def test_mixed_durations_rejected():
    tab = np.vstack([S.from_args(duration=10.0).table, S.from_args(duration=20.0).table])
    with pytest.raises(ConfigError, match="duration"):
        plant.simulate_batch(tab)
