"""The C model-based detector against firmware_py/core/model_fdi.py in float32, for both manifold models:
hypothesis-drawn drives (noise, load steps, valve faults of either sign, MAP sensor jumps and biases, holds at the
input box's edges, alternations, tick gaps short and long, rejected frames) through both, from a cold start and
after restored learned values (the drive's own or arbitrary ones); decision bits, every float state word, every
integer state word and the learned values identical after every frame."""

from __future__ import annotations

import ctypes as C

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import model_fdi as M

from .cbind import ptr

MODELS = ["linear", "nonlinear"]


def drive(seed: int, n: int, kinds: list[str]) -> list[tuple[np.float32, np.float32, np.float32, int]]:
    rng = np.random.default_rng(seed)
    y1 = 22.46 + rng.normal(0, 0.05, n)
    y2 = 800 + rng.normal(0, 4, n)
    th = 4.93 + rng.normal(0, 0.1, n)
    steps = np.ones(n, dtype=np.int64)
    for kind in kinds:
        k0 = int(rng.integers(0, n))
        k1 = min(n, k0 + int(rng.integers(1, 200)))
        if kind == "valve":
            th[k0:k1] += rng.choice([-0.5, 0.22, 0.5])
            y2[k0:k1] += rng.choice([-40.0, 35.0])
        elif kind == "bias":
            y1[k0:] += rng.choice([-1.8, 1.8, 0.5, -3.0])
        elif kind == "load":
            y2[k0:k1] -= rng.uniform(50, 250)
            y1[k0:k1] += rng.uniform(1, 7)
        elif kind == "edge":
            y1[k0:k1] = rng.choice([10.0, 100.0])
            y2[k0:k1] = rng.choice([300.0, 2000.0])
            th[k0:k1] = rng.choice([0.0, 15.0])
        elif kind == "alternate":
            y2[k0:k1:2] = 310.0
            y2[k0 + 1:k1:2] = 1990.0
        elif kind == "gap":
            steps[k0] = int(rng.choice([2, 5, 39, 40, 41, 300]))
        elif kind == "bad":
            y1[k0] = rng.choice([np.nan, np.inf, 150.0, 5.0])
        elif kind == "repeat":
            steps[k0] = 0
    ticks = np.cumsum(steps) + 1000
    return [(np.float32(a), np.float32(b), np.float32(c), int(t)) for a, b, c, t in zip(y1, y2, th, ticks, strict=True)]


KINDS = st.lists(st.sampled_from(["valve", "bias", "load", "edge", "alternate", "gap", "bad", "repeat"]), max_size=6)


class Pair:
    def __init__(self, clib, model):
        self.clib = clib
        self.cal = M.make_cal(np.float32, manifold_model=model)
        self.cali = M.make_cal_i()
        self.cali_c = self.cali.astype(np.int32)  # the C struct's int32_t words
        self.st, self.ist = M.make_state(np.float32)
        self.cst = np.zeros(M.NF, dtype=np.float32)
        self.cist = np.zeros(M.NI, dtype=np.int32)
        clib.mfdi_reset(ptr(self.cst), ptr(self.cist))
        self.check("reset")

    def args(self):
        return ptr(self.cst), ptr(self.cist), ptr(self.cal), ptr(self.cali_c)

    def check(self, what):
        assert (self.cst.view(np.uint32) == self.st.view(np.uint32)).all(), (what, _diff(self.cst, self.st))
        assert (self.cist.astype(np.int64) == self.ist).all(), (what, self.cist, self.ist)

    def run(self, frames):
        for k, (y1, y2, th, tick) in enumerate(frames):
            want = M.step(self.st, self.ist, self.cal, self.cali, y1, y2, th, tick)
            got = self.clib.mfdi_step(*self.args(), y1, y2, th, tick)
            assert got == want, (k, y1, y2, th, tick)
            self.check(k)

    def learned(self):
        a = np.zeros(M.NL, dtype=np.float32)
        b = np.zeros(M.NL, dtype=np.float32)
        M.learned(self.st, self.ist, self.cal, self.cali, a)
        self.clib.mfdi_learned(*self.args(), ptr(b))
        assert a.view(np.uint32).tolist() == b.view(np.uint32).tolist()
        return a

    def restore(self, vals):
        vals = np.asarray(vals, dtype=np.float32)
        M.reset_learned(self.st, self.ist, self.cal, self.cali, vals)
        self.clib.mfdi_reset_learned(*self.args(), ptr(vals.copy()))
        self.check("reset_learned")


def _diff(c, py):
    bad = np.nonzero(c.view(np.uint32) != py.view(np.uint32))[0]
    return [(M.STATE.entries[i].name, float(c[i]), float(py[i])) for i in bad[:5]]


def test_layout_sizes_and_default_cal(clib):
    assert M.STATE.size_bytes() == 4 * M.NF and M.ISTATE.size_bytes() == 4 * M.NI
    assert M.CALIB.size_bytes() == 4 * M.NC
    got = np.ctypeslib.as_array((C.c_float * M.NC).from_address(clib.mfdi_cal_default.value))
    assert got.view(np.uint32).tolist() == M.make_cal(np.float32).view(np.uint32).tolist()


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(50, 700), kinds=KINDS)
def test_drives_match(clib, model, seed, n, kinds):
    Pair(clib, model).run(drive(seed, n, kinds))


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31), kinds=KINDS, kinds2=KINDS,
       vals=st.none() | st.lists(st.floats(-200, 200, width=32) | st.sampled_from([0.0, 1.0, np.nan]),
                                 min_size=M.NL, max_size=M.NL))  # fmt: skip
def test_learned_across_cycles_match(clib, model, seed, kinds, kinds2, vals):
    p = Pair(clib, model)
    p.run(drive(seed, 600, kinds))
    kept = p.learned()
    p.restore(kept if vals is None else vals)
    p.run(drive(seed + 1, 400, kinds2))
    p.learned()
