"""The fixed-point model: agreement with the float32 core on quantised runs, saturation at its declared ranges
under adversarial in-range raw inputs (hypothesis), no allocation per frame."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import frames
from idlemon.firmware.core import model_fdi as M
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.core.fixed import qspec as QS
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from ..nrt import allocs, counting


@pytest.fixture(scope="module")
def runs():
    sc = S.validation_test_set(seed=3, n_runs=8)
    b = plant.simulate_batch(sc.table[:6])
    return MQ.raw_inputs(b.y1, b.y2, b.theta)


def test_agrees_with_float32_on_quantised_runs(runs):
    r1, r2, r3 = runs
    qc = MQ.make_cal()
    cal = M.make_cal(np.float32)
    cal_i = M.make_cal_i()
    n_alarm = 0
    for i in range(r1.shape[0]):
        k = r1.shape[1]
        ticks = np.arange(k, dtype=np.int64)
        dq, d32 = np.empty(k, np.int64), np.empty(k, np.int64)
        qs, iq = MQ.make_state()
        MQ.run_frames(qs, iq, qc, r1[i], r2[i], r3[i], ticks, dq)
        st32, i32 = M.make_state(np.float32)
        M.run_frames(st32, i32, cal, cal_i, (r1[i] * 0.01).astype(np.float32), (r2[i] * 0.25).astype(np.float32),
                     (r3[i] * 0.001).astype(np.float32), ticks, d32)  # fmt: skip
        for slot in (M.I_FIRST_V, M.I_FIRST_VL, M.I_FIRST_P):
            assert (iq[slot] < 0) == (i32[slot] < 0), (i, slot)
            assert abs(iq[slot] - i32[slot]) <= 1, (i, slot, iq[slot], i32[slot])
            n_alarm += iq[slot] >= 0
        assert (dq != d32).mean() < 1e-3, i
        f = MQ.to_float(qs, qc)
        assert abs(f[M.F_BASE] - st32[M.F_BASE]) < 0.01  # rpm: the slow mean keeps its precision
        assert abs(f[M.F_RV] - st32[M.F_RV]) < 0.05
        assert abs(f[M.F_GDEV] - st32[M.F_GDEV]) < 1e-4
        # the entries the Q state derives (qspec.DERIVED) against the float core's own, after a full frame
        assert abs(f[M.F_PMHAT] - st32[M.F_PMHAT]) < 1e-3 and abs(f[M.F_NHAT] - st32[M.F_NHAT]) < 0.05
        assert abs(f[M.F_RN] - st32[M.F_RN]) < 0.05 and abs(f[M.F_THAT] - st32[M.F_THAT]) < 0.05
        for k in ("uio_p_u", "uio_g", "smo_g"):
            assert abs(f[M.STATE.offset(k)] - st32[M.STATE.offset(k)]) < 1e-3, k
    assert n_alarm >= 2  # the handful of runs has faults that alarm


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
@given(st.lists(_FRAME, min_size=1, max_size=400))
def test_state_stays_in_its_declared_ranges(seq):
    qc = MQ.make_cal()
    qs, ist = MQ.make_state()
    tick = 0
    for y1, y2, th, dt in seq:
        tick = max(0, tick + dt)
        MQ.step(qs, ist, qc, y1, y2, th, tick)
        bad = QS.QSTATE.out_of_range(qs) + M.ISTATE.out_of_range(ist)
        assert not bad, bad


def test_saturations_are_reached_and_counted():
    qc = MQ.make_cal()
    qs, ist = MQ.make_state()
    k = 0
    for _ in range(300):  # a speed alternating between the accepted limits: r_N and the model pressures saturate
        for y2 in (1200, 8000):
            MQ.step(qs, ist, qc, 10000, y2, 15000, k)
            k += 1
    assert ist[M.I_N_SAT] > 0
    lo, hi = QS.QSTATE.entries[MQ.S_SRN].lo, QS.QSTATE.entries[MQ.S_SRN].hi  # smo r_n
    assert lo <= qs[MQ.S_SRN] <= hi


def test_no_allocation_per_frame(runs):
    r1, r2, r3 = (np.ascontiguousarray(a[0]) for a in runs)
    ticks = np.arange(r1.size, dtype=np.int64)
    ticks[700:] += 2
    dec = np.empty(r1.size, np.int64)
    qc = MQ.make_cal()
    qs, ist = MQ.make_state()
    MQ.run_frames(qs, ist, qc, r1[:10], r2[:10], r3[:10], ticks[:10], dec[:10])  # compile
    with counting():
        counts = []
        for m in (0, 2000, 20000):
            MQ.reset(qs, ist)
            a0 = allocs()
            MQ.run_frames(qs, ist, qc, r1[:m], r2[:m], r3[:m], ticks[:m], dec[:m])
            counts.append(allocs() - a0)
        assert counts[0] == counts[1] == counts[2], counts


def test_learned_values_carry_over_like_the_float_core(runs):
    """Two drive cycles: the values learned in the first restore the second (a valid baseline, restored = 1); the
    fixed-point core's learned values and second-cycle alarms follow the float32 core's."""
    r1, r2, r3 = (np.ascontiguousarray(a[1]) for a in runs)
    k = r1.size
    ticks = np.arange(k, dtype=np.int64)
    qc, cal = MQ.make_cal(), M.make_cal(np.float32)
    cal_i = M.make_cal_i()
    f = [(r1 * 0.01).astype(np.float32), (r2 * 0.25).astype(np.float32), (r3 * 0.001).astype(np.float32)]
    qs, iq = MQ.make_state()
    st32, i32 = M.make_state(np.float32)
    dq, d32 = np.empty(k, np.int64), np.empty(k, np.int64)
    MQ.run_frames(qs, iq, qc, r1, r2, r3, ticks, dq)
    M.run_frames(st32, i32, cal, cal_i, *f, ticks, d32)
    lq, l32 = np.zeros(M.NL, np.int64), np.zeros(M.NL, np.float32)
    MQ.learned(qs, iq, qc, lq)
    M.learned(st32, i32, cal, cal_i, l32)
    lsb = {M.L_BASE: QS.N.lsb, M.L_RPOFF: QS.P.lsb, M.L_BHAT: QS.P.lsb, M.L_GDEV: QS.G.lsb, M.L_VALID: 1.0}
    tol = {M.L_BASE: 0.01, M.L_RPOFF: 1e-4, M.L_BHAT: 1e-4, M.L_GDEV: 1e-5, M.L_VALID: 0.0}
    for j in range(M.NL):
        assert abs(lq[j] * lsb[j] - l32[j]) <= tol[j], (j, lq[j] * lsb[j], l32[j])
    assert lq[M.L_VALID] == 1
    MQ.reset_learned(qs, iq, qc, lq)
    M.reset_learned(st32, i32, cal, cal_i, l32)
    assert iq[M.I_RESTORED] == i32[M.I_RESTORED] == 1
    MQ.run_frames(qs, iq, qc, r1, r2, r3, ticks, dq)
    M.run_frames(st32, i32, cal, cal_i, *f, ticks, d32)
    for slot in (M.I_FIRST_V, M.I_FIRST_VL, M.I_FIRST_P):
        assert (iq[slot] < 0) == (i32[slot] < 0) and abs(iq[slot] - i32[slot]) <= 1, slot


def test_fixed_vectors_replay_exactly():
    """The shipped fixed-point golden vectors (tests/vectors/model_fdi_fixed*.csv): every decision and every state
    entry, bit for bit, from the shipped calibration, which is the current one."""
    import csv
    from pathlib import Path

    vec = Path(__file__).parent.parent / "vectors"
    with open(vec / "model_fdi_fixed_cal.csv", newline="") as f:
        cal_rows = list(csv.reader(f))[1:]
    qc = np.array([int(r[2]) for r in cal_rows], dtype=np.int64)
    assert [r[1] for r in cal_rows] == list(QS.QCALIB.names())
    assert np.array_equal(qc, MQ.make_cal())
    with open(vec / "model_fdi_fixed.csv", newline="") as f:
        rows = list(csv.reader(f))
    h, rows = rows[0], rows[1:]
    qcols = [i for i, x in enumerate(h) if x.startswith("qs_")]
    icols = [i for i, x in enumerate(h) if x.startswith("ist_")]
    qs, ist = MQ.make_state()
    seen = 0
    for r in rows:
        d = MQ.step(qs, ist, qc, int(r[2]), int(r[3]), int(r[4]), int(r[1]))
        assert d == int(r[5]), r[0]
        assert list(qs) == [int(r[i]) for i in qcols], r[0]
        assert list(ist) == [int(r[i]) for i in icols], r[0]
        seen |= d
    assert seen & M.D_VALVE and seen & M.D_PRESS and seen & M.D_REJECTED and seen & M.D_HOLD
