"""OBD-II service handler (SAE J1979 / ISO 15031-5 on CAN): request bytes in, answer bytes out.

Portable core: a function of the request, the DTC memory (``firmware_py/core/dtc.py``) and the live values the
host supplies; no I/O, no clock. ``handle`` never raises on any request bytes.

    cal = make_cal(TABLE)                    # once: "obd" section -> ObdCal (VIN, CALID, CVN, limits)
    answer = handle(request, functional, dtc_state, live, cal)   # bytes, or None = stay silent

Services 01, 02, 03, 04, 06, 07, 09, 0A and 22 (manufacturer records FD00-FD03, a list of DIDs per request),
their answers byte by byte and the negative responses: docs/obd.md ("Services"). Services 01-0A answer only
with ISO 15031-5's codes (11 and 12 on physical requests only, 22 for a refused clear) and not at all to a
request that names only PIDs, MIDs, frames or InfoTypes this ECU does not support; service 22 with ISO
14229-1's (13 wrong length, 31 no DID supported, 14 answer too long; 11, 12, 31 suppressed on functional ones).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from idlemon.firmware.core import csem, dtc
from idlemon.firmware.core.errors import ConfigError

NRC_SERVICE_NOT_SUPPORTED = 0x11
NRC_SUBFUNCTION_NOT_SUPPORTED = 0x12  # also "invalid format" in J1979 practice
NRC_INCORRECT_LENGTH = 0x13  # ISO 14229-1 (service 22 only)
NRC_RESPONSE_TOO_LONG = 0x14  # ISO 14229-1 (service 22 only)
NRC_CONDITIONS_NOT_CORRECT = 0x22
NRC_REQUEST_OUT_OF_RANGE = 0x31  # ISO 14229-1 (service 22 only): never an answer of services 01-0A
NRCS_15031 = (0x10, 0x11, 0x12, 0x21, 0x22, 0x78)  # the only codes ISO 15031-5 allows services 01-0A
MAX_ANSWER = 4095  # the largest ISO-TP message on classic CAN

DID_COUNTERS = 0xFD00
DID_DTC_RECORDS = 0xFD01
DID_FREEZE_FRAMES = 0xFD02
DID_SUPERVISION = 0xFD03  # frame supervision counters by reason, SUPERVISION_FIELDS order, u32 each
DID_ENABLE = 0xFD04  # IAC valve monitor enable statistics of this operation cycle: frames tested, suspended (u32)
ENABLE_FIELDS = ("valve_frames_tested", "valve_frames_suspended")
SUPERVISION_FIELDS = ("rx", "used", "wrong_dlc", "wrong_crc", "repeated", "out_of_range", "lost_frames",
                      "late", "timeouts", "resyncs")  # fmt: skip

PIDS_01 = (0x00, 0x01, 0x05, 0x0B, 0x0C, 0x0D, 0x1C, 0x20, 0x30, 0x40, 0x41, 0x4C)
PIDS_02 = (0x00, 0x02, 0x05, 0x0B, 0x0C, 0x0D, 0x20, 0x40, 0x4C)
INFOTYPES_09 = (0x00, 0x02, 0x04, 0x06, 0x0A)


@dataclass
class Live:
    """Current values the host supplies (scaled units; NaN = not available)."""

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


_DEFAULT_CAL: ObdCal | None = None


def default_cal() -> ObdCal:
    global _DEFAULT_CAL
    if _DEFAULT_CAL is None:
        _DEFAULT_CAL = make_cal()
    return _DEFAULT_CAL


# --- helpers ----------------------------------------------------------------------------------------------
def support_bitmap(supported, base: int) -> bytes:
    """4-byte bitmap of base+1 .. base+0x20 (bit 7 of the first byte = base+1)."""
    v = 0
    for p in supported:
        if base < p <= base + 0x20:
            v |= 1 << (base + 0x20 - p)
    return struct.pack(">I", v)


def _with_chain(ids) -> set[int]:
    """ids plus the bitmap IDs 00, 20, 40 ... needed to reach every id."""
    out = set(ids) | {0}
    for b in range(0x20, 0x100, 0x20):
        if any(i > b for i in ids):
            out.add(b)
    return out


def _u8(x: float) -> int:
    return max(0, min(255, csem.round_half_up(x)))


def _neg(sid: int, nrc: int, functional: bool):
    return None if functional else bytes((0x7F, sid, nrc))


def _dtc_list(sid: int, codes: list[int]) -> bytes:
    out = bytearray((sid + 0x40, len(codes)))
    for c in codes:
        out += struct.pack(">H", c)
    return bytes(out)


def _ccm_incomplete(st, bit) -> bool:
    return any(st.d[i, dtc.D_STATUS] & bit for i in range(dtc.N_DTC))


def _pid_01(pid: int, st, live: Live, cal: ObdCal) -> bytes | None:
    """Data bytes of one service 01 PID, None when not supported / not available."""
    if pid in (0x00, 0x20, 0x40):
        return support_bitmap(PIDS_01, pid)
    if pid == 0x01:
        n = min(127, len(dtc.codes_with(st, dtc.CONFIRMED)))
        b = 0x04 | (0x40 if _ccm_incomplete(st, dtc.TNCSLC) else 0)
        return bytes(((0x80 if dtc.mil_on(st) else 0) | n, b, 0, 0))
    if pid == 0x41:
        return bytes((0, 0x04 | (0x40 if _ccm_incomplete(st, dtc.TNCTOC) else 0), 0, 0))
    if pid == 0x1C:
        return bytes((cal.obd_standard,))
    if pid == 0x30:
        return bytes((int(st.g[dtc.G_WARMUPS_CLR]) & 0xFF,))
    return _pid_value(pid, live.map_kpa, live.rpm, live.speed_kph, live.coolant_c, live.iac_pct)


def _pid_value(pid, map_kpa, rpm, speed_kph, coolant_c, iac_pct) -> bytes | None:
    """Encodings shared by service 01 and 02 (J1979 PID formulas); None for NaN / unknown PIDs."""
    if pid == 0x05:
        return None if math.isnan(coolant_c) else bytes((_u8(coolant_c + 40),))
    if pid == 0x0B:
        return None if math.isnan(map_kpa) else bytes((_u8(map_kpa),))
    if pid == 0x0C:
        return None if math.isnan(rpm) else struct.pack(">H", max(0, min(65535, csem.round_half_up(rpm * 4))))
    if pid == 0x0D:
        return None if math.isnan(speed_kph) else bytes((_u8(speed_kph),))
    if pid == 0x4C:
        return None if math.isnan(iac_pct) else bytes((_u8(iac_pct * 255.0 / 100.0),))
    return None


# --- services ---------------------------------------------------------------------------------------------
def _service_01(req, functional, st, live, cal):
    pids = req[1:]
    if not pids or len(pids) > cal.max_pids:
        return _neg(0x01, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    out = bytearray((0x41,))
    for pid in pids:
        data = _pid_01(pid, st, live, cal)
        if data is not None:
            out += bytes((pid,)) + data
    return bytes(out) if len(out) > 1 else None  # nothing supported: no answer


def _service_02(req, functional, st, live, cal):
    body = req[1:]
    if len(body) == 1:
        pairs, with_frame = [(body[0], 0)], False
    elif body and len(body) % 2 == 0 and len(body) // 2 <= cal.max_pids:
        pairs, with_frame = [(body[k], body[k + 1]) for k in range(0, len(body), 2)], True
    else:
        return _neg(0x02, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    frames = dtc.freeze_frames(st)
    out = bytearray((0x42,))
    for pid, frame in pairs:
        ff = frames[frame] if frame < len(frames) else None
        if pid in (0x00, 0x20, 0x40):
            data = support_bitmap(PIDS_02, pid) if (ff is not None or frame == 0) else None
        elif pid == 0x02:
            if ff is not None:
                data = struct.pack(">H", ff["code"])
            else:
                data = b"\0\0" if frame == 0 else None
        elif ff is not None and pid in PIDS_02:
            data = _pid_value(pid, ff["map_kpa"], ff["rpm"], ff["speed_kph"], ff["coolant_c"], ff["iac_pct"])
        else:
            data = None
        if data is not None:
            out += bytes((pid, frame)) + data if with_frame else bytes((pid,)) + data
    return bytes(out) if len(out) > 1 else None  # nothing supported: no answer


def _service_04(req, functional, st, live, cal):
    if len(req) != 1:
        return _neg(0x04, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if cal.refuse_clear_running and live.engine_running:
        return bytes((0x7F, 0x04, NRC_CONDITIONS_NOT_CORRECT))
    dtc.clear(st)
    return b"\x44"


def _service_06(req, functional, st, live, cal):
    mids = req[1:]
    results = dtc.monitor_results(st)
    test_mids = sorted({r[0] for r in results})
    supported = _with_chain(test_mids)
    if not mids or len(mids) > 6:
        return _neg(0x06, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if all(m % 0x20 == 0 for m in mids):
        out = bytearray((0x46,))
        for m in mids:
            if m in supported:
                out += bytes((m,)) + support_bitmap(supported, m)
        return bytes(out) if len(out) > 1 else None  # nothing supported: no answer
    if len(mids) != 1:
        return _neg(0x06, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    out = bytearray((0x46,))
    for mid, tid, uasid, value, vmin, vmax in results:
        if mid == mids[0]:
            out += struct.pack(">BBBHHH", mid, tid, uasid, value, vmin, vmax)
    return bytes(out) if len(out) > 1 else None  # not a supported MID: no answer


def _service_09(req, functional, st, live, cal):
    if len(req) != 2:
        return _neg(0x09, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    it = req[1]
    if it == 0x00:
        return b"\x49\x00" + support_bitmap(INFOTYPES_09, 0)
    data = {0x02: cal.vin, 0x04: cal.calid, 0x06: cal.cvn, 0x0A: cal.ecu_name}.get(it)
    if data is None:
        return None  # not a supported InfoType: no answer
    return bytes((0x49, it, 0x01)) + data


FUNCTIONAL_SILENT_NRCS = frozenset((0x11, 0x12, 0x31, 0x7E, 0x7F))  # ISO 14229-1: never sent to a functional request


def _neg_uds(sid: int, nrc: int, functional: bool) -> bytes | None:
    """ISO 14229-1 negative answer, None for the codes a functional request never gets."""
    return None if functional and nrc in FUNCTIONAL_SILENT_NRCS else bytes((0x7F, sid, nrc))


def read_did_list(req, functional, max_dids: int, record) -> bytes | None:
    """ISO 14229-1 service 22 on a list of DIDs: ``record(did)`` gives each one's data (None = not supported);
    answered in request order, unsupported DIDs left out; 13 for a bad length or more than ``max_dids``, 31 when
    none is supported, 14 when the answer does not fit one ISO-TP message."""
    body = req[1:]
    if not body or len(body) % 2 or len(body) // 2 > max_dids:
        return _neg_uds(0x22, NRC_INCORRECT_LENGTH, functional)
    out = bytearray(b"\x62")
    for k in range(0, len(body), 2):
        data = record((body[k] << 8) | body[k + 1])
        if data is not None:
            out += body[k : k + 2] + data
    if len(out) == 1:
        return _neg_uds(0x22, NRC_REQUEST_OUT_OF_RANGE, functional)
    if len(out) > MAX_ANSWER:
        return _neg_uds(0x22, NRC_RESPONSE_TOO_LONG, functional)
    return bytes(out)


def _service_22(req, functional, st, live, cal):
    return read_did_list(req, functional, cal.max_dids, lambda did: _did_record(did, st, live))


def _did_record(did: int, st, live) -> bytes | None:
    """The data record of one manufacturer DID (without the DID), None when not supported."""
    if did == DID_COUNTERS:
        vals = [
            int(v) & 0xFFFFFFFF for v in (live.frames_rx, live.frames_rejected, live.frame_gaps, live.alarms)
        ]
        return struct.pack(">IIII", *vals)
    if did == DID_SUPERVISION and len(live.supervision) == len(SUPERVISION_FIELDS):
        return struct.pack(">" + "I" * len(SUPERVISION_FIELDS), *(int(v) & 0xFFFFFFFF for v in live.supervision))
    if did == DID_ENABLE and len(live.enable) == len(ENABLE_FIELDS):
        return struct.pack(">II", *(min(max(int(v), 0), 0xFFFFFFFF) for v in live.enable))
    if did == DID_DTC_RECORDS:
        out = bytearray((dtc.N_DTC,))
        for i in range(dtc.N_DTC):
            d = st.d[i]
            out += struct.pack(
                ">HBBBBB",
                st.code(i),
                int(d[dtc.D_STATUS]) & 0xFF,
                int(d[dtc.D_FAIL_CYC]),
                int(d[dtc.D_PASS_CYC]),
                int(d[dtc.D_WARMUPS]),
                int(d[dtc.D_PERM]),
            )
        return bytes(out)
    if did == DID_FREEZE_FRAMES:
        rows = [i for i in range(dtc.N_DTC) if st.d[i, dtc.D_FF_SEQ] != 0]
        rows.sort(key=lambda i: int(st.d[i, dtc.D_FF_SEQ]))
        out = bytearray((len(rows),))
        for i in rows:
            d = [int(x) for x in st.d[i]]
            out += struct.pack(
                ">HHHBBHI",
                st.code(i),
                d[dtc.D_FF_MAP],
                d[dtc.D_FF_RPM],
                d[dtc.D_FF_SPEED],
                d[dtc.D_FF_COOLANT] + 40,
                d[dtc.D_FF_IAC],
                d[dtc.D_FF_TICK] & 0xFFFFFFFF,
            )
        return bytes(out)
    return None


def _service_dtcs(bit):
    def service(req, functional, st, live, cal):
        sid = req[0]
        if len(req) != 1:
            return _neg(sid, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
        codes = dtc.permanent_codes(st) if bit is None else dtc.codes_with(st, bit)
        return _dtc_list(sid, codes)

    return service


SERVICES = {
    0x01: _service_01,
    0x02: _service_02,
    0x03: _service_dtcs(dtc.CONFIRMED),
    0x04: _service_04,
    0x06: _service_06,
    0x07: _service_dtcs(dtc.PENDING),
    0x09: _service_09,
    0x0A: _service_dtcs(None),
    0x22: _service_22,
}


def handle(
    request: bytes, functional: bool, dtc_state, live: Live | None = None, cal: ObdCal | None = None
) -> bytes | None:
    """The answer to one OBD request.

    ``request``: the reassembled ISO-TP payload (service ID first); ``functional``: True when it came on the
    functional ID 0x7DF (then unsupported or malformed requests get silence instead of a negative response);
    ``dtc_state``: the DTC memory (``dtc.DtcState``; service 04 clears it); ``live``: the host's current values
    (``Live``; default: none available); ``cal``: ``make_cal()``'s result (default: the calibration table's).
    Returns the answer bytes (positive ``SID + 0x40 ...`` or negative ``7F SID NRC``), or None to stay silent.
    Never raises on request content."""
    if not request:
        return None
    req = bytes(request)
    if cal is None:
        cal = default_cal()
    if live is None:
        live = Live()
    service = SERVICES.get(req[0])
    if service is None:
        if req[0] == 0x7F or req[0] >= 0x40 and req[0] - 0x40 in SERVICES:
            return None  # an answer (another ECU's, or our own echo) is never answered
        return _neg(req[0], NRC_SERVICE_NOT_SUPPORTED, functional)
    return service(req, functional, dtc_state, live, cal)
