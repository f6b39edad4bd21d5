"""OBD-II tester: ISO-TP requests on 0x7DF (functional) / 0x7E0 (physical), answers on 0x7E8; decoders.

``ObdClient(bus, notifier)`` owns one ISO-TP stack (tx 0x7E0, rx 0x7E8; can-isotp's state machine driven from
the notifier's thread, ``obd_isotp.DirectStack``): it receives every answer and sends the flow control of
multi-frame answers to 0x7E0 from the thread that received the first frame. A functional request is a single
frame, sent directly on 0x7DF (padded to 8 bytes). ``request`` waits for the answer, follows NRC 0x78
(response pending, up to 5 s) and returns None on timeout (the caller prints NO DATA).

The decoders turn answer bytes into plain dicts (what ``idlemon obd ... --json`` prints).
"""

from __future__ import annotations

import struct
import time

import can
import isotp
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host import obd_isotp
from idlemon.firmware.host.obd_isotp import DirectStack

NRC_NAMES = {
    0x10: "general reject",
    0x11: "service not supported",
    0x12: "sub-function not supported / invalid format",
    0x13: "incorrect message length or invalid format",
    0x14: "response too long",
    0x22: "conditions not correct",
    0x31: "request out of range",
    0x78: "response pending",
}

# Descriptions of the codes this system sets (J2012), plus a few neighbours a tester may meet.
DTC_TEXT = {
    0x0505: "Idle Air Control System",
    0x0506: "Idle Control System RPM Lower Than Expected",
    0x0507: "Idle Control System RPM Higher Than Expected",
    0x0106: "MAP/Barometric Pressure Circuit Range/Performance",
    0x0107: "MAP/Barometric Pressure Circuit Low",
    0x0108: "MAP/Barometric Pressure Circuit High",
    0xC100: "Lost Communication With ECM/PCM A",
}

UDS_BITS = (
    "testFailed",
    "testFailedThisOperationCycle",
    "pendingDTC",
    "confirmedDTC",
    "testNotCompletedSinceLastClear",
    "testFailedSinceLastClear",
    "testNotCompletedThisOperationCycle",
    "warningIndicatorRequested",
)

MONITOR_TEXT = {
    0xE1: "IAC valve monitor",
    0xE2: "MAP rationality monitor",
    0xE3: "sensor frame supervision",
}


class ObdError(Exception):
    """A negative answer (7F SID NRC)."""

    def __init__(self, sid: int, nrc: int):
        self.sid, self.nrc = sid, nrc
        super().__init__(
            f"negative answer to service {sid:02X}: NRC {nrc:02X} ({NRC_NAMES.get(nrc, 'unknown')})"
        )


class ObdClient:
    def __init__(self, bus: can.BusABC, notifier: can.Notifier, table=None, timeout: float = 1.0):
        sec, ids = (table or TABLE)["obd"], (table or TABLE)["frames"]
        self.bus = bus
        self.functional_id = int(ids["obd_functional_id"].value)
        self.tx_id = int(ids["obd_request_id"].value)
        self.rx_id = int(ids["obd_response_id"].value)
        self.padding = int(sec["tx_padding"].value)
        self.timeout = timeout
        addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=self.tx_id, rxid=self.rx_id)
        params = obd_isotp.isotp_params(table)
        self.errors: list[Exception] = []
        # only the answer ID is queued: a tester on a busy bus (fast-forwarded runs) must not wade through frames
        self.notifier = notifier
        self.stack = DirectStack(bus, addr, params, error_handler=self.errors.append)
        notifier.add_listener(self.stack.on_message_received)

    def close(self) -> None:
        try:
            self.notifier.remove_listener(self.stack.on_message_received)
        except ValueError:  # the notifier was stopped and its listeners dropped already
            pass

    def __enter__(self) -> ObdClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def send(self, data: bytes, functional: bool = True) -> None:
        while self.stack.recv(block=False) is not None:  # drop stale answers
            pass
        if functional and len(data) > 7:
            raise ValueError("a functional request must fit one frame (7 bytes)")
        if len(data) <= 7:  # a single frame goes straight onto the bus (no hand-over to the stack's thread)
            payload = bytes((len(data),)) + data
            payload += bytes((self.padding,)) * (8 - len(payload))
            fid = self.functional_id if functional else self.tx_id
            self.bus.send(can.Message(arbitration_id=fid, data=payload, is_extended_id=False))
        else:
            self.stack.send_now(data)  # the first frame now, the consecutive frames when the flow control comes

    def request(self, data: bytes, functional: bool = True, timeout: float | None = None) -> bytes | None:
        """Send one request, return the answer bytes (None on timeout). Raises ObdError on 7F."""
        timeout = self.timeout if timeout is None else timeout
        self.send(bytes(data), functional)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.stack.tick()  # ISO-TP timeouts of a transfer still open (this thread is the stack's ticker)
            due = self.stack.tick_delay()
            ans = self.stack.recv(block=True, timeout=left if due is None else min(left, due))
            if ans is None:
                continue
            ans = bytes(ans)
            if len(ans) >= 3 and ans[0] == 0x7F and ans[1] == data[0]:
                if ans[2] == 0x78:
                    deadline = time.monotonic() + 5.0
                    continue
                raise ObdError(ans[1], ans[2])
            if ans and ans[0] == data[0] + 0x40:
                return ans
            # an answer to something else: keep waiting


# --- decoders ---------------------------------------------------------------------------------------------
def decode_dtc_list(ans: bytes) -> list[dict]:
    """``43 <count> <hi lo>...`` -> [{code, description}]; ValueError when count and length disagree."""
    if len(ans) < 2 or len(ans) != 2 + 2 * ans[1]:
        raise ValueError(f"malformed DTC answer {ans.hex(' ')} (CAN answers carry a count byte)")
    codes = [struct.unpack_from(">H", ans, 2 + 2 * k)[0] for k in range(ans[1])]
    return [dict(code=dtc.dtc_to_str(c), description=DTC_TEXT.get(c, "")) for c in codes]


def decode_pid_01(ans: bytes) -> list[dict]:
    """``41 PID data [PID data]...`` -> [{pid, name, value, unit}]."""
    out, pos = [], 1
    while pos < len(ans):
        pid = ans[pos]
        n = PID_LENGTH.get(pid)
        if n is None or pos + 1 + n > len(ans):
            out.append(dict(pid=f"{pid:02X}", name="unknown", value=ans[pos + 1 :].hex(" "), unit=""))
            break
        out.append(dict(pid=f"{pid:02X}", **decode_pid_value(pid, ans[pos + 1 : pos + 1 + n])))
        pos += 1 + n
    return out


PID_LENGTH = {
    0x00: 4,
    0x01: 4,
    0x02: 2,
    0x05: 1,
    0x0B: 1,
    0x0C: 2,
    0x0D: 1,
    0x1C: 1,
    0x20: 4,
    0x30: 1,
    0x40: 4,
    0x41: 4,
    0x4C: 1,
}
OBD_STANDARDS = {1: "OBD-II (CARB)", 2: "OBD (EPA)", 3: "OBD and OBD-II", 6: "EOBD"}


def _bitmap(base: int, data: bytes) -> list[str]:
    v = struct.unpack(">I", data)[0]
    return [f"{base + k:02X}" for k in range(1, 33) if v & (1 << (32 - k))]


def decode_pid_value(pid: int, d: bytes) -> dict:
    if pid in (0x00, 0x20, 0x40):
        return dict(name=f"PIDs supported {pid + 1:02X}-{pid + 0x20:02X}", value=_bitmap(pid, d), unit="")
    if pid in (0x01, 0x41):
        value = dict(mil=bool(d[0] & 0x80), ccm_supported=bool(d[1] & 0x04), ccm_incomplete=bool(d[1] & 0x40))
        if pid == 0x01:
            value["dtc_count"] = d[0] & 0x7F
        name = "monitor status since DTCs cleared" if pid == 0x01 else "monitor status this drive cycle"
        return dict(name=name, value=value, unit="")
    if pid == 0x02:
        code = struct.unpack(">H", d)[0]
        return dict(
            name="DTC that stored the freeze frame", value=dtc.dtc_to_str(code) if code else None, unit=""
        )
    if pid == 0x05:
        return dict(name="coolant temperature", value=d[0] - 40, unit="C")
    if pid == 0x0B:
        return dict(name="intake manifold absolute pressure", value=d[0], unit="kPa")
    if pid == 0x0C:
        return dict(name="engine speed", value=struct.unpack(">H", d)[0] / 4, unit="rpm")
    if pid == 0x0D:
        return dict(name="vehicle speed", value=d[0], unit="km/h")
    if pid == 0x1C:
        return dict(name="OBD standard", value=OBD_STANDARDS.get(d[0], f"{d[0]}"), unit="")
    if pid == 0x30:
        return dict(name="warm-ups since codes cleared", value=d[0], unit="")
    if pid == 0x4C:
        return dict(name="commanded throttle actuator (IAC)", value=round(d[0] * 100 / 255, 2), unit="%")
    return dict(name="unknown", value=d.hex(" "), unit="")


def decode_freeze(ans: bytes, with_frame: bool = True) -> list[dict]:
    """``42 PID FRAME data...`` (or without the frame byte) -> [{pid, frame, name, value, unit}]."""
    out, pos = [], 1
    step = 2 if with_frame else 1
    while pos < len(ans):
        pid = ans[pos]
        frame = ans[pos + 1] if with_frame and pos + 1 < len(ans) else 0
        n = PID_LENGTH.get(pid)
        if n is None or pos + step + n > len(ans):
            raise ValueError(f"cannot decode freeze frame answer {ans.hex(' ')}")
        out.append(
            dict(pid=f"{pid:02X}", frame=frame, **decode_pid_value(pid, ans[pos + step : pos + step + n]))
        )
        pos += step + n
    return out


def decode_mode6(ans: bytes) -> list[dict]:
    """``46`` + 9-byte blocks -> [{mid, tid, uasid, value, min, max, unit, passed}] (scaled)."""
    body = ans[1:]
    if len(body) % 9:
        raise ValueError(f"mode 06 answer length {len(ans)} is not 1 + 9n")
    out = []
    for k in range(0, len(body), 9):
        mid, tid, uasid, raw, rmin, rmax = struct.unpack_from(">BBBHHH", body, k)
        signed, scale, unit = dtc.UASID.get(uasid, (False, 1.0, "raw"))

        def conv(r, signed=signed, scale=scale):
            if signed and r >= 0x8000:
                r -= 0x10000
            return round(r * scale, 6)

        v, lo, hi = conv(raw), conv(rmin), conv(rmax)
        completed = (raw, rmin, rmax) != (0, 0, 0)
        out.append(
            dict(
                mid=f"{mid:02X}",
                tid=f"{tid:02X}",
                uasid=f"{uasid:02X}",
                monitor=MONITOR_TEXT.get(mid, ""),
                value=v,
                min=lo,
                max=hi,
                unit=unit,
                completed=completed,
                passed=(lo <= v <= hi) if completed else None,
            )
        )
    return out


def decode_bitmap_answer(ans: bytes) -> list[str]:
    """``46 00 b b b b [20 b b b b]...`` or ``41 00 ...`` -> supported IDs."""
    out, pos = [], 1
    while pos + 5 <= len(ans):
        out += _bitmap(ans[pos], ans[pos + 1 : pos + 5])
        pos += 5
    return out


def decode_dtc_records(ans: bytes) -> list[dict]:
    """``62 FD 01 n`` + 7 bytes per DTC -> [{code, status, bits, failing_cycles, ...}]."""
    n = ans[3]
    if len(ans) != 4 + 7 * n:
        raise ValueError(f"malformed DTC record answer {ans.hex(' ')}")
    out = []
    for k in range(n):
        code, status, fail, passed, warm, perm = struct.unpack_from(">HBBBBB", ans, 4 + 7 * k)
        out.append(
            dict(
                code=dtc.dtc_to_str(code),
                description=DTC_TEXT.get(code, ""),
                status=f"{status:02X}",
                bits=[UDS_BITS[b] for b in range(8) if status & (1 << b)],
                failing_cycles=fail,
                passing_cycles=passed,
                aging_warmups=warm,
                permanent=bool(perm),
            )
        )
    return out


def decode_freeze_records(ans: bytes) -> list[dict]:
    """``62 FD 02 n`` + 14 bytes per frame -> [{frame, dtc, map_kpa, rpm, ...}] in scaled units."""
    n = ans[3]
    if len(ans) != 4 + 14 * n:
        raise ValueError(f"malformed freeze frame record answer {ans.hex(' ')}")
    out = []
    for k in range(n):
        code, m, rpm, speed, cool, iac, tick = struct.unpack_from(">HHHBBHI", ans, 4 + 14 * k)
        out.append(
            dict(
                frame=k,
                dtc=dtc.dtc_to_str(code),
                map_kpa=m / 100,
                rpm=rpm / 4,
                speed_kph=speed,
                coolant_c=cool - 40,
                iac_pct=iac / 100,
                tick=tick,
            )
        )
    return out


def decode_freeze_estimates(ans: bytes) -> list[dict]:
    """``62 FD 05 n`` + 6 bytes per frame -> [{frame, dtc, valve_bias_pct, map_bias_kpa}]: the fault estimator's
    estimates when each freeze frame was stored (0.01 % and 0.01 kPa, signed; -32768 = not available: None)."""
    n = ans[3]
    if len(ans) != 4 + 6 * n:
        raise ValueError(f"malformed freeze frame estimates answer {ans.hex(' ')}")
    out = []
    for k in range(n):
        code, fv, fp = struct.unpack_from(">Hhh", ans, 4 + 6 * k)
        out.append(
            dict(
                frame=k,
                dtc=dtc.dtc_to_str(code),
                valve_bias_pct=None if fv == dtc.FF_NA else fv / 100,
                map_bias_kpa=None if fp == dtc.FF_NA else fp / 100,
            )
        )
    return out


def decode_counters(ans: bytes) -> dict:
    rx, rej, gaps, alarms = struct.unpack_from(">IIII", ans, 3)
    return dict(frames_received=rx, frames_rejected=rej, frame_gaps=gaps, alarms=alarms)


def decode_supervision(ans: bytes) -> dict:
    """DID FD03: the monitor's frame supervision counters by reason."""
    names = obd_service.SUPERVISION_FIELDS
    return dict(zip(names, struct.unpack_from(">" + "I" * len(names), ans, 3), strict=True))


def decode_enable(ans: bytes) -> dict:
    """DID FD04: the IAC valve monitor's frames tested and suspended this operation cycle, and the suspended %."""
    tested, suspended = struct.unpack_from(">II", ans, 3)
    total = tested + suspended
    return dict(valve_frames_tested=tested, valve_frames_suspended=suspended,
                valve_suspended_pct=round(100.0 * suspended / total, 2) if total else 0.0)  # fmt: skip


def decode_vehicle_info(ans: bytes) -> str | bytes:
    data = ans[3:]
    if ans[1] in (0x02, 0x04, 0x0A):
        return data.rstrip(b"\0").decode("ascii", "replace")
    return data
