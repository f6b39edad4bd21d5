"""Fixtures of the ELM327 bridge tests (imported by tests/test_elm327_*.py).

- ``ecu_on_bus`` (session): a running "ECU on a bus" that a scan tool can query. Today it is the OBD
  ISO-TP server (``firmware_py/obd_server.py``) over a DTC memory in which P0106 and P0507 failed in two
  operation cycles (confirmed, MIL on, freeze frame of P0106) and the mode 06 tests have results. To test
  against the full monitor ECU instead, change only ``_start_ecu``: it must return an ``EcuOnBus`` whose
  ``channel`` is the virtual channel the ECU answers on and whose ``restore_faults()`` brings the DTCs
  back after a test cleared them.
- ``bridge_on`` (function): ``bridge_on(channel, transport="pty"|"tcp")`` starts the bridge (engine +
  BusExchange on its own virtual Bus) and stops it, with its bus, at the end of the test.
- ``no_fd_leaks`` (autouse where imported): fails a test that leaves a pty, socket or other descriptor open.
  ``canbus_fixtures.no_bus_leaks`` (import it too) covers virtual buses, threads and child processes.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import can
import pytest
from idlemon.firmware import dtc, obd_service
from idlemon.firmware.calibration import TABLE
from idlemon.firmware.obd_server import ObdServer
from idlemon.tools.elm327 import Elm327
from idlemon.tools.elm327_host import BusExchange, PtyBridge, TcpBridge

from .canbus_fixtures import unique_channel

LIVE = obd_service.Live(map_kpa=24.0, rpm=846.25, speed_kph=0.0, coolant_c=85.0, iac_pct=5.1,
                        engine_running=True)
VIN = str(TABLE["obd"]["vin"].value)
# mode 06 results stored in the memory: (MID, TID, value, min, max) in scaled units
MONITOR_RESULTS = ((0xE1, 0x80, 2.5, 0.0, 2.0), (0xE1, 0x81, 0.45, -0.3, 0.3), (0xE2, 0x80, 5.0, 0.0, 5.0),
                   (0xE2, 0x81, 1.8, -0.9, 0.9), (0xE3, 0x80, 12.0, 0.0, 1250.0))


def confirmed_p0106_p0507():
    """DTC memory after two failing operation cycles of the MAP (first) and valve monitors."""
    st = dtc.init(dtc.make_cal(TABLE))
    for cycle in range(2):
        dtc.operation_cycle_start(st)
        base = 10_000 * cycle
        dtc.report(st, dtc.PRESSURE, True, base + 100, 24.26, 801.0, 0.0, 4.9, 60.0)
        dtc.report(st, dtc.VALVE, True, base + 200, 22.5, 846.25, 3.0, 4.72, 61.0)
        if cycle == 0:
            dtc.operation_cycle_end(st, True)
    for mid, tid, value, vmin, vmax in MONITOR_RESULTS:
        assert dtc.set_monitor_result(st, mid, tid, value, vmin, vmax) == dtc.MON_OK
    return st


@dataclass
class EcuOnBus:
    channel: str  # virtual channel: open can.Bus(interface="virtual", channel=...) to reach the ECU
    holder: dict
    server: ObdServer

    @property
    def memory(self):
        return self.holder["st"]

    def restore_faults(self) -> None:
        with self.server.lock:
            self.holder["st"] = confirmed_p0106_p0507()


def _start_ecu(channel: str | None = None):
    channel = channel or unique_channel("elm-ecu")
    bus = can.Bus(interface="virtual", channel=channel)
    notifier = can.Notifier(bus, [], timeout=0.05)
    holder = {"st": confirmed_p0106_p0507()}
    server = ObdServer(bus, notifier, state_fn=lambda: holder["st"], live_fn=lambda: LIVE)
    for req in ("0100", "0101", "0202", "03", "07", "0600", "06E1", "0900", "0902"):  # numba compiles now
        server.answer(bytes.fromhex(req), True)
    server.answer(b"\x04", False)
    holder["st"] = confirmed_p0106_p0507()
    server.start()

    def stop():
        server.stop()
        notifier.stop()
        bus.shutdown()

    return EcuOnBus(channel, holder, server), stop


@pytest.fixture(scope="session")
def ecu_on_bus():
    ecu, stop = _start_ecu()
    try:
        yield ecu
    finally:
        stop()


class RunningBridge:
    """A bridge and what it owns (engine, exchange, bus); ``stop()`` closes everything."""

    def __init__(self, channel: str, transport: str = "pty", **engine_kw):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.exchange = BusExchange(self.bus)
        self.engine = Elm327(self.exchange, **engine_kw)
        if transport == "pty":
            self.bridge = PtyBridge(self.engine)
            self.path = self.bridge.path
        else:
            self.bridge = TcpBridge(self.engine, "127.0.0.1", 0)
            self.path = "socket://{}:{}".format(*self.bridge.address)
        self.bridge.start()

    def stop(self) -> None:
        self.bridge.stop()
        self.exchange.close()
        self.bus.shutdown()
        assert self.bridge.error is None, f"bridge thread died: {self.bridge.error!r}"


@pytest.fixture
def bridge_on():
    started = []

    def start(channel: str, transport: str = "pty", **engine_kw) -> RunningBridge:
        b = RunningBridge(channel, transport, **engine_kw)
        started.append(b)
        return b

    yield start
    for b in started:
        b.stop()


def _fds() -> dict[int, str]:
    out = {}
    for name in os.listdir("/proc/self/fd"):
        try:
            out[int(name)] = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            pass
    return out


@pytest.fixture(autouse=True)
def no_fd_leaks():
    before = _fds()
    yield
    deadline = time.monotonic() + 2.0
    while True:
        leaked = {fd: t for fd, t in _fds().items() if before.get(fd) != t and "pytest" not in t}
        leaked = {fd: t for fd, t in leaked.items() if t.startswith(("/dev/pts", "/dev/ptmx", "socket:"))}
        if not leaked or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not leaked, f"test left descriptors open: {leaked}"
