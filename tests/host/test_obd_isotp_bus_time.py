"""N_Bs and N_Cr judged on the frames' bus times: a frame that came in time is taken even when its thread gets to
it late (the process descheduled), a frame that came late ends the transfer (reported, never raised). Byte-exact."""

import time

import can
import isotp
import pytest
from idlemon.firmware.host.obd_isotp import DirectStack, isotp_params

pytestmark = pytest.mark.bus

PAYLOAD = bytes(range(0x40, 0x54))  # 20 bytes: a first frame and two consecutive frames


@pytest.fixture
def pair(request):
    kw = dict(interface="virtual", channel=f"bus-time-{request.node.name}")
    bus, peer = can.Bus(**kw), can.Bus(**kw)
    errors = []
    addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=0x7E8, rxid=0x7E0)
    stack = DirectStack(bus, addr, isotp_params(), error_handler=errors.append)
    yield stack, peer, errors
    bus.shutdown()
    peer.shutdown()


def _frames(peer):
    out = []
    while (m := peer.recv(timeout=0.05)) is not None:
        out.append(f"{m.arbitration_id:03X} {m.data.hex(' ').upper()}")
    return out


def _msg(hexdata, timestamp):
    return can.Message(arbitration_id=0x7E0, is_extended_id=False, data=bytes.fromhex(hexdata), timestamp=timestamp)


def test_parameters_iso_15765_4_on_bus_times():
    addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=0x7E8, rxid=0x7E0)
    bus = can.Bus(interface="virtual", channel="bus-time-params")
    try:
        s = DirectStack(bus, addr, isotp_params())
        assert (s.n_bs_s, s.n_cr_s) == (0.075, 0.150)
        # can-isotp's own timers (read when it processes a frame) only end a transfer whose frame never comes
        assert (s.params.rx_flowcontrol_timeout, s.params.rx_consecutive_frame_timeout) == (1000, 1000)
    finally:
        bus.shutdown()


def test_flow_control_in_time_but_taken_late_is_honoured(pair):
    stack, peer, errors = pair
    stack.send_now(PAYLOAD)
    t_ff = stack._t_tx
    assert _frames(peer) == ["7E8 10 14 40 41 42 43 44 45"]
    time.sleep(0.12)  # the receiving thread gets to the flow control after N_Bs ...
    stack.on_message_received(_msg("30 00 00 55 55 55 55 55", t_ff + 0.010))  # ... which came 10 ms after the FF
    assert _frames(peer) == ["7E8 21 46 47 48 49 4A 4B 4C", "7E8 22 4D 4E 4F 50 51 52 53"]
    assert errors == [] and not stack.transmitting()


def test_late_flow_control_ends_the_answer(pair):
    stack, peer, errors = pair
    stack.send_now(PAYLOAD)
    t_ff = stack._t_tx
    _frames(peer)
    stack.on_message_received(_msg("30 00 00 55 55 55 55 55", t_ff + 0.080))  # 80 ms > N_Bs
    assert _frames(peer) == []
    assert len(errors) == 1 and isinstance(errors[0], isotp.errors.FlowControlTimeoutError)
    assert not stack.transmitting()


def test_consecutive_frame_in_time_but_taken_late_completes_the_request(pair):
    stack, peer, errors = pair
    t0 = time.time()
    stack.on_message_received(_msg("10 0A 02 02 00 0C 00 0B", t0))
    assert _frames(peer) == ["7E8 30 00 00 55 55 55 55 55"]  # the flow control
    t_fc = stack._t_tx
    time.sleep(0.2)  # taken after N_Cr, but it came 20 ms after the flow control
    stack.on_message_received(_msg("21 00 05 00 0D 55 55 55", t_fc + 0.020))
    assert bytes(stack.recv()) == bytes.fromhex("02 02 00 0C 00 0B 00 05 00 0D") and errors == []


def test_late_consecutive_frame_ends_the_reception(pair):
    stack, peer, errors = pair
    stack.on_message_received(_msg("10 0A 02 02 00 0C 00 0B", time.time()))
    _frames(peer)
    stack.on_message_received(_msg("21 00 05 00 0D 55 55 55", stack._t_tx + 0.160))  # 160 ms > N_Cr
    assert stack.recv() is None and stack.rx_state == stack.RxState.IDLE
    assert len(errors) == 1 and isinstance(errors[0], isotp.errors.ConsecutiveFrameTimeoutError)


def test_a_timestamp_on_another_clock_counts_as_arrival_now(pair):
    stack, peer, errors = pair
    stack.send_now(PAYLOAD)
    _frames(peer)
    stack.on_message_received(_msg("30 00 00 55 55 55 55 55", 1234.5))  # an interface's own clock (s since boot)
    assert len(_frames(peer)) == 2 and errors == []
