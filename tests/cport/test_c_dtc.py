"""The C DTC memory against firmware_py/core/dtc.py: hypothesis-generated sequences of reports (any entry, bad
indexes, debounce runs, clock steps across the 32-bit wrap, freeze-frame values with NaN, inf, ties), operation
cycle starts (resumed or not) and ends (warm-up or not), clears and mode 06 results (in and out of limits,
clipped, refused, unknown tests) through both: events, statuses, every state word and the NVM image identical
byte for byte after every call; images (valid, corrupted, truncated, foreign) load to the same state."""

from __future__ import annotations

import ctypes as C
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import dtc
from idlemon.firmware.host import c_core

from .cbind import bytes_in, ptr, u8buf

CAL = dtc.make_cal()
N_WORDS = c_core.DTC_WORDS  # the mode 06 tests in 16 and 8 bits
FF = st.one_of(st.sampled_from([float("nan"), float("inf"), -float("inf"), 22.5, 22.505, 800.125, -40.5, 0.0,
                                1e300, -1e300, 655.35, 655.355]),
               st.floats(-100, 20000), st.floats(allow_nan=True, allow_infinity=True))  # fmt: skip
MON = [(int(CAL.mon[j, dtc.MC_MID]), int(CAL.mon[j, dtc.MC_TID])) for j in range(dtc.N_MON)]
VAL = st.one_of(st.sampled_from([0.0, 1.0, 1.005, 0.995, 1.0049999, 655.35, 655.36, 1250.0, 1250.5, -0.01,
                                 float("nan"), float("inf"), 1e13, -1e13, 2.0, 0.5]),
                st.floats(-10, 2000), st.floats(allow_nan=True, allow_infinity=True))  # fmt: skip
DT = st.sampled_from([0, 1, 5, 19, 20, 21, 50, 499, 500, 501, 999, 1000, 1001]) | st.integers(-2**31, 2**31 - 1)
OP = st.one_of(
    st.tuples(st.just("report"), st.sampled_from([0, 1, 2, 3, 0, 1, 2, 3, -1, 4]), st.booleans(), DT, FF, FF, FF,
              FF, FF, FF, FF),
    st.tuples(st.just("report"), st.integers(0, 3), st.booleans(), DT, FF, FF, FF, FF, FF, FF, FF),
    st.tuples(st.just("start"), st.sampled_from([None, 0, 1, 2, 7, 0xFFFFFFFE])),
    st.tuples(st.just("end"), st.booleans()),
    st.tuples(st.just("clear")),
    st.tuples(st.just("mon"), st.sampled_from(MON + [(0xE1, 0x82), (0x01, 0x80)]), VAL,
              st.sampled_from([0.0, -1.0, 0.5]) | VAL, st.sampled_from([1.0, 1250.0, 655.35]) | VAL),
)


def words(st_: dtc.DtcState) -> np.ndarray:
    return c_core.dtc_words(st_.d, st_.g, st_.m)


class Pair:
    """The Python and the C memory side by side."""

    def __init__(self, clib):
        self.clib = clib
        self.py = dtc.init(CAL)
        self.c = clib.words("dtc_state")
        assert self.c.size == N_WORDS
        clib.dtc_init(ptr(self.c))
        self.now = 0

    def image_c(self) -> bytes:
        out = u8buf(dtc.image_size(CAL))
        self.clib.dtc_to_image(ptr(self.c), self.clib.dtc_cal_default, out)
        return bytes(out)

    def check(self, what):
        assert (self.c == words(self.py)).all(), (what, self.c, words(self.py))
        assert self.image_c() == dtc.to_image(self.py), what

    def do(self, op):
        clib, cal = self.clib, self.clib.dtc_cal_default
        ev_c = np.zeros(dtc.N_DTC, dtype=np.uint32)
        if op[0] == "report":
            _, idx, failed, dt, *ff = op
            self.now = (self.now + dt) & 0xFFFFFFFF
            want = dtc.report(self.py, idx, failed, self.now, *ff)
            got = clib.dtc_report(ptr(self.c), cal, idx, failed, self.now, *ff)
        elif op[0] == "start":
            cid = op[1]
            want = dtc.operation_cycle_start(self.py, cid).tolist()
            clib.dtc_cycle_start(ptr(self.c), cal, dtc.NO_CYCLE_ID if cid is None else cid, ptr(ev_c))
            got = ev_c.tolist()
        elif op[0] == "end":
            want = dtc.operation_cycle_end(self.py, op[1]).tolist()
            clib.dtc_cycle_end(ptr(self.c), cal, op[1], ptr(ev_c))
            got = ev_c.tolist()
        elif op[0] == "clear":
            dtc.clear(self.py)
            clib.dtc_clear(ptr(self.c))
            want = got = None
        else:
            _, (mid, tid), v, lo, hi = op
            want = dtc.set_monitor_result(self.py, mid, tid, v, lo, hi)
            got = clib.dtc_set_monitor_result(ptr(self.c), cal, clib.dtc_scale_default, mid, tid, v, lo, hi)
        assert got == want, op
        self.check(op)


class EntryCal(C.Structure):  # idm_dtc_entry_cal_t: C_* order, each field as narrow as its range
    _fields_ = [("code", C.c_uint16), ("fail_ticks", C.c_int32), ("pass_ticks", C.c_int32),
                ("confirm", C.c_uint8), ("mil_off", C.c_uint8), ("erase", C.c_uint8)]  # fmt: skip


class MonCal(C.Structure):  # idm_dtc_mon_cal_t: MC_* order
    _fields_ = [("mid", C.c_uint8), ("tid", C.c_uint8), ("uasid", C.c_uint8), ("is_signed", C.c_int32),
                ("entry", C.c_uint8)]  # fmt: skip


class DtcCal(C.Structure):
    _fields_ = [("c", EntryCal * dtc.N_DTC), ("mon", MonCal * dtc.N_MON)]


def test_sizes_and_default_cal(clib):
    assert clib.size("dtc_state") == 4 * N_WORDS
    assert clib.size("dtc_cal") == C.sizeof(DtcCal)  # 148 bytes (236 as int32 words and 56 of doubles before)
    got = DtcCal.from_address(clib.dtc_cal_default.value)
    rows = [[getattr(got.c[i], n) for n, _ in EntryCal._fields_] for i in range(dtc.N_DTC)]
    assert rows == CAL.c.tolist()
    rows = [[getattr(got.mon[j], n) for n, _ in MonCal._fields_] for j in range(dtc.N_MON)]
    assert rows == CAL.mon.tolist()
    scale = np.ctypeslib.as_array((C.c_double * dtc.N_MON).from_address(clib.dtc_scale_default.value))
    assert scale.tobytes() == CAL.mon_scale.tobytes()


@settings(max_examples=120, deadline=None)
@given(t0=st.sampled_from([0, 2**32 - 300, 123456]), ops=st.lists(OP, min_size=1, max_size=60))
def test_sequences_match(clib, t0, ops):
    p = Pair(clib)
    p.now = t0
    p.check("init")
    for op in ops:
        p.do(op)


def _life_cycle(clib) -> Pair:
    """Pending, confirmed, MIL on, freeze frames, mode 06 results, passing cycles, a clear: a full story."""
    p = Pair(clib)
    for cycle in range(5):
        p.do(("start", cycle))
        for k in range(30):
            fail = cycle < 2 and k > 10
            p.do(("mon", MON[0], 1.5 if fail else 0.3, 0.0, 1.0))
            p.do(("report", 0, fail, 50, 22.5, 800.125, 0.0, 4.93, 85.0, 0.2194, float("nan")))
            p.do(("report", 2, cycle == 1 and k > 20, 50, 30.0, 790.0, 0.0, 5.0, 90.0, -0.005, 1.7968))
        p.do(("end", True))
    return p


def test_life_cycle_matches(clib):
    p = _life_cycle(clib)
    assert p.py.d[0, dtc.D_FF_SEQ] != 0  # the story reached a stored freeze frame


def _images(clib):
    p = _life_cycle(clib)
    good = dtc.to_image(p.py)
    fresh = dtc.to_image(dtc.init(CAL))
    foreign = bytearray(good)
    foreign[4] = 2
    foreign[-4:] = struct.pack(">I", dtc.crc32(bytes(foreign[:-4])))
    other_code = bytearray(good)
    other_code[28:30] = b"\x01\x07"
    other_code[-4:] = struct.pack(">I", dtc.crc32(bytes(other_code[:-4])))
    flipped = bytearray(good)
    flipped[40] ^= 0x10
    zero_seq = bytearray(good)
    zero_seq[12:16] = b"\0\0\0\0"
    zero_seq[-4:] = struct.pack(">I", dtc.crc32(bytes(zero_seq[:-4])))
    return [good, fresh, bytes(foreign), bytes(other_code), bytes(flipped), bytes(zero_seq), good[:-1], good + b"\0",
            b"", b"IDT", b"XDTC" + good[4:], b"\xff" * len(good)]  # fmt: skip


@pytest.mark.parametrize("k", range(12))
def test_images_load_the_same(clib, k):
    data = _images(clib)[k]
    c = clib.words("dtc_state")
    got = clib.dtc_from_image(ptr(c), bytes_in(data), len(data), clib.dtc_cal_default)
    want_st, want = dtc.from_image(data, CAL)
    assert got == want == dtc.check_image(data, CAL)
    assert clib.dtc_check_image(bytes_in(data), len(data), clib.dtc_cal_default) == want
    assert (c == words(want_st)).all()


@settings(max_examples=100, deadline=None)
@given(data=st.binary(min_size=160, max_size=170))
def test_random_images_load_the_same(clib, data):
    c = clib.words("dtc_state")
    got = clib.dtc_from_image(ptr(c), bytes_in(data), len(data), clib.dtc_cal_default)
    want_st, want = dtc.from_image(data, CAL)
    assert got == want and (c == words(want_st)).all()


@settings(max_examples=100, deadline=None)
@given(data=st.binary(max_size=300))
def test_crc32_matches(clib, data):
    assert clib.crc32(bytes_in(data), len(data), 0) == dtc.crc32(data)


@settings(max_examples=100, deadline=None)
@given(body=st.binary(min_size=dtc.image_size(CAL), max_size=dtc.image_size(CAL)))
def test_valid_images_with_any_fields_load_the_same(clib, body):
    # a well-formed image (magic, layout, codes, tests, CRC right) whose every other byte is arbitrary
    good = dtc.to_image(dtc.init(CAL))
    img = bytearray(body)
    img[0:8] = good[0:8]
    for i in range(dtc.N_DTC):
        img[28 + 28 * i:30 + 28 * i] = good[28 + 28 * i:30 + 28 * i]
    for j in range(dtc.N_MON):
        o = 28 + 28 * dtc.N_DTC + 10 * j
        img[o:o + 3] = good[o:o + 3]
    data = bytes(img[:-4]) + struct.pack(">I", dtc.crc32(bytes(img[:-4])))
    c = clib.words("dtc_state")
    got = clib.dtc_from_image(ptr(c), bytes_in(data), len(data), clib.dtc_cal_default)
    want_st, want = dtc.from_image(data, CAL)
    assert got == want == dtc.IMG_OK and (c == words(want_st)).all()
