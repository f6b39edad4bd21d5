"""What the ELM327 bridge tests run against (the fixtures built on it are in tests/tools/conftest.py).

- ``ecu_on_bus`` (session, parametrized): a running "ECU on a bus" that a scan tool can query
  (``channel`` = the virtual channel it answers on, ``live()`` / ``memory`` = what it should report,
  ``restore_faults()`` = bring P0106/P0507 back after a test cleared them), once as each of:
  "server": the OBD ISO-TP server over a DTC memory in which the two faults were reported in two cycles;
  "monitor": the full monitor ECU (``firmware_py/host/monitor_ecu.py``, sim clock) fed by the simulator ECU for two
  operation cycles with the valve fault from 6 s and the MAP fault from 10 s.
  Either way P0106 and P0507 are confirmed with MIL on. ``IDLEMON_ELM327_ECU=monitor`` (or ``server``)
  runs one kind only.
- ``server_on_bus`` (session): always the OBD server over that fixed memory, with fixed live values
  (``LIVE``): for byte-exact checks of the bridge's output.
- ``bridge_on`` (function): ``bridge_on(channel, transport="pty"|"tcp")`` starts the bridge (engine +
  BusExchange on its own virtual Bus) and stops it, with its bus, at the end of the test.
- ``no_fd_leaks``: fails a test that leaves a pty or socket open (the modules turn it on with pytestmark).
  ``no_bus_leaks`` (tests/conftest.py; the test modules turn it on with pytestmark) covers virtual buses,
  threads and child processes.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import can
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.obd_isotp import ObdServer
from idlemon.tools.tester.elm327 import Elm327
from idlemon.tools.tester.elm327_bridge import BusExchange, PtyBridge, TcpBridge

from .. import dtc_states
from ..buses import unique_channel

LIVE = obd_service.Live(map_kpa=24.0, rpm=846.25, speed_kph=0.0, coolant_c=85.0, iac_pct=5.1, engine_running=True)
VIN = str(TABLE["obd"]["vin"].value)
# mode 06 results stored in the memory: (MID, TID, value, min, max) in scaled units; P0507 and P0106 fail their
# tests (statistic / threshold above 1.00), U0100's passes
MONITOR_RESULTS = ((0xE1, 0x80, 2.5, 0.0, 1.0), (0xE2, 0x80, 1.37, 0.0, 1.0), (0xE3, 0x80, 12.0, 0.0, 1250.0))


def confirmed_p0106_p0507():
    """DTC memory after two failing operation cycles of the MAP (first) and valve monitors."""
    st = dtc_states.confirmed(lost_comm=False)
    for mid, tid, value, vmin, vmax in MONITOR_RESULTS:
        assert dtc.set_monitor_result(st, mid, tid, value, vmin, vmax) == dtc.MON_OK
    return st


@dataclass
class EcuOnBus:
    """The OBD server over a fixed memory (``kind`` "server")."""

    channel: str  # virtual channel: open can.Bus(interface="virtual", channel=...) to reach the ECU
    holder: dict
    server: ObdServer
    kind: str = "server"

    @property
    def memory(self):
        return self.holder["st"]

    def live(self) -> obd_service.Live:
        return LIVE

    def restore_faults(self) -> None:
        with self.server.lock:
            self.holder["st"] = confirmed_p0106_p0507()


# one operation cycle of the simulator ECU: the valve fault from 6 s, the MAP fault from 10 s
FAULT_ROW = dict(seed=5, cold=0.3, valve_fault_at=6.0, pressure_fault_at=10.0, duration=14.0)


class MonitorOnBus:
    """The monitor ECU (sim clock) and the simulator ECU that feeds it (``kind`` "monitor")."""

    kind = "monitor"

    def __init__(self, channel: str):
        from idlemon.firmware.host.monitor_ecu import MonitorEcu
        from idlemon.simbench import scenarios as S

        self.channel = channel
        self.row = S.from_args(**FAULT_ROW).table[0]
        self.mon_bus = can.Bus(interface="virtual", channel=channel)
        self.sim_bus = can.Bus(interface="virtual", channel=channel)
        self.mon = MonitorEcu(self.mon_bus, clock="sim").start()
        self.cycle = 0
        self.sent = 0

    @property
    def memory(self):
        return self.mon.core.dtc

    def live(self) -> obd_service.Live:
        with self.mon.lock:
            return dataclasses.replace(self.mon.core.live_values())

    def run_cycles(self, n: int) -> None:
        from idlemon.firmware.core import supervision as SV
        from idlemon.simbench.ecu import SimulatorEcu

        for _ in range(n):
            self.cycle += 1
            ecu = SimulatorEcu(self.sim_bus, [self.row], realtime=False, first_cycle=self.cycle, off_time_s=0.5)
            counters = ecu.run()
            assert counters.frames_failed == 0
            self.sent += _sensor_frames(counters)
            self.mon.wait_received(self.sent)
            assert self.mon.core.sup[SV.S_N_RX] == self.sent, "the monitor did not receive every sensor frame"

    def confirmed(self) -> set[str]:
        with self.mon.lock:
            return {dtc.dtc_to_str(c) for c in dtc.codes_with(self.mon.core.dtc, dtc.CONFIRMED)}

    def restore_faults(self) -> None:
        if not {"P0106", "P0507"} <= self.confirmed() or not dtc.mil_on(self.memory):
            self.run_cycles(2)
        assert {"P0106", "P0507"} <= self.confirmed()

    def stop(self) -> None:
        self.mon.stop()
        self.mon_bus.shutdown()
        self.sim_bus.shutdown()


def _sensor_frames(counters) -> int:
    from idlemon.firmware.core import frames as F

    return counters.sent.get(F.SENSOR_ID, 0)


def _start_monitor(channel: str | None = None):
    m = MonitorOnBus(channel or unique_channel("elm-mon"))
    try:
        m.run_cycles(2)
    except BaseException:
        m.stop()
        raise
    return m, m.stop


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


ECU_KINDS = [k.strip() for k in os.environ.get("IDLEMON_ELM327_ECU", "server,monitor").split(",") if k.strip()]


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


def _fds() -> dict[int, str]:
    out = {}
    for name in os.listdir("/proc/self/fd"):
        try:
            out[int(name)] = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            pass
    return out
