"""The reference OBD handler: the service handlers as plain Python building ``bytes`` with ``struct``, byte layout
by byte layout (J1979 services 01-0A and 22 FDxx; OBD on UDS 10 14 19 22 3E and the protocol dispatcher).

It was the monitor's handler before the jitted one over flat arrays (``firmware_py/core/obd_service.py``,
``uds_service.py``); the tests keep it as the slow, obvious reference those are compared with over random requests
and random DTC memories and live values (``test_obd_handler_differential.py``). ``handle(request, functional, st,
live, cal, ucal)`` -> answer bytes or None, with the core's ``Live``, ``ObdCal`` and ``UdsCal``.
"""

from __future__ import annotations

import math
import struct

from idlemon.firmware.core import csem, dtc, obd_service, uds_service

NRC_SERVICE_NOT_SUPPORTED = 0x11
NRC_SUBFUNCTION_NOT_SUPPORTED = 0x12
NRC_INCORRECT_LENGTH = 0x13
NRC_RESPONSE_TOO_LONG = 0x14
NRC_CONDITIONS_NOT_CORRECT = 0x22
NRC_REQUEST_OUT_OF_RANGE = 0x31
MAX_ANSWER = 4095
MIN_ANSWER = 64  # the least answer buffer: the longest answer but 22's (06 on one MID holding all 7 mode 06 tests)
DID_COUNTERS = 0xFD00
DID_DTC_RECORDS = 0xFD01
DID_FREEZE_FRAMES = 0xFD02
DID_SUPERVISION = 0xFD03
DID_ENABLE = 0xFD04
DID_FF_ESTIMATES = 0xFD05
SUPERVISION_FIELDS = obd_service.SUPERVISION_FIELDS
ENABLE_FIELDS = ("valve_frames_tested", "valve_frames_suspended")
PIDS_01 = (0x00, 0x01, 0x05, 0x0B, 0x0C, 0x0D, 0x1C, 0x20, 0x30, 0x40, 0x41, 0x4C)
PIDS_02 = (0x00, 0x02, 0x05, 0x0B, 0x0C, 0x0D, 0x20, 0x40, 0x4C)
INFOTYPES_09 = (0x00, 0x02, 0x04, 0x06, 0x0A)
J1979_SIDS = frozenset(range(0x01, 0x0B))
FGID_EMISSIONS = 0x33
GROUP_EMISSIONS = 0xFFFF33
GROUP_ALL = 0xFFFFFF
DTC_FORMAT_J2012_04 = 0x04
STATUS_AVAILABILITY = 0xFF
SEVERITY_AVAILABILITY = 0xE0
FREEZE_RECORD = 0x00
ALL_RECORDS = 0xFF
SNAPSHOT_DIDS = (0xF405, 0xF40B, 0xF40C, 0xF40D, 0xF44C)
EXT_RECORDS = {0x01: dtc.D_FAIL_CYC, 0x02: dtc.D_PASS_CYC, 0x03: dtc.D_WARMUPS, 0x04: dtc.D_PERM}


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


def _pid_01(pid: int, st, live, cal) -> bytes | None:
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
    if did == DID_FF_ESTIMATES:
        rows = [i for i in range(dtc.N_DTC) if st.d[i, dtc.D_FF_SEQ] != 0]
        rows.sort(key=lambda i: int(st.d[i, dtc.D_FF_SEQ]))
        out = bytearray((len(rows),))
        for i in rows:
            out += struct.pack(">Hhh", st.code(i), int(st.d[i, dtc.D_FF_FV]), int(st.d[i, dtc.D_FF_FP]))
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


def handle_j1979(request, functional, dtc_state, live=None, cal=None):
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
        cal = obd_service.default_cal()
    if live is None:
        live = obd_service.Live()
    service = SERVICES.get(req[0])
    if service is None:
        if req[0] == 0x7F or req[0] >= 0x40 and req[0] - 0x40 in SERVICES:
            return None  # an answer (another ECU's, or our own echo) is never answered
        return _neg(req[0], NRC_SERVICE_NOT_SUPPORTED, functional)
    return service(req, functional, dtc_state, live, cal)


# --- helpers ----------------------------------------------------------------------------------------------
_neg = _neg_uds


def dtc3(st, i: int, ucal) -> int:
    """The 3-byte DTC of entry i: J2012 two-byte code << 8 | failure-type byte."""
    return (st.code(i) << 8) | ucal.ftb[i]


def _dtc_and_status(st, i, ucal) -> bytes:
    return struct.pack(">I", dtc3(st, i, ucal))[1:] + bytes((st.status(i) & STATUS_AVAILABILITY,))


def _entry_of(st, req, ucal) -> int | None:
    """Entry whose 3-byte DTC is req[2:5], None if this memory has no such DTC."""
    want = int.from_bytes(req[2:5], "big")
    for i in range(dtc.N_DTC):
        if dtc3(st, i, ucal) == want:
            return i
    return None


def _freeze_dids(st, i) -> bytes:
    d = st.d[i]
    values = dict(
        map_kpa=d[dtc.D_FF_MAP] / 100.0,
        rpm=d[dtc.D_FF_RPM] / 4.0,
        speed_kph=float(d[dtc.D_FF_SPEED]),
        coolant_c=float(d[dtc.D_FF_COOLANT]),
        iac_pct=d[dtc.D_FF_IAC] / 100.0,
    )
    out = bytearray((FREEZE_RECORD, len(SNAPSHOT_DIDS)))
    for did in SNAPSHOT_DIDS:
        out += struct.pack(">H", did) + _pid_value(did & 0xFF, **values)
    return bytes(out)


# --- 19 ReadDTCInformation ----------------------------------------------------------------------------------
def _report_number(req, st, ucal):
    n = sum(1 for i in range(dtc.N_DTC) if st.status(i) & req[2] & STATUS_AVAILABILITY)
    return bytes((0x59, 0x01, STATUS_AVAILABILITY, DTC_FORMAT_J2012_04)) + struct.pack(">H", n)


def _report_by_mask(req, st, ucal):
    out = bytearray((0x59, req[1] & 0x7F, STATUS_AVAILABILITY))
    mask = req[2] if len(req) > 2 else 0xFF  # 0A: every supported DTC
    for i in range(dtc.N_DTC):
        if req[1] & 0x7F == 0x0A or st.status(i) & mask:
            out += _dtc_and_status(st, i, ucal)
    return bytes(out)


def _report_snapshot_ids(req, st, ucal):
    out = bytearray((0x59, 0x03))
    rows = sorted((int(st.d[i, dtc.D_FF_SEQ]), i) for i in range(dtc.N_DTC) if st.d[i, dtc.D_FF_SEQ])
    for _, i in rows:
        out += struct.pack(">I", dtc3(st, i, ucal))[1:] + bytes((FREEZE_RECORD,))
    return bytes(out)


def _report_snapshot(req, st, ucal):
    i = _entry_of(st, req, ucal)
    if i is None or req[5] not in (FREEZE_RECORD, ALL_RECORDS):
        return NRC_REQUEST_OUT_OF_RANGE
    out = b"\x59\x04" + _dtc_and_status(st, i, ucal)
    return out + _freeze_dids(st, i) if st.d[i, dtc.D_FF_SEQ] else out


def _report_ext_data(req, st, ucal):
    i = _entry_of(st, req, ucal)
    rec = req[5]
    if i is None or (rec != ALL_RECORDS and rec not in EXT_RECORDS):
        return NRC_REQUEST_OUT_OF_RANGE
    out = bytearray(b"\x59\x06" + _dtc_and_status(st, i, ucal))
    for r, field in EXT_RECORDS.items():
        if rec in (r, ALL_RECORDS):
            out += bytes((r, min(255, max(0, int(st.d[i, field])))))
    return bytes(out)


def _report_wwh_obd(req, st, ucal):
    if req[2] != FGID_EMISSIONS:
        return NRC_REQUEST_OUT_OF_RANGE
    status_mask, severity_mask = req[3], req[4]
    out = bytearray((0x59, 0x42, FGID_EMISSIONS, STATUS_AVAILABILITY, SEVERITY_AVAILABILITY, DTC_FORMAT_J2012_04))
    for i in range(dtc.N_DTC):
        if st.status(i) & status_mask and ucal.severity & severity_mask:
            out += bytes((ucal.severity,)) + _dtc_and_status(st, i, ucal)
    return bytes(out)


def _report_wwh_permanent(req, st, ucal):
    if req[2] != FGID_EMISSIONS:
        return NRC_REQUEST_OUT_OF_RANGE
    out = bytearray((0x59, 0x55, FGID_EMISSIONS, STATUS_AVAILABILITY, DTC_FORMAT_J2012_04))
    for i in range(dtc.N_DTC):
        if st.d[i, dtc.D_PERM]:
            out += _dtc_and_status(st, i, ucal)
    return bytes(out)


# reportType -> (request length, report function)
REPORTS = {
    0x01: (3, _report_number),
    0x02: (3, _report_by_mask),
    0x03: (2, _report_snapshot_ids),
    0x04: (6, _report_snapshot),
    0x06: (6, _report_ext_data),
    0x0A: (2, _report_by_mask),
    0x42: (5, _report_wwh_obd),
    0x55: (3, _report_wwh_permanent),
}


def _service_19(req, functional, st, live, cal, ucal):
    if len(req) < 2:
        return _neg(0x19, NRC_INCORRECT_LENGTH, functional)
    report = REPORTS.get(req[1] & 0x7F)
    if report is None:
        return _neg(0x19, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if len(req) != report[0]:
        return _neg(0x19, NRC_INCORRECT_LENGTH, functional)
    ans = report[1](req, st, ucal)
    if isinstance(ans, int):
        return _neg(0x19, ans, functional)
    return None if req[1] & 0x80 else ans


# --- 22 ReadDataByIdentifier ----------------------------------------------------------------------------------
def _monitor_did(mid, st) -> bytes | None:
    results = dtc.monitor_results(st)
    if mid % 0x20 == 0:
        supported = _with_chain(sorted({r[0] for r in results}))
        return support_bitmap(supported, mid) if mid in supported else None
    data = b"".join(struct.pack(">BBHHH", tid, uasid, v, lo, hi) for m, tid, uasid, v, lo, hi in results if m == mid)
    return data or None


def _info_did(it, cal) -> bytes | None:
    if it == 0x00:
        return support_bitmap(INFOTYPES_09, 0)
    return {0x02: cal.vin, 0x04: cal.calid, 0x06: cal.cvn, 0x0A: cal.ecu_name}.get(it)


def read_did(did: int, st, live, cal) -> bytes | None:
    """The data of one DID (None = not supported / not available now)."""
    hi, lo = did >> 8, did & 0xFF
    if hi == 0xF4:
        return _pid_01(lo, st, live, cal)
    if hi == 0xF6:
        return _monitor_did(lo, st)
    if hi == 0xF8:
        return _info_did(lo, cal)
    return _did_record(did, st, live)  # the manufacturer records (FDxx)


def _service_22(req, functional, st, live, cal, ucal):
    return read_did_list(req, functional, cal.max_dids, lambda did: read_did(did, st, live, cal))


# --- 10, 14, 3E -------------------------------------------------------------------------------------------------
def _service_10(req, functional, st, live, cal, ucal):
    if len(req) < 2:
        return _neg(0x10, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x7F != 0x01:
        return _neg(0x10, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if len(req) != 2:
        return _neg(0x10, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x80:
        return None
    return b"\x50\x01" + struct.pack(">HH", ucal.p2_ms, ucal.p2_star_ms // 10)


def _service_3e(req, functional, st, live, cal, ucal):
    if len(req) < 2:
        return _neg(0x3E, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x7F != 0x00:
        return _neg(0x3E, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if len(req) != 2:
        return _neg(0x3E, NRC_INCORRECT_LENGTH, functional)
    return None if req[1] & 0x80 else b"\x7e\x00"


def _service_14(req, functional, st, live, cal, ucal):
    if len(req) != 4:
        return _neg(0x14, NRC_INCORRECT_LENGTH, functional)
    if int.from_bytes(req[1:4], "big") not in (GROUP_EMISSIONS, GROUP_ALL):
        return _neg(0x14, NRC_REQUEST_OUT_OF_RANGE, functional)
    if cal.refuse_clear_running and live.engine_running:
        return _neg(0x14, NRC_CONDITIONS_NOT_CORRECT, functional)
    dtc.clear(st)
    return b"\x54"


UDS_SERVICES = {0x10: _service_10, 0x14: _service_14, 0x19: _service_19, 0x22: _service_22, 0x3E: _service_3e}


def handle(request, functional, dtc_state, live=None, cal=None, ucal=None, buffer=MAX_ANSWER):
    """The answer to one diagnostic request (J1979 or UDS, as ``ucal.protocol`` selects), None = silence, into an
    answer buffer of ``buffer`` bytes: none below MIN_ANSWER; a service 22 answer longer than the buffer is NRC 14
    (every other answer fits MIN_ANSWER)."""
    if not request or buffer < MIN_ANSWER:
        return None
    ans = _handle(request, functional, dtc_state, live, cal, ucal)
    if ans is not None and ans[0] == 0x62 and len(ans) > buffer:
        return _neg_uds(0x22, NRC_RESPONSE_TOO_LONG, functional)
    return ans


def _handle(request, functional, dtc_state, live, cal, ucal):
    req = bytes(request)
    cal = cal if cal is not None else obd_service.default_cal()
    ucal = ucal if ucal is not None else uds_service.default_cal()
    live = live if live is not None else obd_service.Live()
    sid = req[0]
    if sid == 0x7F or (sid >= 0x40 and (sid - 0x40 in UDS_SERVICES or sid - 0x40 in SERVICES)):
        return None  # an answer (another ECU's, or our own echo) is never answered
    if ucal.protocol != "j1979" and sid in UDS_SERVICES:
        return UDS_SERVICES[sid](req, functional, dtc_state, live, cal, ucal)
    if ucal.protocol == "j1979-2" and sid in J1979_SIDS:
        return _neg(sid, NRC_SERVICE_NOT_SUPPORTED, functional)
    return handle_j1979(req, functional, dtc_state, live, cal)
