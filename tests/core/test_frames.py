"""The portable frame codec (firmware_py/core/frames.py) against cantools, byte-exact, and its E2E checks."""

from __future__ import annotations

import math
from pathlib import Path

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import frames as F

DBC = Path(__file__).parent.parent.parent / "dbc" / "idlemon.dbc"
DB = cantools.database.load_file(str(DBC), strict=True)
SENS = DB.get_message_by_frame_id(F.SENSOR_ID)
STAT = DB.get_message_by_frame_id(F.STATUS_ID)
HARN = DB.get_message_by_frame_id(F.HARNESS_ID)
TRUTH = DB.get_message_by_frame_id(F.TRUTH_ID)


def crc8_bitwise(data: bytes, init: int = 0xFF, poly: int = 0x1D, xorout: int = 0xFF) -> int:
    """The slow, obvious CRC-8 (MSB first) the table-driven one must equal."""
    crc = init
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ xorout


# --- CRC-8 SAE J1850 ---


@pytest.mark.parametrize(
    ("data", "crc"),
    [  # the check value of the CRC catalogue and the examples of the AUTOSAR CRC library (SAE J1850 CRC8)
        (b"123456789", 0x4B),
        (bytes.fromhex("00000000"), 0x59),
        (bytes.fromhex("F20183"), 0x37),
        (bytes.fromhex("0FAA0055"), 0x79),
        (bytes.fromhex("00FF5511"), 0xB8),
        (bytes.fromhex("332255AABBCCDDEEFF"), 0xCB),
        (bytes.fromhex("926B55"), 0x8C),
        (bytes.fromhex("FFFFFFFF"), 0x74),
    ],
)
def test_crc8_j1850_known_values(data, crc):
    assert F.crc8_j1850(data) == crc
    assert crc8_bitwise(data) == crc


@given(st.binary(max_size=64))
def test_crc8_table_equals_bitwise(data):
    assert F.crc8_j1850(data) == crc8_bitwise(data)


@given(st.integers(0, 0x7FF), st.binary(min_size=8, max_size=8))
def test_e2e_crc_covers_data_id_then_bytes_1_to_7(fid, data):
    assert F.e2e_crc(fid, data) == crc8_bitwise(bytes([fid & 0xFF, fid >> 8]) + data[1:])


# --- byte-exact vectors (cantools-checked layout, bitwise-checked CRC) ---


def test_sensor_frame_vector():
    data, flags = F.pack_sensors(3, 22.46, -3.25, 4.935)
    assert flags == 0
    assert data == bytes.fromhex("49 03 C6 08 F3 FF 47 13")
    assert data[0] == crc8_bitwise(bytes([0x00, 0x01]) + data[1:])


def test_status_frame_vector():
    data, flag = F.pack_status(1, True, True, False, 7, 55.5, 12.3)
    assert not flag
    body = bytes.fromhex("31 07 00 2B 02 7B 00")
    assert data == bytes([crc8_bitwise(b"\x00\x02" + body)]) + body


def test_harness_frame_vector():
    data, flags = F.pack_harness(2, F.CMD_ON, F.CMD_RELEASE, F.CMD_ON, F.CYCLE_END, -10.5)
    assert flags == 0
    body = bytes.fromhex("02 6E E6 FB 00 00 00")  # 0x6E = 2 | 3 << 2 | 2 << 4 | 1 << 6
    assert data == bytes([crc8_bitwise(b"\xf0\x06" + body)]) + body


def test_harness_frame_vector_with_fault_sizes():
    # valve -0.219 % = raw -219 = 0xF25 (s12), pressure +0.9 kPa = raw 180 = 0x0B4 (s12)
    data, flags = F.pack_harness(5, F.CMD_ON, F.CMD_ON, 0, 0, 0.0, -0.219, 0.9)
    assert flags == 0
    body = bytes.fromhex("05 0A 00 00 25 4F 0B")  # bits 40..51 = 0xF25, bits 52..63 = 0x0B4
    assert data == bytes([crc8_bitwise(b"\xf0\x06" + body)]) + body
    h = F.unpack_harness(data)
    assert (h.valve_size, h.pressure_size) == (pytest.approx(-0.219), pytest.approx(0.9))
    assert F.pack_harness(0, F.CMD_ON, valve_size=3.0)[1] == F.HARN_RANGE  # saturated, said so


def test_truth_frame_vector():
    data, flag = F.pack_truth(12345, True, False, True, -3.21, 10.0)
    assert not flag
    assert data == bytes.fromhex("39 30 00 05 BF FE E8 03")


# --- against cantools: raw integers in, the same bytes and values out ---

raw_sensors = st.tuples(
    st.integers(0, 15),
    st.integers(F.MAP.raw_min, F.MAP.raw_max),
    st.integers(F.SPEED.raw_min, F.SPEED.raw_max),
    st.integers(F.IAC.raw_min, F.IAC.raw_max),
)


@settings(max_examples=300)
@given(raw_sensors, st.integers(0, 7))
def test_sensors_pack_equals_cantools(raws, flags):
    cnt, m, s, i = raws
    data = F.pack_sensors_raw(cnt, flags, m, s, i)
    ref = SENS.encode(
        {
            "SensCrc": data[0],
            "SensCounter": cnt,
            "MapRangeFlag": flags & 1,
            "SpeedRangeFlag": flags >> 1 & 1,
            "IacRangeFlag": flags >> 2 & 1,
            "ManifoldPressure": m * F.MAP.factor,
            "EngineSpeed": s * F.SPEED.factor,
            "IacCommand": i * F.IAC.factor,
        },
        scaling=True,
        strict=True,
    )
    assert data == ref
    dec = SENS.decode(data, decode_choices=False)
    got = F.unpack_sensors(data)
    assert got.status == F.E2E_OK and got.counter == cnt and got.range_flags == flags
    assert got.map_kpa == pytest.approx(dec["ManifoldPressure"], abs=1e-9)
    assert got.speed_rpm == pytest.approx(dec["EngineSpeed"], abs=1e-9)
    assert got.iac_pct == pytest.approx(dec["IacCommand"], abs=1e-9)
    assert F.unpack_sensors_raw(data)[1:] == (cnt, flags, m, s, i)


finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=300)
@given(
    st.floats(F.MAP.minimum, F.MAP.maximum, **finite),
    st.floats(F.SPEED.minimum, F.SPEED.maximum, **finite),
    st.floats(F.IAC.minimum, F.IAC.maximum, **finite),
)
def test_sensors_scaled_within_half_a_step_and_unflagged_in_range(m, s, i):
    data, flags = F.pack_sensors(0, m, s, i)
    assert flags == 0 and data[1] >> 4 == 0
    dec = SENS.decode(data)
    assert abs(dec["ManifoldPressure"] - m) <= 0.5 * F.MAP.factor + 1e-9
    assert abs(dec["EngineSpeed"] - s) <= 0.5 * F.SPEED.factor + 1e-9
    assert abs(dec["IacCommand"] - i) <= 0.5 * F.IAC.factor + 1e-9


@settings(max_examples=200)
@given(
    st.integers(0, 15),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.integers(0, 65535),
    st.integers(F.COOLANT.raw_min, F.COOLANT.raw_max),
    st.integers(0, F.TIME_SINCE_START.raw_max),
)
def test_status_pack_equals_cantools(cnt, ign, run, stall, cyc, c_raw, t_raw):
    data, flag = F.pack_status(
        cnt, ign, run, stall, cyc, c_raw * F.COOLANT.factor, t_raw * F.TIME_SINCE_START.factor
    )
    assert not flag
    ref = STAT.encode(
        {
            "StatCrc": data[0],
            "StatCounter": cnt,
            "IgnitionOn": int(ign),
            "EngineRunning": int(run),
            "EngineStalled": int(stall),
            "StatRangeFlag": 0,
            "OperationCycle": cyc,
            "CoolantTemp": c_raw * F.COOLANT.factor,
            "TimeSinceStart": t_raw * F.TIME_SINCE_START.factor,
        },
        strict=True,
    )
    assert data == ref
    got = F.unpack_status(data)
    assert got.status == F.E2E_OK
    assert (got.counter, got.ignition_on, got.engine_running, got.engine_stalled, got.operation_cycle) == (
        cnt,
        ign,
        run,
        stall,
        cyc,
    )
    assert got.coolant_c == pytest.approx(c_raw * F.COOLANT.factor)


@settings(max_examples=200)
@given(
    st.integers(0, 15),
    st.integers(0, 3),
    st.integers(0, 3),
    st.integers(0, 3),
    st.integers(0, 3),
    st.integers(F.LOAD_CMD.raw_min, F.LOAD_CMD.raw_max),
    st.integers(F.VALVE_SIZE.raw_min, F.VALVE_SIZE.raw_max),
    st.integers(F.PRESSURE_SIZE.raw_min, F.PRESSURE_SIZE.raw_max),
)
def test_harness_pack_equals_cantools(cnt, v, p, ld, cy, raw, rv, rp):
    vs, ps = rv * F.VALVE_SIZE.factor, rp * F.PRESSURE_SIZE.factor
    data, flags = F.pack_harness(cnt, v, p, ld, cy, raw * F.LOAD_CMD.factor, vs, ps)
    assert flags == 0
    ref = HARN.encode(
        {
            "HarnCrc": data[0],
            "HarnCounter": cnt,
            "ValveFaultCmd": v,
            "PressureFaultCmd": p,
            "LoadCmd": ld,
            "CycleCmd": cy,
            "LoadTorqueCmd": raw * F.LOAD_CMD.factor,
            "ValveFaultSize": vs,
            "PressureFaultSize": ps,
        },
        strict=True,
    )
    assert data == ref
    assert F.unpack_harness(data) == F.Harness(
        F.E2E_OK, cnt, v, p, ld, cy, pytest.approx(raw * F.LOAD_CMD.factor), pytest.approx(vs), pytest.approx(ps)
    )


@settings(max_examples=200)
@given(
    st.integers(0, F.SAMPLE_INDEX_MAX),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.integers(F.TORQUE.raw_min, F.TORQUE.raw_max),
    st.integers(F.TORQUE.raw_min, F.TORQUE.raw_max),
)
def test_truth_pack_equals_cantools(k, v, p, la, t_raw, l_raw):
    data, flag = F.pack_truth(k, v, p, la, t_raw * F.TORQUE.factor, l_raw * F.TORQUE.factor)
    assert not flag
    ref = TRUTH.encode(
        {
            "SampleIndex": k,
            "ValveFaultActive": int(v),
            "PressureFaultActive": int(p),
            "LoadActive": int(la),
            "TruthRangeFlag": 0,
            "TfdTrue": t_raw * F.TORQUE.factor,
            "LoadTorque": l_raw * F.TORQUE.factor,
        },
        strict=True,
    )
    assert data == ref
    got = F.unpack_truth(data)
    assert (got.sample_index, got.valve_fault, got.pressure_fault, got.load_active) == (k, v, p, la)


# --- never clip silently ---


@pytest.mark.parametrize(
    ("args", "flag", "signal", "sent"),
    [
        ((150.006, 800.0, 5.0), F.SENS_MAP_RANGE, "ManifoldPressure", 150.0),
        ((-0.006, 800.0, 5.0), F.SENS_MAP_RANGE, "ManifoldPressure", 0.0),
        ((22.0, 8000.2, 5.0), F.SENS_SPEED_RANGE, "EngineSpeed", 8000.0),
        ((22.0, -600.0, 5.0), F.SENS_SPEED_RANGE, "EngineSpeed", -500.0),
        ((22.0, 800.0, 65.0006), F.SENS_IAC_RANGE, "IacCommand", 65.0),
        ((22.0, 800.0, -1.0), F.SENS_IAC_RANGE, "IacCommand", 0.0),
        ((math.nan, 800.0, 5.0), F.SENS_MAP_RANGE, "ManifoldPressure", 0.0),
        ((22.0, math.inf, 5.0), F.SENS_SPEED_RANGE, "EngineSpeed", 8000.0),
        ((22.0, 800.0, -math.inf), F.SENS_IAC_RANGE, "IacCommand", 0.0),
    ],
)
def test_out_of_range_sensor_values_are_saturated_and_flagged(args, flag, signal, sent):
    data, flags = F.pack_sensors(0, *args)
    assert flags == flag
    dec = SENS.decode(data, decode_choices=False)
    assert dec[signal] == pytest.approx(sent)
    name = {
        F.SENS_MAP_RANGE: "MapRangeFlag",
        F.SENS_SPEED_RANGE: "SpeedRangeFlag",
        F.SENS_IAC_RANGE: "IacRangeFlag",
    }
    assert {k: dec[k] for k in name.values()} == {v: int(k == flag) for k, v in name.items()}
    assert F.unpack_sensors(data).range_flags == flag


def test_edges_of_the_range_are_not_flagged():
    assert F.pack_sensors(0, 150.004, 8000.1, 65.0004)[1] == 0
    assert F.pack_sensors(0, -0.004, -500.1, -0.0004)[1] == 0


def test_out_of_range_status_truth_and_harness_are_reported():
    assert F.pack_status(0, True, True, False, 1, 300.0, 1.0)[1] is True
    assert F.unpack_status(F.pack_status(0, True, True, False, 1, 20.0, 7000.0)[0]).range_flag
    data, flag = F.pack_truth(F.SAMPLE_INDEX_MAX + 1, False, False, False, 0.0, 0.0)
    assert (
        flag and F.unpack_truth(data).range_flag and F.unpack_truth(data).sample_index == F.SAMPLE_INDEX_MAX
    )
    assert F.pack_truth(0, False, False, False, 400.0, 0.0)[1]
    assert F.pack_harness(0, load_cmd=F.CMD_ON, load_nm=150.0)[1] == F.HARN_RANGE
    data, flags = F.pack_harness(0, valve_cmd=7)
    assert flags == F.HARN_BAD_CMD and F.unpack_harness(data).valve_cmd == F.CMD_NO_CHANGE


def test_operation_cycle_wraps_rather_than_saturating():
    assert F.unpack_status(F.pack_status(0, True, True, False, 65536 + 5, 20.0, 0.0)[0]).operation_cycle == 5


# --- E2E receive checks ---


@given(st.integers(0, 63), raw_sensors)
def test_every_single_bit_error_is_caught(bit, raws):
    cnt, m, s, i = raws
    data = bytearray(F.pack_sensors_raw(cnt, 0, m, s, i))
    data[bit // 8] ^= 1 << (bit % 8)
    assert F.unpack_sensors(bytes(data)).status == F.E2E_WRONG_CRC


def test_a_frame_under_another_id_fails_the_crc():
    data, _ = F.pack_status(0, True, True, False, 1, 20.0, 0.0)
    assert F.unpack_status(data).status == F.E2E_OK
    assert F.unpack_sensors(data).status == F.E2E_WRONG_CRC  # the data ID is part of the CRC


@pytest.mark.parametrize("n", [0, 1, 7, 9])
def test_wrong_length_is_reported_not_raised(n):
    data = bytes(n)
    assert F.unpack_sensors(data).status == F.E2E_WRONG_DLC
    assert F.unpack_status(data).status == F.E2E_WRONG_DLC
    assert F.unpack_harness(data).status == F.E2E_WRONG_DLC
    assert F.unpack_truth(data).status == F.E2E_WRONG_DLC


@pytest.mark.parametrize(
    ("prev", "new", "expect"),
    [
        (-1, 9, (F.CNT_INITIAL, 0)),
        (3, 4, (F.CNT_OK, 0)),
        (15, 0, (F.CNT_OK, 0)),
        (7, 7, (F.CNT_REPEATED, 0)),
        (3, 5, (F.CNT_LOST, 1)),
        (14, 1, (F.CNT_LOST, 2)),
        (3, 7, (F.CNT_WRONG_SEQUENCE, 3)),
        (5, 4, (F.CNT_WRONG_SEQUENCE, 14)),
    ],
)
def test_counter_check(prev, new, expect):
    assert F.counter_check(prev, new) == expect


def test_counter_is_taken_modulo_16():
    assert F.unpack_sensors(F.pack_sensors(19, 22.0, 800.0, 5.0)[0]).counter == 3
