"""The composed model-based core: against the Python reference, float32 vs float64, bad input, the paper's runs."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import model_fdi
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

sys.path.insert(0, str(Path(__file__).parent))
from ref_model_fdi import RefModelFdi  # noqa: E402

TS = 0.005


def _run(name: str, seed: int = 0):
    b = plant.simulate_batch(S.named(name, seed=seed).table)
    return b, b.y1[0], b.y2[0], b.theta[0]


def _trace(y1, y2, th, ticks=None, dtype=np.float64, cal=None):
    cal = model_fdi.make_cal(dtype) if cal is None else cal
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state(dtype)
    ticks = np.arange(y1.size, dtype=np.int64) if ticks is None else ticks
    dec = np.empty(y1.size, np.int64)
    out = np.empty((y1.size, model_fdi.NF))
    sig = (np.ascontiguousarray(a, dtype=dtype) for a in (y1, y2, th))
    model_fdi.run_trace(st, ist, cal, cal_i, *sig, ticks, dec, out)
    return dec, out, st, ist


@pytest.fixture(scope="module")
def fig3_faulty():
    return _run("fig3-faulty")


def test_matches_reference(fig3_faulty):
    b, y1, y2, th = fig3_faulty
    k = 19000  # both faults (valve 20 s, pressure 80 s) are inside
    dec, out, _, ist = _trace(y1[:k], y2[:k], th[:k])
    ref = RefModelFdi()
    worst = {"rp": 0.0, "rn": 0.0, "rv": 0.0, "rpb": 0.0}
    for i in range(k):
        alarms, status = ref.step(float(y1[i]), float(y2[i]), float(th[i]), i)
        assert bool(dec[i] & model_fdi.D_VALVE) == alarms["valve_up"], i
        assert bool(dec[i] & model_fdi.D_VALVE_LOW) == alarms["valve_lo"], i
        assert bool(dec[i] & model_fdi.D_PRESS) == alarms["pressure"], i
        assert bool(dec[i] & model_fdi.D_SUSP) == (status == "suspended"), i
        cols = (("rp", model_fdi.F_RP), ("rn", model_fdi.F_RN), ("rv", model_fdi.F_RV), ("rpb", model_fdi.F_RPB))
        for key, col in cols:
            worst[key] = max(worst[key], abs(getattr(ref, key) - out[i, col]))
    assert max(worst.values()) < 1e-8, worst
    assert ist[model_fdi.I_FIRST_V] == ref.first["valve"] and ist[model_fdi.I_FIRST_P] == ref.first["pressure"]
    assert ref.first["valve"] > 0 and ref.first["pressure"] > 0


def test_fig3_faulty_detects_both_and_accommodates(fig3_faulty):
    b, y1, y2, th = fig3_faulty
    dec, out, st, ist = _trace(y1, y2, th)
    t = b.t
    tv, tp = b.onset_valve[0], b.onset_press[0]
    first_v, first_p = t[ist[model_fdi.I_FIRST_V]], t[ist[model_fdi.I_FIRST_P]]
    assert tv <= first_v <= tv + 5.0
    assert tp <= first_p <= tp + 5.0
    assert ist[model_fdi.I_N_ACCOM] == 1
    assert st[model_fdi.F_BHAT] == pytest.approx(1.797, abs=0.2)
    # the torque estimate after accommodation is not moved by the sensor bias (docs/model-based.md)
    after = (t > tp + 1) & (t < tp + 5)
    before = (t > tp - 5) & (t < tp - 1)
    assert abs(out[after, model_fdi.F_THAT].mean() - out[before, model_fdi.F_THAT].mean()) < 1.5


def test_fig3_healthy_no_alarm():
    b, y1, y2, th = _run("fig3-healthy")
    dec, out, st, ist = _trace(y1, y2, th)
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_PRESS)).any()
    assert ist[model_fdi.I_FIRST_V] == -1 and ist[model_fdi.I_FIRST_P] == -1
    # the torque estimate follows the true T_fri+dist (Figure 8): low-passed error small once warm
    bt = plant.simulate_batch(S.named("fig3-healthy").table, keep_truth=True)
    err = out[2000:, model_fdi.F_THAT] - bt.tfd[0, 2000:]
    assert np.sqrt(np.mean(err**2)) < 3.0


def test_float32_same_alarms():
    sc = S.validation_test_set(seed=3, n_runs=80)
    b = plant.simulate_batch(sc.table[40:])
    firsts = {}
    for dt in (np.float64, np.float32):
        cal = model_fdi.make_cal(dt)
        f = np.empty((40, 2), np.int64)
        for i in range(40):
            _, _, _, ist = _trace(b.y1[i], b.y2[i], b.theta[i], dtype=dt, cal=cal)
            f[i] = ist[model_fdi.I_FIRST_V], ist[model_fdi.I_FIRST_P]
        firsts[dt] = f
    a, c = firsts[np.float64], firsts[np.float32]
    assert ((a < 0) == (c < 0)).all()
    assert np.abs(a - c)[a >= 0].max(initial=0) <= 1
    assert (a >= 0).sum() > 10  # the set has faults and they are found


def _healthy_warm():
    row = S.blank_row(seed=11)
    row[S.COL_KV0] = 1.0
    b = plant.simulate_batch(row[None, :])
    return b.y1[0, :6000].copy(), b.y2[0, :6000].copy(), b.theta[0, :6000].copy()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e6, -5.0])
@pytest.mark.parametrize("which", [0, 1, 2])
def test_bad_values_rejected_never_alarm(bad, which):
    sig = list(_healthy_warm())
    clean = _trace(*sig)
    idx = np.arange(1000, 6000, 97)
    sig[which][idx] = bad
    dec, out, st, ist = _trace(*sig)
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_PRESS)).any()
    assert (dec[idx] & model_fdi.D_REJECTED).all()
    rej = ist[model_fdi.I_IC + IC.I_N_NONFINITE] + ist[model_fdi.I_IC + IC.I_N_RANGE]
    assert rej == idx.size
    assert ist[model_fdi.I_N_ACCOM] == 0
    assert np.isfinite(out[:, model_fdi.F_UIO:]).all()  # F_IN_* echo the frame as received, rejected ones too
    # never propagated: the residuals stay close to the clean run's
    ok = np.ones(6000, bool)
    ok[:200] = False
    assert np.abs(out[ok, model_fdi.F_RPB] - clean[1][ok, model_fdi.F_RPB]).max() < 0.3
    assert np.abs(out[ok, model_fdi.F_RN] - clean[1][ok, model_fdi.F_RN]).max() < 15.0


def test_skipped_and_repeated_ticks():
    y1, y2, th = _healthy_warm()
    ticks = np.arange(6000, dtype=np.int64)
    ticks[3000:] += 3  # three ticks skipped once
    ticks[4500] = ticks[4499]  # a repeated tick (rejected; the tick it replaced counts as skipped)
    keep = np.ones(6000, bool)
    keep[[1500, 1501, 1502]] = False  # frames lost: the tick jumps
    dec, out, st, ist = _trace(y1[keep], y2[keep], th[keep], ticks=ticks[keep])
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_PRESS)).any()
    assert ist[model_fdi.I_IC + IC.I_N_SKIPPED] == 3 + 3 + 1
    assert ist[model_fdi.I_IC + IC.I_N_GAPS] == 3
    assert ist[model_fdi.I_IC + IC.I_N_TICK] == 1
    assert ist[model_fdi.I_N_RESYNC] == 3
    assert ist[model_fdi.I_N_ACCOM] == 0
    # a long gap restarts the observers and still raises nothing
    ticks2 = np.arange(6000, dtype=np.int64)
    ticks2[3000:] += 1000
    dec, out, st, ist = _trace(y1, y2, th, ticks=ticks2)
    assert ist[model_fdi.I_N_RESTART] == 1
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_PRESS)).any()


def test_per_frame_entry_from_python():
    y1, y2, th = _healthy_warm()
    cal = model_fdi.make_cal()
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state()
    decs = [model_fdi.step(st, ist, cal, cal_i, float(y1[k]), float(y2[k]), float(th[k]), k) for k in range(300)]
    dec, out, st2, _ = _trace(y1[:300], y2[:300], th[:300])
    assert decs == list(dec)
    assert np.array_equal(st, st2)


def test_reset_returns_to_power_on():
    y1, y2, th = _healthy_warm()
    dec, out, st, ist = _trace(y1[:500], y2[:500], th[:500])
    model_fdi.reset(st, ist)
    st0, ist0 = model_fdi.make_state()
    assert np.array_equal(st, st0) and np.array_equal(ist, ist0)
