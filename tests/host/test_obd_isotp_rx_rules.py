"""ISO 15765-2/-4 receive rules in front of can-isotp: malformed frames on 0x7DF and 0x7E0 are ignored
(never executed, never answered), counted by reason, and the DTC memory is the same before and after.

Byte-exact: every frame on the bus is checked.
"""

import time

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st
from idlemon.firmware.core import dtc
from idlemon.firmware.host.obd_isotp import (
    IGNORE_BAD_TYPE,
    IGNORE_FF_DL_SHORT,
    IGNORE_FUNCTIONAL_MULTI,
    IGNORE_SF_DL_LONG,
    IGNORE_SF_DL_ZERO,
    classic_rx_violation,
)

pytestmark = pytest.mark.bus


def send_raw(channel, arb_id, hexdata):
    with can.Bus(interface="virtual", channel=channel) as bus:
        bus.send(can.Message(arbitration_id=arb_id, is_extended_id=False, data=bytes.fromhex(hexdata)))


def memory(ecu):
    return dtc.to_image(ecu.state)


@pytest.mark.parametrize("arb_id", [0x7DF, 0x7E0])
@pytest.mark.parametrize(
    "frame, reason",
    [
        ("00 01 04 55 55 55 55 55", IGNORE_SF_DL_ZERO),  # would be the CAN FD escape of service 04
        ("00 03 AA AA AA AA AA AA", IGNORE_SF_DL_ZERO),  # would invent a request from the padding
        ("00 02 01 0C", IGNORE_SF_DL_ZERO),
        ("08 03 55 55 55 55 55 55", IGNORE_SF_DL_LONG),  # SF_DL 8 does not fit a classic frame
        ("05 03 55 55", IGNORE_SF_DL_LONG),
    ],
)
def test_malformed_single_frame_is_ignored_and_memory_kept(virtual_bus, arb_id, frame, reason):  # noqa: F811
    ecu, tester, sniff, channel = virtual_bus
    before = memory(ecu)
    assert dtc.mil_on(ecu.state), "the fixture's memory holds confirmed DTCs"
    send_raw(channel, arb_id, frame)
    time.sleep(0.2)
    assert sniff.frames == [f"{arb_id:03X} {frame.upper()}"]  # no answer at all
    assert memory(ecu) == before
    assert ecu.server.requests == 0 and ecu.server.ignored[reason] == 1
    # the server still answers a well-formed request afterwards
    assert tester.client.request(b"\x03", functional=(arb_id == 0x7DF)).hex() == "430305070106c100"


def test_functional_multi_frame_request_is_ignored(virtual_bus):  # noqa: F811
    ecu, tester, sniff, channel = virtual_bus
    send_raw(channel, 0x7DF, "10 0D 02 02 00 0C 00 0B")
    send_raw(channel, 0x7DF, "21 00 05 00 0D 00 4C 00")
    time.sleep(0.3)
    assert sniff.frames == ["7DF 10 0D 02 02 00 0C 00 0B", "7DF 21 00 05 00 0D 00 4C 00"]  # no FC, no answer
    assert ecu.server.ignored[IGNORE_FUNCTIONAL_MULTI] == 2 and ecu.server.requests == 0


def test_physical_first_frame_shorter_than_8_is_ignored(virtual_bus):  # noqa: F811
    ecu, tester, sniff, channel = virtual_bus
    send_raw(channel, 0x7E0, "10 05 03 55 55 55 55 55")
    time.sleep(0.2)
    assert sniff.frames == ["7E0 10 05 03 55 55 55 55 55"]  # no flow control
    assert ecu.server.ignored[IGNORE_FF_DL_SHORT] == 1


def test_physical_multi_frame_request_still_works(virtual_bus):  # noqa: F811
    ecu, tester, sniff, _ = virtual_bus
    req = bytes.fromhex("02 02 00 0C 00 0B 00 05 00 0D 00 4C 00")
    assert tester.client.request(req, functional=False).hex(" ").upper().startswith("42 02 00 01 06")
    assert sum(ecu.server.ignored.values()) == 0


@pytest.mark.parametrize(
    "data, functional, want",
    [
        ("", False, IGNORE_BAD_TYPE),
        ("40 00", False, IGNORE_BAD_TYPE),
        ("F1 00 00", True, IGNORE_BAD_TYPE),
        ("01 03", True, None),
        ("07 01 02 03 04 05 06 07", False, None),
        ("10 08 43 03 05 07 01 06", False, None),
        ("10 07 43 03 05 07 01 06", False, IGNORE_FF_DL_SHORT),
        ("21 00", False, None),
        ("30 00 00", True, IGNORE_FUNCTIONAL_MULTI),
    ],
)
def test_classic_rx_violation_table(data, functional, want):
    assert classic_rx_violation(bytes.fromhex(data), functional) == want


@given(st.binary(min_size=0, max_size=8), st.booleans())
def test_classic_rx_violation_accepts_only_well_formed_single_frames_on_functional(data, functional):
    why = classic_rx_violation(data, functional)
    if why is None and functional:
        assert data[0] >> 4 == 0 and 1 <= (data[0] & 0xF) <= len(data) - 1
    if why is None and not functional:
        assert data[0] >> 4 <= 3
        if data[0] >> 4 == 0:
            assert 1 <= (data[0] & 0xF) <= len(data) - 1
