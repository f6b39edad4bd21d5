"""OBD on UDS (SAE J1979-2 over ISO 14229-1): request bytes in, answer bytes out, beside J1979's services.

Portable core, like ``obd_service``: jitted functions of the request, the DTC memory's arrays
(``firmware_py/core/dtc.py``), the live values' arrays and the calibration arrays; no I/O, no clock, no
allocation per request; ``handle_k`` never raises on any request bytes. It is the diagnostic dispatcher of the
monitor: the calibration ``uds.protocol`` selects which protocols it serves (``j1979``, ``j1979-2`` or ``both``,
the default), and J1979's services 01-0A (and service 22 in ``j1979`` mode) go to ``obd_service.j1979_k``.

    ucal = make_cal(TABLE)                                   # once: the "uds" section
    ci, cb = obd_service.cal_arrays(obd_cal, ucal)           # once
    n = handle_k(req, n_req, functional, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out)
    answer = handle(request, functional, dtc_state, live, obd_cal, ucal)   # the same as bytes, or None

``handle_k``'s arguments are ``obd_service.j1979_k``'s (without its last): the request buffer and its length, the
functional flag, the DTC arrays, the live arrays, the calibration arrays and the caller's answer buffer of at least
``obd_service.MIN_ANSWER`` bytes (64; a shorter one gets no answer); it returns the answer's length (0 = stay
silent). Every answer fits that minimum but service 22's, which is NRC 0x14 when it does not fit the buffer.

Services (ISO 14229-1 layouts; every byte choice is listed in docs/obd.md, "OBD on UDS")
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
- 22 ReadDataByIdentifier, up to ``obd.max_dids`` DIDs (the limit of J1979's 22 too): F4xx = the service 01
  PID xx data, F6xx = monitor results of OBDMID xx (bitmaps at F600, F620 ...; 8 bytes per test: TID UASID value
  min max), F8xx = InfoType xx without J1979's item-count byte (F802 VIN 17, F804 CALID 16, F806 CVN 4, F80A ECU
  name 20); the manufacturer DIDs FD00-FD04 as in J1979's service 22. Unsupported DIDs are left out; none supported: 31.

Negative answers ``7F SID NRC``: 11 service not supported, 12 sub-function not supported, 13 wrong length,
14 answer too long (service 22: longer than the caller's buffer or 4,095 bytes), 22 conditions not correct, 31
request out of range. To a functional request the NRCs 11, 12, 31 (and 7E, 7F) are not sent (ISO 14229-1); 13, 14
and 22 are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.obd_service import (
    C_FTB0,
    C_P2_MS,
    C_P2_STAR_10MS,
    C_PROTOCOL,
    C_SEVERITY,
    PROTO_J1979,  # fmt: skip
    PROTO_J1979_2,
    neg_uds,
    pid_value_put,
    put16,
)

PROTOCOLS = ("j1979", "j1979-2", "both")
J1979_SIDS = frozenset(range(0x01, 0x0B))
SERVICES = frozenset((0x10, 0x14, 0x19, 0x22, 0x3E))  # the UDS service IDs served here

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
_EXT_FIELDS = np.array([dtc.D_FAIL_CYC, dtc.D_PASS_CYC, dtc.D_WARMUPS, dtc.D_PERM], dtype=np.int64)  # records 01-04
_SNAPSHOT_DIDS = np.array(SNAPSHOT_DIDS, dtype=np.int64)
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


# --- kernels (numba; arrays and scalars only; never raise, never allocate) ----------------------------------
@nb.njit(cache=True)
def dtc3(c, ci, i):
    """The 3-byte DTC of entry i: J2012 two-byte code << 8 | failure-type byte."""
    return ((c[i, dtc.C_CODE] & 0xFFFF) << 8) | (ci[C_FTB0 + i] & 0xFF)


@nb.njit(cache=True)
def _dtc_and_status(d, c, ci, i, out, pos):
    v = dtc3(c, ci, i)
    out[pos] = (v >> 16) & 0xFF
    out[pos + 1] = (v >> 8) & 0xFF
    out[pos + 2] = v & 0xFF
    out[pos + 3] = d[i, dtc.D_STATUS] & STATUS_AVAILABILITY
    return pos + 4


@nb.njit(cache=True)
def _entry_of(req, c, ci):
    """Entry whose 3-byte DTC is req[2:5], -1 if this memory has no such DTC."""
    want = (np.int64(req[2]) << 16) | (np.int64(req[3]) << 8) | req[4]
    for i in range(c.shape[0]):
        if dtc3(c, ci, i) == want:
            return i
    return -1


# 19 ReadDTCInformation: the request length of each reportType (0 = not supported)
@nb.njit(cache=True)
def _report_length(rt):
    if rt == 0x01 or rt == 0x02 or rt == 0x55:
        return 3
    if rt == 0x03 or rt == 0x0A:
        return 2
    if rt == 0x04 or rt == 0x06:
        return 6
    if rt == 0x42:
        return 5
    return 0


@nb.njit(cache=True)
def _report(req, d, c, ci, out):
    """The positive answer of one 19 report (length), or -NRC."""
    rt = req[1] & 0x7F
    out[0] = 0x59
    out[1] = rt
    if rt == 0x01:
        k = 0
        for i in range(d.shape[0]):
            if d[i, dtc.D_STATUS] & req[2] & STATUS_AVAILABILITY:
                k += 1
        out[2], out[3] = STATUS_AVAILABILITY, DTC_FORMAT_J2012_04
        return put16(out, 4, k)
    if rt == 0x02 or rt == 0x0A:
        out[2] = STATUS_AVAILABILITY
        pos = 3
        for i in range(d.shape[0]):
            if rt == 0x0A or d[i, dtc.D_STATUS] & req[2]:
                pos = _dtc_and_status(d, c, ci, i, out, pos)
        return pos
    if rt == 0x03:
        pos = 2
        i = obd_service.ff_next(d, 0, -1)
        while i >= 0:
            pos = _dtc_and_status(d, c, ci, i, out, pos)
            out[pos - 1] = FREEZE_RECORD  # the record number in place of the status byte
            i = obd_service.ff_next(d, d[i, dtc.D_FF_SEQ], i)
        return pos
    if rt == 0x04:
        i = _entry_of(req, c, ci)
        if i < 0 or (req[5] != FREEZE_RECORD and req[5] != ALL_RECORDS):
            return -NRC_REQUEST_OUT_OF_RANGE
        pos = _dtc_and_status(d, c, ci, i, out, 2)
        if d[i, dtc.D_FF_SEQ] == 0:
            return pos
        out[pos], out[pos + 1] = FREEZE_RECORD, len(SNAPSHOT_DIDS)
        pos += 2
        cap = out.shape[0]
        for did in _SNAPSHOT_DIDS:
            pos = put16(out, pos, did)
            r = pid_value_put(did & 0xFF, d[i, dtc.D_FF_MAP] / 100.0, d[i, dtc.D_FF_RPM] / 4.0,
                              np.float64(d[i, dtc.D_FF_SPEED]), np.float64(d[i, dtc.D_FF_COOLANT]),
                              d[i, dtc.D_FF_IAC] / 100.0, out, pos, cap)  # fmt: skip
            pos = r if r >= 0 else pos  # the five PIDs always have a value from a stored frame
        return pos
    if rt == 0x06:
        i = _entry_of(req, c, ci)
        rec = req[5]
        if i < 0 or (rec != ALL_RECORDS and not 1 <= rec <= 4):
            return -NRC_REQUEST_OUT_OF_RANGE
        pos = _dtc_and_status(d, c, ci, i, out, 2)
        for r in range(1, 5):
            if rec == r or rec == ALL_RECORDS:
                v = d[i, _EXT_FIELDS[r - 1]]
                out[pos] = r
                out[pos + 1] = 255 if v > 255 else (0 if v < 0 else v)
                pos += 2
        return pos
    if rt == 0x42:
        if req[2] != FGID_EMISSIONS:
            return -NRC_REQUEST_OUT_OF_RANGE
        out[2], out[3], out[4], out[5] = FGID_EMISSIONS, STATUS_AVAILABILITY, SEVERITY_AVAILABILITY, DTC_FORMAT_J2012_04
        pos = 6
        sev = ci[C_SEVERITY]
        for i in range(d.shape[0]):
            if d[i, dtc.D_STATUS] & req[3] and sev & req[4]:
                out[pos] = sev
                pos = _dtc_and_status(d, c, ci, i, out, pos + 1)
        return pos
    # 0x55, the only other reportType _report_length lets through
    if req[2] != FGID_EMISSIONS:
        return -NRC_REQUEST_OUT_OF_RANGE
    out[2], out[3], out[4] = FGID_EMISSIONS, STATUS_AVAILABILITY, DTC_FORMAT_J2012_04
    pos = 5
    for i in range(d.shape[0]):
        if d[i, dtc.D_PERM]:
            pos = _dtc_and_status(d, c, ci, i, out, pos)
    return pos


@nb.njit(cache=True)
def _service_19(req, n, functional, d, c, ci, out):
    if n < 2:
        return neg_uds(out, 0x19, NRC_INCORRECT_LENGTH, functional)
    want = _report_length(req[1] & 0x7F)
    if want == 0:
        return neg_uds(out, 0x19, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if n != want:
        return neg_uds(out, 0x19, NRC_INCORRECT_LENGTH, functional)
    r = _report(req, d, c, ci, out)
    if r < 0:
        return neg_uds(out, 0x19, -r, functional)
    return 0 if req[1] & 0x80 else r


@nb.njit(cache=True)
def _service_10(req, n, functional, ci, out):
    if n < 2:
        return neg_uds(out, 0x10, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x7F != 0x01:
        return neg_uds(out, 0x10, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if n != 2:
        return neg_uds(out, 0x10, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x80:
        return 0
    out[0], out[1] = 0x50, 0x01
    pos = put16(out, 2, ci[C_P2_MS])
    return put16(out, pos, ci[C_P2_STAR_10MS])


@nb.njit(cache=True)
def _service_3e(req, n, functional, out):
    if n < 2:
        return neg_uds(out, 0x3E, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x7F != 0x00:
        return neg_uds(out, 0x3E, NRC_SUBFUNCTION_NOT_SUPPORTED, functional)
    if n != 2:
        return neg_uds(out, 0x3E, NRC_INCORRECT_LENGTH, functional)
    if req[1] & 0x80:
        return 0
    out[0], out[1] = 0x7E, 0x00
    return 2


@nb.njit(cache=True)
def _service_14(req, n, functional, d, g, m, li, ci, out):
    if n != 4:
        return neg_uds(out, 0x14, NRC_INCORRECT_LENGTH, functional)
    group = (np.int64(req[1]) << 16) | (np.int64(req[2]) << 8) | req[3]
    if group != GROUP_EMISSIONS and group != GROUP_ALL:
        return neg_uds(out, 0x14, NRC_REQUEST_OUT_OF_RANGE, functional)
    if not obd_service.clear_k(d, g, m, li, ci):
        return neg_uds(out, 0x14, NRC_CONDITIONS_NOT_CORRECT, functional)
    out[0] = 0x54
    return 1


@nb.njit(cache=True)
def is_service(sid):
    return sid == 0x10 or sid == 0x14 or sid == 0x19 or sid == 0x22 or sid == 0x3E


@nb.njit(cache=True)
def handle_k(req, n_req, functional, d, g, m, c, mon, lf, li, ci, cb, out):
    """The answer to one diagnostic request (J1979 or UDS, as ``ci[C_PROTOCOL]`` selects) written into ``out``;
    returns its length, 0 = stay silent."""
    n = min(n_req, req.shape[0])
    if n <= 0 or out.shape[0] < obd_service.MIN_ANSWER:
        return 0
    sid = req[0]
    if sid == 0x7F or (sid >= 0x40 and (is_service(sid - 0x40) or obd_service.is_service(sid - 0x40))):
        return 0  # an answer (another ECU's, or our own echo) is never answered
    proto = ci[C_PROTOCOL]
    if proto != PROTO_J1979 and is_service(sid):
        if sid == 0x19:
            return _service_19(req, n, functional, d, c, ci, out)
        if sid == 0x22:
            return obd_service.service_22_k(req, n, functional, 1, d, g, m, c, mon, lf, li, ci, cb, out)
        if sid == 0x10:
            return _service_10(req, n, functional, ci, out)
        if sid == 0x14:
            return _service_14(req, n, functional, d, g, m, li, ci, out)
        return _service_3e(req, n, functional, out)
    if proto == PROTO_J1979_2 and 0x01 <= sid <= 0x0A:
        return neg_uds(out, sid, NRC_SERVICE_NOT_SUPPORTED, functional)
    return obd_service.j1979_k(req, n, functional, d, g, m, c, mon, lf, li, ci, cb, out, 0)


# --- Python entry (tests, tools, the soak): the same kernels, bytes in / bytes out ---------------------------
def handle(
    request: bytes,
    functional: bool,
    dtc_state,
    live: obd_service.Live | None = None,
    cal: obd_service.ObdCal | None = None,
    ucal: UdsCal | None = None,
    buffer: int = obd_service.MAX_ANSWER,
) -> bytes | None:
    """The answer to one diagnostic request (J1979 or UDS, as ``ucal.protocol`` selects), None = silence;
    ``buffer``: the answer buffer's size (at least ``obd_service.MIN_ANSWER``, else silence). Allocates its arrays
    per call; a host calls ``handle_k`` with buffers of its own."""
    if not request:
        return None
    cal = cal if cal is not None else obd_service.default_cal()
    ucal = ucal if ucal is not None else default_cal()
    ci, cb = obd_service.cal_arrays(cal, ucal)
    lf, li = obd_service.live_arrays(live)
    st = dtc_state
    out = np.empty(buffer, dtype=np.uint8)
    req = obd_service.request_array(request)
    k = handle_k(req, req.size, bool(functional), st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out)
    return bytes(out[:k]) if k else None
