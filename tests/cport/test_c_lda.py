"""The C data-driven detector against firmware_py/core/lda_detector.py in float32 (float32 inputs, as its batch
driver passes them), with the shipped calibration and variants (the paper's fixed reference, no speed gate, the
paper's projection): hypothesis-drawn runs (noise, valve-like and pressure-like shifts, both, speed transients for
the gate, rejected samples, tick gaps within and across half-frames) through the input check and the detector in
both; status bits, every float and integer state word and the learned values identical after every sample, also
across a restore of learned values (the run's own or arbitrary ones)."""

from __future__ import annotations

import ctypes as C

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as L
from idlemon.firmware.host import lda_cal

from .cbind import ptr

VARIANTS = {"shipped": {}, "fixed_reference": {"alpha": 0.0}, "no_gate": {"n_gate": 0.0},
            "paper_lda": {"projection": "lda"}}  # fmt: skip
ICAL = IC.make_cal(np.float32)
CALI = L.make_cal_i()  # the integer constants: the variants change only float ones
CALI_C = CALI.astype(np.int32)  # the C struct's int32_t words


def cal_for(variant: str) -> np.ndarray:
    return lda_cal.cal_array(lda_cal.load(), np.float32, **VARIANTS[variant])


def run_samples(seed: int, n: int, kinds: list[str]):
    rng = np.random.default_rng(seed)
    y1 = 22.46 + rng.normal(0, 0.08, n)
    y2 = 800 + rng.normal(0, 5, n)
    th = 4.93 + rng.normal(0, 0.05, n)
    steps = np.ones(n, dtype=np.int64)
    for kind in kinds:
        k0 = int(rng.integers(0, n))
        if kind == "valve":
            th[k0:] -= rng.uniform(0.1, 0.4)
            y2[k0:] += rng.uniform(0, 40)
        elif kind == "pressure":
            y1[k0:] += rng.choice([1.8, -1.8, 3.0])
        elif kind == "transient":
            y2[k0:k0 + 100] += rng.choice([-120.0, 110.0])
        elif kind == "reject":
            y1[k0:k0 + int(rng.integers(1, 60))] = np.nan
        elif kind == "gap":
            steps[k0] = int(rng.choice([2, 7, 49, 50, 51, 120]))
    ticks = np.cumsum(steps) + int(rng.integers(0, 100))
    return [(np.float32(a), np.float32(b), np.float32(c), int(t)) for a, b, c, t in zip(y1, y2, th, ticks, strict=True)]


class Pair:
    def __init__(self, clib, cal):
        self.clib, self.cal = clib, cal
        self.sf, self.si = L.new_state(np.float32)
        L.init(self.sf, self.si, cal, CALI)
        self.ist = IC.make_state()
        self.csf = np.zeros(L.NF, dtype=np.float32)
        self.csi = np.zeros(L.NI, dtype=np.uint32)
        self.cist = np.zeros(IC.NI, dtype=np.int32)
        clib.lda_init(ptr(self.csf), ptr(self.csi), ptr(cal), ptr(CALI_C))
        clib.ic_reset(ptr(self.cist))
        self.check("init")

    def check(self, what):
        assert (self.csf.view(np.uint32) == self.sf.view(np.uint32)).all(), (what, self.csf, self.sf)
        assert (self.csi == (self.si & 0xFFFFFFFF).astype(np.uint32)).all(), (what, self.csi, self.si)
        assert (self.cist.astype(np.int64) == self.ist).all(), what

    def run(self, samples):
        alarms = 0
        for k, (y1, y2, th, tick) in enumerate(samples):
            want = L.step(self.sf, self.si, self.cal, CALI, self.ist, ICAL, y1, y2, th, tick)
            got = self.clib.lda_step(ptr(self.csf), ptr(self.csi), ptr(self.cal), ptr(CALI_C), ptr(self.cist),
                                     ptr(ICAL), y1, y2, th, tick)  # fmt: skip
            assert got == want, (k, y1, y2, th, tick)
            self.check(k)
            alarms += bool(want & (L.ST_ALARM_V | L.ST_ALARM_P))
        return alarms

    def learned(self):
        a = np.zeros(L.NL, dtype=np.float32)
        b = np.zeros(L.NL, dtype=np.float32)
        L.learned(self.sf, self.si, self.cal, CALI, a)
        self.clib.lda_learned(ptr(self.csf), ptr(self.csi), ptr(self.cal), ptr(CALI_C), ptr(b))
        assert a.view(np.uint32).tolist() == b.view(np.uint32).tolist()
        return a

    def restore(self, vals):
        vals = np.asarray(vals, dtype=np.float32)
        L.reset_learned(self.sf, self.si, self.cal, CALI, vals)
        self.clib.lda_reset_learned(ptr(self.csf), ptr(self.csi), ptr(self.cal), ptr(CALI_C), ptr(vals.copy()))
        self.check("reset_learned")


KINDS = st.lists(st.sampled_from(["valve", "pressure", "transient", "reject", "gap"]), max_size=4)


def test_default_cal_and_sizes(clib):
    """The C calibration is the shipped file's up to the reciprocals table, which the C code computes instead
    (1.0f / k): float32(1 / k), the table's entries, is the correctly rounded float32 quotient for every k."""
    want = lda_cal.load_array(dtype=np.float32)
    got = np.ctypeslib.as_array((C.c_float * L.K_INV_N).from_address(clib.lda_cal_default.value))
    assert got.view(np.uint32).tolist() == want[: L.K_INV_N].view(np.uint32).tolist()
    k = np.arange(1, L.NCAL - L.K_INV_N, dtype=np.float32)
    assert (np.float32(1.0) / k).view(np.uint32).tolist() == want[L.K_INV_N + 1 :].view(np.uint32).tolist()
    assert L.STATE.size_bytes() == 4 * L.NF and L.ISTATE.size_bytes() == 4 * L.NI


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31), kinds=KINDS)
def test_runs_match(clib, variant, seed, kinds):
    Pair(clib, cal_for(variant)).run(run_samples(seed, 3000, kinds))


def test_a_fault_run_alarms_in_both(clib):
    # the comparison above covers alarms: this run raises them (in both, identically)
    p = Pair(clib, cal_for("shipped"))
    assert p.run(run_samples(7, 4000, ["pressure"])) >= 1


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31), kinds=KINDS,
       vals=st.none() | st.lists(st.floats(-600, 600, width=32) | st.sampled_from([0.0, 1.0, np.nan]),
                                 min_size=L.NL, max_size=L.NL))  # fmt: skip
def test_learned_across_cycles_match(clib, seed, kinds, vals):
    p = Pair(clib, cal_for("shipped"))
    p.run(run_samples(seed, 2500, kinds))
    kept = p.learned()
    p.restore(kept if vals is None else vals)
    p.run(run_samples(seed + 1, 1500, kinds))
    p.learned()
