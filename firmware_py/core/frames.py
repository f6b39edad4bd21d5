"""The portable frame codec of dbc/idlemon.dbc: pack / unpack with scaling, CRC-8 SAE J1850, counter check.

Both ECUs (the simulator in simbench, the monitor in firmware_py) use this module; it is what a C port
copies. Plain numbers and bytes in, plain numbers and bytes out; no python-can, no cantools, no clocks.
cantools is the reference the tests check this codec against (tests/core/test_frames.py), never used per frame.

Names: ``*_raw`` are the integers on the wire, the others are scaled engineering units (kPa, rpm, %, degC, s,
Nm). All frames are 8 bytes, Intel byte order, laid out as ``struct`` formats below.

E2E protection (EngineSensors, EngineStatus, HarnessCommand), similar to AUTOSAR E2E profile 1:
  byte 0 = CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF, not reflected; check("123456789") = 0x4B)
  over the data ID (frame ID, 2 bytes, low byte first) then bytes 1..7; byte 1 bits 0..3 = rolling counter.

Scaling and overflow behaviour: ``to_raw`` rounds half up (floor(x / factor + 0.5)) and saturates to the
signal's declared [min, max] (the DBC's range, not the field width); a saturated or NaN value sets the
signal's range flag, which the pack functions return and also write into the frame's range-flag bit(s).
Nothing is clipped without saying so. The hosts count the flags (simbench/ecu.py) or raise (harness tools).
Counters are taken modulo 16; the operation cycle counter modulo 65536 (wrapping, not saturating).
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL

# --- frame IDs and periods (from the calibration table, section "frames") -------------------------
SENSOR_ID: int = CAL.value("frames", "sensor_id")
STATUS_ID: int = CAL.value("frames", "status_id")
HARNESS_ID: int = CAL.value("frames", "harness_id")
TRUTH_ID: int = CAL.value("frames", "truth_id")
OBD_FUNCTIONAL_ID: int = CAL.value("frames", "obd_functional_id")
OBD_REQUEST_ID: int = CAL.value("frames", "obd_request_id")
OBD_RESPONSE_ID: int = CAL.value("frames", "obd_response_id")
SENSOR_PERIOD_MS: int = CAL.value("frames", "sensor_period_ms")
STATUS_PERIOD_MS: int = CAL.value("frames", "status_period_ms")
DLC: int = CAL.value("frames", "frame_dlc")
COUNTER_MODULO: int = CAL.value("frames", "e2e_counter_modulo")
MAX_DELTA_COUNTER: int = CAL.value("frames", "e2e_max_delta_counter")

# --- CRC-8 SAE J1850 ------------------------------------------------------------------------------
CRC8_POLY: int = CAL.value("frames", "e2e_crc_poly")
CRC8_INIT: int = CAL.value("frames", "e2e_crc_init")
CRC8_XOROUT: int = CAL.value("frames", "e2e_crc_xorout")


def _crc8_table(poly: int) -> bytes:
    table = bytearray(256)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ poly) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[i] = c
    return bytes(table)


CRC8_TABLE: bytes = _crc8_table(CRC8_POLY)


def crc8_j1850(data: bytes | bytearray, start: int = CRC8_INIT) -> int:
    """CRC-8 SAE J1850 of ``data`` (``start`` = the register before the first byte; final XOR applied)."""
    table = CRC8_TABLE
    crc = start
    for b in data:
        crc = table[crc ^ b]
    return crc ^ CRC8_XOROUT


def e2e_crc(frame_id: int, data: bytes | bytearray) -> int:
    """The E2E CRC of an 8-byte frame: over the data ID (frame ID low byte, high byte) and bytes 1..7."""
    table = CRC8_TABLE
    crc = table[CRC8_INIT ^ (frame_id & 0xFF)]
    crc = table[crc ^ ((frame_id >> 8) & 0xFF)]
    for i in range(1, 8):
        crc = table[crc ^ data[i]]
    return crc ^ CRC8_XOROUT


CRC8_TABLE_U8 = np.frombuffer(CRC8_TABLE, dtype=np.uint8).copy()  # the same table for the jitted decoders


@nb.njit(cache=True)
def e2e_crc_k(frame_id, data):
    """``e2e_crc`` for the jitted step: data = 8 received bytes (a uint8 array)."""
    crc = CRC8_TABLE_U8[(CRC8_INIT ^ (frame_id & 0xFF)) & 0xFF]
    crc = CRC8_TABLE_U8[crc ^ ((frame_id >> 8) & 0xFF)]
    for i in range(1, 8):
        crc = CRC8_TABLE_U8[crc ^ data[i]]
    return np.int64(crc) ^ CRC8_XOROUT


# --- E2E check results ----------------------------------------------------------------------------
E2E_OK = 0  # length and CRC right
E2E_WRONG_DLC = 1  # not 8 bytes (nothing else checked, values zero)
E2E_WRONG_CRC = 2  # CRC mismatch (values decoded but must not be used)

CNT_OK = 0  # counter advanced by one
CNT_INITIAL = 1  # first frame after (re)start: no previous counter
CNT_REPEATED = 2  # same counter as the previous frame (frame repeated / stuck sender)
CNT_LOST = 3  # advanced by 2..MAX_DELTA_COUNTER: frames lost (how many: returned), data usable
CNT_WRONG_SEQUENCE = 4  # advanced by more than MAX_DELTA_COUNTER


def counter_check(prev: int, counter: int) -> tuple[int, int]:
    """(status CNT_*, frames lost) of a rolling counter after ``prev`` (prev < 0: no previous frame)."""
    if prev < 0:
        return CNT_INITIAL, 0
    delta = (counter - prev + COUNTER_MODULO) % COUNTER_MODULO  # operands >= 0: C and Python agree
    if delta == 1:
        return CNT_OK, 0
    if delta == 0:
        return CNT_REPEATED, 0
    if delta <= MAX_DELTA_COUNTER:
        return CNT_LOST, delta - 1
    return CNT_WRONG_SEQUENCE, delta - 1


# --- scaling --------------------------------------------------------------------------------------
class Scaling(NamedTuple):
    """A signal's linear scaling: scaled = raw * factor (no offsets), valid raw in [raw_min, raw_max]."""

    factor: float
    raw_min: int
    raw_max: int

    @property
    def minimum(self) -> float:
        return self.raw_min * self.factor

    @property
    def maximum(self) -> float:
        return self.raw_max * self.factor


def _scaling(factor: float, minimum: float, maximum: float) -> Scaling:
    return Scaling(factor, math.ceil(minimum / factor - 1e-9), math.floor(maximum / factor + 1e-9))


# Ranges as declared in the DBC ([min|max]); factor = the DBC factor.
MAP = _scaling(0.01, 0.0, 150.0)  # kPa, u16
SPEED = _scaling(0.25, -500.0, 8000.0)  # rpm, s16
IAC = _scaling(0.001, 0.0, 65.0)  # %, u16
COOLANT = _scaling(0.1, -40.0, 215.0)  # degC, s16
TIME_SINCE_START = _scaling(0.1, 0.0, 6553.5)  # s, u16
LOAD_CMD = _scaling(0.01, -100.0, 100.0)  # Nm, s16
VALVE_SIZE = _scaling(0.001, -2.047, 2.047)  # % opening, s12 (HarnessCommand ValveFaultSize)
PRESSURE_SIZE = _scaling(0.005, -10.235, 10.235)  # kPa, s12 (HarnessCommand PressureFaultSize)
TORQUE = _scaling(0.01, -300.0, 300.0)  # Nm, s16 (TfdTrue, LoadTorque)
SAMPLE_INDEX_MAX = 0xFFFFFF  # u24


_MAP_F, _MAP_LO, _MAP_HI = MAP.factor, MAP.raw_min, MAP.raw_max
_SPEED_F, _SPEED_LO, _SPEED_HI = SPEED.factor, SPEED.raw_min, SPEED.raw_max
_IAC_F, _IAC_LO, _IAC_HI = IAC.factor, IAC.raw_min, IAC.raw_max


def to_raw(value: float, sc: Scaling) -> tuple[int, bool]:
    """(raw, saturated): round half up, saturate to the declared range; NaN -> (raw_min, True)."""
    if value != value:  # NaN
        return sc.raw_min, True
    x = value / sc.factor + 0.5
    if x >= sc.raw_max + 1:
        return sc.raw_max, True
    if x < sc.raw_min:
        return sc.raw_min, True
    return math.floor(x), False


# --- EngineSensors (0x100, 5 ms) ------------------------------------------------------------------
# byte 0 CRC, byte 1 counter | MapRangeFlag<<4 | SpeedRangeFlag<<5 | IacRangeFlag<<6,
# u16 MAP, s16 speed, u16 IAC
_SENSORS = struct.Struct("<BBHhH")
SENS_MAP_RANGE = 0x1  # range-flag bits as returned by pack_sensors (frame byte 1 bits 4..6)
SENS_SPEED_RANGE = 0x2
SENS_IAC_RANGE = 0x4


class Sensors(NamedTuple):
    status: int  # E2E_*
    counter: int
    range_flags: int  # SENS_*_RANGE bits as received
    map_kpa: float
    speed_rpm: float
    iac_pct: float


def pack_sensors_raw(counter: int, range_flags: int, map_raw: int, speed_raw: int, iac_raw: int) -> bytes:
    """The 8 bytes of EngineSensors from raw values (CRC computed here). Raw values must be in range."""
    b1 = (counter & 0xF) | ((range_flags & 0x7) << 4)
    body = bytearray(_SENSORS.pack(0, b1, map_raw, speed_raw, iac_raw))
    body[0] = e2e_crc(SENSOR_ID, body)
    return bytes(body)


def pack_sensors(counter: int, map_kpa: float, speed_rpm: float, iac_pct: float) -> tuple[bytes, int]:
    """(frame bytes, range flags SENS_*_RANGE) from scaled values; flagged values are sent saturated."""
    m, fm = to_raw(map_kpa, MAP)
    s, fs = to_raw(speed_rpm, SPEED)
    i, fi = to_raw(iac_pct, IAC)
    flags = fm | (fs << 1) | (fi << 2)
    return pack_sensors_raw(counter, flags, m, s, i), flags


@nb.njit(cache=True, inline="always")
def _to_raw_k(value, factor, raw_min, raw_max):
    """``to_raw`` for jitted encoders: (raw, 1 if saturated)."""
    if value != value:
        return raw_min, 1
    x = value / factor + 0.5
    if x >= raw_max + 1:
        return raw_max, 1
    if x < raw_min:
        return raw_min, 1
    return np.int64(math.floor(x)), 0


@nb.njit(cache=True)
def pack_sensors_k(buf, counter, map_kpa, speed_rpm, iac_pct):
    """``pack_sensors`` into buf[8] (a uint8 array) for jitted drivers; returns the range flags."""
    m, fm = _to_raw_k(map_kpa, _MAP_F, _MAP_LO, _MAP_HI)
    s, fs = _to_raw_k(speed_rpm, _SPEED_F, _SPEED_LO, _SPEED_HI)
    i, fi = _to_raw_k(iac_pct, _IAC_F, _IAC_LO, _IAC_HI)
    flags = fm | (fs << 1) | (fi << 2)
    buf[1] = (counter & 0xF) | ((flags & 0x7) << 4)
    buf[2] = m & 0xFF
    buf[3] = (m >> 8) & 0xFF
    buf[4] = s & 0xFF
    buf[5] = (s >> 8) & 0xFF
    buf[6] = i & 0xFF
    buf[7] = (i >> 8) & 0xFF
    buf[0] = e2e_crc_k(SENSOR_ID, buf)
    return flags


def unpack_sensors_raw(data: bytes | bytearray) -> tuple[int, int, int, int, int, int]:
    """(crc, counter, range_flags, map_raw, speed_raw, iac_raw) of an 8-byte EngineSensors frame."""
    crc, b1, m, s, i = _SENSORS.unpack(data)
    return crc, b1 & 0xF, (b1 >> 4) & 0x7, m, s, i


def unpack_sensors(data: bytes | bytearray) -> Sensors:
    """Check and decode EngineSensors; a wrong length gives status E2E_WRONG_DLC and zeros."""
    if len(data) != DLC:
        return Sensors(E2E_WRONG_DLC, 0, 0, 0.0, 0.0, 0.0)
    crc, counter, flags, m, s, i = unpack_sensors_raw(data)
    status = E2E_OK if crc == e2e_crc(SENSOR_ID, data) else E2E_WRONG_CRC
    return Sensors(status, counter, flags, m * MAP.factor, s * SPEED.factor, i * IAC.factor)


@nb.njit(cache=True, inline="always")
def _u16(data, i):
    return np.int64(data[i]) | (np.int64(data[i + 1]) << 8)


@nb.njit(cache=True, inline="always")
def _s16(data, i):
    v = _u16(data, i)
    return v - 65536 if v >= 32768 else v


@nb.njit(cache=True)
def e2e_check_k(frame_id, dlc, data):
    """E2E_* of a received frame for the jitted step: a length other than DLC (or a buffer shorter than 8 bytes)
    is E2E_WRONG_DLC and no byte is read; else the CRC of byte 0 against ``frame_id`` and bytes 1..7."""
    if dlc != DLC or data.shape[0] < DLC:
        return E2E_WRONG_DLC
    return E2E_OK if np.int64(data[0]) == e2e_crc_k(frame_id, data) else E2E_WRONG_CRC


@nb.njit(cache=True)
def sensors_raw_k(data):
    """(counter, range_flags, map_raw, speed_raw, iac_raw) of EngineSensors bytes (``unpack_sensors_raw``)."""
    b1 = np.int64(data[1])
    return b1 & 0xF, (b1 >> 4) & 0x7, _u16(data, 2), _s16(data, 4), _u16(data, 6)


@nb.njit(cache=True)
def status_raw_k(data):
    """(counter, flags byte 1 >> 4, operation_cycle, coolant_raw, time_raw) of EngineStatus bytes; flag bits:
    1 ignition on, 2 engine running, 4 engine stalled, 8 range flag."""
    b1 = np.int64(data[1])
    return b1 & 0xF, (b1 >> 4) & 0xF, _u16(data, 2), _s16(data, 4), _u16(data, 6)


@nb.njit(cache=True)
def status_check_k(frame_id, dlc, data):
    """E2E status | counter << 8 of an EngineStatus frame (the host's simulated clock needs both before the
    frame goes to the core)."""
    e = e2e_check_k(frame_id, dlc, data)
    if e == E2E_WRONG_DLC:
        return e
    return e | ((np.int64(data[1]) & 0xF) << 8)


# --- EngineStatus (0x200, 100 ms) -----------------------------------------------------------------
# byte 0 CRC, byte 1 counter | IgnitionOn<<4 | EngineRunning<<5 | EngineStalled<<6 | StatRangeFlag<<7,
# u16 operation cycle, s16 coolant 0.1 degC, u16 time since start 0.1 s
_STATUS = struct.Struct("<BBHhH")


class Status(NamedTuple):
    status: int  # E2E_*
    counter: int
    ignition_on: bool
    engine_running: bool
    engine_stalled: bool
    range_flag: bool
    operation_cycle: int
    coolant_c: float
    time_since_start_s: float


def pack_status(
    counter: int,
    ignition_on: bool,
    engine_running: bool,
    engine_stalled: bool,
    operation_cycle: int,
    coolant_c: float,
    time_since_start_s: float,
) -> tuple[bytes, bool]:
    """(frame bytes, range flag) of EngineStatus; the flag (also in the frame) marks a saturated value."""
    c, fc = to_raw(coolant_c, COOLANT)
    t, ft = to_raw(time_since_start_s, TIME_SINCE_START)
    flag = fc or ft
    b1 = (counter & 0xF) | (bool(ignition_on) << 4) | (bool(engine_running) << 5)
    b1 |= (bool(engine_stalled) << 6) | (flag << 7)
    body = bytearray(_STATUS.pack(0, b1, operation_cycle & 0xFFFF, c, t))
    body[0] = e2e_crc(STATUS_ID, body)
    return bytes(body), flag


def unpack_status(data: bytes | bytearray) -> Status:
    if len(data) != DLC:
        return Status(E2E_WRONG_DLC, 0, False, False, False, False, 0, 0.0, 0.0)
    crc, b1, cyc, c, t = _STATUS.unpack(data)
    status = E2E_OK if crc == e2e_crc(STATUS_ID, data) else E2E_WRONG_CRC
    return Status(status, b1 & 0xF, bool(b1 & 0x10), bool(b1 & 0x20), bool(b1 & 0x40), bool(b1 & 0x80), cyc,
                  c * COOLANT.factor, t * TIME_SINCE_START.factor)  # fmt: skip


# --- HarnessCommand (0x6F0, event) ----------------------------------------------------------------
# byte 0 CRC, byte 1 counter, byte 2 ValveFaultCmd | PressureFaultCmd<<2 | LoadCmd<<4 | CycleCmd<<6,
# s16 load torque 0.01 Nm (bytes 3-4), s12 valve fault size 0.001 % (bits 40..51), s12 pressure fault size
# 0.005 kPa (bits 52..63); a size of 0 = the scenario's size
_HARNESS = struct.Struct("<BBBhBBB")
CMD_NO_CHANGE = 0
CMD_OFF = 1  # ValveFaultCmd / PressureFaultCmd: force off; LoadCmd: extra load off
CMD_ON = 2  # force on; LoadCmd: extra load = LoadTorqueCmd
CMD_RELEASE = 3  # faults: follow the scenario again; LoadCmd: reserved
CYCLE_END = 1  # CycleCmd: end the operation cycle now
HARN_RANGE = 0x1  # pack_harness flag: load torque saturated
HARN_BAD_CMD = 0x2  # pack_harness flag: a command outside 0..3 was replaced by 0 (no change)


class Harness(NamedTuple):
    status: int  # E2E_*
    counter: int
    valve_cmd: int
    pressure_cmd: int
    load_cmd: int
    cycle_cmd: int
    load_nm: float
    valve_size: float = 0.0  # % opening of a forced valve fault (0 = the scenario's size)
    pressure_size: float = 0.0  # kPa of a forced pressure fault (0 = the scenario's size)


def pack_harness(
    counter: int, valve_cmd: int = 0, pressure_cmd: int = 0, load_cmd: int = 0, cycle_cmd: int = 0,
    load_nm: float = 0.0, valve_size: float = 0.0, pressure_size: float = 0.0,
) -> tuple[bytes, int]:  # fmt: skip
    """(frame bytes, flags HARN_*) of a HarnessCommand. The sizes go with ForceOn (0 = the scenario's size);
    HARN_RANGE when the load or a size was saturated."""
    flags = 0
    cmds = []
    for cmd in (valve_cmd, pressure_cmd, load_cmd, cycle_cmd):
        if not (isinstance(cmd, int) and 0 <= cmd <= 3):
            flags |= HARN_BAD_CMD
            cmd = 0
        cmds.append(cmd)
    raw, sat = to_raw(load_nm, LOAD_CMD)
    rv, sat_v = to_raw(valve_size, VALVE_SIZE)
    rp, sat_p = to_raw(pressure_size, PRESSURE_SIZE)
    flags |= HARN_RANGE if (sat or sat_v or sat_p) else 0
    b2 = cmds[0] | (cmds[1] << 2) | (cmds[2] << 4) | (cmds[3] << 6)
    rv, rp = rv & 0xFFF, rp & 0xFFF
    body = bytearray(_HARNESS.pack(0, counter & 0xF, b2, raw, rv & 0xFF, (rv >> 8) | ((rp & 0xF) << 4), rp >> 4))
    body[0] = e2e_crc(HARNESS_ID, body)
    return bytes(body), flags


def unpack_harness(data: bytes | bytearray) -> Harness:
    if len(data) != DLC:
        return Harness(E2E_WRONG_DLC, 0, 0, 0, 0, 0, 0.0)
    crc, b1, b2, raw, b5, b6, b7 = _HARNESS.unpack(data)
    status = E2E_OK if crc == e2e_crc(HARNESS_ID, data) else E2E_WRONG_CRC
    load = raw * LOAD_CMD.factor
    rv = b5 | ((b6 & 0xF) << 8)
    rp = (b6 >> 4) | (b7 << 4)
    rv, rp = (r - 0x1000 if r & 0x800 else r for r in (rv, rp))
    return Harness(status, b1 & 0xF, b2 & 3, (b2 >> 2) & 3, (b2 >> 4) & 3, (b2 >> 6) & 3, load,
                   rv * VALVE_SIZE.factor, rp * PRESSURE_SIZE.factor)  # fmt: skip


# --- SimTruth (0x6F8, 5 ms) -----------------------------------------------------------------------
# u32: bits 0..23 sample index, 24 valve fault, 25 pressure fault, 26 load active, 27 range flag;
# s16 TfdTrue 0.01 Nm, s16 LoadTorque 0.01 Nm. No E2E (recording only).
_TRUTH = struct.Struct("<Ihh")


class Truth(NamedTuple):
    status: int  # E2E_OK or E2E_WRONG_DLC (no CRC in this frame)
    sample_index: int
    valve_fault: bool
    pressure_fault: bool
    load_active: bool
    range_flag: bool
    tfd_nm: float
    load_nm: float


def pack_truth(
    sample_index: int, valve_fault: bool, pressure_fault: bool, load_active: bool, tfd_nm: float,
    load_nm: float,
) -> tuple[bytes, bool]:  # fmt: skip
    """(frame bytes, range flag) of SimTruth; a flagged value (also in the frame) is sent saturated."""
    sat_k = not 0 <= sample_index <= SAMPLE_INDEX_MAX
    k = min(max(sample_index, 0), SAMPLE_INDEX_MAX)
    t, ft = to_raw(tfd_nm, TORQUE)
    ld, fl = to_raw(load_nm, TORQUE)
    flag = sat_k or ft or fl
    word = k | (bool(valve_fault) << 24) | (bool(pressure_fault) << 25) | (bool(load_active) << 26)
    word |= flag << 27
    return _TRUTH.pack(word, t, ld), flag


def unpack_truth(data: bytes | bytearray) -> Truth:
    if len(data) != DLC:
        return Truth(E2E_WRONG_DLC, 0, False, False, False, False, 0.0, 0.0)
    word, t, ld = _TRUTH.unpack(data)
    return Truth(E2E_OK, word & SAMPLE_INDEX_MAX, bool(word >> 24 & 1), bool(word >> 25 & 1),
                 bool(word >> 26 & 1), bool(word >> 27 & 1), t * TORQUE.factor,
                 ld * TORQUE.factor)  # fmt: skip
