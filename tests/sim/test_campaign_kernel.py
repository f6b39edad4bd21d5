"""The campaign's fused simulate+detect kernel gives the alarms of the benchmark's batch loops (the same core
step functions on the same runs) for all three methods, and the fault estimator's estimates, on one thread and
on several alike; a method left out changes nothing in the others."""

from __future__ import annotations

import numpy as np
from idlemon.simbench import eval_lda as EL
from idlemon.simbench import fdi_estimator, fdi_model, plant
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import scenarios as S
from idlemon.simbench.campaign import kernel as K


def test_fused_kernel_matches_the_batch_loops():
    tab = S.validation_test_set(seed=3, n_runs=24).table
    cals = K.monitor_cals()
    serial = K.simulate_detect(tab, 1, cals)
    threaded = K.simulate_detect(tab, 1, cals, parallel=True)
    for key in ("first", "qual", "mag", "stall"):
        assert np.array_equal(serial[key], threaded[key], equal_nan=True)
    alone = K.simulate_detect(tab, 1, cals, methods=("model",))
    assert np.array_equal(alone["first"][:, K.MODEL], serial["first"][:, K.MODEL])
    assert (alone["first"][:, [K.LDA, K.EST]] == -1).all() and np.isnan(alone["mag"]).all()
    b = plant.simulate_batch(tab)
    n, k = b.y1.shape
    first = np.empty((n, 2), np.int64)
    pre, win, po = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    env = np.empty((n, 2, 4))
    fdi_model.run_batch(b.y1, b.y2, b.theta, cals["model"], cals["model_i"], E.onset_frames(tab, b.t[0]), 1000, 2,
                        first, pre, win, env, po, np.empty((0, k)), np.empty((0, k)))  # fmt: skip
    model_ref = np.where(first >= 0, first + K.TICK0, -1)
    lda_ref, _ = EL.sample_alarms(cals["lda"], b.y1, b.y2, b.theta, K.TICK0, cali=cals["lda_i"])
    assert np.array_equal(serial["first"][:, K.MODEL, :], model_ref)
    assert np.array_equal(serial["first"][:, K.LDA, :], lda_ref[:, :2])
    assert (model_ref >= 0).sum() >= 10  # the set has faults: alarms were compared, not just -1s
    chunk = E.Chunk(b.t, b.y1, b.y2, b.theta, E.onset_frames(tab, b.t[0]), tab)
    st, _, mag = fdi_estimator.EstimatorMethod()._run(chunk, cals["estimator"], trace=False)
    assert np.array_equal(serial["first"][:, K.EST, :], np.where(st.first >= 0, st.first + K.TICK0, -1))
    assert np.array_equal(serial["mag"][:, :2], mag, equal_nan=True)
    assert np.isfinite(mag).sum() >= 10 and (serial["first"][:, K.EST] >= 0).sum() >= 10
    # a qualified failure comes fail_k ticks after an alarm that held, never before the first alarm
    q, f = serial["qual"], serial["first"]
    assert np.all((q < 0) | (q >= f + cals["fail_k"][None, None, :]))


def test_second_cycle_starts_from_the_learned_values():
    tab = np.tile(S.validation_test_set(seed=5, n_runs=2).table[:1], (2, 1))
    tab[:, S.COL_T_PRESS] = np.inf
    tab[:, S.COL_T_VALVE] = [40.0, 0.0]  # valve fault from 40 s, still there from key-on in cycle 2
    cals = K.monitor_cals()
    two = K.simulate_detect(tab, 2, cals)
    cold = K.simulate_detect(tab[1:], 1, cals)
    # cold, a fault present from key-on is learned as normal by the model-based test; after a learned healthy
    # cycle it fails again (the monitor's second trip)
    assert two["first"][0, K.MODEL, 0] >= 0
    assert cold["first"][0, K.MODEL, 0] < 0 and two["first"][1, K.MODEL, 0] >= 0
