"""DTC memory of the monitor: UDS status bytes, the J1979 life cycle, freeze frames, mode 06 results, its image.

Portable core block: fixed-size memory, one entry per monitored fault (``VALVE`` P0507, ``PRESSURE`` P0106,
``LOST_COMM`` U0100, ``VALVE_LOW`` P0506; calibration section "dtc"), no allocation after ``init``, no I/O, no clock
(time is the ``tick`` argument, in ms), faults reported as return codes. The step kernels (``_report_k``,
``_cycle_end_k``, ...) take only integer arrays and scalars and are compiled with numba; the public functions are thin
wrappers.

The host calls ``make_cal`` once, ``init`` (or ``from_image``), then ``report`` per decision,
``operation_cycle_start`` / ``operation_cycle_end`` at ignition on / off, ``clear`` for service 04, and writes
``to_image`` when ``st.generation`` moved. The status byte, the life cycle, the fixed-point formats and the image
layout byte by byte: docs/obd.md. Mode 06: each test belongs to the DTC entry it decides (``MONITOR_TESTS``);
``set_monitor_result`` stores a candidate result that is published (what ``monitor_results`` shows) only while
its J1979 verdict (failed = raw value outside [min, max]) equals the entry's testFailed bit, so mode 06 and the
DTC status never contradict each other (docs/obd.md, "Mode 06").
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numba
import numpy as np
from idlemon.firmware.core import csem
from idlemon.firmware.core.errors import ConfigError

# --- status byte bits -------------------------------------------------------------------------------------
TF = 0x01
TFTOC = 0x02
PENDING = 0x04
CONFIRMED = 0x08
TNCSLC = 0x10
TFSLC = 0x20
TNCTOC = 0x40
WIR = 0x80
STATUS_AFTER_CLEAR = TNCSLC | TNCTOC

# --- entries ----------------------------------------------------------------------------------------------
VALVE = 0
PRESSURE = 1
LOST_COMM = 2
VALVE_LOW = 3
N_DTC = 4
ENTRY_NAMES = ("valve", "pressure", "lost_comm", "valve_low")

# --- event bits returned by report / cycle functions ------------------------------------------------------
EV_NONE = 0
EV_FAILED = 0x01  # qualified failure (testFailed set)
EV_PASSED = 0x02  # qualified pass (testFailed cleared)
EV_PENDING = 0x04  # pendingDTC newly set
EV_CONFIRMED = 0x08  # confirmedDTC newly set
EV_MIL_ON = 0x10
EV_MIL_OFF = 0x20
EV_ERASED = 0x40  # aged out or pending dropped
EV_PERMANENT_ERASED = 0x80
EV_BAD_INDEX = 0x100  # report() with an index outside the memory: ignored
EV_RESUMED = 0x200  # operation_cycle_start() resumed the open cycle of the same id

# --- set_monitor_result status ----------------------------------------------------------------------------
MON_OK = 0  # stored and published
MON_UNKNOWN = 1  # no such (MID, TID) in the table
MON_SATURATED = 2  # the value was clipped to the 16-bit range (its verdict kept)
MON_REFUSED = 4  # a limit does not fit the UASID, or clipping would change the verdict: nothing stored
MON_HELD = 8  # stored as candidate; published when the DTC memory qualifies the same verdict

# --- image status -----------------------------------------------------------------------------------------
IMG_OK = 0
IMG_EMPTY = 1
IMG_BAD_SIZE = 2
IMG_BAD_MAGIC = 3
IMG_BAD_CRC = 4
IMG_FOREIGN = 5
IMG_STATUS_NAMES = ("ok", "empty", "bad size", "bad magic", "bad CRC", "foreign layout")

# --- per-DTC state fields (int64 array d[N_DTC, D_N]) -----------------------------------------------------
D_STATUS = 0  # UDS status byte
D_DEB = 1  # debounce direction: 0 none, 1 failing reports running, -1 passing reports running
D_DEB_T0 = 2  # tick at which the current run of equal reports started
D_FAIL_CYC = 3  # consecutive operation cycles that ended with TFTOC (saturates at 255)
D_PASS_CYC = 4  # consecutive completed passing cycles while WIR is on
D_WARMUPS = 5  # warm-up cycles without failure since WIR went off (aging counter)
D_PERM = 6  # permanent DTC flag
D_FF_SEQ = 7  # freeze-frame sequence number (0 = no frame)
D_FF_MAP = 8  # 0.01 kPa
D_FF_RPM = 9  # 0.25 rpm
D_FF_SPEED = 10  # km/h
D_FF_COOLANT = 11  # C (signed)
D_FF_IAC = 12  # 0.01 %
D_FF_TICK = 13  # tick of the snapshot
D_FF_FV = 14  # fault estimator's valve bias estimate, 0.01 % (signed; FF_NA = not available: estimator off)
D_FF_FP = 15  # fault estimator's MAP bias estimate, 0.01 kPa (signed; FF_NA = not available)
D_N = 16
FF_NA = -32768  # a freeze-frame estimate that was not available (the estimator not running)

# --- global fields (int64 array g[G_N]) -------------------------------------------------------------------
G_GEN = 0  # generation: +1 per persistent change
G_FF_SEQ = 1  # next freeze-frame sequence number (starts at 1)
G_WARMUPS_CLR = 2  # warm-up cycles since the last clear (PID 30), saturates at 255
G_IN_CYCLE = 3  # 1 between operation_cycle_start and operation_cycle_end
G_CYCLES = 4  # operation cycles ended since init (u32 wrap)
G_CYCLE_ID = 5  # id of the open operation cycle as given by the host (0xFFFFFFFF = none)
G_CLEARS = 6  # clears (service 04) since init, not persisted: lets the host notice one (monitor_core)
G_N = 7
NO_CYCLE_ID = 0xFFFFFFFF

# --- per-DTC calibration (int64 array c[N_DTC, C_N]) ------------------------------------------------------
C_CODE = 0  # 16-bit DTC (J2012 two-byte form: P0507 = 0x0507, U0100 = 0xC100)
C_FAIL_TICKS = 1  # failing reports needed for this long before a qualified failure
C_PASS_TICKS = 2
C_CONFIRM = 3  # consecutive failing cycles to confirm (2)
C_MIL_OFF = 4  # consecutive passing cycles to switch WIR off (3)
C_ERASE = 5  # warm-up cycles without failure to erase (40)
C_N = 6

# --- mode 06 fields ---------------------------------------------------------------------------------------
M_VALUE = 0  # published result (the image holds these four)
M_MIN = 1
M_MAX = 2
M_VALID = 3
M_C_VALUE = 4  # candidate result, waiting for the DTC memory to qualify its verdict (not persisted)
M_C_MIN = 5
M_C_MAX = 6
M_C_VALID = 7
M_C_FAIL = 8  # candidate verdict: 1 = outside its limits
M_N = 9
MC_MID = 0
MC_TID = 1
MC_UASID = 2
MC_SIGNED = 3
MC_ENTRY = 4  # the DTC entry the test decides
MC_N = 5

# Unit and scaling IDs (SAE J1979 Appendix E) this memory can encode: id -> (signed, scale, unit).
UASID = {
    0x01: (False, 1.0, "count"),
    0x03: (False, 0.01, "count"),
    0x07: (False, 0.25, "rpm"),
    0x10: (False, 1.0, "ms"),
    0x17: (False, 0.01, "kPa"),
    0x24: (False, 1.0, "count"),
    0x2F: (False, 0.01, "%"),
    0x81: (True, 1.0, "count"),
    0x83: (True, 0.01, "count"),
    0x99: (True, 0.1, "kPa"),
    0xAF: (True, 0.01, "%"),
    0xFC: (True, 0.01, "kPa"),
}

# Mode 06 tests: (name in the "dtc" section, the entry it decides, meaning). MID/TID/UASID: calibration table.
MONITOR_TESTS = (
    ("valve_cusum", VALVE, "IAC valve monitor: decision statistic / its threshold (fails above 1.00)"),
    ("pressure_cusum", PRESSURE, "MAP rationality monitor: decision statistic / its threshold (fails above 1.00)"),
    ("frames_gap", LOST_COMM, "sensor frame supervision: frame gap or silence vs the frame timeout (ms)"),
    ("valve_low_cusum", VALVE_LOW, "IAC valve monitor, less air: decision statistic / its threshold"
     " (fails above 1.00)"),
    ("valve_est", VALVE, "fault estimator: valve bias estimate, % of opening (fails above +v_alt/2)"),
    ("valve_low_est", VALVE_LOW, "fault estimator: valve bias estimate, % of opening (fails below -v_alt/2)"),
    ("pressure_est", PRESSURE, "fault estimator: MAP bias estimate, kPa (fails outside +/-p_alt/2)"),
)
N_DECIDING = 4  # the first N_DECIDING tests are the deciding tests of the entries, in entry order
N_MON = len(MONITOR_TESTS)


@dataclass(frozen=True)
class DtcCal:
    """Constant arrays derived once from the "dtc" calibration section."""

    c: np.ndarray  # int64[N_DTC, C_N]
    mon: np.ndarray  # int64[N_MON, MC_N]
    mon_scale: np.ndarray  # float64[N_MON]: scaled units per raw bit
    tick_ms: float
    descriptions: tuple[str, ...]


class DtcState:
    """Mutable DTC memory: three preallocated integer arrays (layouts: D_*, G_*, M_* above)."""

    __slots__ = ("cal", "d", "g", "m")

    def __init__(self, cal: DtcCal):
        self.cal = cal
        self.d = np.zeros((N_DTC, D_N), dtype=np.int64)
        self.g = np.zeros(G_N, dtype=np.int64)
        self.m = np.zeros((N_MON, M_N), dtype=np.int64)

    @property
    def generation(self) -> int:
        return int(self.g[G_GEN])

    def status(self, idx: int) -> int:
        return int(self.d[idx, D_STATUS])

    def code(self, idx: int) -> int:
        return int(self.cal.c[idx, C_CODE])

    def copy(self) -> DtcState:
        other = DtcState(self.cal)
        other.d[:] = self.d
        other.g[:] = self.g
        other.m[:] = self.m
        return other


# --- DTC text form ----------------------------------------------------------------------------------------
def dtc_to_str(code: int) -> str:
    """J2012 two-byte code to text: 0x0507 -> "P0507", 0xC100 -> "U0100"."""
    return "PCBU"[(code >> 14) & 3] + str((code >> 12) & 3) + f"{code & 0x0FFF:03X}"


def dtc_from_str(text: str) -> int:
    """ "P0507" -> 0x0507; ValueError on anything else."""
    t = text.strip().upper()
    if len(t) != 5 or t[0] not in "PCBU" or t[1] not in "0123":
        raise ValueError(f"not a DTC: {text!r}")
    return ("PCBU".index(t[0]) << 14) | (int(t[1]) << 12) | int(t[2:], 16)


# --- calibration ------------------------------------------------------------------------------------------
def make_cal(table=None) -> DtcCal:
    """Validate the "dtc" section and derive the constant arrays (ConfigError names a bad entry)."""
    if table is None:
        from idlemon.firmware.core.calibration import TABLE as table
    sec = table["dtc"]

    def get(name):
        if name not in sec:
            raise ConfigError(f"dtc.{name}", "missing from the calibration table")
        return sec[name].value

    def get_int(name, lo, hi):
        v = get(name)
        if isinstance(v, str):
            try:
                v = dtc_from_str(v) if name.startswith("code_") else int(v, 0)
            except ValueError as exc:
                raise ConfigError(f"dtc.{name}", str(exc)) from None
        if not float(v).is_integer() or not lo <= v <= hi:
            raise ConfigError(f"dtc.{name}", f"{v!r} is not an integer in [{lo}, {hi}]")
        return int(v)

    tick_ms = float(get("tick_ms"))
    if not tick_ms > 0:
        raise ConfigError("dtc.tick_ms", f"{tick_ms!r} must be > 0")
    c = np.zeros((N_DTC, C_N), dtype=np.int64)
    descriptions = []
    for i, name in enumerate(ENTRY_NAMES):
        c[i, C_CODE] = get_int(f"code_{name}", 0, 0xFFFF)
        for field, key in ((C_FAIL_TICKS, "fail_ms_"), (C_PASS_TICKS, "pass_ms_")):
            ms = float(get(key + name))
            if not 0 <= ms <= 3.6e6:
                raise ConfigError(f"dtc.{key}{name}", f"{ms!r} must be in [0, 3600000] ms")
            c[i, field] = csem.round_half_up(ms / tick_ms)
        c[i, C_CONFIRM] = get_int("confirm_cycles", 1, 255)
        c[i, C_MIL_OFF] = get_int("mil_off_cycles", 1, 255)
        c[i, C_ERASE] = get_int("erase_warmups", 1, 255)
        descriptions.append(str(sec[f"code_{name}"].doc))
    if len(set(c[:, C_CODE].tolist())) != N_DTC:
        raise ConfigError("dtc.code_*", "DTC codes must differ")
    mon = np.zeros((N_MON, MC_N), dtype=np.int64)
    scale = np.zeros(N_MON, dtype=np.float64)
    for j, (name, entry, _) in enumerate(MONITOR_TESTS):
        mon[j, MC_MID] = get_int(f"mid_{name}", 0x01, 0xFF)
        mon[j, MC_TID] = get_int(f"tid_{name}", 0x01, 0xFF)
        u = get_int(f"uasid_{name}", 0x01, 0xFF)
        if u not in UASID:
            raise ConfigError(f"dtc.uasid_{name}", f"unit/scaling ID 0x{u:02X} not known here")
        if mon[j, MC_MID] % 0x20 == 0:
            raise ConfigError(f"dtc.mid_{name}", "MIDs 00, 20, 40 ... are support bitmaps")
        mon[j, MC_UASID] = u
        mon[j, MC_SIGNED] = int(UASID[u][0])
        mon[j, MC_ENTRY] = entry
        scale[j] = UASID[u][1]
    pairs = {(int(a), int(b)) for a, b in mon[:, :2]}
    if len(pairs) != N_MON:
        raise ConfigError("dtc.tid_*", "(MID, TID) pairs must differ")
    return DtcCal(c=c, mon=mon, mon_scale=scale, tick_ms=tick_ms, descriptions=tuple(descriptions))


# --- kernels (numba; arrays and scalars only; never raise) ------------------------------------------------
@numba.njit(cache=True)
def _sat(x, lo, hi):
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@numba.njit(cache=True)
def _quant(x, lo, hi, nan_value):
    """floor(x + 0.5) saturated to [lo, hi] (the comparisons first, so +/-inf saturates too); NaN -> nan_value."""
    if x != x:
        return nan_value
    if x >= hi:
        return hi
    if x <= lo:
        return lo
    return _sat(csem.round_half_up(x), lo, hi)


@numba.njit(cache=True)
def _snapshot(d, i, tick, ff_map, ff_rpm, ff_speed, ff_iac, ff_coolant, ff_fv, ff_fp):
    d[i, D_FF_MAP] = ff_map
    d[i, D_FF_RPM] = ff_rpm
    d[i, D_FF_SPEED] = ff_speed
    d[i, D_FF_IAC] = ff_iac
    d[i, D_FF_COOLANT] = ff_coolant
    d[i, D_FF_TICK] = tick & 0xFFFFFFFF
    d[i, D_FF_FV] = ff_fv
    d[i, D_FF_FP] = ff_fp


@numba.njit(cache=True)
def _report_k(d, g, c, i, failed, tick, map_kpa, rpm, speed_kph, iac_pct, coolant_c, fv_pct, fp_kpa):
    """``_report_raw_k`` with the freeze-frame values scaled (NaN, a value the host does not have: 0 / the
    range's low end; the estimates FF_NA), each quantised to its field first."""
    return _report_raw_k(d, g, c, i, failed, tick, _quant(map_kpa * 100.0, 0, 65535, 0),
                         _quant(rpm * 4.0, 0, 65535, 0), _quant(speed_kph, 0, 255, 0),
                         _quant(iac_pct * 100.0, 0, 65535, 0), _quant(coolant_c, -40, 215, -40),
                         _quant(fv_pct * 100.0, -32767, 32767, FF_NA),
                         _quant(fp_kpa * 100.0, -32767, 32767, FF_NA))  # fmt: skip


@numba.njit(cache=True)
def _report_raw_k(d, g, c, i, failed, tick, ff_map, ff_rpm, ff_speed, ff_iac, ff_coolant, ff_fv, ff_fp):
    """One raw test result; the freeze-frame values already in their fields' units (0.01 kPa 0..65535, 0.25 rpm
    0..65535, km/h 0..255, 0.01 % 0..65535, C -40..215; the estimates 0.01 % and 0.01 kPa -32767..32767, FF_NA
    not available): integer arithmetic only."""
    if i < 0 or i >= d.shape[0]:
        return EV_BAD_INDEX
    ev = EV_NONE
    direction = 1 if failed else -1
    if d[i, D_DEB] != direction:
        d[i, D_DEB] = direction
        d[i, D_DEB_T0] = csem.u32(tick)
    need = c[i, C_FAIL_TICKS] if failed else c[i, C_PASS_TICKS]
    if csem.elapsed_ms(csem.u32(tick), d[i, D_DEB_T0]) < need:  # 32-bit clock, wrap-safe
        return ev
    s = d[i, D_STATUS]
    old = s
    if failed:
        if (s & TF) == 0:
            ev |= EV_FAILED
        s = (s | TF | TFTOC | TFSLC) & ~(TNCSLC | TNCTOC)
        if (s & PENDING) == 0:
            s |= PENDING
            ev |= EV_PENDING
        if d[i, D_FF_SEQ] == 0:
            d[i, D_FF_SEQ] = g[G_FF_SEQ]
            g[G_FF_SEQ] += 1
            _snapshot(d, i, tick, ff_map, ff_rpm, ff_speed, ff_iac, ff_coolant, ff_fv, ff_fp)
        if (s & WIR) == 0 and d[i, D_FAIL_CYC] >= c[i, C_CONFIRM] - 1:
            if (s & CONFIRMED) == 0:
                ev |= EV_CONFIRMED
            s |= CONFIRMED | WIR
            ev |= EV_MIL_ON
            d[i, D_PERM] = 1
            d[i, D_PASS_CYC] = 0
            d[i, D_WARMUPS] = 0
            _snapshot(d, i, tick, ff_map, ff_rpm, ff_speed, ff_iac, ff_coolant, ff_fv, ff_fp)
    else:
        if (s & TF) != 0:
            ev |= EV_PASSED
        s = s & ~(TF | TNCSLC | TNCTOC)
    if s != old or (ev & EV_CONFIRMED) != 0:
        d[i, D_STATUS] = s
        g[G_GEN] += 1
    return ev


@numba.njit(cache=True)
def _erase_ff(d, i):
    for f in range(D_FF_SEQ, D_N):
        d[i, f] = 0


@numba.njit(cache=True)
def _cycle_end_k(d, g, c, warm_up, events):
    """Close the operation cycle; events[i] gets each entry's EV_* bits. Returns 1 if a cycle was open."""
    was_open = g[G_IN_CYCLE]
    for i in range(d.shape[0]):
        ev = EV_NONE
        s = d[i, D_STATUS]
        failed = (s & TFTOC) != 0
        tested = (s & TNCTOC) == 0
        mil_was_off = (s & WIR) == 0
        if failed:
            d[i, D_FAIL_CYC] = _sat(d[i, D_FAIL_CYC] + 1, 0, 255)
            d[i, D_PASS_CYC] = 0
            d[i, D_WARMUPS] = 0
        elif tested:
            d[i, D_FAIL_CYC] = 0
            if (s & PENDING) != 0:
                s &= ~PENDING
                if (s & CONFIRMED) == 0 and d[i, D_FF_SEQ] != 0:
                    _erase_ff(d, i)
                    ev |= EV_ERASED
            if (s & WIR) != 0:
                d[i, D_PASS_CYC] = _sat(d[i, D_PASS_CYC] + 1, 0, 255)
                if d[i, D_PASS_CYC] >= c[i, C_MIL_OFF]:
                    s &= ~WIR
                    ev |= EV_MIL_OFF
                    d[i, D_PASS_CYC] = 0
                    d[i, D_WARMUPS] = 0
                    if d[i, D_PERM] != 0:
                        d[i, D_PERM] = 0
                        ev |= EV_PERMANENT_ERASED
            elif d[i, D_PERM] != 0:
                d[i, D_PERM] = 0
                ev |= EV_PERMANENT_ERASED
        if not failed and warm_up and mil_was_off and (s & CONFIRMED) != 0:
            d[i, D_WARMUPS] = _sat(d[i, D_WARMUPS] + 1, 0, 255)
            if d[i, D_WARMUPS] >= c[i, C_ERASE]:
                s &= ~(CONFIRMED | PENDING | WIR)
                d[i, D_WARMUPS] = 0
                d[i, D_FAIL_CYC] = 0
                _erase_ff(d, i)
                ev |= EV_ERASED
        d[i, D_STATUS] = s
        d[i, D_DEB] = 0
        events[i] = ev
    if warm_up:
        g[G_WARMUPS_CLR] = _sat(g[G_WARMUPS_CLR] + 1, 0, 255)
    g[G_IN_CYCLE] = 0
    g[G_CYCLE_ID] = NO_CYCLE_ID
    g[G_CYCLES] = (g[G_CYCLES] + 1) & 0xFFFFFFFF
    g[G_GEN] += 1
    return was_open


@numba.njit(cache=True)
def _cycle_start_k(d, g):
    for i in range(d.shape[0]):
        d[i, D_STATUS] = (d[i, D_STATUS] & ~TFTOC) | TNCTOC
        d[i, D_DEB] = 0
    g[G_IN_CYCLE] = 1
    g[G_GEN] += 1


@numba.njit(cache=True)
def cycle_start_k(d, g, c, cycle_id, events):
    """``operation_cycle_start`` for the jitted monitor step: events[i] gets each entry's EV_* bits (of the
    implicit end of an open cycle, or EV_RESUMED); cycle_id < 0 = none. Returns 1 if the cycle was resumed."""
    cid = NO_CYCLE_ID if cycle_id < 0 else cycle_id & 0xFFFFFFFF
    for i in range(events.shape[0]):
        events[i] = EV_NONE
    if g[G_IN_CYCLE] != 0 and cid != NO_CYCLE_ID and g[G_CYCLE_ID] == cid:
        for i in range(events.shape[0]):
            events[i] = EV_RESUMED
        return 1
    if g[G_IN_CYCLE] != 0:
        _cycle_end_k(d, g, c, False, events)
    _cycle_start_k(d, g)
    g[G_CYCLE_ID] = cid
    return 0


@numba.njit(cache=True)
def _clear_k(d, g, m):
    for i in range(d.shape[0]):
        perm = d[i, D_PERM]
        for f in range(D_N):
            d[i, f] = 0
        d[i, D_STATUS] = STATUS_AFTER_CLEAR
        d[i, D_PERM] = perm
    for j in range(m.shape[0]):
        for f in range(M_N):
            m[j, f] = 0
    g[G_WARMUPS_CLR] = 0
    g[G_CLEARS] += 1
    g[G_GEN] += 1


@numba.njit(cache=True)
def _encode(x, scale, signed):
    """Scaled value -> saturated 16-bit raw (two's complement for signed IDs); second result 1 if clipped."""
    if x != x:
        return 0, 1
    r = csem.round_half_up(x / scale) if abs(x / scale) < 1e12 else (1 << 40 if x > 0 else -(1 << 40))
    lo = -32768 if signed else 0
    hi = 32767 if signed else 65535
    clipped = 1 if (r < lo or r > hi) else 0
    r = _sat(r, lo, hi)
    return r & 0xFFFF, clipped


@numba.njit(cache=True)
def _signed(r, sg):
    """16-bit raw -> its integer value (two's complement for signed IDs)."""
    return r - 65536 if sg and r >= 32768 else r


@numba.njit(cache=True)
def mon_index_k(mc, mid, tid):
    """The row of test (mid, tid) in the mode 06 table, -1 if none."""
    for j in range(mc.shape[0]):
        if mc[j, MC_MID] == mid and mc[j, MC_TID] == tid:
            return j
    return -1


@numba.njit(cache=True)
def _set_mon_k(m, mc, scale, d, mid, tid, value, vmin, vmax):
    """``_set_mon_raw_k`` from a scaled value and scaled limits (the host's and the tests' form)."""
    j = mon_index_k(mc, mid, tid)
    if j < 0:
        return MON_UNKNOWN
    sg = mc[j, MC_SIGNED] != 0
    a, ca = _encode(value, scale[j], sg)
    b, cb = _encode(vmin, scale[j], sg)
    e, ce = _encode(vmax, scale[j], sg)
    lo, hi = _signed(b, sg), _signed(e, sg)
    if cb | ce or lo > hi or value != value:
        return MON_REFUSED
    v = _signed(a, sg)
    if ca:  # the clipped side, far enough out to stay clipped
        v = v + (1 << 20) if v > 0 else v - (1 << 20)
    return _set_mon_raw_k(m, mc, d, j, v, value > vmax, value < vmin, lo, hi)


@numba.njit(cache=True)
def _set_mon_raw_k(m, mc, d, j, r, above, below, lo, hi):
    """The candidate result of test j from its raw value r (rounded, any integer; outside the 16-bit range it is
    clipped and MON_SATURATED), the verdict of the unrounded value (above: over the upper limit, below: under the
    lower one) and the raw limits lo <= hi (encodable). Integer arithmetic only."""
    sg = mc[j, MC_SIGNED] != 0
    top = 32767 if sg else 65535
    bot = -32768 if sg else 0
    ca = r < bot or r > top
    v = _sat(r, bot, top)
    # keep the verdict of the unrounded value in the raw one (J1979 decodes the raw ones)
    if above and v <= hi:
        if ca or hi >= top:
            return MON_REFUSED
        v = hi + 1
    elif below and v >= lo:
        if ca or lo <= bot:
            return MON_REFUSED
        v = lo - 1
    elif not above and not below:
        v = min(max(v, lo), hi)
    fail = 1 if (v < lo or v > hi) else 0
    m[j, M_C_VALUE] = v & 0xFFFF
    m[j, M_C_MIN] = lo & 0xFFFF
    m[j, M_C_MAX] = hi & 0xFFFF
    m[j, M_C_VALID] = 1
    m[j, M_C_FAIL] = fail
    status = MON_SATURATED if ca else MON_OK
    if fail == (d[mc[j, MC_ENTRY], D_STATUS] & TF):
        _publish_one(m, j)
    else:
        status |= MON_HELD
    return status


@numba.njit(cache=True)
def _publish_one(m, j):
    m[j, M_VALUE] = m[j, M_C_VALUE]
    m[j, M_MIN] = m[j, M_C_MIN]
    m[j, M_MAX] = m[j, M_C_MAX]
    m[j, M_VALID] = 1


@numba.njit(cache=True)
def _publish_k(m, mc, d, idx):
    """After a report of entry idx: publish its tests' candidates whose verdict is now the entry's testFailed."""
    for j in range(m.shape[0]):
        if mc[j, MC_ENTRY] == idx and m[j, M_C_VALID] != 0 and m[j, M_C_FAIL] == (d[idx, D_STATUS] & TF):
            _publish_one(m, j)


@numba.njit(cache=True)
def shown_result_k(m, mc, d, j):
    """Mode 06 result of test j as a scan tool reads it: (value, min, max), raw 16-bit; zeros while the test has
    not completed since a clear, or while its published result does not agree with its entry's testFailed bit."""
    sg = mc[j, MC_SIGNED] != 0
    v, lo, hi = _signed(m[j, M_VALUE], sg), _signed(m[j, M_MIN], sg), _signed(m[j, M_MAX], sg)
    failed = v < lo or v > hi
    if m[j, M_VALID] != 0 and failed == ((d[mc[j, MC_ENTRY], D_STATUS] & TF) != 0):
        return m[j, M_VALUE], m[j, M_MIN], m[j, M_MAX]
    return 0, 0, 0


# --- public API -------------------------------------------------------------------------------------------
def init(cal: DtcCal) -> DtcState:
    """A fresh memory: no DTC, every test 'not completed' (status 0x50), outside an operation cycle."""
    st = DtcState(cal)
    st.d[:, D_STATUS] = STATUS_AFTER_CLEAR
    st.g[G_FF_SEQ] = 1
    st.g[G_CYCLE_ID] = NO_CYCLE_ID
    return st


def report(
    st: DtcState,
    idx: int,
    failed: bool,
    tick: int,
    map_kpa: float = float("nan"),
    rpm: float = float("nan"),
    speed_kph: float = float("nan"),
    iac_pct: float = float("nan"),
    coolant_c: float = float("nan"),
    fv_pct: float = float("nan"),
    fp_kpa: float = float("nan"),
) -> int:
    """Report one raw test result, debounced here in time (calibration ``fail_ms_*`` / ``pass_ms_*``).

    ``idx``: the entry (VALVE, PRESSURE, LOST_COMM); ``failed``: this decision's result; ``tick``: now, in ms
    (``tick_ms`` per tick); the freeze-frame values, scaled: ``map_kpa`` [kPa], ``rpm``, ``speed_kph`` [km/h],
    ``iac_pct`` [%], ``coolant_c`` [C] (NaN = not available, stored as 0 / -40 C), the fault estimator's
    ``fv_pct`` [%] and ``fp_kpa`` [kPa] (NaN = not available, stored as FF_NA), copied only when a frame is
    stored. Returns the EV_* bits of what changed (EV_PENDING, EV_CONFIRMED, EV_MIL_ON, ...; EV_BAD_INDEX for a
    bad ``idx``). Never raises. A mode 06 candidate of the entry's tests whose verdict the memory now holds is
    published."""
    ev = int(
        _report_k(
            st.d,
            st.g,
            st.cal.c,
            int(idx),
            bool(failed),
            int(tick),
            float(map_kpa),
            float(rpm),
            float(speed_kph),
            float(iac_pct),
            float(coolant_c),
            float(fv_pct),
            float(fp_kpa),
        )
    )
    if not ev & EV_BAD_INDEX:
        _publish_k(st.m, st.cal.mon, st.d, int(idx))
    return ev


def report_raw(st: DtcState, idx: int, failed: bool, tick: int, ff=(0, 0, 0, 0, -40, FF_NA, FF_NA)) -> int:
    """``report`` with the freeze-frame values already in their fields' units, integers (``ff``: MAP 0.01 kPa,
    0.25 rpm, km/h, IAC 0.01 %, coolant C, the estimates 0.01 % and 0.01 kPa or FF_NA; ``_report_raw_k``'s
    ranges): what the monitor reports, and the C API's ``idm_dtc_report_raw`` (a host that runs the memory on its
    own passes its own ``idx``: EV_BAD_INDEX for one outside the table). Never raises."""
    ev = int(_report_raw_k(st.d, st.g, st.cal.c, int(idx), bool(failed), int(tick) & 0xFFFFFFFF,
                           *(int(x) for x in ff)))  # fmt: skip
    if not ev & EV_BAD_INDEX:
        _publish_k(st.m, st.cal.mon, st.d, int(idx))
    return ev


def set_monitor_raw(st: DtcState, j: int, r: int, above: bool, below: bool, lo: int, hi: int) -> int:
    """The candidate result of test row j (0 .. N_MON - 1) from its raw value r (any int32: outside the test's
    16-bit range it is clipped, MON_SATURATED), the verdict of the unrounded value and the raw limits lo <= hi:
    ``_set_mon_raw_k``, the monitor's path and the C API's ``idm_dtc_set_monitor_raw``; MON_* bits."""
    return int(_set_mon_raw_k(st.m, st.cal.mon, st.d, int(j), int(r), bool(above), bool(below), int(lo), int(hi)))


def operation_cycle_start(st: DtcState, cycle_id: int | None = None) -> np.ndarray:
    """Begin an operation cycle; returns EV_* bits per entry (of the implicit end of an open cycle).

    ``cycle_id`` (0 .. 2**32-2, e.g. the EngineStatus operation-cycle counter): if the memory is still inside
    the cycle with that same id (loaded from an image after a restart), the cycle is resumed instead: nothing
    changes and every entry's events are ``EV_RESUMED``.
    """
    events = np.zeros(N_DTC, dtype=np.int64)
    cid = -1 if cycle_id is None else int(cycle_id) & 0xFFFFFFFF
    cycle_start_k(st.d, st.g, st.cal.c, cid, events)
    return events


def operation_cycle_end(st: DtcState, warm_up: bool) -> np.ndarray:
    """End the operation cycle (ignition off); returns EV_* bits per entry. Ignored outside a cycle."""
    events = np.zeros(N_DTC, dtype=np.int64)
    if st.g[G_IN_CYCLE]:
        _cycle_end_k(st.d, st.g, st.cal.c, bool(warm_up), events)
    return events


def clear(st: DtcState) -> None:
    """Service 04: DTCs, freeze frames, mode 06 results, readiness. Permanent DTCs survive."""
    _clear_k(st.d, st.g, st.m)


def set_monitor_result(st: DtcState, mid: int, tid: int, value: float, vmin: float, vmax: float) -> int:
    """The latest result of test (mid, tid); MON_* bits (see "Mode 06 results")."""
    return int(
        _set_mon_k(st.m, st.cal.mon, st.cal.mon_scale, st.d, int(mid), int(tid), float(value), float(vmin), float(vmax))
    )


def limits_fit(cal: DtcCal, mid: int, tid: int, vmin: float, vmax: float) -> bool:
    """True when (mid, tid) is a test of this memory and its limits encode without clipping, with room for a
    failing value on the side(s) a value can fail (checked once by the host at start)."""
    for j in range(N_MON):
        if cal.mon[j, MC_MID] == mid and cal.mon[j, MC_TID] == tid:
            sg = bool(cal.mon[j, MC_SIGNED])
            b, cb = _encode(float(vmin), cal.mon_scale[j], sg)
            e, ce = _encode(float(vmax), cal.mon_scale[j], sg)
            top = 32767 if sg else 65535
            return not (cb or ce) and _signed(b, sg) <= _signed(e, sg) < top
    return False


# --- queries the service handler uses ---------------------------------------------------------------------
def codes_with(st: DtcState, bit: int) -> list[int]:
    """Codes whose status has ``bit`` (CONFIRMED for mode 03, PENDING for mode 07), in entry order."""
    return [int(st.cal.c[i, C_CODE]) for i in range(N_DTC) if st.d[i, D_STATUS] & bit]


def permanent_codes(st: DtcState) -> list[int]:
    return [int(st.cal.c[i, C_CODE]) for i in range(N_DTC) if st.d[i, D_PERM]]


def mil_on(st: DtcState) -> bool:
    return bool(np.any(st.d[:, D_STATUS] & WIR))


def freeze_frames(st: DtcState) -> list[dict]:
    """Stored freeze frames, oldest first (frame number = position), scaled values."""
    rows = [i for i in range(N_DTC) if st.d[i, D_FF_SEQ] != 0]
    rows.sort(key=lambda i: int(st.d[i, D_FF_SEQ]))
    out = []
    for i in rows:
        d = st.d[i]
        out.append(
            dict(
                index=i,
                code=int(st.cal.c[i, C_CODE]),
                map_kpa=d[D_FF_MAP] / 100.0,
                rpm=d[D_FF_RPM] / 4.0,
                speed_kph=int(d[D_FF_SPEED]),
                iac_pct=d[D_FF_IAC] / 100.0,
                coolant_c=int(d[D_FF_COOLANT]),
                tick=int(d[D_FF_TICK]),
                valve_bias_pct=None if d[D_FF_FV] == FF_NA else d[D_FF_FV] / 100.0,
                map_bias_kpa=None if d[D_FF_FP] == FF_NA else d[D_FF_FP] / 100.0,
            )
        )
    return out


def monitor_results(st: DtcState) -> list[tuple[int, int, int, int, int, int]]:
    """(MID, TID, UASID, value, min, max) raw 16-bit; zeros where the test has not completed since a clear (or
    its published result no longer agrees with its entry's testFailed bit: not qualified yet)."""
    out = []
    for j in range(N_MON):
        mc = st.cal.mon[j]
        v, lo, hi = shown_result_k(st.m, st.cal.mon, st.d, j)
        out.append((int(mc[MC_MID]), int(mc[MC_TID]), int(mc[MC_UASID]), int(v), int(lo), int(hi)))
    return out


# --- CRC-32 (IEEE 802.3; same as zlib.crc32) --------------------------------------------------------------
def _crc_table() -> tuple[int, ...]:
    tab = []
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ 0xEDB88320 if c & 1 else c >> 1
        tab.append(c)
    return tuple(tab)


_CRC_TABLE = _crc_table()


def crc32(data: bytes, crc: int = 0) -> int:
    crc ^= 0xFFFFFFFF
    for b in data:
        crc = _CRC_TABLE[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


# --- persistent image -------------------------------------------------------------------------------------
MAGIC = b"IDTC"
LAYOUT_VERSION = 4  # 4: the fault estimator's estimates in the freeze frames, its three mode 06 tests
_HEAD = struct.Struct(">4sBBBBIIHBBII")  # 28 bytes
_ENTRY = struct.Struct(">HBBBBBBIHHBBHIhh")  # 28 bytes
_MON = struct.Struct(">BBBBHHH")  # 10 bytes
_CRC = struct.Struct(">I")


def image_size(cal: DtcCal) -> int:
    return _HEAD.size + N_DTC * _ENTRY.size + N_MON * _MON.size + _CRC.size


def to_image(st: DtcState) -> bytes:
    """The fixed-layout persistent image (see module docstring) ending in its CRC-32."""
    g = st.g
    parts = [
        _HEAD.pack(
            MAGIC,
            LAYOUT_VERSION,
            N_DTC,
            N_MON,
            0,
            int(g[G_GEN]) & 0xFFFFFFFF,
            int(g[G_FF_SEQ]) & 0xFFFFFFFF,
            int(g[G_WARMUPS_CLR]),
            int(g[G_IN_CYCLE]),
            0,
            int(g[G_CYCLES]) & 0xFFFFFFFF,
            int(g[G_CYCLE_ID]) & 0xFFFFFFFF,
        )
    ]
    for i in range(N_DTC):
        d = [int(x) for x in st.d[i]]
        parts.append(
            _ENTRY.pack(
                int(st.cal.c[i, C_CODE]),
                d[D_STATUS] & 0xFF,
                d[D_FAIL_CYC],
                d[D_PASS_CYC],
                d[D_WARMUPS],
                d[D_PERM],
                0,
                d[D_FF_SEQ] & 0xFFFFFFFF,
                d[D_FF_MAP],
                d[D_FF_RPM],
                d[D_FF_SPEED],
                d[D_FF_COOLANT] + 40,
                d[D_FF_IAC],
                d[D_FF_TICK] & 0xFFFFFFFF,
                d[D_FF_FV],
                d[D_FF_FP],
            )
        )
    for j in range(N_MON):
        mc, m = st.cal.mon[j], st.m[j]
        parts.append(
            _MON.pack(
                int(mc[MC_MID]),
                int(mc[MC_TID]),
                int(mc[MC_UASID]),
                int(m[M_VALID]),
                int(m[M_VALUE]),
                int(m[M_MIN]),
                int(m[M_MAX]),
            )
        )
    body = b"".join(parts)
    return body + _CRC.pack(crc32(body))


def check_image(data: bytes, cal: DtcCal) -> int:
    """IMG_* status of an image without decoding it."""
    if not data:
        return IMG_EMPTY
    if len(data) != image_size(cal):
        return IMG_BAD_MAGIC if data[:4] != MAGIC else IMG_BAD_SIZE
    if data[:4] != MAGIC:
        return IMG_BAD_MAGIC
    if crc32(data[:-4]) != _CRC.unpack_from(data, len(data) - 4)[0]:
        return IMG_BAD_CRC
    head = _HEAD.unpack_from(data, 0)
    if head[1] != LAYOUT_VERSION or head[2] != N_DTC or head[3] != N_MON:
        return IMG_FOREIGN
    off = _HEAD.size
    for i in range(N_DTC):
        if _ENTRY.unpack_from(data, off)[0] != int(cal.c[i, C_CODE]):
            return IMG_FOREIGN
        off += _ENTRY.size
    for j in range(N_MON):
        mid, tid, uasid = _MON.unpack_from(data, off)[:3]
        if (mid, tid, uasid) != tuple(int(x) for x in cal.mon[j, :3]):
            return IMG_FOREIGN
        off += _MON.size
    return IMG_OK


def from_image(data: bytes, cal: DtcCal) -> tuple[DtcState, int]:
    """Decode an image: (state, IMG_OK) or (fresh state, IMG_* reason). Never raises on bad bytes."""
    data = bytes(data or b"")
    status = check_image(data, cal)
    st = init(cal)
    if status != IMG_OK:
        return st, status
    head = _HEAD.unpack_from(data, 0)
    st.g[G_GEN] = head[5]
    st.g[G_FF_SEQ] = max(1, head[6])
    st.g[G_WARMUPS_CLR] = head[7]
    st.g[G_IN_CYCLE] = 1 if head[8] else 0
    st.g[G_CYCLES] = head[10]
    st.g[G_CYCLE_ID] = head[11]
    off = _HEAD.size
    for i in range(N_DTC):
        e = _ENTRY.unpack_from(data, off)
        off += _ENTRY.size
        d = st.d[i]
        d[D_STATUS], d[D_FAIL_CYC], d[D_PASS_CYC], d[D_WARMUPS], d[D_PERM] = e[1], e[2], e[3], e[4], e[5]
        d[D_FF_SEQ], d[D_FF_MAP], d[D_FF_RPM], d[D_FF_SPEED] = e[7], e[8], e[9], e[10]
        d[D_FF_COOLANT], d[D_FF_IAC], d[D_FF_TICK] = e[11] - 40, e[12], e[13]
        d[D_FF_FV], d[D_FF_FP] = e[14], e[15]
        d[D_DEB] = 0
        d[D_DEB_T0] = 0
    for j in range(N_MON):
        e = _MON.unpack_from(data, off)
        off += _MON.size
        st.m[j, M_VALID], st.m[j, M_VALUE], st.m[j, M_MIN], st.m[j, M_MAX] = e[3] != 0, e[4], e[5], e[6]
    return st, IMG_OK
