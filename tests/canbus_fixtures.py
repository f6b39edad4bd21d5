"""Bus fixtures of the bus tests (imported by tests/test_ecu_*.py, test_busargs.py, test_canlog.py).

- ``no_bus_leaks`` (autouse where imported): fails a test that leaves a virtual bus open, a thread running or
  a child process alive (python-can's own test suite has the same kind of guard for virtual buses).
- ``hub``: a python-can-remote hub on 127.0.0.1 (never 0.0.0.0) in a thread, on a fresh virtual channel.
- ``bus_kind``: the interfaces the same suite runs on: virtual (one process), remote (through the hub),
  socketcan on vcan0 (skipped with the reason where the kernel has no SocketCAN or vcan0 is down).
"""

from __future__ import annotations

import gc
import itertools
import os
import signal
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import can
import can.interfaces.virtual as _virtual
import pytest

_counter = itertools.count()


def unique_channel(prefix: str = "t") -> str:
    return f"{prefix}-{os.getpid()}-{next(_counter)}"


def _child_pids() -> set[int]:
    me = str(os.getpid())
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == me and fields[0] != "Z":
            out.add(int(d.name))
    return out


def _open_virtual() -> dict:
    with _virtual.channels_lock:
        return {k: len(v) for k, v in _virtual.channels.items()}


@pytest.fixture(autouse=True)
def no_bus_leaks(caplog):
    gc.collect()  # buses dropped by earlier tests are closed (and logged) now, not blamed on this test
    caplog.clear()
    threads0 = set(threading.enumerate())
    virt0 = _open_virtual()
    kids0 = _child_pids()
    yield
    gc.collect()  # a bus dropped without shutdown() is closed by its __del__, which python-can logs
    records = caplog.get_records("setup") + caplog.get_records("call") + caplog.records
    unclosed = [r.getMessage() for r in records if "not properly shut down" in r.getMessage()]
    deadline = time.monotonic() + 3.0  # the hub's per-client buses close within 0.5 s of a disconnect
    while True:
        threads = [t for t in threading.enumerate() if t not in threads0 and t.is_alive()]
        virt = {k: n for k, n in _open_virtual().items() if n != virt0.get(k, 0)}
        kids = _child_pids() - kids0
        if not (threads or virt or kids) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    for pid in kids:  # processes this test started and left behind: end them, then fail the test
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
    assert not unclosed, f"test dropped buses without shutting them down: {unclosed}"
    assert not virt, f"test left virtual buses open: {virt}"
    assert not threads, f"test left threads running: {[t.name for t in threads]}"
    assert not kids, f"test left child processes: {sorted(kids)}"


@dataclass
class Hub:
    port: int
    channel: str  # the hub's virtual channel: a virtual Bus on it in this process joins the hub

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/"


@pytest.fixture
def hub():
    from can_remote.server import RemoteServer

    channel = unique_channel("hub")
    server = RemoteServer("127.0.0.1", 0, interface="virtual", channel=channel)
    assert server.server_address[0] == "127.0.0.1"
    th = threading.Thread(
        target=server.serve_forever, kwargs={"poll_interval": 0.05}, name="hub", daemon=True
    )
    th.start()
    try:
        yield Hub(server.server_port, channel)
    finally:
        server.shutdown()
        server.server_close()
        th.join(5)


def vcan0_skip_reason() -> str | None:
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no socket.AF_CAN"
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        return f"the kernel has no SocketCAN ({exc.strerror}); on Linux: ip link add dev vcan0 type vcan"
    s.close()
    if not Path("/sys/class/net/vcan0").exists():
        return "no vcan0 interface (ip link add dev vcan0 type vcan && ip link set up vcan0)"
    return None


BUS_KINDS = ["virtual", "remote", "socketcan"]


@dataclass
class BusKind:
    """How to open the ECU's bus and the observer's bus for one interface kind."""

    name: str
    ecu_config: dict  # can.Bus kwargs for the ECU side
    rx_config: dict  # can.Bus kwargs for the observer side (the test)
    cli_args: list  # idlemon bus arguments reaching the same bus from another process ([] = impossible)

    def open_ecu(self) -> can.BusABC:
        return can.Bus(**self.ecu_config)

    def open_rx(self, **kw) -> can.BusABC:
        return can.Bus(**{**self.rx_config, **kw})


@pytest.fixture(params=BUS_KINDS)
def bus_kind(request):
    kind = request.param
    if kind == "virtual":
        ch = unique_channel("v")
        yield BusKind(
            kind, {"interface": "virtual", "channel": ch}, {"interface": "virtual", "channel": ch}, []
        )
    elif kind == "remote":
        h = request.getfixturevalue("hub")
        yield BusKind(
            kind,
            {"interface": "remote", "channel": h.url},
            {"interface": "virtual", "channel": h.channel},
            ["-i", "remote", "-c", h.url],
        )
    else:
        reason = vcan0_skip_reason()
        if reason:
            pytest.skip(f"socketcan/vcan0 not available: {reason}")
        cfg = {"interface": "socketcan", "channel": "vcan0"}
        yield BusKind(kind, cfg, cfg, ["-i", "socketcan", "-c", "vcan0"])


def drain(bus: can.BusABC, quiet_s: float = 0.3, limit: int = 10_000_000) -> list[can.Message]:
    """Every frame the bus receives until it has been quiet for quiet_s."""
    out = []
    while len(out) < limit:
        msg = bus.recv(timeout=quiet_s)
        if msg is None:
            break
        out.append(msg)
    return out
