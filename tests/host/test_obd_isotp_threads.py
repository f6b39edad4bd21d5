"""Where the OBD server's frames leave from: a first frame from the thread that received the request, the
consecutive frames from the thread that received the tester's flow control (no hand-over to another thread), and
the flow control's block size and STmin honoured (STmin-paced frames from the server's ticker); a refused frame and
an abandoned answer. Byte-exact."""

import threading
import time

import can
import pytest

from .obd_rig import Ecu, three_confirmed

pytestmark = pytest.mark.bus

VIN_FF = "7E8 10 14 49 02 01 35 44 4C"  # 09 02: 20 bytes, a first frame and two consecutive frames
VIN_CF = ["7E8 21 4D 4E 54 52 53 37 53", "7E8 22 37 30 30 30 30 36 33"]


class Timed(can.Listener):
    def __init__(self, bus_kwargs):
        self.frames = []  # (perf_counter, "ID DATA")
        self.bus = can.Bus(**bus_kwargs)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.02)

    def on_message_received(self, msg):
        if msg.arbitration_id in (0x7DF, 0x7E0, 0x7E8):
            self.frames.append((time.perf_counter(), f"{msg.arbitration_id:03X} {msg.data.hex(' ').upper()}"))

    def text(self):
        return [f for _, f in self.frames]

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


@pytest.fixture
def rig(request):
    kwargs = dict(interface="virtual", channel=f"obd-threads-{request.node.name}")
    ecu, sniff, bus = Ecu(kwargs, three_confirmed()), Timed(kwargs), can.Bus(**kwargs)
    # these tests send the flow control after watching the sniffer: on a loaded machine that can take longer than
    # N_Bs (75 ms, tested on its own in test_obd_isotp_timing / test_obd_isotp_bus_time)
    ecu.server.sender.n_bs_s = 1.0
    sent_from = []  # (thread name, "ID DATA", perf_counter) of every frame the server sends, as it sends it
    real_send = ecu.bus.send
    refuse = []  # frames (their first bytes, "7E8 21 ...") the bus refuses, as a driver with a full queue does

    def send(msg, timeout=None):
        frame = f"{msg.arbitration_id:03X} {msg.data.hex(' ').upper()}"
        sent_from.append((threading.current_thread().name, frame, time.perf_counter()))
        if any(frame.startswith(r) for r in refuse):
            raise can.CanOperationError("transmit buffer full")
        real_send(msg, timeout)

    ecu.refuse = refuse

    ecu.bus.send = send

    def tx(arb_id, hexdata):
        bus.send(can.Message(arbitration_id=arb_id, is_extended_id=False, data=bytes.fromhex(hexdata)))

    yield ecu, sniff, tx, sent_from
    bus.shutdown()
    sniff.close()
    ecu.close()


def _wait(sniff, n, timeout=1.0):
    deadline = time.monotonic() + timeout
    while len(sniff.frames) < n and time.monotonic() < deadline:
        time.sleep(0.002)
    time.sleep(0.05)


def test_frames_leave_from_the_receiving_thread(rig):
    ecu, sniff, tx, sent_from = rig
    notifier_thread = ecu.notifier._readers[0].name  # python-can's receive thread of the server's bus
    tx(0x7DF, "02 09 02 55 55 55 55 55")
    _wait(sniff, 2)
    tx(0x7E0, "30 00 00 55 55 55 55 55")
    _wait(sniff, 5)
    assert sniff.text() == ["7DF 02 09 02 55 55 55 55 55", VIN_FF, "7E0 30 00 00 55 55 55 55 55", *VIN_CF]
    assert [(name, f) for name, f, _ in sent_from] == [(notifier_thread, f) for f in (VIN_FF, *VIN_CF)]
    assert ecu.server.answers == 1 and ecu.server.errors == 0


def test_block_size_and_stmin_of_the_flow_control(rig):
    ecu, sniff, tx, sent_from = rig
    tx(0x7E0, "02 09 02 55 55 55 55 55")
    _wait(sniff, 2)
    tx(0x7E0, "30 01 00 55 55 55 55 55")  # block size 1: one consecutive frame, then wait for the next FC
    _wait(sniff, 4)
    assert sniff.text()[1:] == [VIN_FF, "7E0 30 01 00 55 55 55 55 55", VIN_CF[0]]
    tx(0x7E0, "30 00 00 55 55 55 55 55")
    _wait(sniff, 6)
    assert sniff.text()[4:] == ["7E0 30 00 00 55 55 55 55 55", VIN_CF[1]]

    sniff.frames.clear()
    tx(0x7E0, "02 09 02 55 55 55 55 55")
    _wait(sniff, 2)
    tx(0x7E0, "30 00 28 55 55 55 55 55")  # STmin 40 ms between consecutive frames
    _wait(sniff, 5, timeout=2.0)
    assert sniff.text() == ["7E0 02 09 02 55 55 55 55 55", VIN_FF, "7E0 30 00 28 55 55 55 55 55", *VIN_CF]
    (_, cf1, t1), (_, cf2, t2) = sent_from[-2:]  # STmin is the server's wait between handing two frames to the bus
    assert [cf1, cf2] == VIN_CF and 0.040 <= t2 - t1 < 0.5, t2 - t1
    assert sent_from[-1][0] == "obd-server-ticker"  # the paced frame came from the ticker, when it was due
    assert ecu.server.answers == 2 and ecu.server.errors == 0


def test_a_refused_frame_is_reported_and_the_server_goes_on(rig):
    ecu, sniff, tx, _ = rig
    ecu.refuse.append("7E8 21")
    tx(0x7E0, "02 09 02 55 55 55 55 55")
    _wait(sniff, 2)
    tx(0x7E0, "30 00 00 55 55 55 55 55")  # the consecutive frame the FC allows is refused: the answer ends
    _wait(sniff, 3)
    assert sniff.text() == ["7E0 02 09 02 55 55 55 55 55", VIN_FF, "7E0 30 00 00 55 55 55 55 55"]
    assert ecu.server.errors == 1 and isinstance(ecu.server.last_error, can.CanOperationError)
    ecu.refuse.clear()
    tx(0x7E0, "02 01 0D 55 55 55 55 55")  # the receiving thread is still there
    _wait(sniff, 5)
    assert sniff.text()[3:] == ["7E0 02 01 0D 55 55 55 55 55", "7E8 03 41 0D 00 55 55 55 55"]
    assert not ecu.server.sender.transmitting()


def test_a_newer_request_abandons_the_pending_answer_and_gets_its_own(rig):
    ecu, sniff, tx, sent_from = rig
    tx(0x7E0, "02 09 02 55 55 55 55 55")
    _wait(sniff, 2)  # the VIN's first frame; this tester never sends its flow control
    tx(0x7E0, "01 03 55 55 55 55 55 55")  # 03: 3 DTCs, a first frame and one consecutive frame
    _wait(sniff, 4)
    tx(0x7E0, "30 00 00 55 55 55 55 55")
    _wait(sniff, 6)
    assert sniff.text() == ["7E0 02 09 02 55 55 55 55 55", VIN_FF, "7E0 01 03 55 55 55 55 55 55",
                            "7E8 10 08 43 03 05 07 01 06", "7E0 30 00 00 55 55 55 55 55",
                            "7E8 21 C1 00 55 55 55 55 55"]  # fmt: skip  (the newer answer, whole; none of the VIN's)
    assert ecu.server.abandoned == 1 and ecu.server.answers == 2 and ecu.server.errors == 0
    assert not ecu.server.sender.transmitting()
