"""Receive filters applied on delivery on the virtual bus: a filtered connection queues only the frames it accepts
and receives exactly what python-can's own filtering gives; other buses are left as they are."""

import can
import pytest
from idlemon.firmware.host.bus_filter import filter_on_delivery
from idlemon.firmware.host.monitor_ecu import obd_bus_for

pytestmark = pytest.mark.bus

FLT = [{"can_id": 0x7DF, "can_mask": 0x7FF, "extended": False}, {"can_id": 0x7E0, "can_mask": 0x7FF, "extended": False}]
IDS = (0x100, 0x7DF, 0x101, 0x7E0, 0x7E8, 0x7DF)


def _send_all(bus):
    for i, fid in enumerate(IDS):
        bus.send(can.Message(arbitration_id=fid, is_extended_id=False, data=bytes((i,))))
    bus.send(can.Message(arbitration_id=0x7DF, is_extended_id=True, data=b"\x09"))  # extended: refused


def _drain(bus):
    out = []
    while (m := bus.recv(timeout=0.05)) is not None:  # not 0: recv gives up after one refused frame then
        out.append((m.arbitration_id, bytes(m.data)))
    return out


def test_only_accepted_frames_are_queued_and_received_in_order(request):
    kw = dict(interface="virtual", channel=f"flt-{request.node.name}")
    sender = can.Bus(**kw)
    plain = can.Bus(**kw, can_filters=FLT)  # python-can's filtering in recv, for comparison
    fast = filter_on_delivery(can.Bus(**kw, can_filters=FLT))
    try:
        _send_all(sender)
        assert fast.queue.qsize() == 3  # the refused frames never entered its queue
        assert plain.queue.qsize() == 7
        want = [(0x7DF, b"\x01"), (0x7E0, b"\x03"), (0x7DF, b"\x05")]
        assert _drain(fast) == want
        assert _drain(plain) == want
    finally:
        for b in (sender, plain, fast):
            b.shutdown()


def test_unfiltered_and_other_buses_are_unchanged(request):
    kw = dict(interface="virtual", channel=f"flt-{request.node.name}")
    sender, bus = can.Bus(**kw), can.Bus(**kw)
    q = bus.queue
    try:
        assert filter_on_delivery(bus) is bus and bus.queue is q  # no filters: nothing to do
        _send_all(sender)
        assert len(_drain(bus)) == 7
    finally:
        sender.shutdown()
        bus.shutdown()


def test_the_monitors_diagnostic_path_queues_only_requests(request):
    kw = dict(interface="virtual", channel=f"flt-{request.node.name}")
    sender = can.Bus(**kw)
    obd = obd_bus_for(kw)
    try:
        _send_all(sender)
        assert [fid for fid, _ in _drain(obd)] == [0x7DF, 0x7E0, 0x7DF]
        obd.shutdown()
        sender.send(can.Message(arbitration_id=0x7DF, is_extended_id=False, data=b"\x00"))  # channel still works
    finally:
        sender.shutdown()
        obd.shutdown()
