"""The C fault estimator (firmware_c/fault_estimator.c) against firmware_py/core/fault_estimator.py in float32:
hypothesis-drawn drives (noise, valve faults of either sign as ramps through the manifold, MAP sensor steps large
and small, load steps, holds at the input box's edges, tick gaps short and long, rejected and repeated frames)
through both from a cold start; decision bits, every float state word and every integer state word identical
after every frame, and the default calibration identical to make_cal's; the learned values across operation
cycles (learned / reset_learned, the key-on check) the same in both."""

from __future__ import annotations

import ctypes as C

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import fault_estimator as FE

from .cbind import ptr

KINDS = st.lists(st.sampled_from(["valve", "bias", "small_bias", "load", "edge", "gap", "bad", "repeat"]),
                 max_size=6)  # fmt: skip


def drive(seed: int, n: int, kinds: list[str]) -> list[tuple[np.float32, np.float32, np.float32, int]]:
    rng = np.random.default_rng(seed)
    y1 = 22.46 + rng.normal(0, 0.03, n)
    y2 = 800 + rng.normal(0, 3, n)
    th = 4.93 + rng.normal(0, 0.02, n)
    steps = np.ones(n, dtype=np.int64)
    for kind in kinds:
        k0 = int(rng.integers(0, n))
        k1 = min(n, k0 + int(rng.integers(1, 400)))
        if kind == "valve":  # more (less) air than commanded: the pressure ramps up (down) with the manifold
            d = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.5)
            y1[k0:k1] += d * (1.0 - np.exp(-np.arange(k1 - k0) / 26.0))
            y2[k0:k1] += 20.0 * d
        elif kind == "bias":
            y1[k0:] += rng.choice([-1.8, 1.8, 0.5, -3.0])
        elif kind == "small_bias":  # below the jump gate: the step GLR's
            y1[k0:] += rng.choice([-0.2, 0.15, 0.25])
        elif kind == "load":
            y2[k0:k1] -= rng.uniform(50, 250)
            y1[k0:k1] += rng.uniform(1, 7)
        elif kind == "edge":
            y1[k0:k1] = rng.choice([10.0, 100.0])
            y2[k0:k1] = rng.choice([300.0, 2000.0])
            th[k0:k1] = rng.choice([0.0, 15.0])
        elif kind == "gap":
            steps[k0] = int(rng.choice([2, 5, 40, 41, 300]))
        elif kind == "bad":
            y1[k0] = rng.choice([np.nan, np.inf, 150.0, 5.0])
        elif kind == "repeat":
            steps[k0] = 0
    ticks = np.cumsum(steps) + 1000
    return [(np.float32(a), np.float32(b), np.float32(c), int(t)) for a, b, c, t in zip(y1, y2, th, ticks, strict=True)]


class Pair:
    def __init__(self, clib):
        self.clib = clib
        self.cal = FE.make_cal(np.float32)
        self.cali = FE.make_cal_i()
        self.ccali = self.cali.astype(np.int32)
        self.st, self.ist = FE.make_state(np.float32)
        self.cst = np.zeros(FE.NF, dtype=np.float32)
        self.cist = np.zeros(FE.NI, dtype=np.int32)
        clib.fe_reset(ptr(self.cst), ptr(self.cist))
        self.check("reset")

    def check(self, what):
        bad = np.nonzero(self.cst.view(np.uint32) != self.st.view(np.uint32))[0]
        names = [(FE.STATE.entries[i].name, float(self.cst[i]), float(self.st[i])) for i in bad[:5]]
        assert not bad.size, (what, names)
        assert (self.cist.astype(np.int64) == self.ist).all(), (what, self.cist, self.ist)

    def run(self, frames) -> set[int]:
        seen = set()
        for k, (y1, y2, th, tick) in enumerate(frames):
            want = FE.step(self.st, self.ist, self.cal, self.cali, y1, y2, th, tick)
            got = self.clib.fe_step(ptr(self.cst), ptr(self.cist), ptr(self.cal), ptr(self.ccali), y1, y2, th, tick)
            assert got == want, (k, y1, y2, th, tick, got, want)
            self.check(k)
            seen.add(int(want))
        return seen


def test_layout_sizes_and_default_cal(clib):
    assert FE.STATE.size_bytes() == 4 * FE.NF and FE.ISTATE.size_bytes() == 4 * FE.NI
    got = np.ctypeslib.as_array((C.c_float * FE.NC).from_address(clib.fe_cal_default.value))
    assert got.view(np.uint32).tolist() == FE.make_cal(np.float32).view(np.uint32).tolist()
    goti = np.ctypeslib.as_array((C.c_int32 * FE.NCI).from_address(clib.fe_cali_default.value))
    assert goti.tolist() == FE.make_cal_i().tolist()


def test_faults_are_decided_in_both(clib):
    """A valve ramp and a MAP step: both cores alarm (so the drives reach the decisions, not only the warm-up)."""
    rng_kinds = (["valve"], ["bias"])
    seen = set()
    for seed in range(6):
        for kinds in rng_kinds:
            seen |= Pair(clib).run(drive(seed, 900, kinds))
    assert any(b & FE.D_VALVE for b in seen) and any(b & FE.D_PRESS for b in seen)


@pytest.mark.parametrize("k", [18, 19, 20, 21])
def test_map_step_around_the_key_on_balances_close_matches(clib, k):
    """A MAP step in the flow balance's last frames and just after it (the jump test decides it after the close):
    both name it, with every word identical."""
    frames = drive(k, 400, [])
    frames = [(y1 + np.float32(1.8) if i >= k else y1, y2, th, t) for i, (y1, y2, th, t) in enumerate(frames)]
    pair = Pair(clib)
    seen = pair.run(frames)
    assert any(b & FE.D_PRESS for b in seen) and not any(b & (FE.D_VALVE | FE.D_VALVE_LOW) for b in seen)
    assert pair.ist[FE.I_N_JUMP] == 1


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(50, 900), kinds=KINDS)
def test_drives_match(clib, seed, n, kinds):
    Pair(clib).run(drive(seed, n, kinds))


def _learned_pair(pair: Pair) -> np.ndarray:
    want = np.zeros(FE.NL, dtype=np.float32)
    FE.learned(pair.st, pair.ist, pair.cal, want)
    got = np.zeros(FE.NL, dtype=np.float32)
    pair.clib.fe_learned(ptr(pair.cst), ptr(pair.cist), ptr(pair.cal), ptr(got))
    assert got.view(np.uint32).tolist() == want.view(np.uint32).tolist(), (got, want)
    return want


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31), kinds=KINDS, kinds2=KINDS, fv=st.sampled_from([0.0, 0.2, -0.3]),
       fp=st.sampled_from([0.0, 1.8, -0.5]))
def test_learned_values_across_cycles_match(clib, seed, kinds, kinds2, fv, fp):
    """Cycle 1 drawn as above (with the learned values forced valid so that cycle 2 restores, whatever cycle 1
    learned), then cycle 2 from those values in both: the restored state, the key-on check and every frame."""
    pair = Pair(clib)
    pair.run(drive(seed, 600, kinds))
    vals = _learned_pair(pair)
    vals[FE.L_FV] += np.float32(fv)
    vals[FE.L_FP] += np.float32(fp)
    vals[FE.L_VALID] = np.float32(1.0)
    FE.reset_learned(pair.st, pair.ist, pair.cal, vals)
    clib.fe_reset_learned(ptr(pair.cst), ptr(pair.cist), ptr(pair.cal), ptr(vals))
    pair.check("reset_learned")
    pair.run(drive(seed + 1, 600, kinds2))
    _learned_pair(pair)


def test_undecided_keyon_check_matches(clib):
    """Learned values whose valve and MAP signatures are alike here (0.2 % and 1.2 kPa), cycle 2 with that MAP bias
    from key-on: 'MAP kept, valve repaired' and 'valve kept, sensor replaced' fit alike, the key-on check is
    undecided in both (the tests hold for the cycle) and both hand on the values they were given."""
    pair = Pair(clib)
    pair.run(drive(3, 600, []))
    vals = _learned_pair(pair)
    vals[FE.L_FV], vals[FE.L_FP], vals[FE.L_VALID] = np.float32(0.2), np.float32(1.2), np.float32(1.0)
    FE.reset_learned(pair.st, pair.ist, pair.cal, vals)
    clib.fe_reset_learned(ptr(pair.cst), ptr(pair.cist), ptr(pair.cal), ptr(vals))
    seen = pair.run([(y1 + np.float32(1.2), y2, th, t) for y1, y2, th, t in drive(4, 600, [])])
    assert pair.ist[FE.I_RESTORED] == 3 and seen == {FE.D_HOLD}
    assert _learned_pair(pair).view(np.uint32).tolist() == vals.view(np.uint32).tolist()
