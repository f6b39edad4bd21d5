"""The OBD server's test rig: the monitor ECU's OBD side, a scan tool and a sniffer, each on its own bus."""

import bisect
import time

import can
from idlemon.firmware.core import obd_service
from idlemon.firmware.host.obd_isotp import ObdServer
from idlemon.tools.tester import obd_client as oc

from .. import dtc_states

LIVE = obd_service.Live(map_kpa=22.46, rpm=800.0, speed_kph=0.0, coolant_c=85.0, iac_pct=4.93)


def three_confirmed():
    return dtc_states.confirmed()


class Ecu:
    """The monitor ECU's OBD side on its own bus + notifier."""

    def __init__(self, bus_kwargs, state):
        self.state = state
        self.bus = can.Bus(**bus_kwargs)
        self.notifier = can.Notifier(self.bus, [], timeout=0.02)
        self.server = ObdServer(self.bus, self.notifier, lambda: self.state, lambda: LIVE)
        self.server.start()

    def close(self):
        self.server.stop()
        self.notifier.stop()
        self.bus.shutdown()


class ScanTool:
    def __init__(self, bus_kwargs, timeout=1.0):
        self.bus = can.Bus(**bus_kwargs)
        self.notifier = can.Notifier(self.bus, [], timeout=0.02)
        self.client = oc.ObdClient(self.bus, self.notifier, timeout=timeout)

    def close(self):
        self.client.close()
        self.notifier.stop()
        self.bus.shutdown()


class _InSendOrder(list):
    """Frame texts in the order they were sent: python-can's virtual bus stamps a frame when it is sent and then
    hands it to each receiver in turn, so on a loaded machine an answer to a frame (the tester's flow control) can
    reach the sniffer before the frame itself has; ordering by the send stamps gives the bus's order."""

    def __init__(self):
        super().__init__()
        self._stamps = []

    def add(self, stamp: float, text: str) -> None:
        i = bisect.bisect_right(self._stamps, stamp)
        self._stamps.insert(i, stamp)
        self.insert(i, text)

    def clear(self) -> None:
        super().clear()
        self._stamps.clear()


class Sniffer(can.Listener):
    def __init__(self, bus_kwargs):
        self.frames = _InSendOrder()
        self.bus = can.Bus(**bus_kwargs)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.02)

    def on_message_received(self, msg):
        if msg.arbitration_id in (0x7DF, 0x7E0, 0x7E8):
            self.frames.add(msg.timestamp, f"{msg.arbitration_id:03X} {msg.data.hex(' ').upper()}")

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


def settle(sniff, n, timeout=1.0):
    deadline = time.monotonic() + timeout
    while len(sniff.frames) < n and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(0.02)
    return sniff.frames
