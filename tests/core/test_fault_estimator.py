"""The fault estimator core: decisions and magnitudes on a few runs, float32 vs float64, ranges, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import fault_estimator as FE
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

TS = 0.005
T0 = 2.0  # the first kept sample
ANY_VALVE = FE.D_VALVE | FE.D_VALVE_LOW


def _signals(**kw):
    b = plant.simulate_batch(S.from_args(**kw).table)
    return b.y1[0], b.y2[0], b.theta[0]


def _truth_torque(**kw):
    return plant.simulate_batch(S.from_args(**kw).table, keep_truth=True).tfd[0]


def _trace(y1, y2, th, dtype=np.float64, ticks=None):
    cal = FE.make_cal(dtype)
    cali = FE.make_cal_i()
    st, ist = FE.make_state(dtype)
    ticks = np.arange(y1.size, dtype=np.int64) if ticks is None else ticks
    dec = np.empty(y1.size, np.int64)
    out = np.empty((y1.size, 9))
    FE.run_trace(st, ist, cal, cali, *(np.ascontiguousarray(a, dtype=dtype) for a in (y1, y2, th)), ticks, dec, out)
    return dec, out, st, ist


def _out_of_range(st):
    """Declared-range violations, but for the raw inputs as received (NaN there is a rejected frame)."""
    return [b for b in FE.STATE.out_of_range(st) if not b.startswith("in_")]


def _k(t: float) -> int:
    return int(round((t - T0) / TS))


@pytest.mark.parametrize("size", [0.219, -0.219])
def test_valve_bias_of_either_sign_is_named_and_sized(size):
    dec, out, _, _ = _trace(*_signals(seed=3, cold=0.5, valve_fault_at=30.0, valve_fault_size=size,
                                      load_pulses=[(60.0, 75.0)]))  # fmt: skip
    bit = FE.D_VALVE if size > 0 else FE.D_VALVE_LOW
    on = _k(30.0)
    assert not (dec[:on] & (ANY_VALVE | FE.D_PRESS)).any()
    first = np.flatnonzero(dec & bit)[0]
    assert 0 <= first - on <= int(1.0 / TS)  # within a second
    assert not (dec & FE.D_PRESS).any()  # never the MAP sensor
    fv = out[_k(40.0), 0]
    assert abs(fv - size) < 0.1 * abs(size), fv  # the estimate 10 s after onset, within 10 %


@pytest.mark.parametrize("size", [1.797, -1.797, 0.25])
def test_map_bias_of_either_sign_is_named_and_sized(size):
    """0.25 kPa is below the one-frame jump gate (0.27 kPa): the step GLR takes it."""
    dec, out, _, ist = _trace(*_signals(seed=4, cold=0.3, pressure_fault_at=50.0, pressure_fault_size=size,
                                        load_pulses=[(20.0, 35.0)]))  # fmt: skip
    on = _k(50.0)
    assert not (dec[:on] & FE.D_PRESS).any()
    first = np.flatnonzero(dec & FE.D_PRESS)[0]
    assert 0 <= first - on <= int(0.5 / TS)
    assert not (dec & ANY_VALVE).any()  # never the valve
    assert abs(out[_k(60.0), 1] - size) < 0.1 * abs(size)
    assert (ist[FE.I_N_JUMP] if abs(size) > 0.3 else ist[FE.I_N_GLR]) >= 1


def keyon_step_at(k: int) -> float:
    """The fault time whose onset is monitoring frame k (the onset frame is the first sample at or after it)."""
    return T0 + (k - 0.5) * TS


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("k", [19, 20])
def test_map_bias_in_the_key_on_balances_last_frames_is_named(k, dtype):
    """A MAP step in the flow balance's last two frames is decided by the jump test after the balance's close
    (two frames late): it restarts the balance and is named as the MAP with its size, never as a valve bias."""
    dec, out, _, ist = _trace(*_signals(seed=6, cold=0.4, duration=10.0, pressure_fault_at=keyon_step_at(k)),
                              dtype)  # fmt: skip
    first = np.flatnonzero(dec & FE.D_PRESS)[0]
    assert k <= first <= k + int(0.5 / TS)
    assert not (dec & ANY_VALVE).any()
    assert ist[FE.I_N_JUMP] == 1
    assert abs(out[k + int(5.0 / TS), 1] - 1.797) < 0.1 * 1.797


def test_both_faults_each_named_with_its_size():
    dec, out, _, _ = _trace(*_fig3())
    v, p = _k(20.0), _k(80.0)
    assert not (dec[:v] & (ANY_VALVE | FE.D_PRESS)).any()
    assert (dec[v:v + int(1.0 / TS)] & FE.D_VALVE).any()
    assert not (dec[:p] & FE.D_PRESS).any()
    assert (dec[p:p + int(0.1 / TS)] & FE.D_PRESS).any()
    assert abs(out[_k(90.0), 1] - 1.797) < 0.18


def _fig3():
    b = plant.simulate_batch(S.named("fig3-faulty").table)
    return b.y1[0], b.y2[0], b.theta[0]


@pytest.mark.parametrize("nm", [10.0, 15.0, 20.0])
def test_load_pulses_raise_no_alarm(nm):
    """Accessory-size load steps on and off (the torque is the unknown input: it enters no estimate)."""
    kw = {"seed": 5, "cold": 0.8, "load_nm": nm, "load_pulses": [(10.0, 30.0), (50.0, 53.0)]}
    dec, out, _, ist = _trace(*_signals(**kw))
    assert not (dec & (ANY_VALVE | FE.D_PRESS)).any()
    assert ist[FE.I_N_JUMP] == 0 and ist[FE.I_N_GLR] == 0
    tfd = _truth_torque(**kw)
    for t in (25.0, 45.0):  # the torque estimate carries the load and the cold friction
        assert abs(out[_k(t), 2] - tfd[_k(t)]) < 1.5, (t, out[_k(t), 2], tfd[_k(t)])
    assert (dec & FE.D_SUSP).any()  # the valve test was suspended in the transients


def test_float32_decisions_equal_float64():
    sig = _fig3()
    d64, _, _, i64 = _trace(*sig, np.float64)
    d32, _, _, i32 = _trace(*sig, np.float32)
    for i in (FE.I_FIRST_V, FE.I_FIRST_VL, FE.I_FIRST_P, FE.I_N_JUMP, FE.I_N_GLR):
        assert i32[i] == i64[i]
    assert np.mean(d32 == d64) > 0.9999


def test_state_stays_in_its_declared_ranges_with_bad_input():
    y1, y2, th = (a.copy() for a in _fig3())
    y1[1000] = np.nan  # rejected
    y2[1500] = 5000.0  # out of range: rejected
    ticks = np.arange(y1.size, dtype=np.int64)
    ticks[3000:] += 3  # a short gap
    ticks[9000:] += 100  # a long gap: restart
    cal = FE.make_cal()
    cali = FE.make_cal_i()
    assert not FE.CALIB.out_of_range(cal)
    st, ist = FE.make_state()
    for k in range(y1.size):
        FE.step(st, ist, cal, cali, y1[k], y2[k], th[k], ticks[k])
        if k % 97 == 0 or 998 <= k <= 1003:
            assert not _out_of_range(st), (k, _out_of_range(st))
            assert not FE.ISTATE.out_of_range(ist), (k, FE.ISTATE.out_of_range(ist))
    assert ist[FE.I_IC + 2] == 1 and ist[FE.I_IC + 3] == 1  # the two rejected frames counted
    assert ist[FE.I_N_RESTART] == 1
    assert ist[FE.I_FIRST_P] > 0 and ist[FE.I_FIRST_V] > 0  # both faults still found


def test_extreme_inputs_saturate_instead_of_overflowing():
    cal = FE.make_cal()
    cali = FE.make_cal_i()
    st, ist = FE.make_state()
    rng = np.random.default_rng(1)
    for k in range(4000):  # accepted but absurd frames: the estimates and the model stop at their clamps
        y1 = 10.0 if (k // 50) % 2 else 100.0
        FE.step(st, ist, cal, cali, y1, rng.uniform(300.0, 2000.0), rng.uniform(0.0, 15.0), k)
        assert not _out_of_range(st), (k, _out_of_range(st))


def test_layouts_declare_every_entry():
    assert FE.CALIB.size == FE.NC and FE.STATE.size == FE.NF and FE.ISTATE.size == FE.NI
    d = FE.glr_design(*FE.gains())
    assert abs(d["w"] @ np.r_[np.zeros(FE.N_PRE), d["tp"]] - 1.0) < 1e-9  # the weights estimate a unit step as 1
    assert abs(d["w"] @ np.ones(FE.N_WIN)) < 1e-9  # and ignore a constant
