"""The C frame supervision against firmware_py/core/supervision.py: hypothesis-generated sequences of sensor
frames (any E2E status, counter, range flag, clock step including backwards steps and long gaps, near the 32-bit
clock wrap), silence checks and ignition toggles through both; verdicts and every state word identical."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import supervision as SV

from .cbind import ptr, u32view

DT = st.one_of(st.integers(-50, 50), st.sampled_from([5, 5, 5, 10, 15, 20, 21, 80, 85, 1250, 1251, 5000]),
               st.integers(-(2**31), 2**31 - 1))  # fmt: skip
OP = st.one_of(
    st.tuples(st.just("frame"), DT, st.sampled_from([0, 0, 0, 0, 1, 2]), st.integers(0, 15),
              st.sampled_from([0, 0, 0, 0, 1, 2, 4, 7])),  # fmt: skip
    st.tuples(st.just("time"), DT),
    st.tuples(st.just("ignition"), st.booleans()),
)


def test_layout_sizes(clib):
    assert clib.size("sup_state") == SV.STATE.size_bytes() and clib.size("sup_cal") == SV.CALIB.size_bytes()
    cal = np.frombuffer((np.ctypeslib.as_array((__import__("ctypes").c_uint32 * SV.NC).from_address(
        clib.sup_cal_default.value))).tobytes(), dtype=np.int32)  # fmt: skip
    assert cal.tolist() == SV.make_cal().tolist()


@settings(max_examples=150, deadline=None)
@given(t0=st.sampled_from([0, 1000, 2**32 - 200, 2**32 - 1, 2**31 - 3]), ops=st.lists(OP, min_size=1, max_size=60))
def test_sequences_match(clib, t0, ops):
    cal = SV.make_cal()
    py = SV.init()
    c = clib.words("sup_state")
    clib.sup_reset(ptr(c))
    assert (c == u32view(py)).all()
    ccal = clib.sup_cal_default
    now = t0
    tel_c = np.zeros(7, dtype=np.int32)
    tel_py = np.zeros(7, dtype=np.int64)
    for op in ops:
        if op[0] == "frame":
            _, dt, e2e, counter, flags = op
            now = (now + dt) & 0xFFFFFFFF
            want = SV.step_frame(py, cal, now, e2e, counter, flags)
            got = clib.sup_step_frame(ptr(c), ccal, now, e2e, counter, flags)
        elif op[0] == "time":
            now = (now + op[1]) & 0xFFFFFFFF
            want = SV.step_time(py, cal, now)
            got = clib.sup_step_time(ptr(c), ccal, now)
        else:
            SV.set_ignition(py, op[1], now)
            clib.sup_set_ignition(ptr(c), op[1])
            want = got = 0
        assert got == want, op
        assert (c == u32view(py)).all(), (op, c, py)
    SV.telemetry(tel_py, 0, py)
    clib.sup_telemetry(ptr(c), ptr(tel_c))
    assert tel_c.tolist() == tel_py.tolist()


def test_saturated_counters_match(clib):
    # counters and the tick at the top of their range: both saturate at 2**31 - 1
    cal = SV.make_cal()
    py = SV.init()
    c = clib.words("sup_state")
    clib.sup_reset(ptr(c))
    SV.step_frame(py, cal, 0, 0, 0, 0)
    clib.sup_step_frame(ptr(c), clib.sup_cal_default, 0, 0, 0, 0)
    for i in range(SV.S_TICK, SV.NS):
        if i not in (SV.S_TIMED_OUT, SV.S_IGNITION):
            py[i] = 2**31 - 3
            c[i] = 2**31 - 3
    for k, (dt, e2e, counter, flags) in enumerate([(5, 0, 1, 0), (5, 1, 2, 0), (5, 2, 2, 0), (5, 0, 1, 0),
                                                   (15, 0, 4, 0), (5, 0, 5, 1), (400, 0, 12, 0), (3000, 0, 13, 0)]):
        now = 10 + 5 * k + dt
        assert clib.sup_step_frame(ptr(c), clib.sup_cal_default, now, e2e, counter, flags) == SV.step_frame(
            py, cal, now, e2e, counter, flags)  # fmt: skip
        assert (c == u32view(py)).all()
    assert py[SV.S_N_RX] == 2**31 - 1
