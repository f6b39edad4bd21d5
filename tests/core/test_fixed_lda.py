"""The fixed-point data-driven detector (lda_q): the float detector's decisions and integer state on quantised
runs, its Q-format state within the declared ranges under any raw input (hypothesis), learned values across
cycles, the shipped fixed vectors replayed bit for bit, and the doc's tables printed from the declaration."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import frames
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as L
from idlemon.firmware.core.fixed import lda_q as LQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.core.fixed import qspec as QS
from idlemon.firmware.host import lda_cal
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

ROOT = Path(__file__).resolve().parents[2]
TICK0 = 400


@pytest.fixture(scope="module")
def runs():
    b = plant.simulate_batch(S.paper_runs(np.random.default_rng(11), 4))
    return MQ.raw_inputs(b.y1, b.y2, b.theta)


def _float_run(cal, r1, r2, r3, dtype):
    sf, si = L.new_state(dtype)
    ist = np.empty(IC.NI, dtype=np.int64)
    ical = IC.make_cal(dtype)
    y1, y2, th = (r1 * 0.01).astype(dtype), (r2 * 0.25).astype(dtype), (r3 * 0.001).astype(dtype)
    L.run_one(cal, L.make_cal_i(), ical, y1, y2, th, TICK0, sf, si, ist)
    return sf, si


def test_same_integer_state_as_the_float_detector(runs):
    """Every counter, mode and alarm tick of the float64 detector on the same raw samples; z and the reference
    within 1e-4 of it (the sums are exact integers here)."""
    cal = lda_cal.cal_array(lda_cal.load())
    qc = LQ.make_cal(cal)
    r1, r2, r3 = runs
    n_alarm = 0
    for i in range(r1.shape[0]):
        qf, si, ist = LQ.new_state()
        LQ.run_one(qc, r1[i], r2[i], r3[i], TICK0, qf, si, ist)
        sf, si64 = _float_run(cal, r1[i], r2[i], r3[i], np.float64)
        assert np.array_equal(si, si64), (i, L.ISTATE.names(), si, si64)
        f = LQ.to_float(qf)
        for k in (L.F_Z1, L.F_Z2, L.F_R1, L.F_R2, L.F_S1, L.F_SV, L.F_SPR):
            assert abs(f[k] - sf[k]) < 1e-4, (i, k, f[k], sf[k])
        assert abs(f[L.F_NM] - sf[L.F_NM]) < 1e-3
        n_alarm += (si[L.I_ALARM_V] >= 0) + (si[L.I_ALARM_P] >= 0)
    assert n_alarm >= 3


_FRAME = st.one_of(
    st.tuples(st.integers(1000, 10000), st.integers(1200, 8000), st.integers(0, 15000), st.just(1)),
    st.tuples(st.sampled_from([1000, 10000]), st.sampled_from([1200, 8000]), st.sampled_from([0, 15000]),
              st.just(1)),  # the accepted box's corners: the worst case of the sums and the projection
    st.tuples(st.integers(0, frames.MAP.raw_max), st.integers(frames.SPEED.raw_min, frames.SPEED.raw_max),
              st.integers(0, frames.IAC.raw_max), st.integers(-1, 120)),  # anything the bus carries, any tick step
)  # fmt: skip


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_FRAME, min_size=1, max_size=600))
def test_state_stays_in_its_declared_ranges(seq):
    qc = LQ.make_cal()
    qf, si, ist = LQ.new_state()
    LQ.init(qf, si, qc)
    IC.reset(ist)
    tick = 0
    for y1, y2, th, dt in seq:
        tick = max(0, tick + dt)
        LQ.step(qf, si, qc, ist, y1, y2, th, tick)
        bad = QS.QLSTATE.out_of_range(qf) + L.ISTATE.out_of_range(si)
        assert not bad, bad


def test_learned_reference_carries_over(runs):
    qc = LQ.make_cal()
    r1, r2, r3 = (a[0] for a in runs)
    qf, si, ist = LQ.new_state()
    LQ.run_one(qc, r1, r2, r3, TICK0, qf, si, ist)
    out = np.zeros(L.NL, dtype=np.int64)
    LQ.learned(qf, si, qc, out)
    assert out[L.L_VALID] == 1
    LQ.reset_learned(qf, si, qc, out)
    assert si[L.I_MODE] == L.MODE_HEALTHY and qf[L.F_R1] == out[L.L_R1] and qf[L.F_R2] == out[L.L_R2]
    bad = out.copy()
    bad[L.L_R1] = QS.QLSTATE.entries[L.F_Z1].hi + 1  # outside +/-z_max: a cold start
    LQ.reset_learned(qf, si, qc, bad)
    assert si[L.I_MODE] == L.MODE_INIT


def test_a_calibration_outside_the_formats_is_refused():
    cal = lda_cal.cal_array(lda_cal.load())
    cal[L.K_W11] = 600.0  # above the weights' fixed-point bound (z_max)
    with pytest.raises(Exception, match="w11"):
        LQ.make_cal(cal)


def _rows(name):
    with open(ROOT / "tests" / "vectors" / name, newline="") as f:
        return list(csv.reader(f))


def test_fixed_vectors_replay_exactly():
    cal_rows = _rows("lda_fixed_cal.csv")[1:]
    qc = np.array([int(r[2]) for r in cal_rows], dtype=np.int64)
    assert [r[1] for r in cal_rows] == list(QS.QLCALIB.names())
    assert np.array_equal(qc, LQ.make_cal())
    rows = _rows("lda_fixed.csv")
    h, rows = rows[0], rows[1:]
    cols = [i for i, x in enumerate(h) if x.startswith(("qf_", "si_", "ic_"))]
    qf, si, ist = LQ.new_state()
    LQ.init(qf, si, qc)
    IC.reset(ist)
    seen = 0
    for r in rows:
        s = LQ.step(qf, si, qc, ist, int(r[2]), int(r[3]), int(r[4]), int(r[1]))
        assert s == int(r[5]), r[0]
        assert [*qf, *si, *ist] == [int(r[i]) for i in cols], r[0]
        seen |= s
    assert seen & L.ST_FRAME and seen & L.ST_REJECT and seen & L.ST_GAP


def test_porting_doc_prints_the_declaration():
    doc = (ROOT / "docs" / "porting.md").read_text()
    assert QS.markdown_lda_state() in doc
    assert QS.markdown_lda_coefficients() in doc
