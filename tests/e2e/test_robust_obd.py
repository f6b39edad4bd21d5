"""OBD and ISO-TP under hostile testers: the service handler on arbitrary bytes (hypothesis) and the running
monitor's ISO-TP server on a virtual bus (oversized first frames, wrong sequence numbers, missing consecutive
frames, flow-control abuse, wrong IDs, request floods): every answer valid or silence, the server keeps serving,
its queues stay bounded. tests/core/test_obd_service_props.py has the short-request properties; these go further
(requests up to 4095 bytes, a full J1979 layout check of every answer)."""

from __future__ import annotations

import random
import time
import tracemalloc

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import robustness as R

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

CAL = dtc.make_cal(TABLE)
OBD_CAL = obd_service.make_cal(TABLE)
PAD = 0x55


def _state(seed):
    return R.random_dtc_state(seed, CAL)


sids = hst.sampled_from([0x01, 0x02, 0x03, 0x04, 0x06, 0x07, 0x09, 0x0A, 0x22, 0x10, 0x3E, 0x41, 0x7F, 0xFF])
requests = hst.one_of(
    hst.binary(min_size=0, max_size=4095),
    hst.tuples(sids, hst.binary(max_size=40)).map(lambda t: bytes([t[0]]) + t[1]),
    hst.tuples(sids, hst.lists(hst.sampled_from([0, 1, 2, 5, 0xB, 0xC, 0xD, 0x20, 0x40, 0xE0, 0xE1, 0xFD]),
                               max_size=14)).map(lambda t: bytes([t[0], *t[1]])),
)  # fmt: skip
live_floats = hst.one_of(hst.just(float("nan")), hst.floats(min_value=-1e6, max_value=1e6))


@settings(max_examples=300, deadline=None)
@given(requests, hst.booleans(), hst.integers(0, 2**16), live_floats, live_floats, hst.booleans())
def test_any_request_gets_a_valid_j1979_answer_or_silence(req, functional, seed, v1, v2, running):
    st = _state(seed)
    before = dtc.to_image(st)
    live = obd_service.Live(map_kpa=v1, rpm=v2, coolant_c=v1, iac_pct=v2, engine_running=running, frames_rx=2**40)
    ans = obd_service.handle(req, functional, st, live, OBD_CAL)
    assert R.j1979_problem(req, functional, ans) is None, (req.hex(), ans.hex() if ans else ans)
    if not (req[:1] == b"\x04" and ans == b"\x44"):
        assert dtc.to_image(st) == before  # only an accepted clear writes


# --- ISO-TP on the bus ------------------------------------------------------------------------------------
def _pad(b):
    return bytes(b) + bytes([PAD] * (8 - len(b)))


def sf(payload):
    return _pad([len(payload), *payload])


def ff(length, first6):
    return bytes([0x10 | (length >> 8), length & 0xFF, *first6[:6]])


def cf(sn, data7):
    return _pad([0x20 | (sn & 0xF), *data7[:7]])


def fc(status=0, bs=0, stmin=0):
    return _pad([0x30 | status, bs, stmin])


class RawTester:
    """A raw tester: frames out on any ID, the monitor's 0x7E8 frames in."""

    def __init__(self, ch):
        self.bus = can.Bus(interface="virtual", channel=ch, can_filters=[{"can_id": 0x7E8, "can_mask": 0x7FF}])

    def send(self, data, fid=0x7E0, **kw):
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=kw.pop("ext", False), **kw))

    def frames(self, quiet=0.15, first=None):
        """The frames received until none came for ``quiet`` s; ``first``: wait that long for the first one (a frame
        that must come: a loaded machine can delay the server's answer beyond ``quiet``)."""
        out = []
        timeout = quiet if first is None else first
        while (m := self.bus.recv(timeout=timeout)) is not None:
            out.append(bytes(m.data))
            timeout = quiet
        return out

    def answer(self, payload=b"\x01\x00", fid=0x7E0, timeout=3.0):
        """A normal single-frame request; the single-frame answer (other frames before it are skipped)."""
        self.send(sf(payload), fid)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.bus.recv(timeout=0.05)
            if m is not None and m.data[0] >> 4 == 0 and m.data[1] == payload[0] + 0x40:
                return bytes(m.data[1 : 1 + m.data[0]])
        return None


@pytest.fixture
def server():
    ch = unique_channel("obd")
    mon_bus = can.Bus(interface="virtual", channel=ch)
    mon = MonitorEcu(mon_bus, clock="sim").start()
    tester = RawTester(ch)
    try:
        yield mon, tester
    finally:
        mon.stop()
        mon_bus.shutdown()
        tester.bus.shutdown()


def _serving(tester):
    ans = tester.answer()
    assert ans is not None and ans[:2] == b"\x41\x00", ans


def _drained(mon, limit=60.0):
    """Wait until the monitor has read every frame a flood put on its bus: a tester that sends thousands of
    frames unpaced leaves a backlog whose reading, on a loaded machine, can outlast an answer's deadline. The
    limit catches a server that stopped reading."""
    deadline = time.monotonic() + limit
    while mon.bus.queue.qsize() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert mon.bus.queue.qsize() == 0, f"the monitor stopped reading its bus: {mon.bus.queue.qsize()} frames left"


def test_first_frames_up_to_4095_bytes_then_nothing_or_wrong_sequence(server):
    mon, t = server
    for length in (8, 100, 4095):
        t.send(ff(length, b"\x01\x0c\x0c\x0c\x0c\x0c"))
        assert t.frames(first=3.0)[0][0] >> 4 == 3  # the server's flow control
        _serving(t)  # a new single frame aborts the reception (ISO 15765-2) and is answered
    t.send(ff(4095, b"\x01" * 6))
    t.send(cf(2, b"\0" * 7))  # wrong sequence number
    _serving(t)
    t.send(ff(300, b"\x01" * 6))
    for sn in (1, 2, 4):  # one consecutive frame missing
        t.send(cf(sn, b"\x0c" * 7))
    _serving(t)
    t.send(ff(5, b"\x01\x0c\x0c\x0c\x0c\x0c"))  # a first frame that would fit a single frame: not valid
    t.send(ff(0, b""))
    _serving(t)


def test_a_whole_4095_byte_request_is_received_and_answered(server):
    mon, t = server
    payload = bytes([0x01]) + bytes(random.Random(1).randbytes(4094))
    for _attempt in range(3):  # a server stalled for more than N_Cr (150 ms) mid-transfer drops it: ask again
        t.send(ff(4095, payload[:6]))
        assert t.frames(quiet=0.03, first=3.0)[0][0] >> 4 == 3  # the CFs follow within N_Cr
        pos, sn = 6, 1
        while pos < len(payload):
            t.send(cf(sn, payload[pos : pos + 7]))
            pos, sn = pos + 7, sn + 1
        got = t.frames(quiet=0.5)
        if got:
            break
    assert got and got[0][:4] == bytes([3, 0x7F, 0x01, 0x12])  # too many PIDs: a negative answer
    _serving(t)


@pytest.mark.parametrize(
    "abuse",
    [fc(1), fc(2), fc(7), fc(0, 1, 0x80), fc(0, 1, 0xFF), fc(0, 0, 0xF5), None],
    ids=["wait", "overflow", "bad-status", "stmin-reserved", "stmin-ff", "stmin-500us", "no-fc"],
)
def test_flow_control_abuse_on_a_multi_frame_answer(server, abuse):
    mon, t = server
    t.send(sf(b"\x09\x02"))  # VIN: 20 bytes, a multi-frame answer
    first = t.frames(quiet=0.1, first=3.0)
    assert first and first[0][0] >> 4 == 1
    if abuse is not None:
        t.send(abuse)
        t.send(abuse)  # twice: also one flow control too many
    _serving(t)  # within the flow-control timeout (1 s) at most
    assert mon.obd is not None and all(th.is_alive() for th in mon.obd._threads)


def test_unexpected_and_malformed_frames_and_wrong_ids(server):
    mon, t = server
    rng = random.Random(2)
    t.send(fc(0))  # flow control with no transfer going on
    t.send(cf(1, b"\0" * 7))  # consecutive frame with no reception
    for n in range(9):  # every DLC, PCI types 4..15, single frames of length 0 or > 7
        t.send(bytes([rng.choice([0x00, 0x08, 0x0F, 0x40, 0x7F, 0xF0]) | rng.randrange(16)]) + rng.randbytes(n)[1:]
               if n else b"")  # fmt: skip
    t.send(ff(100, b"\x09\x02\0\0\0\0"), fid=0x7DF)  # functional requests are single frames only
    assert all(f[0] >> 4 != 1 for f in t.frames())  # nothing but the flow control for 0x7E0 garbage FFs
    for fid, ext in ((0x7E1, False), (0x7E7, False), (0x7E8, False), (0x7DE, False), (0x18DB33F1, True),
                     (0x7E0, True), (0x7DF, True)):  # fmt: skip
        t.send(sf(b"\x01\x0c"), fid=fid, ext=ext)
    t.send(can.Message(arbitration_id=0x7E0, is_remote_frame=True, is_extended_id=False, dlc=8).data, 0x7E0)
    assert t.frames(quiet=0.3) == [], "answered a request on a wrong ID"
    _serving(t)
    ans = t.answer(fid=0x7DF)  # functional still works
    assert ans is not None and ans[:2] == b"\x41\x00"


def test_request_flood_without_flow_control_stays_bounded_and_serving(server):
    mon, t = server
    for _ in range(500):
        t.send(sf(b"\x09\x02"))  # every answer is multi-frame; this tester never sends a flow control
    _drained(mon)
    time.sleep(0.5)
    assert mon.obd.sender.tx_queue.qsize() <= 1  # one pending answer at most, not one per flooded request
    assert mon.obd.abandoned >= 400
    _serving(t)  # within the 3 s deadline: before the fix it waited one 1 s flow-control timeout per request


def test_memory_bounded_under_repeated_abuse(server):
    mon, t = server
    rng = random.Random(3)

    def round_():
        t.send(ff(4095, b"\x01" * 6))
        for sn in range(1, rng.randint(1, 40)):
            t.send(cf(sn, rng.randbytes(7)))
        t.send(sf(b"\x09\x02"))
        t.send(fc(rng.randrange(16), rng.randrange(256), rng.randrange(256)))
        t.bus.recv(timeout=0)

    for _ in range(50):
        round_()
    _drained(mon)
    _serving(t)
    t.frames(quiet=0.2)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        for _ in range(300):
            round_()
        _drained(mon)
        _serving(t)
        t.frames(quiet=0.2)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert grown < 1_000_000, f"{grown} bytes kept after 300 abusive rounds"
    assert mon.obd.physical.rx_queue.qsize() == 0 and mon.obd.sender.tx_queue.qsize() <= 1
