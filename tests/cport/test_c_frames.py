"""The C frame codec against firmware_py/core/frames.py: CRC-8, E2E CRC, counter check, scaling, pack and unpack
of EngineSensors and EngineStatus, byte for byte and bit for bit (scaled values compared as IEEE bit patterns)."""

from __future__ import annotations

import ctypes as C
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import frames as F

from .cbind import bytes_in, u8buf

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
SCALED = {"MAP": F.MAP, "SPEED": F.SPEED, "IAC": F.IAC, "COOLANT": F.COOLANT, "TIME_SINCE_START": F.TIME_SINCE_START}
# the order of the scalings inside idm_frames_scale_t (the scaled conveniences' own, not the target's calibration)
_SC_OFFSET = {"MAP": 0, "SPEED": 1, "IAC": 2, "COOLANT": 3, "TIME_SINCE_START": 4}


def bits(x: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", x))[0]


class Scaling(C.Structure):
    _fields_ = [("factor", C.c_double), ("raw_min", C.c_int32), ("raw_max", C.c_int32)]


class Sensors(C.Structure):
    _fields_ = [("status", C.c_int32), ("counter", C.c_int32), ("range_flags", C.c_int32),
                ("map_kpa", C.c_double), ("speed_rpm", C.c_double), ("iac_pct", C.c_double)]  # fmt: skip


class Status(C.Structure):
    _fields_ = [("status", C.c_int32), ("counter", C.c_int32), ("ignition_on", C.c_bool),
                ("engine_running", C.c_bool), ("engine_stalled", C.c_bool), ("range_flag", C.c_bool),
                ("operation_cycle", C.c_int32), ("coolant_c", C.c_double),
                ("time_since_start_s", C.c_double)]  # fmt: skip


def scaling_ptr(clib, name):
    return C.c_void_p(clib.frames_scale_default.value + _SC_OFFSET[name] * C.sizeof(Scaling))


def test_struct_sizes_match(clib):
    assert clib.size("sensors") == C.sizeof(Sensors)
    assert clib.size("status") == C.sizeof(Status)
    for name, sc in SCALED.items():
        got = Scaling.from_address(scaling_ptr(clib, name).value)
        assert (got.factor, got.raw_min, got.raw_max) == (sc.factor, sc.raw_min, sc.raw_max)


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=40), start=st.integers(0, 255))
def test_crc8_matches(clib, data, start):
    assert clib.crc8_j1850(clib.frames_cal_default, bytes_in(data), len(data), start) == F.crc8_j1850(data, start)


def test_crc8_check_value(clib):
    assert clib.crc8_j1850(clib.frames_cal_default, bytes_in(b"123456789"), 9, 0xFF) == 0x4B


@settings(max_examples=200, deadline=None)
@given(frame_id=st.integers(0, 0x7FF), data=st.binary(min_size=8, max_size=8))
def test_e2e_crc_matches(clib, frame_id, data):
    assert clib.e2e_crc(clib.frames_cal_default, frame_id, bytes_in(data)) == F.e2e_crc(frame_id, data)


def test_counter_check_every_pair(clib):
    lost = C.c_int32()
    for prev in range(-1, 16):
        for counter in range(16):
            status = clib.counter_check(clib.frames_cal_default, prev, counter, C.byref(lost))
            assert (status, lost.value) == F.counter_check(prev, counter), (prev, counter)


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(SCALED)), value=ANY_FLOAT | st.integers(-40000, 80000).map(lambda k: k / 400))
def test_to_raw_matches(clib, name, value):
    raw = C.c_int32()
    sat = clib.to_raw(value, scaling_ptr(clib, name), C.byref(raw))
    assert (raw.value, bool(sat)) == F.to_raw(value, SCALED[name])


@settings(max_examples=200, deadline=None)
@given(counter=st.integers(-20, 40), m=ANY_FLOAT, s=ANY_FLOAT, i=ANY_FLOAT)
def test_pack_sensors_matches(clib, counter, m, s, i):
    out = u8buf(8)
    flags = clib.pack_sensors(clib.frames_cal_default, clib.frames_scale_default, counter, m, s, i, out)
    assert (bytes(out), flags) == F.pack_sensors(counter, m, s, i)


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=10) | st.binary(min_size=8, max_size=8))
def test_unpack_sensors_matches(clib, data):
    # random bytes (mostly bad CRC), and good frames packed from raw values below
    got = Sensors()
    clib.unpack_sensors(clib.frames_cal_default, clib.frames_scale_default, bytes_in(data), len(data), C.byref(got))
    want = F.unpack_sensors(data)
    assert (got.status, got.counter, got.range_flags) == (want.status, want.counter, want.range_flags)
    assert [bits(x) for x in (got.map_kpa, got.speed_rpm, got.iac_pct)] == [
        bits(x) for x in (want.map_kpa, want.speed_rpm, want.iac_pct)]  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(counter=st.integers(0, 15), flags=st.integers(0, 7), m=st.integers(0, 65535), s=st.integers(-32768, 32767),
       i=st.integers(0, 65535))  # fmt: skip
def test_raw_roundtrip_matches(clib, counter, flags, m, s, i):
    out = u8buf(8)
    clib.pack_sensors_raw(clib.frames_cal_default, counter, flags, m, s, i, out)
    data = F.pack_sensors_raw(counter, flags, m, s, i)
    assert bytes(out) == data
    got = Sensors()
    clib.unpack_sensors(clib.frames_cal_default, clib.frames_scale_default, bytes_in(data), 8, C.byref(got))
    want = F.unpack_sensors(data)
    assert got.status == F.E2E_OK == want.status
    assert [bits(x) for x in (got.map_kpa, got.speed_rpm, got.iac_pct)] == [
        bits(x) for x in (want.map_kpa, want.speed_rpm, want.iac_pct)]  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(counter=st.integers(-3, 20), ign=st.booleans(), run=st.booleans(), stall=st.booleans(),
       cyc=st.integers(-5, 70000), cool=ANY_FLOAT, tss=ANY_FLOAT)  # fmt: skip
def test_status_pack_unpack_matches(clib, counter, ign, run, stall, cyc, cool, tss):
    out = u8buf(8)
    cal, sc = clib.frames_cal_default, clib.frames_scale_default
    flag = clib.pack_status(cal, sc, counter, ign, run, stall, cyc, cool, tss, out)
    data, want_flag = F.pack_status(counter, ign, run, stall, cyc, cool, tss)
    assert (bytes(out), bool(flag)) == (data, want_flag)
    for frame in (data, bytes([data[0] ^ 1]) + data[1:], data[:7]):
        got = Status()
        clib.unpack_status(cal, sc, bytes_in(frame), len(frame), C.byref(got))
        w = F.unpack_status(frame)
        assert (got.status, got.counter, got.ignition_on, got.engine_running, got.engine_stalled, got.range_flag,
                got.operation_cycle) == tuple(w[:7])  # fmt: skip
        assert (bits(got.coolant_c), bits(got.time_since_start_s)) == (bits(w.coolant_c), bits(w.time_since_start_s))
