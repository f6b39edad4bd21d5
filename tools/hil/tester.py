"""The bench's diagnostic tester: what a scan tool reads from the ECU under test, decoded.

``ObdTester`` is the project's OBD-II tester (``idlemon obd``: ISO-TP requests on 0x7DF functional or 0x7E0
physical, answers on 0x7E8) with every answer decoded into plain Python values: DTC codes as strings (``"P0507"``),
the MIL as a bool, freeze frames as dicts. A missing answer is an ``AssertionError`` saying what was asked and on
which bus; a negative answer (7F) raises ``ObdError`` with the NRC named.

Standard services work with any J1979 ECU: 01 (MIL, monitor status), 02 (freeze frames), 03/07/0A (confirmed,
pending, permanent DTCs), 04 (clear), 06, 09. ``dtc_status`` reads the per-DTC UDS status bytes through this
project's manufacturer record (service 22, DID FD01), which only this monitor answers.

With ``protocol="uds"`` the same tester speaks OBD on UDS (SAE J1979-2) on the bus, through the project's
``UdsTester`` (``idlemon obd --protocol uds``): every read above is sent as its UDS form (19 42 / 19 55 for the DTC
lists, 22 F4xx for PIDs, 19 03 / 19 04 for freeze frames, 14 FF FF 33 for the clear) and the answers come back in
the same decoded form, so one test runs against a J1979 ECU and a J1979-2 ECU; ``dtc_status`` then reads the
standard 19 02 (every DTC with its status byte) instead of the manufacturer record.
"""

from __future__ import annotations

import can
from idlemon.tools.commands import obd as cmd_obd
from idlemon.tools.tester import obd_client as oc
from idlemon.tools.tester import uds_client as uc

ObdError = oc.ObdError
STATUS_BITS = oc.UDS_BITS  # bit 0 .. bit 7 names (ISO 14229-1)
PROTOCOLS = ("j1979", "uds")
FREEZE_KEYS = {"0B": "map_kpa", "0C": "rpm", "0D": "speed_kph", "05": "coolant_c", "4C": "iac_pct"}


class ObdTester:
    """An OBD-II tester node on the bench bus (see the module doc).

    Args:
        bus: the tester's ``can.Bus`` handle; a ``can.Notifier`` on it is made here (the caller shuts the bus).
        timeout: seconds to wait for each answer (an ECU behind a fast-forwarded simulator answers after the
            frames queued before the request: allow for that).
        functional: send to 0x7DF (True, what scan tools do) or to 0x7E0 (False).
        where: a callable giving the bench's position in simulated time, for the messages.
        protocol: "j1979" (OBD-II services) or "uds" (the same reads as OBD on UDS, SAE J1979-2).
    """

    def __init__(self, bus: can.BusABC, *, timeout: float = 2.0, functional: bool = True, where=None,
                 describe: str = "", protocol: str = "j1979"):  # fmt: skip
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
        self.bus = bus
        self.functional = functional
        self.timeout = timeout
        self.protocol = protocol
        self.where = where or (lambda: "")
        self.describe = (describe or getattr(bus, "channel_info", "the bus")) + (
            " (as OBD on UDS)" if protocol == "uds" else "")  # fmt: skip
        self.notifier = can.Notifier(bus, [], timeout=0.05)
        self.iso_tp = oc.ObdClient(bus, self.notifier, timeout=timeout)  # sends requests as they are
        self.client = uc.UdsTester(self.iso_tp) if protocol == "uds" else self.iso_tp

    def close(self) -> None:
        self.client.close()
        self.notifier.stop()

    def _action(self, name: str, pids=None) -> dict:
        try:
            return cmd_obd.ACTION_FUNCS[name](self.client, self.functional, pids)[0]
        except cmd_obd.NoData as exc:
            at = self.where()
            raise AssertionError(f"the ECU under test did not answer {exc} within {self.timeout:g} s on "
                                 f"{self.describe}" + (f" ({at})" if at else "")) from None  # fmt: skip

    def request(self, data: bytes) -> bytes:
        """One raw request; the raw positive answer (AssertionError when none comes, ObdError on 7F)."""
        ans = self.client.request(bytes(data), self.functional)
        if ans is None:
            self._no_answer(data)
        return ans

    def _no_answer(self, data: bytes):
        at = self.where()
        raise AssertionError(f"the ECU under test did not answer {bytes(data).hex(' ').upper()} within "
                             f"{self.timeout:g} s on {self.describe}" + (f" ({at})" if at else ""))  # fmt: skip

    # --- DTCs ---
    def confirmed(self) -> list[str]:
        """Service 03: the confirmed (stored) DTCs."""
        return [c["code"] for c in oc.decode_dtc_list(self.request(b"\x03"))]

    def pending(self) -> list[str]:
        """Service 07: the pending DTCs (failed this or the last operation cycle)."""
        return [c["code"] for c in oc.decode_dtc_list(self.request(b"\x07"))]

    def permanent(self) -> list[str]:
        """Service 0A: the permanent DTCs (survive a clear until their monitor passes)."""
        return [c["code"] for c in oc.decode_dtc_list(self.request(b"\x0a"))]

    def mil(self) -> bool:
        """Service 01 PID 01: the MIL (malfunction indicator lamp) commanded on."""
        return self.monitor_status()["mil"]

    def monitor_status(self) -> dict:
        """Service 01 PID 01: ``{mil, dtc_count, ccm_supported, ccm_incomplete}``."""
        return oc.decode_pid_01(self.request(b"\x01\x01"))[0]["value"]

    def clear(self) -> None:
        """Service 04: clear the DTCs (permanent DTCs stay until their monitor passes)."""
        self._action("clear")

    def snapshot(self) -> dict:
        """What a scan tool shows: ``{confirmed, pending, permanent, mil}`` (for messages and logs)."""
        return {"confirmed": self.confirmed(), "pending": self.pending(), "permanent": self.permanent(),
                "mil": self.mil()}  # fmt: skip

    def dtc_status(self) -> dict[str, int]:
        """Per-DTC UDS status byte, ``{"P0507": 0x2F, ...}`` (see ``status_bits``): J1979, this monitor's record
        22 FD01 (every DTC); UDS, the standard 19 02 FF (a DTC whose status byte is 0 is left out)."""
        if self.protocol == "uds":
            ans = self.iso_tp.request(b"\x19\x02\xff", self.functional)
            if ans is None:
                self._no_answer(b"\x19\x02\xff")
            return {r["code"]: int(r["status"], 16) for r in uc.decode_uds_dtcs(ans)}
        records = oc.decode_dtc_records(self.request(b"\x22\xfd\x01"))
        return {r["code"]: int(r["status"], 16) for r in records}

    # --- values ---
    def freeze_frames(self, max_frames: int = 8) -> list[dict]:
        """Service 02 only (what every J1979 ECU answers): the stored freeze frames, ``{frame, dtc, map_kpa, rpm,
        speed_kph, coolant_c, iac_pct}`` at the standard PIDs' resolution (1 kPa, 0.25 rpm, 1 km/h, 1 C, 0.39 %).
        Frame n is read while PID 02 of frame n names a DTC (an ECU may also answer 7F 12 / NO DATA past the last)."""
        out = []
        for n in range(max_frames):
            try:
                ans = self.client.request(bytes((0x02, 0x02, n)), self.functional)
            except ObdError:
                break
            if ans is None:
                if n == 0:
                    self.request(bytes((0x02, 0x02, 0)))  # the AssertionError naming the request and the bus
                break
            code = oc.decode_freeze(ans)[0]["value"]
            if code is None:
                break
            frame = {"frame": n, "dtc": code}
            pids = cmd_obd.FREEZE_PIDS  # MAP, engine speed, vehicle speed, coolant, IAC command
            for k in range(0, len(pids), 3):  # three PID/frame pairs fill one single frame (7 bytes)
                req = bytearray((0x02,))
                for pid in pids[k : k + 3]:
                    req += bytes((pid, n))
                for v in oc.decode_freeze(self.request(bytes(req))):
                    frame[FREEZE_KEYS.get(v["pid"], v["pid"])] = v["value"]
            out.append(frame)
        return out

    def freeze_frame(self, code: str) -> dict:
        """The freeze frame stored by ``code`` (AssertionError naming the stored ones when there is none)."""
        frames = self.freeze_frames()
        for f in frames:
            if f["dtc"] == code:
                return f
        raise AssertionError(f"no freeze frame stored by {code}; stored: {[f['dtc'] for f in frames] or 'none'}")

    def pids(self, *pids: int) -> dict[str, object]:
        """Service 01 live values, ``{"0C": 812.25, ...}`` (hex PID -> scaled value)."""
        return {v["pid"]: v["value"] for v in self._action("pid", list(pids))["pids"]}

    def vin(self) -> str:
        return self._action("vin")["vin"]


def status_bits(status: int) -> list[str]:
    """The names of the bits set in a UDS DTC status byte, bit 0 first."""
    return [STATUS_BITS[b] for b in range(8) if status & (1 << b)]
