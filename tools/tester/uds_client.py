"""OBD on UDS tester (SAE J1979-2): the requests a J1979-2 scan tool sends, answers decoded into J1979's layouts.

``UdsTester(ObdClient)`` offers the same ``request(data, functional)`` as ``ObdClient`` and takes J1979
requests, but puts on the bus their OBD-on-UDS equivalents and turns each UDS answer back into the J1979 answer
it stands for, so every action of ``idlemon obd`` (and its decoders) reads the same things either way:

==========================  =============================================  ==================================
J1979 request               sent instead (UDS)                             answer rebuilt as
==========================  =============================================  ==================================
01 PID...                   22 F4PID... (3 DIDs per functional frame)      41 (PID data)...
02 02 n / 02 (PID n)...     19 03, then 19 04 DTC 00 of the n-th frame      42 02 n DTC / 42 (PID n data)...
03 / 07                     19 42 33 08 FF / 19 42 33 04 FF                43 / 47 count (2-byte DTC)...
0A                          19 55 33                                       4A count (2-byte DTC)...
04                          14 FF FF 33                                    44
06 MID...                   22 F6MID (one DID per request)                 46 (MID bitmap)... / 46 (MID 8 bytes)...
09 IT                       22 F8IT                                        49 IT 01 data
22 DID (manufacturer)       22 DID                                         unchanged
==========================  =============================================  ==================================

A negative UDS answer raises ``ObdError`` with the UDS service and its NRC; no answer returns None. The
failure-type byte of the 3-byte DTCs has no place in J1979's layouts: ``decode_uds_dtcs`` keeps it.
"""

from __future__ import annotations

import struct

from idlemon.firmware.core import dtc
from idlemon.tools.tester import obd_client as oc

FGID_EMISSIONS = 0x33
DIDS_PER_FUNCTIONAL_FRAME = 3  # 22 + 3 x 2 bytes fill a single frame (7 bytes)


def decode_uds_dtcs(ans: bytes) -> list[dict]:
    """``59 42 ..`` (severity DTC status records) or ``59 55 ..`` / ``59 02 ..`` (DTC status) -> records."""
    if len(ans) < 2 or ans[0] != 0x59:
        raise ValueError(f"not a ReadDTCInformation answer: {ans.hex(' ')}")
    head, size, off = {0x42: (6, 5, 1), 0x55: (5, 4, 0), 0x02: (3, 4, 0), 0x0A: (3, 4, 0)}.get(ans[1], (0, 0, 0))
    if not head or len(ans) < head or (len(ans) - head) % size:
        raise ValueError(f"malformed ReadDTCInformation {ans[1]:02X} answer {ans.hex(' ')}")
    out = []
    for k in range(head, len(ans), size):
        code, ftb, status = struct.unpack_from(">HBB", ans, k + off)
        out.append(dict(code=dtc.dtc_to_str(code), ftb=f"{ftb:02X}", dtc=f"{dtc.dtc_to_str(code)}-{ftb:02X}",
                        status=f"{status:02X}", severity=f"{ans[k]:02X}" if off else None,
                        description=oc.DTC_TEXT.get(code, "")))  # fmt: skip
    return out


def split_dids(ans: bytes) -> list[tuple[int, bytes]]:
    """``62 (F4xx data)...`` -> [(did, data)] using the J1979 PID lengths (F4xx DIDs only)."""
    out, pos = [], 1
    while pos < len(ans):
        if pos + 2 > len(ans) or ans[pos] != 0xF4 or ans[pos + 1] not in oc.PID_LENGTH:
            raise ValueError(f"cannot split the DIDs of {ans.hex(' ')}")
        n = oc.PID_LENGTH[ans[pos + 1]]
        out.append(((ans[pos] << 8) | ans[pos + 1], ans[pos + 2 : pos + 2 + n]))
        pos += 2 + n
    return out


def decode_snapshot(ans: bytes) -> dict:
    """``59 04 DTC(3) status [00 n (DID data)...]`` -> {dtc, status, dids: {did: data}} (F4xx DIDs)."""
    if len(ans) < 6 or ans[:2] != b"\x59\x04":
        raise ValueError(f"not a snapshot answer: {ans.hex(' ')}")
    dids, pos = {}, 8
    if len(ans) > 6:
        if len(ans) < 8:
            raise ValueError(f"truncated snapshot {ans.hex(' ')}")
        for _ in range(ans[7]):
            if pos + 2 > len(ans):
                raise ValueError(f"truncated snapshot {ans.hex(' ')}")
            did = struct.unpack_from(">H", ans, pos)[0]
            n = oc.PID_LENGTH.get(did & 0xFF) if did >> 8 == 0xF4 else None
            if n is None or pos + 2 + n > len(ans):
                raise ValueError(f"cannot decode snapshot {ans.hex(' ')}")
            dids[did] = ans[pos + 2 : pos + 2 + n]
            pos += 2 + n
    return dict(dtc=int.from_bytes(ans[2:5], "big"), status=ans[5], dids=dids)


class UdsTester:
    """A J1979-speaking front of ``ObdClient`` that talks OBD on UDS on the bus (see the module docstring)."""

    def __init__(self, client: oc.ObdClient):
        self.client = client

    def close(self) -> None:
        self.client.close()

    def _ask(self, req: bytes, functional: bool) -> bytes | None:
        return self.client.request(req, functional)

    def request(self, data: bytes, functional: bool = True, timeout: float | None = None) -> bytes | None:
        try:
            return self._request(bytes(data), functional)
        except (IndexError, struct.error) as exc:  # an answer shorter than its own layout says
            raise ValueError(f"malformed answer to the UDS form of {bytes(data).hex(' ')}: {exc}") from None

    def _request(self, data: bytes, functional: bool) -> bytes | None:
        sid = data[0]
        if sid in (0x03, 0x07, 0x0A):
            req = b"\x19\x55\x33" if sid == 0x0A else bytes((0x19, 0x42, FGID_EMISSIONS, 0x08 if sid == 3 else 4, 0xFF))
            ans = self._ask(req, functional)
            if ans is None:
                return None
            codes = [dtc.dtc_from_str(r["code"]) for r in decode_uds_dtcs(ans)]
            return bytes((sid + 0x40, len(codes))) + b"".join(struct.pack(">H", c) for c in codes)
        if sid == 0x04:
            return None if self._ask(b"\x14\xff\xff\x33", functional) is None else b"\x44"
        if sid == 0x01:
            out = bytearray(b"\x41")
            step = DIDS_PER_FUNCTIONAL_FRAME if functional else len(data) - 1
            for k in range(1, len(data), max(1, step)):
                req = b"\x22" + b"".join(bytes((0xF4, p)) for p in data[k : k + step])
                ans = self._ask(req, functional)
                if ans is None:
                    return None
                for did, value in split_dids(ans):
                    out += bytes((did & 0xFF,)) + value
            return bytes(out)
        if sid == 0x02:
            return self._freeze(data, functional)
        if sid == 0x06:
            out = bytearray(b"\x46")
            for mid in data[1:]:
                ans = self._ask(bytes((0x22, 0xF6, mid)), functional)
                if ans is None:
                    return None
                body = ans[3:]
                if mid % 0x20 == 0:
                    out += bytes((mid,)) + body
                else:
                    for k in range(0, len(body), 8):
                        out += bytes((mid,)) + body[k : k + 8]
            return bytes(out)
        if sid == 0x09:
            ans = self._ask(bytes((0x22, 0xF8, data[1])), functional)
            return None if ans is None else bytes((0x49, data[1])) + (b"" if data[1] == 0 else b"\x01") + ans[3:]
        return self._ask(data, functional)  # UDS requests (22 FDxx ...) as they are

    def _freeze(self, data: bytes, functional: bool) -> bytes | None:
        ids = self._ask(b"\x19\x03", functional)
        if ids is None:
            return None
        frames = [int.from_bytes(ids[k : k + 3], "big") for k in range(2, len(ids) - 3, 4)]
        pairs = [(data[k], data[k + 1]) for k in range(1, len(data) - 1, 2)]
        out = bytearray(b"\x42")
        for pid, n in pairs:
            if n >= len(frames):
                if n == 0 and pid == 0x02:
                    out += b"\x02\x00\x00\x00"
                    continue
                raise oc.ObdError(0x19, 0x31)
            if pid == 0x02:
                out += bytes((0x02, n)) + struct.pack(">H", frames[n] >> 8)
                continue
            ans = self._ask(b"\x19\x04" + frames[n].to_bytes(3, "big") + b"\x00", functional)
            if ans is None:
                return None
            value = decode_snapshot(ans)["dids"].get(0xF400 | pid)
            if value is not None:
                out += bytes((pid, n)) + value
        return bytes(out)
