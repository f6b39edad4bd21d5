"""The fault estimator's fixed-point model (estimator_q): agreement with the float64 estimator on quantised runs
(decisions and estimates), its learned values over two cycles, its state inside the declared ranges under
adversarial raw input (hypothesis), saturation counted, no allocation per frame, a calibration it cannot hold
refused."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import frames
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.fixed import estimator_q as EQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.core.fixed import qspec as QS
from idlemon.simbench import plant
from idlemon.simbench import robustness as R
from idlemon.simbench import scenarios as S

from ..nrt import allocs, counting


def _raw(table):
    b = plant.simulate_batch(table)
    return MQ.raw_inputs(b.y1, b.y2, b.theta)


@pytest.fixture(scope="module")
def runs():
    """Six runs of a population outside the paper protocol's seeds (both faults, loads, noise), and a run with
    the valve bias below zero."""
    sc = S.validation_test_set(seed=11, n_runs=8)
    neg = S.from_args(seed=5, cold=0.3, duration=30.0, valve_fault_at=8.0, valve_fault_size=-0.219).table
    return _raw(sc.table[:6]), _raw(neg)


def _float64(r1, r2, r3, ticks, cal=None, vals=None):
    cal = FE.make_cal() if cal is None else cal
    stf, isf = FE.make_state()
    if vals is not None:
        FE.reset_learned(stf, isf, cal, vals)
    d = np.empty(r1.size, np.int64)
    tr = np.empty((r1.size, 9))
    FE.run_trace(stf, isf, cal, FE.make_cal_i(), r1 * 0.01, r2 * 0.25, r3 * 0.001, ticks, d, tr)
    return stf, isf, d, tr


def _fixed(r1, r2, r3, ticks, qc=None, vals=None):
    qc = EQ.make_cal() if qc is None else qc
    qs, iq = EQ.make_state()
    if vals is not None:
        EQ.reset_learned(qs, iq, qc, vals)
    d = np.empty(r1.size, np.int64)
    tr = np.empty((r1.size, EQ.NQE + EQ.NQEI), np.int64)
    EQ.run_trace(qs, iq, qc, r1, r2, r3, ticks, d, tr)
    return qs, iq, d, tr


def _agree(r1, r2, r3, ticks):
    """(first-alarm slots of both, max |fv| error %, max |fp| error kPa, share of frames with other bits)."""
    stf, isf, df, tf = _float64(r1, r2, r3, ticks)
    qs, iq, dq, tq = _fixed(r1, r2, r3, ticks)
    assert iq[EQ.I_N_SAT] == 0
    assert not QS.QESTATE.out_of_range(qs) and not QS.QEISTATE.out_of_range(iq)
    efv = np.abs(tq[:, EQ.S_FV] * QS.U.lsb - tf[:, 0]).max()
    efp = np.abs(tq[:, EQ.S_FP] * QS.P.lsb - tf[:, 1]).max()
    slots = [(int(iq[s]), int(isf[s])) for s in (FE.I_FIRST_V, FE.I_FIRST_VL, FE.I_FIRST_P)]
    for s in (FE.I_N_JUMP, FE.I_N_GLR, FE.I_N_RESTART, FE.I_RESTORED):
        assert iq[s] == isf[s], s
    return slots, efv, efp, float((dq != df).mean()), (qs, tq, tf)


def test_agrees_with_float64_on_quantised_runs(runs):
    (r1, r2, r3), neg = runs
    n_alarm = 0
    for i in range(r1.shape[0]):
        ticks = np.arange(r1.shape[1], dtype=np.int64)
        slots, efv, efp, other, _ = _agree(r1[i], r2[i], r3[i], ticks)
        for q, f in slots:
            assert (q < 0) == (f < 0) and abs(q - f) <= 1, (i, slots)
            n_alarm += q >= 0
        assert efv < 1e-4 and efp < 1e-4, (i, efv, efp)  # % and kPa (measured: about 1e-6)
        assert other < 1e-3, i
    assert n_alarm >= 4
    ticks = np.arange(neg[0].shape[1], dtype=np.int64)
    slots, efv, efp, other, _ = _agree(neg[0][0], neg[1][0], neg[2][0], ticks)
    assert slots[1][0] >= 0 and abs(slots[1][0] - slots[1][1]) <= 1 and slots[0] == (-1, -1)  # P0506's side
    assert efv < 1e-4 and efp < 1e-4


def test_whole_state_follows_the_float64_state(runs):
    """Every entry of the fixed state, converted (to_float), against the float64 state at the end of a run, on the
    scale of its own quantity."""
    (r1, r2, r3), _ = runs
    ticks = np.arange(r1.shape[1], dtype=np.int64)
    stf, _, _, _ = _float64(r1[0], r2[0], r3[0], ticks)
    _, _, _, _, (qs, _, _) = _agree(r1[0], r2[0], r3[0], ticks)
    f = EQ.to_float(qs, EQ.make_cal())
    tol = {"U": 1e-4, "P": 1e-4, "G": 1e-6, "T": 0.01, "N": 1e-3, "S": 0.05, "SUMW": 0.05, "P4": 1e-3, "RN": 1e-4}
    for e in QS.QEENTRIES:
        j = FE.STATE.offset(e.name)
        assert abs(f[j] - stf[j]) <= tol[e.fmt.name], (e.name, f[j], stf[j])


def test_gaps_and_rejected_frames_like_the_float(runs):
    """Skipped ticks (re-anchor, a long gap's restart), repeated ticks and out-of-range frames: the same counters
    and decisions."""
    (r1, r2, r3), _ = runs
    a, b, c = (x[1].copy() for x in (r1, r2, r3))
    ticks = np.arange(a.size, dtype=np.int64)
    ticks[3000:] += 3  # a short gap
    ticks[5000:] += 100  # a long gap: restart
    ticks[6001] = ticks[6000]  # a repeated tick
    a[7000:7010] = 20000  # out of range
    slots, efv, efp, other, _ = _agree(a, b, c, ticks)
    for q, f in slots:
        assert (q < 0) == (f < 0) and abs(q - f) <= 1, slots
    assert efv < 1e-4 and efp < 1e-4 and other < 1e-3


@pytest.mark.parametrize("k", [19, 20])
def test_map_bias_in_the_key_on_balances_last_frames_like_the_float(k):
    """A MAP step in the flow balance's last two frames (decided after its close, restarting it): the fixed-point
    model names it as the float64 estimator does, with the same counters."""
    t = 2.0 + (k - 0.5) * 0.005  # onset at monitoring frame k
    r1, r2, r3 = (x[0] for x in _raw(S.from_args(seed=6, cold=0.4, duration=10.0, pressure_fault_at=t).table))
    slots, efv, efp, other, _ = _agree(r1, r2, r3, np.arange(r1.size, dtype=np.int64))
    assert slots[0] == (-1, -1) and slots[1] == (-1, -1)  # no valve alarm in either
    q, f = slots[2]
    assert f >= k and abs(q - f) <= 1
    assert efv < 1e-4 and efp < 1e-4 and other < 1e-3


def _cycle_row(seed, **kw):
    return R.row(seed=seed, duration=12.0, cold=0.5, **kw)


@pytest.mark.parametrize("second", [dict(valve_at=0.0, pressure_at=0.0), {}, dict(valve_at=0.0),
                                    dict(pressure_at=0.0)])  # fmt: skip
def test_learned_values_over_two_cycles_like_the_float(second):
    """Cycle 1 both faults (the valve bias after the flow factor was tested 2 s: valid); cycle 2 both kept, both
    repaired, the sensor replaced, the valve repaired (the key-on check's four cases): the same learned values (to
    their formats' precision), key-on outcome and first alarms."""
    r1, r2, r3 = (x[0] for x in _raw(np.stack([_cycle_row(4, valve_at=5.0, pressure_at=8.0)])))
    ticks = np.arange(r1.size, dtype=np.int64)
    stf, isf, _, _ = _float64(r1, r2, r3, ticks)
    qs, iq, _, _ = _fixed(r1, r2, r3, ticks)
    lf, lq = np.zeros(FE.NL), np.zeros(FE.NL, np.int64)
    cal, qc = FE.make_cal(), EQ.make_cal()
    FE.learned(stf, isf, cal, lf)
    EQ.learned(qs, iq, qc, lq)
    lsb = (QS.G.lsb, QS.U.lsb, QS.P.lsb, 1.0)
    for j, tol in enumerate((1e-6, 1e-4, 1e-4, 0.0)):
        assert abs(lq[j] * lsb[j] - lf[j]) <= tol, (j, lq[j] * lsb[j], lf[j])
    assert lq[FE.L_VALID] == 1 and lq[FE.L_FV] != 0 and lq[FE.L_FP] != 0
    s1, s2, s3 = (x[0] for x in _raw(np.stack([_cycle_row(4, **second)])))
    t2 = np.arange(s1.size, dtype=np.int64)
    _, isf2, df, tf = _float64(s1, s2, s3, t2, vals=lf)
    qs2, iq2, dq, tq = _fixed(s1, s2, s3, t2, vals=lq)
    for s in (FE.I_RESTORED, FE.I_N_KEYON_V, FE.I_N_KEYON_P, FE.I_FIRST_V, FE.I_FIRST_VL, FE.I_FIRST_P):
        assert abs(iq2[s] - isf2[s]) <= (1 if s >= FE.I_FIRST_V and isf2[s] >= 0 else 0), (s, iq2[s], isf2[s])
    assert np.abs(tq[:, EQ.S_FV] * QS.U.lsb - tf[:, 0]).max() < 1e-4
    assert np.abs(tq[:, EQ.S_FP] * QS.P.lsb - tf[:, 1]).max() < 1e-4
    assert iq2[EQ.I_N_SAT] == 0


_Y1 = st.integers(1000, 10000)  # the accepted raw ranges (input check): 10..100 kPa
_Y2 = st.integers(1200, 8000)  # 300..2000 rpm
_TH = st.integers(0, 15000)  # 0..15 %
_FRAME = st.one_of(
    st.tuples(_Y1, _Y2, _TH, st.just(1)),
    st.tuples(st.sampled_from([1000, 10000]), st.sampled_from([1200, 8000]), st.sampled_from([0, 15000]),
              st.just(1)),  # the box's corners, every frame: the worst case the ranges are derived for
    st.tuples(st.integers(0, frames.MAP.raw_max), st.integers(frames.SPEED.raw_min, frames.SPEED.raw_max),
              st.integers(0, frames.IAC.raw_max), st.integers(-1, 60)),  # anything the bus carries, any tick step
)  # fmt: skip


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_FRAME, min_size=1, max_size=300), st.booleans())
def test_state_stays_in_its_declared_ranges(seq, restored):
    qc = EQ.make_cal()
    qs, ist = EQ.make_state()
    if restored:  # learned values at the ends of their ranges: the key-on check's sums at their largest
        EQ.reset_learned(qs, ist, qc, np.array([1 << 29, qc[EQ.C_FV_MAX], -qc[EQ.C_FP_MAX], 1], np.int64))
    tick = 0
    for y1, y2, th, dt in seq:
        tick = max(0, tick + dt)
        EQ.step(qs, ist, qc, y1, y2, th, tick)
        bad = QS.QESTATE.out_of_range(qs) + QS.QEISTATE.out_of_range(ist)
        assert not bad, bad


def test_saturations_are_reached_and_counted():
    """The box's corners alternating every frame drive the pressure model and the torque to their limits."""
    qc = EQ.make_cal()
    qs, ist = EQ.make_state()
    k = 0
    for _ in range(300):
        for y1, y2 in ((10000, 1200), (1000, 8000)):
            EQ.step(qs, ist, qc, y1, y2, 15000, k)
            k += 1
    assert ist[EQ.I_N_SAT] > 0
    assert not QS.QESTATE.out_of_range(qs)


def test_no_allocation_per_frame(runs):
    (r1, r2, r3), _ = runs
    a, b, c = (np.ascontiguousarray(x[0]) for x in (r1, r2, r3))
    ticks = np.arange(a.size, dtype=np.int64)
    ticks[700:] += 2
    dec = np.empty(a.size, np.int64)
    qc = EQ.make_cal()
    qs, ist = EQ.make_state()
    EQ.run_frames(qs, ist, qc, a[:10], b[:10], c[:10], ticks[:10], dec[:10])
    with counting():
        counts = []
        for m in (0, 2000, 20000):
            EQ.reset(qs, ist)
            a0 = allocs()
            EQ.run_frames(qs, ist, qc, a[:m], b[:m], c[:m], ticks[:m], dec[:m])
            counts.append(allocs() - a0)
        assert counts[0] == counts[1] == counts[2], counts


def test_a_calibration_beyond_the_formats_is_refused():
    cal = FE.make_cal()
    cal[FE.K_L2TS] = 2.0  # above l2ts's fixed-point bound (1 %/kPa)
    with pytest.raises(ConfigError, match="l2ts"):
        EQ.make_cal(cal)
    cali = FE.make_cal_i()
    cali[FE.KI_N_GEND] = 200
    cali[FE.KI_N_GCAL] = 1000  # a balance whose sums leave their formats
    with pytest.raises(ConfigError, match="key-on balance"):
        EQ.make_cal(None, cali)


def test_fixed_vectors_replay_exactly():
    """The shipped golden vectors (tests/vectors/estimator_fixed*.csv): every decision and every state word, bit for
    bit, from the shipped calibration (the current one); cycle 2 from cycle 1's learned values through the key-on
    check; the jump test, the step GLR, rejected and held frames all occur."""
    import csv
    from pathlib import Path

    vec = Path(__file__).parent.parent / "vectors"
    with open(vec / "estimator_fixed_cal.csv", newline="") as f:
        cal_rows = list(csv.reader(f))[1:]
    qc = np.array([int(r[2]) for r in cal_rows], dtype=np.int64)
    assert [r[1] for r in cal_rows] == list(QS.QECALIB.names())
    assert np.array_equal(qc, EQ.make_cal())
    with open(vec / "estimator_fixed.csv", newline="") as f:
        rows = list(csv.reader(f))
    h, rows = rows[0], rows[1:]
    qcols = [i for i, x in enumerate(h) if x.startswith("qs_")]
    icols = [i for i, x in enumerate(h) if x.startswith("ist_")]
    qs, ist = EQ.make_state()
    seen, cycle = 0, 1
    lv = np.zeros(FE.NL, np.int64)
    for r in rows:
        if int(r[0]) != cycle:
            cycle = int(r[0])
            EQ.learned(qs, ist, qc, lv)
            lv[FE.L_VALID] = 1
            EQ.reset_learned(qs, ist, qc, lv)
        d = EQ.step(qs, ist, qc, int(r[3]), int(r[4]), int(r[5]), int(r[2]))
        assert d == int(r[6]), r[:2]
        assert list(qs) == [int(r[i]) for i in qcols], r[:2]
        assert list(ist) == [int(r[i]) for i in icols], r[:2]
        seen |= d
    assert seen & FE.D_VALVE and seen & FE.D_PRESS and seen & FE.D_REJECTED and seen & FE.D_HOLD
    assert cycle == 2 and ist[FE.I_RESTORED] == 2 and ist[FE.I_N_GLR] >= 1 and ist[FE.I_N_JUMP] >= 1
