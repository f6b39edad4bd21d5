"""Learned values across drive cycles, detector level (model_fdi.learned / reset_learned).

One engine (kv0 fixed) over several operation cycles, each simulated from key-on (t_keep = 0) with its own
noise seed and cold-start level: a fault present from key-on is seen against the baseline learned in a
healthy earlier cycle, a learned sensor bias keeps the pressure test failing, and the plain reset is the
power-on state it always was.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from idlemon.firmware.core import cusum, model_fdi
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from ..nrt import allocs, counting

CAL = model_fdi.make_cal()
CALI = model_fdi.make_cal_i()
N_WARM = int(CALI[model_fdi.KI_N_WARM])


def _cycle(st, ist, seed, cold=0.3, kv0=1.0, duration=30.0, **faults):
    """Run one cycle (from key-on) through the detector; (decisions, float state trace)."""
    b = plant.simulate_batch(S.from_args(seed=seed, cold=cold, kv0=kv0, duration=duration, **faults).table,
                             t_keep=0.0)  # fmt: skip
    y1, y2, th = (np.ascontiguousarray(a[0], dtype=np.float64) for a in (b.y1, b.y2, b.theta))
    dec = np.empty(y1.size, np.int64)
    out = np.empty((y1.size, model_fdi.NF))
    model_fdi.run_trace(st, ist, CAL, CALI, y1, y2, th, np.arange(y1.size, dtype=np.int64), dec, out)
    return dec, out


def _learned(st, ist):
    lv = np.zeros(model_fdi.NL)
    model_fdi.learned(st, ist, CAL, CALI, lv)
    return lv


@pytest.fixture(scope="module")
def healthy_cycle():
    """Cycle 1 of a kv0 = 0.97 engine (its offset in the valve fault's direction), healthy, 40 s."""
    st, ist = model_fdi.make_state()
    dec, _ = _cycle(st, ist, seed=11, cold=1.0, kv0=0.97, duration=40.0)
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_PRESS)).any()
    return _learned(st, ist)


def test_healthy_cycle_learns_a_valid_baseline(healthy_cycle):
    lv = healthy_cycle
    assert lv[model_fdi.L_VALID] == 1.0 and lv[model_fdi.L_BHAT] == 0.0
    # kv0 = 0.97: the manifold model's valve-flow factor takes it (1 / kv - 1: +0.011 at the cold key-on, where
    # the cold engine's volumetric efficiency is 2 % higher, +0.024 at 40 s; the factor follows in 60 s), so
    # little is left for the r_N baseline and the r_p offset
    assert 0.008 < lv[model_fdi.L_GDEV] < 0.03
    assert abs(lv[model_fdi.L_BASE]) < 8.0 and abs(lv[model_fdi.L_RPOFF]) < 0.25


def test_valve_fault_from_key_on_detected_only_with_learned_values(healthy_cycle):
    st, ist = model_fdi.make_state()
    model_fdi.reset_learned(st, ist, CAL, CALI, healthy_cycle)
    dec, out = _cycle(st, ist, seed=12, cold=0.0, kv0=0.97, valve_fault_at=0.0)
    assert 0 < ist[model_fdi.I_FIRST_V] < 3 * N_WARM  # within 1.5 s of key-on
    assert ist[model_fdi.I_FIRST_P] < 0
    # the base never took the fault
    assert out[-1, model_fdi.F_BASE] == pytest.approx(healthy_cycle[model_fdi.L_BASE], abs=1.0)
    model_fdi.reset(st, ist)  # the plain reset: the fault is learned as the engine's offset and missed
    dec, _ = _cycle(st, ist, seed=12, cold=0.0, kv0=0.97, valve_fault_at=0.0)
    assert ist[model_fdi.I_FIRST_V] < 0 and not (dec & model_fdi.D_VALVE).any()


def test_a_whole_faulty_cycle_does_not_become_the_baseline(healthy_cycle):
    st, ist = model_fdi.make_state()
    lv = healthy_cycle.copy()
    for seed in (21, 22, 23):  # three cycles with the valve fault from key-on, each detected
        model_fdi.reset_learned(st, ist, CAL, CALI, lv)
        _cycle(st, ist, seed=seed, cold=0.5, kv0=0.97, duration=40.0, valve_fault_at=0.0)
        assert 0 < ist[model_fdi.I_FIRST_V] < 3 * N_WARM, seed
        lv = _learned(st, ist)
        assert lv[model_fdi.L_BASE] == pytest.approx(healthy_cycle[model_fdi.L_BASE], abs=1.0)
        assert lv[model_fdi.L_VALID] == 1.0


def test_valve_fault_mid_cycle_keeps_the_pre_fault_baseline_valid():
    st, ist = model_fdi.make_state()
    _, out = _cycle(st, ist, seed=31, cold=0.3, duration=40.0, valve_fault_at=20.0)
    assert 4000 < ist[model_fdi.I_FIRST_V] < 4000 + 400
    lv = _learned(st, ist)
    assert lv[model_fdi.L_VALID] == 1.0  # 19.5 s of healthy adaptation >= learn_min_s
    assert lv[model_fdi.L_BASE] == pytest.approx(out[3990, model_fdi.F_BASE], abs=0.5)  # the value before the onset
    model_fdi.reset_learned(st, ist, CAL, CALI, lv)
    _cycle(st, ist, seed=32, cold=0.3, valve_fault_at=0.0)
    assert 0 < ist[model_fdi.I_FIRST_V] < 3 * N_WARM


def test_pressure_bias_learned_keeps_the_pressure_test_failing():
    st, ist = model_fdi.make_state()
    _cycle(st, ist, seed=41, cold=1.0, duration=40.0, pressure_fault_at=20.0)
    assert ist[model_fdi.I_FIRST_P] > 4000 and ist[model_fdi.I_FIRST_V] < 0
    lv = _learned(st, ist)
    assert lv[model_fdi.L_BHAT] == pytest.approx(1.797, abs=0.15)
    for seed, cold in ((42, 0.5), (43, 0.0)):  # the bias stays: failing from the first tested frames
        model_fdi.reset_learned(st, ist, CAL, CALI, lv)
        dec, _ = _cycle(st, ist, seed=seed, cold=cold, pressure_fault_at=0.0)
        assert N_WARM <= ist[model_fdi.I_FIRST_P] <= N_WARM + 5, seed
        assert ist[model_fdi.I_FIRST_V] < 0 and ist[model_fdi.I_N_KEYON] == 0
        assert (dec[N_WARM + 5 :] & model_fdi.D_PRESS).all()
        lv = _learned(st, ist)
    # the bias gone while the engine was off (sensor replaced, no clear): the key-on check takes it back
    model_fdi.reset_learned(st, ist, CAL, CALI, lv)
    dec, out = _cycle(st, ist, seed=44, cold=0.3)
    assert ist[model_fdi.I_N_KEYON] == 1 and ist[model_fdi.I_FIRST_P] < 0 and ist[model_fdi.I_FIRST_V] < 0
    assert abs(out[-1, model_fdi.F_BHAT]) < 0.3


@pytest.mark.parametrize("kv0", [0.97, 1.03])
def test_healthy_engine_stays_clean_over_cycles(kv0):
    st, ist = model_fdi.make_state()
    lv = np.zeros(model_fdi.NL)
    h_v = CAL[model_fdi.K_CV + cusum.C_H]
    peaks = []
    cycles = [(51, 1.0, 14.0), (52, 0.0, 30.0), (53, 1.0, 30.0), (54, 0.3, 20.0), (55, 0.0, 30.0)]
    for i, (seed, cold, dur) in enumerate(cycles):
        if i:
            model_fdi.reset_learned(st, ist, CAL, CALI, lv)
        dec, out = _cycle(st, ist, seed=seed, cold=cold, kv0=kv0, duration=dur)
        assert not (dec & (model_fdi.D_VALVE | model_fdi.D_PRESS)).any(), (kv0, seed)
        assert ist[model_fdi.I_N_KEYON] == 0
        peaks.append(out[:, model_fdi.F_CV].max())
        lv = _learned(st, ist)
    assert lv[model_fdi.L_VALID] == 1.0
    assert max(peaks) < 0.5 * h_v, peaks


def test_plain_reset_unchanged_and_invalid_values_start_cold(healthy_cycle):
    b = plant.simulate_batch(S.named("fig3-faulty").table)
    y1, y2, th = (np.ascontiguousarray(a[0], dtype=np.float64) for a in (b.y1, b.y2, b.theta))
    ticks = np.arange(y1.size, dtype=np.int64)

    def run(prepare):
        st, ist = model_fdi.make_state()
        model_fdi.run_frames(st, ist, CAL, CALI, y1, y2, th, ticks, np.empty(y1.size, np.int64))  # some history
        prepare(st, ist)
        dec = np.empty(y1.size, np.int64)
        model_fdi.run_frames(st, ist, CAL, CALI, y1, y2, th, ticks, dec)
        return dec, st.copy(), ist.copy()

    fresh_st, fresh_ist = model_fdi.make_state()
    dec0 = np.empty(y1.size, np.int64)
    model_fdi.run_frames(fresh_st, fresh_ist, CAL, CALI, y1, y2, th, ticks, dec0)
    assert (dec0 & model_fdi.D_VALVE).any() and (dec0 & model_fdi.D_PRESS).any()
    cases = {
        "reset": lambda st, ist: model_fdi.reset(st, ist),
        "nothing learned": lambda st, ist: model_fdi.reset_learned(st, ist, CAL, CALI, np.zeros(model_fdi.NL)),
        "not valid": lambda st, ist: model_fdi.reset_learned(st, ist, CAL, CALI, np.array([30.0, 1.0, 0.0, 0.0, 0.0])),
        "nan": lambda st, ist: model_fdi.reset_learned(st, ist, CAL, CALI, np.full(model_fdi.NL, np.nan)),
        "out of range": lambda st, ist: model_fdi.reset_learned(st, ist, CAL, CALI,
                                                                np.array([500.0, 0.1, 99.0, 1.0, 9.0])),  # fmt: skip
    }
    for name, prepare in cases.items():
        dec, st, ist = run(prepare)
        assert np.array_equal(dec, dec0), name
        assert np.array_equal(st, fresh_st) and np.array_equal(ist, fresh_ist), name


@numba.njit
def _cycles(st, ist, cal, cal_i, lv, n):
    for _ in range(n):
        model_fdi.reset_learned(st, ist, cal, cal_i, lv)
        model_fdi.learned(st, ist, cal, cal_i, lv)


def test_learned_and_reset_learned_allocate_nothing(healthy_cycle):
    st, ist = model_fdi.make_state()
    lv = healthy_cycle.copy()
    _cycles(st, ist, CAL, CALI, lv, 1)  # compile
    counts = []
    with counting():
        for n in (0, 10, 1000):
            a0 = allocs()
            _cycles(st, ist, CAL, CALI, lv, n)
            counts.append(allocs() - a0)
    assert counts[0] == counts[1] == counts[2], counts  # only the call's own argument unboxing
    assert ist[model_fdi.I_RESTORED] == 1 and st[model_fdi.F_BASE] == healthy_cycle[model_fdi.L_BASE]


@pytest.mark.parametrize("kv0", [0.97, 1.03])
def test_bias_learned_before_a_valid_baseline_is_still_checked_at_key_on(kv0):
    st, ist = model_fdi.make_state()
    _cycle(st, ist, seed=61, cold=1.0, kv0=kv0, duration=8.0, pressure_fault_at=4.0)  # a short first cycle
    lv = _learned(st, ist)
    # 7.5 s of learning: the baseline is not kept, the bias is
    assert lv[model_fdi.L_VALID] == 0.0 and lv[model_fdi.L_BHAT] > 1.5
    model_fdi.reset_learned(st, ist, CAL, CALI, lv)
    assert ist[model_fdi.I_RESTORED] == 2
    _cycle(st, ist, seed=62, cold=1.0, kv0=kv0, pressure_fault_at=0.0)  # still biased: P0106 from key-on
    assert N_WARM <= ist[model_fdi.I_FIRST_P] <= N_WARM + 5
    assert ist[model_fdi.I_N_KEYON] == 0 and ist[model_fdi.I_FIRST_V] < 0
    model_fdi.reset_learned(st, ist, CAL, CALI, lv)
    _cycle(st, ist, seed=63, cold=0.0, kv0=kv0)  # the bias gone: taken back at key-on, no alarm
    assert ist[model_fdi.I_N_KEYON] == 1 and ist[model_fdi.I_FIRST_P] < 0 and ist[model_fdi.I_FIRST_V] < 0
