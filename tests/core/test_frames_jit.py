"""The jitted frame decode and encode the monitor step uses, byte-exact against the Python codec (frames.py), for
any bytes and any length."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import frames as F

_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-600.0, 8100.0),
                    st.integers(0, 20000).map(lambda k: k * 0.005))  # fmt: skip


def _buf(data: bytes) -> np.ndarray:
    b = np.zeros(8, np.uint8)
    b[: min(8, len(data))] = np.frombuffer(data[:8], np.uint8)
    return b


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(min_size=0, max_size=12))
def test_decode_equals_the_python_codec(fid, data):
    buf = _buf(data)
    e2e = F.e2e_check_k(fid, len(data), buf)
    if len(data) != 8:
        assert e2e == F.E2E_WRONG_DLC
        return
    assert e2e == (F.E2E_OK if data[0] == F.e2e_crc(fid, data) else F.E2E_WRONG_CRC)
    if fid == F.SENSOR_ID:
        s = F.unpack_sensors(data)
        assert e2e == s.status
        counter, flags, m, sp, i = F.sensors_raw_k(buf)
        assert (counter, flags) == (s.counter, s.range_flags)
        assert (m * F.MAP.factor, sp * F.SPEED.factor, i * F.IAC.factor) == (s.map_kpa, s.speed_rpm, s.iac_pct)
    if fid == F.STATUS_ID:
        s = F.unpack_status(data)
        counter, flags, cyc, c, t = F.status_raw_k(buf)
        assert (counter, bool(flags & 1), bool(flags & 2), bool(flags & 4), bool(flags & 8)) == (
            s.counter, s.ignition_on, s.engine_running, s.engine_stalled, s.range_flag)
        assert (cyc, c * F.COOLANT.factor, t * F.TIME_SINCE_START.factor) == (
            s.operation_cycle, s.coolant_c, s.time_since_start_s)
        assert F.status_check_k(fid, 8, buf) == s.status | (s.counter << 8)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 1000), _values, _values, _values)
def test_jitted_encoder_is_byte_exact(counter, m, s, i):
    buf = np.zeros(8, np.uint8)
    flags = F.pack_sensors_k(buf, counter, m, s, i)
    assert (bytes(buf), flags) == F.pack_sensors(counter, m, s, i)


def test_a_short_buffer_is_never_read():
    assert F.e2e_check_k(F.SENSOR_ID, 8, np.zeros(5, np.uint8)) == F.E2E_WRONG_DLC
