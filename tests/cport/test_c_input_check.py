"""The C input check against firmware_py/core/input_check.py in float32: hypothesis-generated values (NaN, inf,
the range edges and their float32 neighbours, any float32) and tick steps (repeated, backwards, long jumps)
through both; statuses and every state word identical."""

from __future__ import annotations

import ctypes as C

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import input_check as IC

from .cbind import ptr, u32view

CAL = IC.make_cal(np.float32)


def edges(lo, hi):
    pts = []
    for v in (np.float32(lo), np.float32(hi)):
        pts += [v, np.nextafter(v, np.float32(-np.inf)), np.nextafter(v, np.float32(np.inf))]
    return st.sampled_from(pts) | st.floats(width=32, allow_nan=True, allow_infinity=True).map(np.float32) | st.floats(
        float(lo) - 5, float(hi) + 5, width=32).map(np.float32)  # fmt: skip


Y1 = edges(CAL[IC.C_Y1_MIN], CAL[IC.C_Y1_MAX])
Y2 = edges(CAL[IC.C_Y2_MIN], CAL[IC.C_Y2_MAX])
TH = edges(CAL[IC.C_TH_MIN], CAL[IC.C_TH_MAX])
STEP = st.sampled_from([1, 1, 1, 1, 2, 3, 0, -1, 41, -100]) | st.integers(-(2**31), 2**31 - 1)


def test_default_cal_is_the_float32_table(clib):
    got = np.ctypeslib.as_array((C.c_float * IC.NC).from_address(clib.ic_cal_default.value))
    assert got.view(np.uint32).tolist() == CAL.view(np.uint32).tolist()
    assert clib.size("ic_state") == IC.STATE.size_bytes() and clib.size("ic_cal") == IC.CALIB.size_bytes(4)


@settings(max_examples=150, deadline=None)
@given(t0=st.sampled_from([0, 7, 2**31 - 50]), frames=st.lists(st.tuples(Y1, Y2, TH, STEP), min_size=1, max_size=40))
def test_sequences_match(clib, t0, frames):
    py = IC.make_state()
    c = clib.words("ic_state")
    clib.ic_reset(ptr(c))
    assert (c == u32view(py)).all()
    tick = t0
    for y1, y2, th, step in frames:
        tick = int(np.clip(tick + step, -(2**31), 2**31 - 1))
        want = IC.step(py, CAL, y1, y2, th, tick)
        got = clib.ic_step(ptr(c), clib.ic_cal_default, y1, y2, th, tick)
        assert got == want, (y1, y2, th, tick)
        assert (c == u32view(py)).all()
