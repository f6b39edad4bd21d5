"""OBD-II service handler (SAE J1979 / ISO 15031-5 on CAN): request bytes in, answer bytes out, over flat arrays.

Portable core: jitted functions of the request, the DTC memory's arrays (``firmware_py/core/dtc.py``), the live
values' arrays (``firmware_py/core/live.py``) and the handler's calibration arrays; no I/O, no clock, no allocation
per request; the answer is written into a buffer the caller owns. Never raises on any request bytes.

    cal = make_cal(TABLE)                          # once: the "obd" section, validated (ObdCal)
    ci, cb = cal_arrays(cal, ucal)                 # once: integer limits and flags, identification bytes
    n = j1979_k(req, n_req, functional, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out, 0)
    answer = handle(request, functional, dtc_state, live, cal)   # the same as bytes, or None = stay silent

The monitor's dispatcher (J1979 and OBD on UDS, as ``uds.protocol`` selects) is ``uds_service.handle_k``; this
module holds J1979's services 01, 02, 03, 04, 06, 07, 09, 0A and service 22 (manufacturer records FD00-FD04 and,
for OBD on UDS, the J1979 data under the DIDs F4xx / F6xx / F8xx), a list of DIDs per request. Answers byte by
byte and the negative responses: docs/obd.md ("Services"). Services 01-0A answer only with ISO 15031-5's codes
(11 and 12 on physical requests only, 22 for a refused clear) and not at all to a request that names only PIDs,
MIDs, frames or InfoTypes this ECU does not support; service 22 with ISO 14229-1's (13 wrong length, 31 no DID
supported, 14 answer too long; 11, 12, 31 suppressed on functional ones).

Kernel arguments (every one an array the caller owns, or a scalar): ``req`` uint8 request (service ID first),
``n_req`` its length, ``functional`` 1 for the functional ID 0x7DF; the DTC memory ``d``, ``g``, ``m`` and its
calibration ``c``, ``mon`` (``DtcState.d/.g/.m``, ``DtcCal.c/.mon``; service 04 clears the memory in place);
the live values ``lf`` (float32 or float64) and ``li`` (int32); the calibration ``ci`` (int32, ``CAL_I``) and
``cb`` (uint8, ``CAL_B``); ``out`` uint8 of at least ``MIN_ANSWER`` bytes (the caller's capacity: an ECU's
diagnostic buffer may be shorter than ISO-TP's ``MAX_ANSWER``). Returns the answer's length in ``out``, 0 = no
answer (also when ``out`` is shorter than ``MIN_ANSWER``). Every answer but service 22's fits ``MIN_ANSWER``; a
service 22 answer longer than ``min(len(out), MAX_ANSWER)`` is NRC 0x14 (docs/obd.md, "The answer buffer").
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numba as nb
import numpy as np
from idlemon.firmware.core import csem, dtc
from idlemon.firmware.core import live as lv
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout

NRC_SERVICE_NOT_SUPPORTED = 0x11
NRC_SUBFUNCTION_NOT_SUPPORTED = 0x12  # also "invalid format" in J1979 practice
NRC_INCORRECT_LENGTH = 0x13  # ISO 14229-1 (service 22 only)
NRC_RESPONSE_TOO_LONG = 0x14  # ISO 14229-1 (service 22 only)
NRC_CONDITIONS_NOT_CORRECT = 0x22
NRC_REQUEST_OUT_OF_RANGE = 0x31  # ISO 14229-1 (service 22 only): never an answer of services 01-0A
NRCS_15031 = (0x10, 0x11, 0x12, 0x21, 0x22, 0x78)  # the only codes ISO 15031-5 allows services 01-0A
FUNCTIONAL_SILENT_NRCS = frozenset((0x11, 0x12, 0x31, 0x7E, 0x7F))  # ISO 14229-1: never sent to a functional request
MAX_ANSWER = 4095  # the largest ISO-TP message on classic CAN: no answer is longer
# The least answer buffer the entries take: the longest answer of any request but service 22 (whose DID list the
# tester chooses, up to max_dids DIDs: an answer longer than the buffer is NRC 0x14). The longest of them: service
# 02 with 6 PID / frame pairs (max_pids at the top of its range) of 4-byte bitmaps, 1 + 6 * 6 bytes; service 06
# on one MID that holds every mode 06 test, 1 + 9 * N_MON; 19 42 with every DTC, 6 + 5 * N_DTC (01, 03, 06's
# bitmaps, 09, 10 and the other 19 reports are shorter; tests/core/test_obd_answer_buffer.py checks each). 64 here.
MIN_ANSWER = max(1 + 6 * 6, 1 + 9 * dtc.N_MON, 6 + 5 * dtc.N_DTC)

DID_COUNTERS = 0xFD00
DID_DTC_RECORDS = 0xFD01
DID_FREEZE_FRAMES = 0xFD02
DID_SUPERVISION = 0xFD03  # frame supervision counters by reason, SUPERVISION_FIELDS order, u32 each
DID_ENABLE = 0xFD04  # IAC valve monitor enable statistics of this operation cycle: frames tested, suspended (u32)
DID_FF_ESTIMATES = 0xFD05  # the fault estimator's estimates of each stored freeze frame (frame order, as FD02)
ENABLE_FIELDS = ("valve_frames_tested", "valve_frames_suspended")
SUPERVISION_FIELDS = lv.SUPERVISION_NAMES

PIDS_01 = (0x00, 0x01, 0x05, 0x0B, 0x0C, 0x0D, 0x1C, 0x20, 0x30, 0x40, 0x41, 0x4C)
PIDS_02 = (0x00, 0x02, 0x05, 0x0B, 0x0C, 0x0D, 0x20, 0x40, 0x4C)
INFOTYPES_09 = (0x00, 0x02, 0x04, 0x06, 0x0A)
SERVICES = frozenset((0x01, 0x02, 0x03, 0x04, 0x06, 0x07, 0x09, 0x0A, 0x22))  # the service IDs served here
_PIDS_01 = np.array(PIDS_01, dtype=np.int64)  # constants of the kernels
_PIDS_02 = np.array(PIDS_02, dtype=np.int64)
_INFOTYPES_09 = np.array(INFOTYPES_09, dtype=np.int64)

# --- the handler's calibration as arrays (built once by cal_arrays) -----------------------------------------
PROTO_J1979, PROTO_J1979_2, PROTO_BOTH = 0, 1, 2  # uds.protocol: j1979, j1979-2, both
CAL_I = Layout("OBD handler calibration (integer)")
C_MAX_PIDS = CAL_I.add("max_pids", "i32", "PIDs", 1, 6, "most PIDs (pairs) per 01 / 02 request (obd.max_pids)")
C_MAX_DIDS = CAL_I.add("max_dids", "i32", "DIDs", 1, 64, "most DIDs in one service 22 request (obd.max_dids)")
C_OBD_STANDARD = CAL_I.add("obd_standard", "i32", "enum", 1, 255, "PID 1C value (obd.obd_standard)")
C_REFUSE_CLEAR = CAL_I.add("refuse_clear_running", "i32", "-", 0, 1, "1: refuse 04 / 14 while the engine runs")
C_PROTOCOL = CAL_I.add("protocol", "i32", "enum", 0, 2, "protocols served: 0 j1979, 1 j1979-2, 2 both (uds.protocol)")
C_SEVERITY = CAL_I.add("severity", "i32", "-", 0, 255, "DTCSeverity in 19 42 records (uds.severity)")
C_P2_MS = CAL_I.add("p2_ms", "i32", "ms", 0, 65535, "P2server_max announced by 10 01 (uds.p2_server_ms)")
C_P2_STAR_10MS = CAL_I.add("p2_star_10ms", "i32", "10 ms", 0, 65535, "P2*server_max / 10 ms (uds.p2_star_server_ms)")
C_FTB0 = CAL_I.size  # first of the failure-type bytes, one per DTC entry in dtc.ENTRY_NAMES order
for _name in dtc.ENTRY_NAMES:
    CAL_I.add("ftb_" + _name, "i32", "FTB", 0, 255, f"failure-type byte of {_name} in 3-byte DTCs (uds.ftb_{_name})")
NCI = CAL_I.size

# identification bytes: (name, bytes), offsets from this declaration
IDENT_FIELDS = (("vin", 17), ("calid", 16), ("cvn", 4), ("ecu_name", 20))
_offsets = np.cumsum([0] + [n for _, n in IDENT_FIELDS]).tolist()
B_VIN, B_CALID, B_CVN, B_ECU_NAME, NCB = _offsets
CAL_B = {name: (off, n) for (name, n), off in zip(IDENT_FIELDS, _offsets, strict=False)}  # name -> (offset, length)


@dataclass
class Live:
    """Current values the host supplies (scaled units; NaN = not available); ``fill_live`` turns them into the
    live arrays the kernels read (``live.LIVE_F`` / ``live.LIVE_I``)."""

    map_kpa: float = math.nan
    rpm: float = math.nan
    speed_kph: float = 0.0
    coolant_c: float = math.nan
    iac_pct: float = math.nan
    engine_running: bool = False
    frames_rx: int = 0
    frames_rejected: int = 0
    frame_gaps: int = 0
    alarms: int = 0
    supervision: tuple = ()  # SUPERVISION_FIELDS values (empty: this ECU has no frame supervision)
    enable: tuple = ()  # ENABLE_FIELDS values (empty: this ECU reports no enable statistics)


_ZERO_SUP = (0,) * len(SUPERVISION_FIELDS)
_LIVE_I_AT = np.array([lv.I_ENGINE_RUNNING, lv.I_HAVE_SUPERVISION, lv.I_HAVE_ENABLE, lv.I_FRAMES_RX,
                       lv.I_FRAMES_REJECTED, lv.I_FRAME_GAPS, lv.I_ALARMS,
                       *range(lv.I_SUP0, lv.I_SUP0 + len(SUPERVISION_FIELDS)), lv.I_VALVE_TESTED,
                       lv.I_VALVE_SUSPENDED])  # where fill_live's values go  # fmt: skip


def fill_live(live: Live, lf: np.ndarray, li: np.ndarray) -> None:
    """Write a ``Live`` into the live arrays (``live.make()``): the bridge from a host that keeps a ``Live``
    (the monitor core's ``live_values()``) to the kernels; counters saturate to [0, 2**31 - 1] as the step's do."""
    lf[lv.L_MAP_KPA], lf[lv.L_RPM], lf[lv.L_SPEED_KPH] = live.map_kpa, live.rpm, live.speed_kph
    lf[lv.L_COOLANT_C], lf[lv.L_IAC_PCT] = live.coolant_c, live.iac_pct
    have_sup = len(live.supervision) == len(SUPERVISION_FIELDS)
    have_enable = len(live.enable) == len(ENABLE_FIELDS)
    vals = (1 if live.engine_running else 0, int(have_sup), int(have_enable), live.frames_rx, live.frames_rejected,
            live.frame_gaps, live.alarms, *(live.supervision if have_sup else _ZERO_SUP),
            *(live.enable if have_enable else (0, 0)))  # fmt: skip
    li[_LIVE_I_AT] = [min(max(int(v), 0), csem.I32_MAX) for v in vals]


def live_arrays(live: Live | None, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Fresh live arrays holding ``live`` (None: nothing available)."""
    lf, li = lv.make(dtype)
    fill_live(live if live is not None else Live(), lf, li)
    return lf, li


@dataclass(frozen=True)
class ObdCal:
    vin: bytes
    calid: bytes
    cvn: bytes
    ecu_name: bytes
    max_pids: int
    max_dids: int
    obd_standard: int
    refuse_clear_running: bool


def table_cvn(table) -> bytes:
    """Calibration verification number: CRC-32 of the canonical text of the whole calibration table."""
    text = "".join(f"{s}.{n}={table[s][n].value!r};" for s in sorted(table) for n in sorted(table[s]))
    return struct.pack(">I", dtc.crc32(text.encode()))


def make_cal(table=None) -> ObdCal:
    """Validate the "obd" section (ConfigError names a bad entry)."""
    if table is None:
        from idlemon.firmware.core.calibration import TABLE as table
    sec = table["obd"]

    def text(name, n, exact):
        v = str(sec[name].value)
        if not v.isascii() or (len(v) != n if exact else len(v) > n):
            raise ConfigError(
                f"obd.{name}", f"{v!r} must be {'exactly' if exact else 'at most'} {n} ASCII characters"
            )
        return v.encode().ljust(n, b"\0")

    def integer(name, lo, hi):
        v = sec[name].value
        if isinstance(v, str) or not float(v).is_integer() or not lo <= v <= hi:
            raise ConfigError(f"obd.{name}", f"{v!r} is not an integer in [{lo}, {hi}]")
        return int(v)

    return ObdCal(
        vin=text("vin", 17, True),
        calid=text("calid", 16, False),
        cvn=table_cvn(table),
        ecu_name=text("ecu_name", 20, False),
        max_pids=integer("max_pids", 1, 6),
        max_dids=integer("max_dids", 1, 64),
        obd_standard=integer("obd_standard", 1, 255),
        refuse_clear_running=bool(integer("refuse_clear_running", 0, 1)),
    )


_CAL_ARRAYS: dict = {}  # (cal, ucal) -> (ci, cb): the wrappers' calls build each calibration's arrays once


def cal_arrays(cal: ObdCal, ucal=None) -> tuple[np.ndarray, np.ndarray]:
    """The handler's calibration as the kernels read it: (``ci`` int32[NCI], ``cb`` uint8[NCB]), from ``make_cal``'s
    result and ``uds_service.make_cal``'s (None: J1979 only, no UDS entries). Built once per calibration (kept:
    the caller must not write into them)."""
    key = (cal, ucal)
    if key not in _CAL_ARRAYS:
        if len(_CAL_ARRAYS) >= 64:
            _CAL_ARRAYS.clear()
        _CAL_ARRAYS[key] = _build_cal_arrays(cal, ucal)
    return _CAL_ARRAYS[key]


def _build_cal_arrays(cal: ObdCal, ucal) -> tuple[np.ndarray, np.ndarray]:
    ci = np.zeros(NCI, dtype=np.int32)
    ci[C_MAX_PIDS] = cal.max_pids
    ci[C_MAX_DIDS] = cal.max_dids
    ci[C_OBD_STANDARD] = cal.obd_standard
    ci[C_REFUSE_CLEAR] = 1 if cal.refuse_clear_running else 0
    if ucal is not None:
        ci[C_PROTOCOL] = ("j1979", "j1979-2", "both").index(ucal.protocol)
        ci[C_SEVERITY] = ucal.severity
        ci[C_P2_MS] = ucal.p2_ms
        ci[C_P2_STAR_10MS] = ucal.p2_star_ms // 10
        for i in range(dtc.N_DTC):
            ci[C_FTB0 + i] = ucal.ftb[i]
    for e in CAL_I.entries:
        if not e.lo <= ci[e.offset] <= e.hi:
            raise ConfigError(f"obd.{e.name}", f"{int(ci[e.offset])} is not in [{e.lo}, {e.hi}]")
    cb = np.zeros(NCB, dtype=np.uint8)
    for name, (off, n) in CAL_B.items():
        data = getattr(cal, name)
        if len(data) != n:
            raise ConfigError(f"obd.{name}", f"{len(data)} bytes, not {n}")
        cb[off : off + n] = np.frombuffer(data, dtype=np.uint8)
    return ci, cb


_DEFAULT_CAL: ObdCal | None = None


def default_cal() -> ObdCal:
    global _DEFAULT_CAL
    if _DEFAULT_CAL is None:
        _DEFAULT_CAL = make_cal()
    return _DEFAULT_CAL


# --- kernels: helpers (numba; arrays and scalars only; never raise, never allocate) -------------------------
# A writer puts its bytes at out[pos:] and returns the new end; -1 = not supported / not available (nothing
# written), -2 = it does not fit below ``cap`` (nothing written).
NOT_SUPPORTED = -1
NO_ROOM = -2


@nb.njit(cache=True)
def put16(out, pos, v):
    out[pos] = (v >> 8) & 0xFF
    out[pos + 1] = v & 0xFF
    return pos + 2


@nb.njit(cache=True)
def put32(out, pos, v):
    out[pos] = (v >> 24) & 0xFF
    out[pos + 1] = (v >> 16) & 0xFF
    out[pos + 2] = (v >> 8) & 0xFF
    out[pos + 3] = v & 0xFF
    return pos + 4


@nb.njit(cache=True)
def neg_15031(out, sid, nrc, functional):
    """ISO 15031-5 negative answer of services 01-0A: none to a functional request."""
    if functional:
        return 0
    out[0] = 0x7F
    out[1] = sid
    out[2] = nrc
    return 3


@nb.njit(cache=True)
def neg_uds(out, sid, nrc, functional):
    """ISO 14229-1 negative answer; none for the codes a functional request never gets (FUNCTIONAL_SILENT_NRCS)."""
    if functional and (nrc == 0x11 or nrc == 0x12 or nrc == 0x31 or nrc == 0x7E or nrc == 0x7F):
        return 0
    out[0] = 0x7F
    out[1] = sid
    out[2] = nrc
    return 3


@nb.njit(cache=True)
def _sat_round(x, hi):
    """floor(x + 0.5) saturated to [0, hi], the comparisons first (so huge values and +/-inf saturate); x not NaN."""
    if x >= hi:
        return hi
    if x <= 0.0:
        return 0
    r = csem.round_half_up(x)
    return hi if r > hi else r


@nb.njit(cache=True)
def bitmap_put(out, pos, ids, base):
    """4-byte bitmap of base+1 .. base+0x20 of the constant id list ``ids`` (bit 7 of the first byte = base+1)."""
    v = 0
    for p in ids:
        if base < p <= base + 0x20:
            v |= 1 << (base + 0x20 - p)
    return put32(out, pos, v)


@nb.njit(cache=True)
def mid_supported(mon, mid):
    """Mode 06 MIDs answered: 00, every test's MID, and the bitmap MIDs 20, 40 ... that chain to a higher one."""
    if mid == 0:
        return True
    for j in range(mon.shape[0]):
        if mon[j, dtc.MC_MID] == mid:
            return True
    if mid % 0x20 == 0 and mid < 0x100:
        for j in range(mon.shape[0]):
            if mon[j, dtc.MC_MID] > mid:
                return True
    return False


@nb.njit(cache=True)
def mid_bitmap_put(out, pos, mon, base):
    b = np.int64(base)  # a request byte (uint8): base + 0x21 in its own type would wrap in plain Python
    v = 0
    for p in range(b + 1, b + 0x21):
        if mid_supported(mon, p):
            v |= 1 << (b + 0x20 - p)
    return put32(out, pos, v)


@nb.njit(cache=True)
def ff_next(d, prev_seq, prev_i):
    """Entry of the next stored freeze frame after (prev_seq, prev_i) in (sequence, entry) order (storage order,
    oldest first), -1 when none; start with prev_i = -1 (any prev_seq)."""
    best = -1
    for i in range(d.shape[0]):
        s = d[i, dtc.D_FF_SEQ]
        if s == 0:
            continue
        if prev_i >= 0 and (s < prev_seq or (s == prev_seq and i <= prev_i)):
            continue
        if best < 0 or s < d[best, dtc.D_FF_SEQ]:
            best = i
    return best


@nb.njit(cache=True)
def ff_nth(d, k):
    """Entry of freeze frame number k (0 = the oldest), -1 when there are not that many."""
    i = -1
    seq = 0
    for _ in range(k + 1):
        i = ff_next(d, seq, i)
        if i < 0:
            return -1
        seq = d[i, dtc.D_FF_SEQ]
    return i


@nb.njit(cache=True)
def pid_value_put(pid, map_kpa, rpm, speed_kph, coolant_c, iac_pct, out, pos, cap):
    """J1979 encodings of the value PIDs shared by services 01 and 02 (float64 arguments, NaN = not available)."""
    if pid == 0x05:
        x = coolant_c + 40.0
    elif pid == 0x0B:
        x = map_kpa
    elif pid == 0x0D:
        x = speed_kph
    elif pid == 0x4C:
        x = iac_pct * 255.0 / 100.0
    elif pid == 0x0C:
        if rpm != rpm:
            return NOT_SUPPORTED
        if pos + 2 > cap:
            return NO_ROOM
        return put16(out, pos, _sat_round(rpm * 4.0, 65535))
    else:
        return NOT_SUPPORTED
    if x != x:
        return NOT_SUPPORTED
    if pos + 1 > cap:
        return NO_ROOM
    out[pos] = _sat_round(x, 255)
    return pos + 1


@nb.njit(cache=True)
def _any_status(d, bit):
    for i in range(d.shape[0]):
        if d[i, dtc.D_STATUS] & bit:
            return True
    return False


@nb.njit(cache=True)
def pid_01_put(pid, d, g, lf, ci, out, pos, cap):
    """Data bytes of one service 01 PID (also DID F4xx)."""
    if pid == 0x00 or pid == 0x20 or pid == 0x40 or pid == 0x01 or pid == 0x41:
        if pos + 4 > cap:
            return NO_ROOM
        if pid == 0x01:
            n = 0
            for i in range(d.shape[0]):
                if d[i, dtc.D_STATUS] & dtc.CONFIRMED:
                    n += 1
            out[pos] = (0x80 if _any_status(d, dtc.WIR) else 0) | min(n, 127)
            out[pos + 1] = 0x04 | (0x40 if _any_status(d, dtc.TNCSLC) else 0)
            out[pos + 2] = 0
            out[pos + 3] = 0
            return pos + 4
        if pid == 0x41:
            out[pos] = 0
            out[pos + 1] = 0x04 | (0x40 if _any_status(d, dtc.TNCTOC) else 0)
            out[pos + 2] = 0
            out[pos + 3] = 0
            return pos + 4
        return bitmap_put(out, pos, _PIDS_01, pid)
    if pid == 0x1C or pid == 0x30:
        if pos + 1 > cap:
            return NO_ROOM
        out[pos] = (ci[C_OBD_STANDARD] if pid == 0x1C else g[dtc.G_WARMUPS_CLR]) & 0xFF
        return pos + 1
    return pid_value_put(pid, np.float64(lf[lv.L_MAP_KPA]), np.float64(lf[lv.L_RPM]),
                         np.float64(lf[lv.L_SPEED_KPH]), np.float64(lf[lv.L_COOLANT_C]),
                         np.float64(lf[lv.L_IAC_PCT]), out, pos, cap)  # fmt: skip


@nb.njit(cache=True)
def ident_put(it, cb, out, pos, cap):
    """InfoType data (VIN, CALID, CVN, ECU name) without J1979's item-count byte; 00 = the InfoType bitmap."""
    if it == 0x00:
        if pos + 4 > cap:
            return NO_ROOM
        return bitmap_put(out, pos, _INFOTYPES_09, 0)
    if it == 0x02:
        off, n = B_VIN, B_CALID - B_VIN
    elif it == 0x04:
        off, n = B_CALID, B_CVN - B_CALID
    elif it == 0x06:
        off, n = B_CVN, B_ECU_NAME - B_CVN
    elif it == 0x0A:
        off, n = B_ECU_NAME, NCB - B_ECU_NAME
    else:
        return NOT_SUPPORTED
    if pos + n > cap:
        return NO_ROOM
    for k in range(n):
        out[pos + k] = cb[off + k]
    return pos + n


@nb.njit(cache=True)
def mode06_put(mid, d, m, mon, out, pos, cap):
    """Monitor data of one MID as DID F6xx carries it: the bitmap (MIDs 00, 20 ...) or per test 8 bytes TID UASID
    value min max."""
    if mid % 0x20 == 0:
        if not mid_supported(mon, mid):
            return NOT_SUPPORTED
        if pos + 4 > cap:
            return NO_ROOM
        return mid_bitmap_put(out, pos, mon, mid)
    k = 0
    for j in range(mon.shape[0]):
        if mon[j, dtc.MC_MID] == mid:
            k += 1
    if k == 0:
        return NOT_SUPPORTED
    if pos + 8 * k > cap:
        return NO_ROOM
    for j in range(mon.shape[0]):
        if mon[j, dtc.MC_MID] == mid:
            v, lo, hi = dtc.shown_result_k(m, mon, d, j)
            out[pos] = mon[j, dtc.MC_TID]
            out[pos + 1] = mon[j, dtc.MC_UASID]
            pos = put16(out, pos + 2, v)
            pos = put16(out, pos, lo)
            pos = put16(out, pos, hi)
    return pos


@nb.njit(cache=True)
def _u32_nonneg(v):
    return v if v > 0 else 0


@nb.njit(cache=True)
def did_record_put(did, uds, d, g, m, c, mon, lf, li, cb, ci, out, pos, cap):
    """The data record of one DID (without the DID): FD00-FD04, and with ``uds`` F4xx / F6xx / F8xx."""
    hi, lo = did >> 8, did & 0xFF
    if uds:
        if hi == 0xF4:
            return pid_01_put(lo, d, g, lf, ci, out, pos, cap)
        if hi == 0xF6:
            return mode06_put(lo, d, m, mon, out, pos, cap)
        if hi == 0xF8:
            return ident_put(lo, cb, out, pos, cap)
    if did == DID_COUNTERS:
        if pos + 16 > cap:
            return NO_ROOM
        pos = put32(out, pos, _u32_nonneg(li[lv.I_FRAMES_RX]))
        pos = put32(out, pos, _u32_nonneg(li[lv.I_FRAMES_REJECTED]))
        pos = put32(out, pos, _u32_nonneg(li[lv.I_FRAME_GAPS]))
        return put32(out, pos, _u32_nonneg(li[lv.I_ALARMS]))
    if did == DID_SUPERVISION and li[lv.I_HAVE_SUPERVISION] != 0:
        if pos + 4 * len(SUPERVISION_FIELDS) > cap:
            return NO_ROOM
        for k in range(len(SUPERVISION_FIELDS)):
            pos = put32(out, pos, _u32_nonneg(li[lv.I_SUP0 + k]))
        return pos
    if did == DID_ENABLE and li[lv.I_HAVE_ENABLE] != 0:
        if pos + 8 > cap:
            return NO_ROOM
        pos = put32(out, pos, _u32_nonneg(li[lv.I_VALVE_TESTED]))
        return put32(out, pos, _u32_nonneg(li[lv.I_VALVE_SUSPENDED]))
    if did == DID_DTC_RECORDS:
        if pos + 1 + 7 * d.shape[0] > cap:
            return NO_ROOM
        out[pos] = d.shape[0]
        pos += 1
        for i in range(d.shape[0]):
            pos = put16(out, pos, c[i, dtc.C_CODE])
            out[pos] = d[i, dtc.D_STATUS] & 0xFF
            out[pos + 1] = d[i, dtc.D_FAIL_CYC] & 0xFF
            out[pos + 2] = d[i, dtc.D_PASS_CYC] & 0xFF
            out[pos + 3] = d[i, dtc.D_WARMUPS] & 0xFF
            out[pos + 4] = d[i, dtc.D_PERM] & 0xFF
            pos += 5
        return pos
    if did == DID_FREEZE_FRAMES:
        rows = 0
        for i in range(d.shape[0]):
            if d[i, dtc.D_FF_SEQ] != 0:
                rows += 1
        if pos + 1 + 14 * rows > cap:
            return NO_ROOM
        out[pos] = rows
        pos += 1
        i = ff_next(d, 0, -1)
        while i >= 0:
            pos = put16(out, pos, c[i, dtc.C_CODE])
            pos = put16(out, pos, d[i, dtc.D_FF_MAP])
            pos = put16(out, pos, d[i, dtc.D_FF_RPM])
            out[pos] = d[i, dtc.D_FF_SPEED] & 0xFF
            out[pos + 1] = (d[i, dtc.D_FF_COOLANT] + 40) & 0xFF
            pos = put16(out, pos + 2, d[i, dtc.D_FF_IAC])
            pos = put32(out, pos, d[i, dtc.D_FF_TICK])
            i = ff_next(d, d[i, dtc.D_FF_SEQ], i)
        return pos
    if did == DID_FF_ESTIMATES:  # n, then per frame: u16 DTC, s16 valve bias 0.01 %, s16 MAP bias 0.01 kPa
        rows = 0
        for i in range(d.shape[0]):
            if d[i, dtc.D_FF_SEQ] != 0:
                rows += 1
        if pos + 1 + 6 * rows > cap:
            return NO_ROOM
        out[pos] = rows
        pos += 1
        i = ff_next(d, 0, -1)
        while i >= 0:
            pos = put16(out, pos, c[i, dtc.C_CODE])
            pos = put16(out, pos, d[i, dtc.D_FF_FV] & 0xFFFF)
            pos = put16(out, pos, d[i, dtc.D_FF_FP] & 0xFFFF)
            i = ff_next(d, d[i, dtc.D_FF_SEQ], i)
        return pos
    return NOT_SUPPORTED


# --- kernels: services --------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _service_01(req, n, functional, d, g, lf, ci, out):
    if n == 1 or n - 1 > ci[C_MAX_PIDS]:
        return neg_15031(out, 0x01, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    out[0] = 0x41
    pos = 1
    for k in range(1, n):
        r = pid_01_put(req[k], d, g, lf, ci, out, pos + 1, out.shape[0])
        if r >= 0:
            out[pos] = req[k]
            pos = r
    return pos if pos > 1 else 0  # nothing supported: no answer


@nb.njit(cache=True)
def _service_02(req, n, functional, d, c, ci, out):
    nb_ = n - 1
    if nb_ == 1:
        pairs, with_frame = 1, False
    elif nb_ > 0 and nb_ % 2 == 0 and nb_ // 2 <= ci[C_MAX_PIDS]:
        pairs, with_frame = nb_ // 2, True
    else:
        return neg_15031(out, 0x02, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    out[0] = 0x42
    pos = 1
    cap = out.shape[0]
    for k in range(pairs):
        pid = req[1 + 2 * k]
        frame = req[2 + 2 * k] if with_frame else 0
        row = ff_nth(d, frame)
        at = pos + (2 if with_frame else 1)
        if pid == 0x00 or pid == 0x20 or pid == 0x40:
            r = bitmap_put(out, at, _PIDS_02, pid) if (row >= 0 or frame == 0) else NOT_SUPPORTED
        elif pid == 0x02:
            if row >= 0:
                r = put16(out, at, c[row, dtc.C_CODE])
            else:
                r = put16(out, at, 0) if frame == 0 else NOT_SUPPORTED
        elif row >= 0:
            r = pid_value_put(pid, d[row, dtc.D_FF_MAP] / 100.0, d[row, dtc.D_FF_RPM] / 4.0,
                              np.float64(d[row, dtc.D_FF_SPEED]), np.float64(d[row, dtc.D_FF_COOLANT]),
                              d[row, dtc.D_FF_IAC] / 100.0, out, at, cap)  # fmt: skip
        else:
            r = NOT_SUPPORTED
        if r >= 0:
            out[pos] = pid
            if with_frame:
                out[pos + 1] = frame
            pos = r
    return pos if pos > 1 else 0  # nothing supported: no answer


@nb.njit(cache=True)
def _service_dtcs(sid, n, functional, d, c, out):
    """03 confirmed, 07 pending, 0A permanent: count byte, then two bytes per DTC."""
    if n != 1:
        return neg_15031(out, sid, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    out[0] = sid + 0x40
    pos = 2
    for i in range(d.shape[0]):
        if sid == 0x0A:
            hit = d[i, dtc.D_PERM] != 0
        else:
            hit = (d[i, dtc.D_STATUS] & (dtc.CONFIRMED if sid == 0x03 else dtc.PENDING)) != 0
        if hit:
            pos = put16(out, pos, c[i, dtc.C_CODE])
    out[1] = (pos - 2) // 2
    return pos


@nb.njit(cache=True)
def clear_k(d, g, m, li, ci):
    """The clear of services 04 and 14; False (nothing changed) when refused while the engine runs."""
    if ci[C_REFUSE_CLEAR] != 0 and li[lv.I_ENGINE_RUNNING] != 0:
        return False
    dtc._clear_k(d, g, m)
    return True


@nb.njit(cache=True)
def _service_04(n, functional, d, g, m, li, ci, out):
    if n != 1:
        return neg_15031(out, 0x04, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if not clear_k(d, g, m, li, ci):
        out[0], out[1], out[2] = 0x7F, 0x04, NRC_CONDITIONS_NOT_CORRECT
        return 3
    out[0] = 0x44
    return 1


@nb.njit(cache=True)
def _service_06(req, n, functional, d, m, mon, out):
    nm = n - 1
    if nm == 0 or nm > 6:
        return neg_15031(out, 0x06, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    bitmaps = True
    for k in range(1, n):
        if req[k] % 0x20 != 0:
            bitmaps = False
    out[0] = 0x46
    pos = 1
    if bitmaps:
        for k in range(1, n):
            if mid_supported(mon, req[k]):
                out[pos] = req[k]
                pos = mid_bitmap_put(out, pos + 1, mon, req[k])
        return pos if pos > 1 else 0  # nothing supported: no answer
    if nm != 1:
        return neg_15031(out, 0x06, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    for j in range(mon.shape[0]):
        if mon[j, dtc.MC_MID] == req[1]:
            v, lo, hi = dtc.shown_result_k(m, mon, d, j)
            out[pos] = req[1]
            out[pos + 1] = mon[j, dtc.MC_TID]
            out[pos + 2] = mon[j, dtc.MC_UASID]
            pos = put16(out, pos + 3, v)
            pos = put16(out, pos, lo)
            pos = put16(out, pos, hi)
    return pos if pos > 1 else 0  # not a supported MID: no answer


@nb.njit(cache=True)
def _service_09(req, n, functional, cb, out):
    if n != 2:
        return neg_15031(out, 0x09, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    out[0] = 0x49
    out[1] = req[1]
    if req[1] == 0x00:
        return ident_put(0, cb, out, 2, out.shape[0])
    out[2] = 0x01
    r = ident_put(req[1], cb, out, 3, out.shape[0])
    return r if r >= 0 else 0  # not a supported InfoType: no answer


@nb.njit(cache=True)
def service_22_k(req, n, functional, uds, d, g, m, c, mon, lf, li, ci, cb, out):
    """ISO 14229-1 service 22 on a list of DIDs, answered in request order, unsupported DIDs left out; 13 for a
    bad length or more than ``max_dids``, 31 when none is supported, 14 when the answer does not fit the caller's
    buffer ``out`` or one ISO-TP message (MAX_ANSWER bytes)."""
    nb_ = n - 1
    if nb_ == 0 or nb_ % 2 != 0 or nb_ // 2 > ci[C_MAX_DIDS]:
        return neg_uds(out, 0x22, NRC_INCORRECT_LENGTH, functional)
    cap = min(out.shape[0], MAX_ANSWER)
    out[0] = 0x62
    pos = 1
    for k in range(1, n, 2):
        did = (np.int64(req[k]) << 8) | req[k + 1]
        r = did_record_put(did, uds, d, g, m, c, mon, lf, li, cb, ci, out, pos + 2, cap)
        if r == NO_ROOM:
            return neg_uds(out, 0x22, NRC_RESPONSE_TOO_LONG, functional)
        if r >= 0:
            out[pos] = req[k]
            out[pos + 1] = req[k + 1]
            pos = r
    if pos == 1:
        return neg_uds(out, 0x22, NRC_REQUEST_OUT_OF_RANGE, functional)
    return pos


@nb.njit(cache=True)
def is_service(sid):
    return sid == 0x01 or sid == 0x02 or sid == 0x03 or sid == 0x04 or sid == 0x06 or sid == 0x07 or sid == 0x09 \
        or sid == 0x0A or sid == 0x22  # fmt: skip


@nb.njit(cache=True)
def j1979_k(req, n_req, functional, d, g, m, c, mon, lf, li, ci, cb, out, uds_dids):
    """The answer to one J1979 request (services 01-0A, 22; the module docstring lists the arguments), written
    into ``out``; returns its length, 0 = stay silent. ``uds_dids`` 1: service 22 serves F4xx / F6xx / F8xx too."""
    n = min(n_req, req.shape[0])
    if n <= 0 or out.shape[0] < MIN_ANSWER:
        return 0
    sid = req[0]
    if sid == 0x01:
        return _service_01(req, n, functional, d, g, lf, ci, out)
    if sid == 0x02:
        return _service_02(req, n, functional, d, c, ci, out)
    if sid == 0x03 or sid == 0x07 or sid == 0x0A:
        return _service_dtcs(sid, n, functional, d, c, out)
    if sid == 0x04:
        return _service_04(n, functional, d, g, m, li, ci, out)
    if sid == 0x06:
        return _service_06(req, n, functional, d, m, mon, out)
    if sid == 0x09:
        return _service_09(req, n, functional, cb, out)
    if sid == 0x22:
        return service_22_k(req, n, functional, uds_dids, d, g, m, c, mon, lf, li, ci, cb, out)
    if sid == 0x7F or (sid >= 0x40 and is_service(sid - 0x40)):
        return 0  # an answer (another ECU's, or our own echo) is never answered
    return neg_15031(out, sid, NRC_SERVICE_NOT_SUPPORTED, functional)


# --- Python entry (tests, tools, the soak): the same kernels, bytes in / bytes out ---------------------------
def request_array(request) -> np.ndarray:
    """A request as the kernels take it (a writable uint8 copy)."""
    return np.array(bytearray(request), dtype=np.uint8)


def handle(
    request: bytes, functional: bool, dtc_state, live: Live | None = None, cal: ObdCal | None = None,
    buffer: int = MAX_ANSWER,
) -> bytes | None:
    """The answer to one J1979 request (this module's services only; the monitor's dispatcher is
    ``uds_service.handle``).

    ``request``: the reassembled ISO-TP payload (service ID first); ``functional``: True when it came on the
    functional ID 0x7DF (then unsupported or malformed requests get silence instead of a negative response);
    ``dtc_state``: the DTC memory (``dtc.DtcState``; service 04 clears it); ``live``: the host's current values
    (``Live``; default: none available); ``cal``: ``make_cal()``'s result (default: the calibration table's);
    ``buffer``: the answer buffer's size, the capacity a host gives (at least MIN_ANSWER, else no answer).
    Returns the answer bytes (positive ``SID + 0x40 ...`` or negative ``7F SID NRC``), or None to stay silent.
    Never raises on request content. Allocates its arrays per call: a host calls ``j1979_k`` (or
    ``uds_service.handle_k``) with buffers of its own instead."""
    if not request:
        return None
    ci, cb = cal_arrays(cal if cal is not None else default_cal())
    lf, li = live_arrays(live)
    st = dtc_state
    out = np.empty(buffer, dtype=np.uint8)
    req = request_array(request)
    k = j1979_k(req, req.size, bool(functional), st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out, 0)
    return bytes(out[:k]) if k else None
