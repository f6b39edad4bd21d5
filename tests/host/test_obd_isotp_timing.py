"""ISO 15765-4 timing of the OBD server's ISO-TP: N_Bs 75 ms (flow control wait), N_Cr 150 ms (consecutive frame
wait), byte-exact on the bus: a late flow control or consecutive frame finds the transfer abandoned."""

import time

import can
import pytest
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.obd_isotp import isotp_params

from .obd_rig import Ecu, Sniffer, three_confirmed

pytestmark = [pytest.mark.bus, pytest.mark.timing]  # N_Bs / N_Cr are wall-clock windows


@pytest.fixture
def ecu_and_sniffer(request):
    kwargs = dict(interface="virtual", channel=f"obd-timing-{request.node.name}")
    ecu, sniff = Ecu(kwargs, three_confirmed()), Sniffer(kwargs)
    bus = can.Bus(**kwargs)
    yield ecu, sniff, lambda hexdata: bus.send(can.Message(arbitration_id=0x7E0, is_extended_id=False,
                                                          data=bytes.fromhex(hexdata)))  # fmt: skip
    bus.shutdown()
    sniff.close()
    ecu.close()


def test_parameters_are_iso_15765_4():
    p = isotp_params(TABLE)
    assert p["rx_flowcontrol_timeout"] == 75 and p["rx_consecutive_frame_timeout"] == 150


def test_late_consecutive_frame_is_not_reassembled(ecu_and_sniffer):
    ecu, sniff, send = ecu_and_sniffer
    send("10 0D 02 02 00 0C 00 0B")
    time.sleep(0.3)  # > N_Cr
    send("21 00 05 00 0D 00 4C 00")
    time.sleep(0.2)
    assert sniff.frames == [
        "7E0 10 0D 02 02 00 0C 00 0B",
        "7E8 30 00 00 55 55 55 55 55",
        "7E0 21 00 05 00 0D 00 4C 00",
    ]  # fmt: skip  (flow control, then nothing)
    assert ecu.server.requests == 0 and ecu.server.errors >= 1  # the timeout was reported, not raised
    sniff.frames.clear()
    send("10 0D 02 02 00 0C 00 0B")
    time.sleep(0.03)  # in time
    send("21 00 05 00 0D 00 4C 00")
    time.sleep(0.2)
    assert ecu.server.requests == 1 and sniff.frames[3].startswith("7E8 10 ")  # answered (multi-frame)


def test_late_flow_control_finds_the_answer_abandoned(ecu_and_sniffer):
    ecu, sniff, send = ecu_and_sniffer
    send("01 03 55 55 55 55 55 55")  # 03: 3 DTCs = 8 bytes, a first frame + one consecutive frame
    time.sleep(0.3)  # > N_Bs, no flow control
    send("30 00 00 55 55 55 55 55")
    time.sleep(0.2)
    assert sniff.frames == [
        "7E0 01 03 55 55 55 55 55 55",
        "7E8 10 08 43 03 05 07 01 06",
        "7E0 30 00 00 55 55 55 55 55",
    ]  # fmt: skip  (no consecutive frame after the FC)
    sniff.frames.clear()
    send("01 03 55 55 55 55 55 55")
    time.sleep(0.02)
    send("30 00 00 55 55 55 55 55")
    time.sleep(0.2)
    assert sniff.frames[-1] == "7E8 21 C1 00 55 55 55 55 55"  # in time: the answer completes
