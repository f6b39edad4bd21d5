"""The data-driven core (firmware_py/core/lda_detector): against the slow reference, the sweep loop against the
sample loop, float32 against float64, bad input, skipped ticks, no allocation, and what it decides on runs."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector
from idlemon.firmware.host import lda_cal
from idlemon.simbench import eval_lda as EL
from idlemon.simbench import lda_train as T
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from ..nrt import counting, stats
from . import ref_lda

TICK0 = EL.TICK0


CI = lda_detector.make_cal_i()  # the integer constants (the table's, which the shipped file's detector block holds)


@pytest.fixture(scope="module")
def cal():
    return lda_cal.load()


@pytest.fixture(scope="module")
def runs():
    """A few runs of the validation/test distribution (faults, loads, cold starts), and fixed cases."""
    sc = S.validation_test_set(seed=11, n_runs=24)
    fixed = [
        S.from_args(seed=1, cold=0.5, valve_fault_at=30.0, load_pulses=[(50.0, 60.0)]),
        S.from_args(seed=2, cold=1.0, pressure_fault_at=20.0, valve_fault_at=70.0,
                            load_pulses=[(40.0, 55.0), (90.0, 100.0)]),
        S.from_args(seed=3, cold=0.0, load_pulses=[(10.0, 30.0), (60.0, 80.0)]),
    ]  # fmt: skip
    tab = np.concatenate([sc.table] + [f.table for f in fixed])
    return tab, plant.simulate_batch(tab)


def _jit_one(c, y1, y2, th, dtype=np.float64, tick0=TICK0):
    sf, si = lda_detector.new_state(dtype)
    ist = np.empty(IC.NI, dtype=np.int64)
    c = lda_cal.cal_array(c, dtype) if isinstance(c, dict) else c
    lda_detector.run_one(c, CI, IC.make_cal(dtype), y1, y2, th, tick0,
              sf, si, ist)  # fmt: skip
    return sf, si, ist


def test_matches_slow_reference(cal, runs):
    tab, b = runs
    c = lda_cal.cal_array(cal, np.float64)
    ical = IC.make_cal(np.float64)
    n_alarms = 0
    for r in list(range(8)) + [len(tab) - 3, len(tab) - 2, len(tab) - 1]:
        sf, si, _ = _jit_one(c, b.y1[r], b.y2[r], b.theta[r])
        ref = ref_lda.run(c, ical, b.y1[r], b.y2[r], b.theta[r], TICK0)
        assert (si[lda_detector.I_ALARM_V], si[lda_detector.I_ALARM_P]) == (ref.alarm[1], ref.alarm[2]), f"run {r}"
        assert sf[lda_detector.F_R1] == pytest.approx(ref.r[0], abs=1e-9)
        n_alarms += (si[lda_detector.I_ALARM_V] >= 0) + (si[lda_detector.I_ALARM_P] >= 0)
    assert n_alarms >= 4  # the comparison covered alarms, not only quiet runs


def test_reference_also_with_bad_input_and_gaps(cal, runs):
    tab, b = runs
    c = lda_cal.cal_array(cal, np.float64)
    ical = IC.make_cal(np.float64)
    r = len(tab) - 2  # pressure at 20 s, valve at 70 s
    y1, y2, th = b.y1[r].copy(), b.y2[r].copy(), b.theta[r].copy()
    rng = np.random.default_rng(5)
    bad = rng.choice(y1.size, 300, replace=False)
    y1[bad[:100]] = np.nan
    y2[bad[100:200]] = np.inf
    th[bad[200:]] = 50.0  # out of the input check's range
    ticks = TICK0 + np.arange(y1.size)
    keep = np.ones(y1.size, dtype=bool)
    keep[3000:3130] = False  # 0.65 s of missing samples (a whole half-frame and parts of two)
    keep[9000:9003] = False
    sf, si = lda_detector.new_state(np.float64)
    lda_detector.init(sf, si, c, CI)
    ist = IC.make_state()
    ref = ref_lda.RefLda(c, ical)
    for k in np.flatnonzero(keep):
        lda_detector.step(sf, si, c, CI, ist, ical, y1[k], y2[k], th[k], ticks[k])
        ref.step(float(y1[k]), float(y2[k]), float(th[k]), int(ticks[k]))
    assert (si[lda_detector.I_ALARM_V], si[lda_detector.I_ALARM_P]) == (ref.alarm[1], ref.alarm[2])
    assert si[lda_detector.I_ALARM_P] > 0 and si[lda_detector.I_ALARM_V] > 0
    assert si[lda_detector.I_N_REJECT] == ref.rejected == keep[bad].sum() > 290
    # ticks between accepted samples: missing or rejected
    assert si[lda_detector.I_N_MISSED] == 133 + si[lda_detector.I_N_REJECT]
    assert si[lda_detector.I_N_SHORT] >= 1


def test_sweep_loop_equals_sample_loop(cal, runs):
    tab, b = runs
    c = lda_cal.cal_array(cal, np.float64)
    al_s, cn = EL.sample_alarms(c, b.y1, b.y2, b.theta)
    hp, ht, hn = (T.half_means(a) for a in (b.y1, b.theta, b.y2))
    al_h = EL.half_alarms(c, hp, ht, hn)
    assert np.array_equal(al_s, al_h)
    assert (al_s[:, :2] >= 0).sum() >= 10
    assert np.all(cn[:, :3] == 0)  # clean input: nothing rejected, missed or short


def test_float32_same_decisions(cal, runs):
    tab, b = runs
    a64, _ = EL.sample_alarms(lda_cal.cal_array(cal, np.float64), b.y1, b.y2, b.theta)
    a32, _ = EL.sample_alarms(lda_cal.cal_array(cal, np.float32), b.y1, b.y2, b.theta)
    both = (a64[:, :2] >= 0) & (a32[:, :2] >= 0)
    assert np.array_equal(a64[:, :2] >= 0, a32[:, :2] >= 0)
    assert np.all(np.abs(a64[:, :2] - a32[:, :2])[both] <= T.HALF)  # within one frame step


def test_state_dtype_is_the_arithmetic(cal, runs):
    _, b = runs
    sf, si, _ = _jit_one(cal, b.y1[0].astype(np.float32), b.y2[0].astype(np.float32),
                         b.theta[0].astype(np.float32), np.float32)  # fmt: skip
    assert sf.dtype == np.float32 and np.all(np.isfinite(sf))


def test_decisions_on_clear_cases(cal, runs):
    tab, b = runs
    al, _ = EL.sample_alarms(lda_cal.cal_array(cal, np.float64), b.y1, b.y2, b.theta)
    t = np.where(al[:, :2] >= 0, al[:, :2] * 0.005, np.nan)
    v, p, h = len(tab) - 3, len(tab) - 2, len(tab) - 1
    assert 30.0 <= t[v, 0] <= 35.0 and np.isnan(t[v, 1])  # valve at 30 s, a load pulse later
    assert 20.0 <= t[p, 1] <= 25.0 and 70.0 <= t[p, 0] <= 75.0  # pressure first, then the valve
    assert np.isnan(t[h]).all()  # healthy, warm, two load pulses: no alarm


def test_bad_input_never_alarms_and_is_counted(cal):
    b = plant.simulate_batch(S.from_args(seed=4, cold=0.3, load_pulses=[(30.0, 45.0)]).table)
    y1, y2, th = b.y1[0].copy(), b.y2[0].copy(), b.theta[0].copy()
    y1[5000:5400:2] = np.nan  # bursts of bad samples and absurd values
    y1[8000:8100] = -np.inf
    th[12000:12050] = 1e9
    y2[15000] = np.nan
    sf, si, ist = _jit_one(cal, y1, y2, th)
    assert si[lda_detector.I_ALARM_V] == -1 and si[lda_detector.I_ALARM_P] == -1
    assert si[lda_detector.I_N_REJECT] == 200 + 100 + 50 + 1
    assert ist[IC.I_N_NONFINITE] == 301 and ist[IC.I_N_RANGE] == 50
    assert np.all(np.isfinite(sf))


def test_repeated_and_backward_ticks_rejected(cal):
    c = lda_cal.cal_array(cal, np.float64)
    ical = IC.make_cal(np.float64)
    sf, si = lda_detector.new_state()
    lda_detector.init(sf, si, c, CI)
    ist = IC.make_state()
    x0p, x0t = c[lda_detector.K_X0_P], c[lda_detector.K_X0_T]
    for t in range(100, 250):
        assert not lda_detector.step(sf, si, c, CI, ist, ical, x0p, 800.0, x0t, t) & lda_detector.ST_REJECT
    assert lda_detector.step(sf, si, c, CI, ist, ical, x0p, 800.0, x0t, 249) & lda_detector.ST_REJECT
    assert lda_detector.step(sf, si, c, CI, ist, ical, x0p, 800.0, x0t, 10) & lda_detector.ST_REJECT
    st = lda_detector.step(sf, si, c, CI, ist, ical, x0p, 800.0, x0t, 400)  # a gap of 150 ticks
    assert st & lda_detector.ST_GAP and si[lda_detector.I_N_MISSED] == 150 and si[lda_detector.I_N_REJECT] == 2


def test_reset_forgets_the_run(cal, runs):
    _, b = runs
    c = lda_cal.cal_array(cal, np.float64)
    r = -2
    sf, si, ist = _jit_one(c, b.y1[r], b.y2[r], b.theta[r])
    assert si[lda_detector.I_ALARM_P] >= 0
    lda_detector.reset(sf, si, c, CI)
    assert si[lda_detector.I_ALARM_P] == -1 and si[lda_detector.I_MODE] == lda_detector.MODE_INIT
    assert sf[lda_detector.F_S1] == 0.0


def test_paper_mode_uses_the_fixed_healthy_mean(cal):
    c = lda_cal.cal_array(cal, np.float64, alpha=0.0, n_init=0, projection="lda")
    sf, si = lda_detector.new_state()
    lda_detector.init(sf, si, c, lda_cal.cal_int(cal, alpha=0.0, n_init=0, projection="lda"))
    mz = np.asarray(cal["classes"]["lda"]["mean_z"])
    assert si[lda_detector.I_MODE] == lda_detector.MODE_HEALTHY
    assert sf[lda_detector.F_R1] == mz[0, 0] and sf[lda_detector.F_R2] == mz[0, 1]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_no_allocation_per_frame(cal, runs, dtype):
    _, b = runs
    c = lda_cal.cal_array(cal, dtype)
    ical = IC.make_cal(dtype)
    sf, si = lda_detector.new_state(dtype)
    ist = np.empty(IC.NI, dtype=np.int64)
    y1, y2, th = (np.ascontiguousarray(np.tile(a[-2], 10), dtype=dtype) for a in (b.y1, b.y2, b.theta))
    n = y1.size // 10
    lda_detector.run_one(c, CI, ical, y1[:n], y2[:n], th[:n], TICK0, sf, si, ist)  # compile
    with counting():
        a0 = stats()
        lda_detector.run_one(c, CI, ical, y1[:n], y2[:n], th[:n], TICK0, sf, si, ist)
        a1 = stats()
        lda_detector.run_one(c, CI, ical, y1, y2, th, TICK0, sf, si, ist)
        a2 = stats()
    assert si[lda_detector.I_N_FRAMES] > 4000  # the long run really went through ~4700 frames
    assert np.subtract(a1, a0).tolist() == [0, 0, 0, 0]
    assert np.subtract(a2, a1).tolist() == [0, 0, 0, 0]


def _run_learned(c, row, vals=None):
    b = plant.simulate_batch(row.table)
    ical = IC.make_cal(np.float64)
    sf, si = lda_detector.new_state()
    ist = IC.make_state()
    if vals is None:
        lda_detector.init(sf, si, c, CI)
    else:
        lda_detector.reset_learned(sf, si, c, CI, vals)
    for k in range(b.y1.shape[1]):
        lda_detector.step(sf, si, c, CI, ist, ical, b.y1[0, k], b.y2[0, k], b.theta[0, k], TICK0 + k)
    out = np.zeros(lda_detector.NL)
    lda_detector.learned(sf, si, c, CI, out)
    return si[lda_detector.I_ALARM_V], si[lda_detector.I_ALARM_P], out


def test_learned_reference_catches_a_fault_present_from_key_on(cal):
    c = lda_cal.cal_array(cal, np.float64)
    kv = 1.02  # one engine: the same volumetric efficiency in every cycle
    _, _, learned_healthy = _run_learned(c, S.from_args(seed=1, cold=0.6, kv0=kv, load_pulses=[(30, 40)]))
    assert learned_healthy[lda_detector.L_VALID] == 1.0
    # a cycle with a valve fault: what it learned is still the healthy level (the fault's shift taken out)
    v, _, learned_valve = _run_learned(c, S.from_args(seed=6, cold=0.0, kv0=kv, valve_fault_at=50.0))
    assert v >= 0
    assert abs(learned_valve[lda_detector.L_R1] - learned_healthy[lda_detector.L_R1]) < 0.3
    cases = (({"valve_fault_at": 2.0}, True, False), ({"pressure_fault_at": 2.0}, False, True),
             ({"valve_fault_at": 2.0, "pressure_fault_at": 2.0}, True, True), ({}, False, False))
    for kw, want_v, want_p in cases:
        row = S.from_args(seed=3, cold=0.3, kv0=kv, **kw)
        av, ap, _ = _run_learned(c, row)  # a cold reset takes a key-on fault as the reference
        assert av < 0 and ap < 0, kw
        av, ap, _ = _run_learned(c, row, learned_healthy)  # the learned reference sees it
        assert (av >= 0, ap >= 0) == (want_v, want_p), kw
        for a in (av, ap):
            assert a < 0 or a * 0.005 <= 2.0 + 5.0
    not_valid = learned_healthy.copy()
    not_valid[lda_detector.L_VALID] = 0.0
    assert _run_learned(c, S.from_args(seed=3, cold=0.3, kv0=kv, valve_fault_at=2.0), not_valid)[0] < 0
