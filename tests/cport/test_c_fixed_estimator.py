"""The C build of the fixed-point fault estimator (firmware_c/fixed/estimator_q.c) against the Python fixed-point
model (firmware_py/core/fixed/estimator_q.py), bit for bit: the shipped golden vectors (two cycles through the
key-on check), a differential fuzz test (hypothesis: segments of a simulated faulty run with edited values and
ticks, learned values restored or not), and the learned values over two cycles in the key-on check's four cases."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import frames
from idlemon.firmware.core.fixed import estimator_q as EQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.host.c_fixed import i32, ptr
from idlemon.simbench import plant
from idlemon.simbench import robustness as R
from idlemon.simbench import scenarios as S

VEC = Path(__file__).resolve().parents[1] / "vectors"


class Pair:
    """The Python model and the C build side by side on the same calibration."""

    def __init__(self, lib, qc=None):
        self.lib = lib
        self.qc = EQ.make_cal() if qc is None else qc
        self.qc32 = i32(self.qc)
        self.qs, self.ist = EQ.make_state()
        self.cqs = np.zeros(EQ.NQE, np.int32)
        self.cist = np.zeros(EQ.NQEI, np.int32)
        lib.est_reset(ptr(self.cqs), ptr(self.cist))

    def restore(self, vals):
        EQ.reset_learned(self.qs, self.ist, self.qc, np.asarray(vals, np.int64))
        v = i32(vals)
        self.lib.est_reset_learned(ptr(self.cqs), ptr(self.cist), ptr(self.qc32), ptr(v))

    def learned(self):
        a = np.zeros(FE.NL, np.int64)
        b = np.zeros(FE.NL, np.int32)
        EQ.learned(self.qs, self.ist, self.qc, a)
        self.lib.est_learned(ptr(self.cqs), ptr(self.cist), ptr(self.qc32), ptr(b))
        assert a.tolist() == b.tolist()
        return a

    def step(self, y1, y2, th, tick):
        a = EQ.step(self.qs, self.ist, self.qc, y1, y2, th, tick)
        b = self.lib.est_step(ptr(self.cqs), ptr(self.cist), ptr(self.qc32), y1, y2, th, tick)
        assert a == b, (tick, a, b)
        assert self.qs.tolist() == self.cqs.tolist(), tick
        assert self.ist.tolist() == self.cist.tolist(), tick
        return a


@pytest.fixture(scope="module")
def run_raw():
    b = plant.simulate_batch(S.named("fig3-faulty").table)
    return tuple(np.ascontiguousarray(a[0]) for a in MQ.raw_inputs(b.y1, b.y2, b.theta))


def test_shipped_vectors_replay_in_c(qlib):
    cal = [int(r[2]) for r in list(csv.reader(open(VEC / "estimator_fixed_cal.csv", newline="")))[1:]]
    rows = list(csv.reader(open(VEC / "estimator_fixed.csv", newline="")))
    h, rows = rows[0], rows[1:]
    qcols = [i for i, x in enumerate(h) if x.startswith("qs_")]
    icols = [i for i, x in enumerate(h) if x.startswith("ist_")]
    qc = i32(cal)
    qs, ist = np.zeros(len(qcols), np.int32), np.zeros(len(icols), np.int32)
    qlib.est_reset(ptr(qs), ptr(ist))
    cycle, lv = 1, np.zeros(FE.NL, np.int32)
    for r in rows:
        if int(r[0]) != cycle:
            cycle = int(r[0])
            qlib.est_learned(ptr(qs), ptr(ist), ptr(qc), ptr(lv))
            lv[FE.L_VALID] = 1
            qlib.est_reset_learned(ptr(qs), ptr(ist), ptr(qc), ptr(lv))
        d = qlib.est_step(ptr(qs), ptr(ist), ptr(qc), int(r[3]), int(r[4]), int(r[5]), int(r[2]))
        assert d == int(r[6]), r[:2]
        assert qs.tolist() == [int(r[i]) for i in qcols], r[:2]
        assert ist.tolist() == [int(r[i]) for i in icols], r[:2]
    assert cycle == 2 and ist[FE.I_RESTORED] == 2


_BUS = st.tuples(st.integers(0, frames.MAP.raw_max), st.integers(frames.SPEED.raw_min, frames.SPEED.raw_max),
                 st.integers(0, frames.IAC.raw_max))  # fmt: skip
_EDIT = st.one_of(st.tuples(st.just("value"), st.integers(0, 2**20), _BUS),
                  st.tuples(st.just("step"), st.integers(0, 2**20), st.integers(-3, 400)),
                  st.tuples(st.just("map"), st.integers(0, 2**20), st.integers(-300, 300)))  # fmt: skip
_LEARNED = st.one_of(st.none(), st.tuples(st.integers(-(1 << 29), 1 << 29), st.integers(-400_000_000, 400_000_000),
                                          st.integers(-160_000_000, 160_000_000)))  # fmt: skip


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.integers(0, 22000), st.integers(50, 1200), st.lists(_EDIT, max_size=12), _LEARNED)
def test_differential_fuzz(qlib, run_raw, start, n, edits, learned):
    """Segments of a faulty run with edited values (anything the bus carries), MAP steps from an edit onwards (the
    jump test and the step GLR), tick steps (gaps, long gaps, repeated and backward ticks) and restored learned
    values: the same bits and every state word after every frame."""
    y1, y2, th = (a[start:start + n].astype(np.int64) for a in run_raw)
    steps = np.ones(len(y1), dtype=np.int64)
    for kind, at, v in edits:
        k = at % len(y1)
        if kind == "value":
            y1[k], y2[k], th[k] = v
        elif kind == "step":
            steps[k] = v
        else:
            y1[k:] = np.clip(y1[k:] + v, 0, frames.MAP.raw_max)
    ticks = np.cumsum(steps)
    p = Pair(qlib)
    if learned is not None:
        p.restore([*learned, 1])
    for k in range(len(y1)):
        p.step(int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
    p.learned()


@pytest.mark.parametrize("k", [19, 20])
def test_map_step_in_the_key_on_balances_last_frames(qlib, k):
    """A MAP step in the flow balance's last two frames, decided after its close (the balance restarts): the same
    bits and every state word in both, the step taken as the MAP."""
    t = 2.0 + (k - 0.5) * 0.005  # onset at monitoring frame k
    b = plant.simulate_batch(S.from_args(seed=6, cold=0.4, duration=4.0, pressure_fault_at=t).table)
    r1, r2, r3 = (a[0] for a in MQ.raw_inputs(b.y1, b.y2, b.theta))
    p = Pair(qlib)
    seen = 0
    for i in range(r1.size):
        seen |= p.step(int(r1[i]), int(r2[i]), int(r3[i]), i)
    assert seen & FE.D_PRESS and not seen & (FE.D_VALVE | FE.D_VALVE_LOW) and p.ist[FE.I_N_JUMP] == 1


@pytest.mark.parametrize("second", [dict(valve_at=0.0, pressure_at=0.0), {}, dict(valve_at=0.0),
                                    dict(pressure_at=0.0)])  # fmt: skip
def test_two_cycles_through_the_key_on_check(qlib, second):
    p = Pair(qlib)
    for kw, first in ((dict(valve_at=5.0, pressure_at=8.0), True), (second, False)):
        b = plant.simulate_batch(np.stack([R.row(seed=4, duration=12.0, cold=0.5, **kw)]))
        r1, r2, r3 = (a[0] for a in MQ.raw_inputs(b.y1, b.y2, b.theta))
        if not first:
            p.restore(p.learned())
        for k in range(r1.size):
            p.step(int(r1[k]), int(r2[k]), int(r3[k]), k)
    assert p.ist[FE.I_RESTORED] in (2, 3)
