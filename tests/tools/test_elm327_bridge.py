"""The bridge's host layer on a virtual bus: frames on the wire, several ECUs, timeouts, bus faults, and the
pty / TCP transports with clients that misbehave (disconnect mid-answer, never read, send garbage)."""

import os
import socket
import struct
import termios
import time

import can
import pytest
from idlemon.tools.tester.elm327 import Elm327
from idlemon.tools.tester.elm327_bridge import TX_BUFFER, BusExchange, TcpBridge, _Output, parse_tcp_address

from idlemon.errors import ConfigError

from .. import buses

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks", "no_fd_leaks")]


class SecondEcu(can.Listener):
    """A transmission-like ECU on 0x7E9 that answers 01 00 only."""

    def __init__(self, channel):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.05)

    def on_message_received(self, msg):
        if msg.arbitration_id == 0x7DF and bytes(msg.data[:3]) == b"\x02\x01\x00":
            self.bus.send(can.Message(arbitration_id=0x7E9, data=bytes.fromhex("06410080000001AA"),
                                      is_extended_id=False))

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


class SlowEcu(can.Listener):
    """Answers 01 0C on 0x7EA with 7F 01 78 (response pending) at once and the data 0.35 s later."""

    def __init__(self, channel):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.05)

    def on_message_received(self, msg):
        if msg.arbitration_id == 0x7DF and bytes(msg.data[:3]) == b"\x02\x01\x0c":
            self.bus.send(can.Message(arbitration_id=0x7EA, data=bytes.fromhex("037F017855555555"),
                                      is_extended_id=False))
            time.sleep(0.35)  # in the notifier thread: nothing else to do here
            self.bus.send(can.Message(arbitration_id=0x7EA, data=bytes.fromhex("04410C0C80555555"),
                                      is_extended_id=False))

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


@pytest.fixture
def engine_on(server_on_bus):
    """An engine over a BusExchange on the ECU's channel (no transport), echo off, protocol 6."""
    made = []

    def make(channel=None, **kw):
        bus = can.Bus(interface="virtual", channel=channel or server_on_bus.channel)
        ex = BusExchange(bus)
        elm = Elm327(ex, **kw)
        elm.feed(b"ATE0\rATSP6\r")
        made.append((bus, ex))
        return elm, ex

    yield make
    for bus, ex in made:
        ex.close()
        bus.shutdown()


def lines(out: bytes) -> list[str]:
    assert out.endswith(b"\r\r>"), out
    return out[:-3].decode().split("\r")


def test_request_and_flow_control_frames_on_the_wire(engine_on, server_on_bus):
    elm, _ = engine_on()
    spy = can.Bus(interface="virtual", channel=server_on_bus.channel)
    try:
        assert lines(elm.feed(b"0902\r"))[0] == "014"
        seen = buses.drain(spy, quiet_s=0.1)
    finally:
        spy.shutdown()
    wire = [(m.arbitration_id, bytes(m.data).hex(" ").upper()) for m in seen]
    assert wire[0] == (0x7DF, "02 09 02 00 00 00 00 00")  # functional request padded with 00
    assert wire[1][0] == 0x7E8 and wire[1][1].startswith("10 14 49 02 01")  # first frame
    assert wire[2] == (0x7E0, "30 00 00 00 00 00 00 00")  # our flow control to the ECU's physical ID
    assert [w[1][:2] for w in wire[3:]] == ["21", "22"]


def test_physical_header_and_raw_multi_frame(engine_on):
    elm, _ = engine_on()
    elm.feed(b"ATH1\rATSH7E0\r")
    out = lines(elm.feed(b"0902\r"))
    assert out[0].startswith("7E8 10 14 49 02 01 ")
    assert [s[:6] for s in out[1:]] == ["7E8 21", "7E8 22"] and len(out) == 3
    assert lines(elm.feed(b"03\r")) == ["7E8 06 43 02 05 07 01 06 "]


def test_every_ecu_that_answers(engine_on, server_on_bus):
    elm, _ = engine_on()
    other = SecondEcu(server_on_bus.channel)
    try:
        elm.feed(b"ATH1\r")
        out = sorted(lines(elm.feed(b"0100\r")))
        assert out == ["7E8 06 41 00 88 38 00 11 ", "7E9 06 41 00 80 00 00 01 "]
        assert sorted(lines(elm.feed(b"01002\r"))) == out  # count 2: both, without waiting the timeout
    finally:
        other.close()


@pytest.mark.timing
def test_response_pending_extends_the_wait(engine_on):
    channel = buses.unique_channel("slow")
    elm, _ = engine_on(channel)
    slow = SlowEcu(channel)
    try:
        elm.feed(b"ATH1\r")
        assert lines(elm.feed(b"010C\r")) == ["7EA 03 7F 01 78 ", "7EA 04 41 0C 0C 80 "]  # 0.35 s > ATST
    finally:
        slow.close()


@pytest.mark.timing
def test_silent_bus_no_data_within_the_timeout(engine_on):
    elm, _ = engine_on(buses.unique_channel("silent"))
    t0 = time.monotonic()
    assert lines(elm.feed(b"0100\r")) == ["NO DATA"]
    assert 0.19 < time.monotonic() - t0 < 0.6  # ATST 32 = 200 ms
    elm.feed(b"ATST0A\r")
    t0 = time.monotonic()
    assert lines(elm.feed(b"0100\r")) == ["NO DATA"]
    assert time.monotonic() - t0 < 0.15  # 40 ms
    elm.feed(b"ATSP0\r")
    assert lines(elm.feed(b"0100\r")) == ["SEARCHING...", "UNABLE TO CONNECT"]


@pytest.mark.timing
def test_fast_count_ends_the_wait_at_once(engine_on):
    elm, ex = engine_on()
    elm.feed(b"ATAT0\r")  # without adaptive timing every answer waits ATST after the last frame
    t0 = time.monotonic()
    elm.feed(b"010C\r")
    slow = time.monotonic() - t0
    t0 = time.monotonic()
    assert lines(elm.feed(b"010C1\r")) == ["41 0C 0D 39 "]
    fast = time.monotonic() - t0
    assert slow > 0.19 and fast < 0.1, (slow, fast)


def test_send_failure_is_can_error(engine_on, monkeypatch):
    elm, ex = engine_on()

    def refuse(msg, timeout=None):
        raise can.CanOperationError("transmit buffer full")

    monkeypatch.setattr(ex.bus, "send", refuse)
    assert lines(elm.feed(b"0100\r")) == ["CAN ERROR"]
    assert ex.send_errors == 1
    monkeypatch.undo()
    assert lines(elm.feed(b"0100\r")) == ["41 00 88 38 00 11 "]


def test_receive_fault_is_can_error(engine_on):
    elm, ex = engine_on()
    ex._listener.on_error(can.CanOperationError("bus off"))
    assert lines(elm.feed(b"0100\r")) == ["CAN ERROR"]


# --- transports -------------------------------------------------------------------------------------------
def read_until_prompt(read, timeout=3.0) -> bytes:
    buf = b""
    deadline = time.monotonic() + timeout
    while not buf.endswith(b">") and time.monotonic() < deadline:
        buf += read()
    return buf


def tcp_client(rb, **sockopts):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    for opt, val in sockopts.items():
        s.setsockopt(socket.SOL_SOCKET, getattr(socket, opt), val)
    s.connect(rb.bridge.address)
    s.settimeout(3.0)
    return s


def ask_tcp(s, text: bytes) -> bytes:
    s.sendall(text)
    return read_until_prompt(lambda: s.recv(4096))


def test_tcp_dialogue_and_client_that_drops_mid_answer(bridge_on, server_on_bus):
    rb = bridge_on(server_on_bus.channel, "tcp")
    assert rb.bridge.address[0] == "127.0.0.1"
    s = tcp_client(rb)
    assert ask_tcp(s, b"ATZ\r") == b"ATZ\r\r\rELM327 v1.5\r\r>"
    assert ask_tcp(s, b"ATE0\r0100\r").endswith(b"SEARCHING...\r41 00 88 38 00 11 \r\r>")
    s.sendall(b"0902\r")  # and go away with a reset before the answer is read
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()
    time.sleep(0.3)
    s2 = tcp_client(rb)
    try:
        assert ask_tcp(s2, b"ATI\r") == b"ELM327 v1.5\r\r>"  # settings survive (echo still off)
        assert ask_tcp(s2, b"03\r") == b"43 02 05 07 01 06 \r\r>"
    finally:
        s2.close()
    assert rb.bridge.clients == 2


def test_tcp_garbage_and_overlong_lines(bridge_on, server_on_bus):
    rb = bridge_on(server_on_bus.channel, "tcp")
    s = tcp_client(rb)
    try:
        ask_tcp(s, b"ATE0\r")
        assert ask_tcp(s, bytes(range(0x21, 0x100)) + b"\r") == b"?\r\r>"
        assert ask_tcp(s, b"\x00\x01\x02\x1b[A\r") == b"?\r\r>"  # control characters ignored, "[A" is not
        assert ask_tcp(s, b"7" * 10_000 + b"\r") == b"?\r\r>"
        assert ask_tcp(s, b"ATWHATEVER\r") == b"?\r\r>"
        assert ask_tcp(s, b"0100\r") == b"SEARCHING...\r41 00 88 38 00 11 \r\r>"
    finally:
        s.close()


def test_tcp_client_that_never_reads_gets_buffer_full(bridge_on, server_on_bus):
    rb = bridge_on(server_on_bus.channel, "tcp")
    s = tcp_client(rb, SO_RCVBUF=2048)
    try:
        ask_tcp(s, b"ATE0\r")
        s.sendall(b"ATI\r" * 8000)  # 120 kB of answers, none read yet
        time.sleep(0.5)
        got = b""
        s.settimeout(0.5)
        try:
            while True:
                chunk = s.recv(65536)
                if not chunk:
                    break
                got += chunk
        except TimeoutError:
            pass
        assert got.endswith(b"\rBUFFER FULL\r\r>")
        assert len(got) < 8000 * len(b"ELM327 v1.5\r\r>")
        s.settimeout(3.0)
        assert ask_tcp(s, b"ATRV\r") == b"12.6V\r\r>"  # still serving
    finally:
        s.close()


def test_output_buffer_keeps_512_bytes_then_buffer_full():
    accepted = []
    room = [0]

    def write(b):
        if room[0] == 0:
            raise BlockingIOError
        n = min(room[0], len(b))
        accepted.append(b[:n])
        room[0] -= n
        return n

    out = _Output(write)
    out.put(b"x" * 600)
    assert out.full and len(out.pending) == TX_BUFFER and out.pending.endswith(b"\rBUFFER FULL\r\r>")
    out.put(b"dropped")
    assert len(out.pending) == TX_BUFFER
    room[0] = 10_000
    out.flush()
    assert not out.full and b"".join(accepted) == b"x" * (TX_BUFFER - 15) + b"\rBUFFER FULL\r\r>"


def test_pty_client_that_closes_mid_answer(bridge_on, server_on_bus):
    rb = bridge_on(server_on_bus.channel, "pty")
    fd = os.open(rb.path, os.O_RDWR | os.O_NOCTTY)
    os.write(fd, b"ATE0\r0902\r")
    os.close(fd)  # gone before the answer
    time.sleep(0.3)
    fd = os.open(rb.path, os.O_RDWR | os.O_NOCTTY)
    try:
        termios.tcflush(fd, termios.TCIFLUSH)  # what pyserial/python-OBD do before writing
        os.write(fd, b"ATI\r")
        assert read_until_prompt(lambda: os.read(fd, 4096)) == b"ELM327 v1.5\r\r>"
    finally:
        os.close(fd)
    assert rb.bridge.error is None


def test_tcp_address_is_loopback_only():
    assert parse_tcp_address("127.0.0.1:35000") == ("127.0.0.1", 35000)
    assert parse_tcp_address("localhost:0") == ("127.0.0.1", 0)
    assert parse_tcp_address("[::1]:35000") == ("::1", 35000)
    assert parse_tcp_address("35000") == ("127.0.0.1", 35000)
    for bad in ("0.0.0.0:35000", "192.168.0.10:35000", "[::]:35000", "example.com:35000", "127.0.0.1:x",
                "127.0.0.1:70000"):
        with pytest.raises(ConfigError) as e:
            parse_tcp_address(bad)
        assert e.value.field == "tcp"
    with pytest.raises(ConfigError):
        TcpBridge(Elm327(lambda ex: None), "0.0.0.0", 0)
