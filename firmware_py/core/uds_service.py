"""OBD on UDS (SAE J1979-2 over ISO 14229-1): request bytes in, answer bytes out, beside J1979's services.

Portable core, like ``obd_service``: a function of the request, the DTC memory (``firmware_py/dtc.py``) and the
live values; no I/O, no clock; ``handle`` never raises on any request bytes. It is the diagnostic dispatcher of
the monitor: the calibration ``uds.protocol`` selects which protocols it serves (``j1979``, ``j1979-2`` or
``both``, the default), and J1979's services 01-0A (and the manufacturer DIDs FDxx) go to ``obd_service``.

    ucal = make_cal(TABLE)                                   # once: the "uds" section
    answer = handle(request, functional, dtc_state, live, obd_cal, ucal)   # bytes, or None = stay silent

Services (ISO 14229-1 layouts; every byte choice is listed in docs/obd_service.md, "OBD on UDS")
-------------------------------------------------------------------------------------
- 10 01 DiagnosticSessionControl, default session: ``50 01 P2(u16 ms) P2*(u16 10 ms)``; other sessions 12.
- 3E 00 TesterPresent: ``7E 00``; ``3E 80`` (suppressPosRspMsgIndicationBit) gets no answer.
- 14 ClearDiagnosticInformation, groupOfDTC ``FF FF 33`` (emissions) or ``FF FF FF`` (all): ``54``, the same
  clear as service 04 (permanent DTCs stay); another group or a single DTC: 31; engine running with
  ``obd.refuse_clear_running``: 22.
- 19 ReadDTCInformation, 3-byte DTCs (J2012 two bytes + the failure-type byte of the calibration), status
  availability mask FF, DTCFormatIdentifier 04 (SAE J2012-DA format 04):
  01 number by status mask ``59 01 FF 04 n(u16)``; 02 by status mask ``59 02 FF (DTC status)*``;
  03 snapshot identification ``59 03 (DTC 00)*``; 04 snapshot (freeze frame) record 00 (or FF = all)
  ``59 04 DTC status 00 05 (DID data)x5`` with DIDs F405 F40B F40C F40D F44C; 06 extended data records
  01-04 (or FF) ``59 06 DTC status (rec u8)*``: 01 failing cycles, 02 passing cycles, 03 aging warm-ups,
  04 permanent flag; 0A supported DTCs ``59 0A FF (DTC status)*``; 42 WWH-OBD by mask record
  ``19 42 33 statusMask severityMask`` -> ``59 42 33 FF E0 04 (severity DTC status)*``; 55 permanent
  ``19 55 33`` -> ``59 55 33 FF 04 (DTC status)*``. Functional groups other than 33: 31.
- 22 ReadDataByIdentifier, up to ``obd.max_dids`` DIDs (the same limit as J1979's 22): F4xx = the service 01 PID xx data, F6xx = monitor
  results of OBDMID xx (bitmaps at F600, F620 ...; 8 bytes per test: TID UASID value min max), F8xx =
  InfoType xx without J1979's item-count byte (F802 VIN 17, F804 CALID 16, F806 CVN 4, F80A ECU name 20);
  any other DID is asked of ``obd_service`` (FD00-FD03). Unsupported DIDs are left out; none supported: 31.

Negative answers ``7F SID NRC``: 11 service not supported, 12 sub-function not supported, 13 wrong length,
14 answer too long, 22 conditions not correct, 31 request out of range. To a functional request the NRCs
11, 12, 31 (and 7E, 7F) are not sent (ISO 14229-1); 13 and 22 are.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.errors import ConfigError

PROTOCOLS = ("j1979", "j1979-2", "both")
J1979_SIDS = frozenset(range(0x01, 0x0B))

NRC_SERVICE_NOT_SUPPORTED = 0x11
NRC_SUBFUNCTION_NOT_SUPPORTED = 0x12
NRC_INCORRECT_LENGTH = 0x13
NRC_CONDITIONS_NOT_CORRECT = 0x22
NRC_REQUEST_OUT_OF_RANGE = 0x31
FUNCTIONAL_SILENT_NRCS = obd_service.FUNCTIONAL_SILENT_NRCS

FGID_EMISSIONS = 0x33
GROUP_EMISSIONS = 0xFFFF33
GROUP_ALL = 0xFFFFFF
DTC_FORMAT_J2012_04 = 0x04
STATUS_AVAILABILITY = 0xFF  # every bit of the status byte is maintained (dtc.py)
SEVERITY_AVAILABILITY = 0xE0  # the three severity bits; no DTC class
FREEZE_RECORD = 0x00  # the OBD freeze frame's snapshot record number
ALL_RECORDS = 0xFF
SNAPSHOT_DIDS = (0xF405, 0xF40B, 0xF40C, 0xF40D, 0xF44C)
EXT_RECORDS = {0x01: dtc.D_FAIL_CYC, 0x02: dtc.D_PASS_CYC, 0x03: dtc.D_WARMUPS, 0x04: dtc.D_PERM}
FTB_NAMES = tuple(f"ftb_{name}" for name in dtc.ENTRY_NAMES)


@dataclass(frozen=True)
class UdsCal:
    protocol: str
    ftb: tuple[int, ...]  # failure-type byte per DTC entry
    severity: int
    p2_ms: int
    p2_star_ms: int


def make_cal(table=None) -> UdsCal:
    """Validate the "uds" section (ConfigError names a bad entry)."""
    if table is None:
        from idlemon.firmware.core.calibration import TABLE as table
    sec = table["uds"]

    def integer(name, lo, hi):
        v = sec[name].value
        if isinstance(v, str) or not float(v).is_integer() or not lo <= v <= hi:
            raise ConfigError(f"uds.{name}", f"{v!r} is not an integer in [{lo}, {hi}]")
        return int(v)

    protocol = str(sec["protocol"].value)
    if protocol not in PROTOCOLS:
        raise ConfigError("uds.protocol", f"{protocol!r} is not one of {', '.join(PROTOCOLS)}")
    p2_star = integer("p2_star_server_ms", 0, 655350)
    if p2_star % 10:
        raise ConfigError("uds.p2_star_server_ms", f"{p2_star} is not a multiple of 10 ms")
    return UdsCal(
        protocol=protocol,
        ftb=tuple(integer(n, 0, 0xFF) for n in FTB_NAMES),
        severity=integer("severity", 0, 0xFF),
        p2_ms=integer("p2_server_ms", 0, 0xFFFF),
        p2_star_ms=p2_star,
    )


_DEFAULT_CAL: UdsCal | None = None


def default_cal() -> UdsCal:
    global _DEFAULT_CAL
    if _DEFAULT_CAL is None:
        _DEFAULT_CAL = make_cal()
    return _DEFAULT_CAL


# --- helpers ----------------------------------------------------------------------------------------------
_neg = obd_service._neg_uds  # one rule for the ISO 14229-1 answers of both handlers


def dtc3(st, i: int, ucal: UdsCal) -> int:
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
        out += struct.pack(">H", did) + obd_service._pid_value(did & 0xFF, **values)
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
        supported = obd_service._with_chain(sorted({r[0] for r in results}))
        return obd_service.support_bitmap(supported, mid) if mid in supported else None
    data = b"".join(struct.pack(">BBHHH", tid, uasid, v, lo, hi) for m, tid, uasid, v, lo, hi in results if m == mid)
    return data or None


def _info_did(it, cal) -> bytes | None:
    if it == 0x00:
        return obd_service.support_bitmap(obd_service.INFOTYPES_09, 0)
    return {0x02: cal.vin, 0x04: cal.calid, 0x06: cal.cvn, 0x0A: cal.ecu_name}.get(it)


def read_did(did: int, st, live, cal) -> bytes | None:
    """The data of one DID (None = not supported / not available now)."""
    hi, lo = did >> 8, did & 0xFF
    if hi == 0xF4:
        return obd_service._pid_01(lo, st, live, cal)
    if hi == 0xF6:
        return _monitor_did(lo, st)
    if hi == 0xF8:
        return _info_did(lo, cal)
    return obd_service._did_record(did, st, live)  # the manufacturer records (FDxx)


def _service_22(req, functional, st, live, cal, ucal):
    return obd_service.read_did_list(req, functional, cal.max_dids, lambda did: read_did(did, st, live, cal))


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


SERVICES = {0x10: _service_10, 0x14: _service_14, 0x19: _service_19, 0x22: _service_22, 0x3E: _service_3e}


def handle(
    request: bytes,
    functional: bool,
    dtc_state,
    live: obd_service.Live | None = None,
    cal: obd_service.ObdCal | None = None,
    ucal: UdsCal | None = None,
) -> bytes | None:
    """The answer to one diagnostic request (J1979 or UDS, as ``ucal.protocol`` selects), None = silence."""
    if not request:
        return None
    req = bytes(request)
    cal = cal if cal is not None else obd_service.default_cal()
    ucal = ucal if ucal is not None else default_cal()
    live = live if live is not None else obd_service.Live()
    sid = req[0]
    if sid == 0x7F or (sid >= 0x40 and (sid - 0x40 in SERVICES or sid - 0x40 in obd_service.SERVICES)):
        return None  # an answer (another ECU's, or our own echo) is never answered
    if ucal.protocol != "j1979" and sid in SERVICES:
        return SERVICES[sid](req, functional, dtc_state, live, cal, ucal)
    if ucal.protocol == "j1979-2" and sid in J1979_SIDS:
        return _neg(sid, NRC_SERVICE_NOT_SUPPORTED, functional)
    return obd_service.handle(req, functional, dtc_state, live, cal)
