"""The C fixed-point build (firmware_c/fixed) against the Python fixed-point models (firmware_py/core/fixed), bit
for bit: a differential fuzz test (hypothesis: raw frames of a simulated faulty run and anything the bus carries,
ticks skipped, repeated and going back, calibration variants) comparing every step's result and every state word,
the learned values across a drive cycle, the shipped fixed vectors, the batch entry points, and the generated
layout header against the declarations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import frames
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as L
from idlemon.firmware.core import model_fdi as M
from idlemon.firmware.core.fixed import lda_q as LQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.host.c_fixed import i32, ptr
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from .cbind import gen_module

qvectors = gen_module("qvectors")


@pytest.fixture(scope="module")
def run_raw():
    """One simulated run with both faults and a load (the paper's test distribution), as raw frames."""
    b = plant.simulate_batch(S.named("fig3-faulty").table)
    return tuple(np.ascontiguousarray(a[0]) for a in MQ.raw_inputs(b.y1, b.y2, b.theta))


_BUS = st.tuples(st.integers(0, frames.MAP.raw_max), st.integers(frames.SPEED.raw_min, frames.SPEED.raw_max),
                 st.integers(0, frames.IAC.raw_max))  # fmt: skip
_EDIT = st.one_of(st.tuples(st.just("value"), st.integers(0, 2**20), _BUS),
                  st.tuples(st.just("tick"), st.integers(0, 2**20), st.integers(-3, 400)))  # fmt: skip
_CASE = st.tuples(st.integers(0, 22000), st.integers(50, 1500), st.lists(_EDIT, max_size=12),
                  st.sampled_from(("default", "variant")))  # fmt: skip


def _frames(run, start, n, edits):
    y1, y2, th = (a[start:start + n].astype(np.int64) for a in run)
    steps = np.ones(len(y1), dtype=np.int64)
    for kind, at, v in edits:
        k = at % len(y1)
        if kind == "value":
            y1[k], y2[k], th[k] = v
        else:
            steps[k] = v
    return y1, y2, th, np.cumsum(steps)  # steps of 0 or less: repeated and backward ticks (rejected)


def _mcal(variant):
    qc = MQ.make_cal()
    if variant == "variant":
        qc[MQ.C_MF_NL] = 0  # the linear manifold model of both observers
    return qc


def _lcal(variant):
    qc = LQ.make_cal()
    if variant == "variant":
        qc[LQ.K_ALPHA] = 0  # the paper's fixed reference
        qc[LQ.K_N_GATE] = 0  # no speed gate
    return qc


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])  # fmt: skip
@given(_CASE)
def test_model_based_step_is_bit_identical(qlib, run_raw, case):
    start, n, edits, variant = case
    y1, y2, th, ticks = _frames(run_raw, start, n, edits)
    qc = _mcal(variant)
    cq = i32(qc)
    qs, ist = MQ.make_state()
    cs, ci = np.zeros(MQ.NQ, np.int32), np.zeros(M.NI, np.int32)
    qlib.mfdi_reset(ptr(cs), ptr(ci))
    assert np.array_equal(i32(qs), cs) and np.array_equal(i32(ist), ci)
    for k in range(len(y1)):
        a = (int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
        d = MQ.step(qs, ist, qc, *a)
        assert qlib.mfdi_step(ptr(cs), ptr(ci), ptr(cq), *a) == d, k
        assert np.array_equal(i32(qs), cs), (k, np.nonzero(i32(qs) != cs))
        assert np.array_equal(i32(ist), ci), (k, np.nonzero(i32(ist) != ci))
    out_py, out_c = np.zeros(M.NL, np.int64), np.zeros(M.NL, np.int32)
    MQ.learned(qs, ist, qc, out_py)
    qlib.mfdi_learned(ptr(cs), ptr(ci), ptr(cq), ptr(out_c))
    assert np.array_equal(i32(out_py), out_c)
    MQ.reset_learned(qs, ist, qc, out_py)
    qlib.mfdi_reset_learned(ptr(cs), ptr(ci), ptr(cq), ptr(out_c))
    assert np.array_equal(i32(qs), cs) and np.array_equal(i32(ist), ci)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])  # fmt: skip
@given(_CASE)
def test_data_driven_step_is_bit_identical(qlib, run_raw, case):
    start, n, edits, variant = case
    y1, y2, th, ticks = _frames(run_raw, start, n, edits)
    qc = _lcal(variant)
    cq = i32(qc)
    qf, si, ist = LQ.new_state()
    LQ.init(qf, si, qc)
    IC.reset(ist)
    cf, cs, ci = np.zeros(LQ.NQL, np.int32), np.zeros(L.NI, np.int32), np.zeros(IC.NI, np.int32)
    qlib.lda_init(ptr(cf), ptr(cs), ptr(cq))
    qlib.ic_reset(ptr(ci))
    for k in range(len(y1)):
        a = (int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]) + 400)
        s = LQ.step(qf, si, qc, ist, *a)
        assert qlib.lda_step(ptr(cf), ptr(cs), ptr(cq), ptr(ci), *a) == s, k
        assert np.array_equal(i32(qf), cf) and np.array_equal(i32(si), cs) and np.array_equal(i32(ist), ci), k
    out_py, out_c = np.zeros(L.NL, np.int64), np.zeros(L.NL, np.int32)
    LQ.learned(qf, si, qc, out_py)
    qlib.lda_learned(ptr(cf), ptr(cs), ptr(cq), ptr(out_c))
    assert np.array_equal(i32(out_py), out_c)
    LQ.reset_learned(qf, si, qc, out_py)
    qlib.lda_reset_learned(ptr(cf), ptr(cs), ptr(cq), ptr(out_c))
    assert np.array_equal(i32(qf), cf) and np.array_equal(i32(si), cs)


def test_whole_faulty_run_and_batch_entry_points(qlib, run_raw):
    """The whole run (both faults alarm) through the C batch loops: the Python models' alarms."""
    from idlemon.firmware.host import c_fixed
    from idlemon.simbench import fdi_fixed

    r = tuple(a[None, :] for a in run_raw)
    qc = MQ.make_cal()
    want = np.empty((1, 2), np.int64)
    fdi_fixed.first_alarms_fixed(*r, qc, want)
    assert (want >= 0).all()
    assert np.array_equal(c_fixed.mfdi_first_alarms(qlib, qc, *r), want)
    lqc = LQ.make_cal()
    lw = np.empty((1, 3), np.int64)
    LQ.run_batch(lqc, *r, 400, lw)
    assert (lw[0, :2] >= 0).all()
    assert np.array_equal(c_fixed.lda_alarms(qlib, lqc, *r, 400), lw)
    # the run's final state through the single-run loops
    y = tuple(i32(a) for a in run_raw)
    ticks = np.arange(y[0].size, dtype=np.int64)
    qs, ist = MQ.make_state()
    dec = np.empty(ticks.size, np.int64)
    MQ.run_frames(qs, ist, qc, *run_raw, ticks, dec)
    cs, ci, cdec = np.zeros(MQ.NQ, np.int32), np.zeros(M.NI, np.int32), np.empty(ticks.size, np.int32)
    cq, ct, clq, clt = i32(qc), i32(ticks), i32(lqc), i32(ticks + 400)  # held: the C calls get their addresses
    qlib.mfdi_reset(ptr(cs), ptr(ci))
    qlib.mfdi_run_frames(ptr(cs), ptr(ci), ptr(cq), *map(ptr, y), ptr(ct), ptr(cdec), ticks.size)
    assert np.array_equal(cdec, dec) and np.array_equal(i32(qs), cs) and np.array_equal(i32(ist), ci)
    qf, si, lst = LQ.new_state()
    LQ.init(qf, si, lqc)
    IC.reset(lst)
    LQ.run_frames(qf, si, lqc, lst, *run_raw, ticks + 400, dec)
    cf, cl, cc = np.zeros(LQ.NQL, np.int32), np.zeros(L.NI, np.int32), np.zeros(IC.NI, np.int32)
    qlib.lda_init(ptr(cf), ptr(cl), ptr(clq))
    qlib.ic_reset(ptr(cc))
    qlib.lda_run_frames(ptr(cf), ptr(cl), ptr(clq), ptr(cc), *map(ptr, y), ptr(clt), ptr(cdec), ticks.size)
    assert np.array_equal(cdec, dec) and np.array_equal(i32(qf), cf) and np.array_equal(i32(si), cl)


def test_shipped_fixed_vectors_through_the_c_build(qlib):
    """tests/vectors/model_fdi_fixed.csv and lda_fixed.csv (through the runner's record writer, which replays
    them with the Python models): the C steps give every word of those results."""
    w = qvectors.drive()
    y1, y2, th, ticks = qvectors.golden_frames()
    got = bytearray()
    cq, lq = i32(w.mqc), i32(w.lqc)
    cs, ci = np.zeros(MQ.NQ, np.int32), np.zeros(M.NI, np.int32)
    qlib.mfdi_reset(ptr(cs), ptr(ci))
    for k in range(len(y1)):
        d = qlib.mfdi_step(ptr(cs), ptr(ci), ptr(cq), int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
        got += np.int32(d).tobytes() + cs.tobytes() + ci.tobytes()
    cf, cl, cc = np.zeros(LQ.NQL, np.int32), np.zeros(L.NI, np.int32), np.zeros(IC.NI, np.int32)
    qlib.lda_init(ptr(cf), ptr(cl), ptr(lq))
    qlib.ic_reset(ptr(cc))
    for k in range(len(y1)):
        s = qlib.lda_step(ptr(cf), ptr(cl), ptr(lq), ptr(cc), int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
        got += np.int32(s).tobytes() + cf.tobytes() + cl.tobytes() + cc.tobytes()
    assert len(got) == len(w.out) > 100_000
    assert bytes(got) == bytes(w.out)


def test_layout_header_is_the_declaration():
    gen = gen_module("gen_qlayout")
    assert gen.OUT.read_text() == gen.text()
