"""End-to-end (HIL style): simulator ECU, monitor ECU and OBD tester on every bus interface available.

The same tests run on `virtual` (one process), through a python-can-remote hub on 127.0.0.1 (the monitor and the
tester as separate `idlemon` processes), and on socketcan vcan0 where it exists (skipped here with the reason).
Faults come from the scenario or are injected through the harness frame. The DTC life cycle test runs on the C
port's monitor and on the fixed-point monitors too (virtual bus; the C core's process on a hub and the silence
through the watchdog are in test_learned_hil.py and test_cores_on_bus.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import can
import pytest
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu, send_harness
from idlemon.tools.commands import obd as cmd_obd
from idlemon.tools.tester.obd_client import ObdClient

from ..buses import BusKind, unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")



# one short operation cycle: the valve fault from 6 s, the pressure fault from 10 s
ROW = S.from_args(seed=5, cold=0.3, valve_fault_at=6.0, pressure_fault_at=10.0, duration=14.0).table[0]


def _run_ecu(bus, rows, first_cycle=1):
    ecu = SimulatorEcu(bus, rows, realtime=False, first_cycle=first_cycle, off_time_s=0.5)
    counters = ecu.run()
    assert counters.frames_failed == 0
    return counters.sent.get(F.SENSOR_ID, 0)


def _obd(client, action):
    return cmd_obd.ACTION_FUNCS[action](client, True, None)[0]


class InProcessMonitor:
    """The monitor ECU in this process (virtual, or any bus this process can open)."""

    def __init__(self, kind, nvm, core):
        self.bus = kind.open_rx()
        self.mon = MonitorEcu(self.bus, nvm_path=nvm, clock="sim", core=core).start()

    def wait_for(self, n_sensor, timeout=30.0):
        assert self.mon.wait_received(n_sensor, timeout)
        assert self.mon.core.sup[SV.S_N_RX] == n_sensor

    def close(self):
        self.mon.stop()
        self.bus.shutdown()


class ProcessMonitor:
    """`idlemon monitor` in its own process on the hub (or vcan0)."""

    def __init__(self, kind, nvm, core):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "idlemon.tools.cli", "monitor", *kind.cli_args, "--clock", "sim", "--nvm",
             str(nvm), "--report-every", "0", "--core", core],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        self.core = core
        deadline = time.monotonic() + 60.0
        seen = []
        while not seen or "Ctrl-C stops" not in seen[-1]:
            seen.append(self.proc.stderr.readline())
            assert seen[-1] or self.proc.poll() is None, f"monitor process died at start: {seen}"
            assert time.monotonic() < deadline, f"monitor process did not start: {seen}"

    def wait_for(self, n_sensor, timeout=30.0):
        time.sleep(1.0)  # the hub delivers in order; give the process time to drain its socket

    def close(self):
        self.proc.terminate()
        out, err = self.proc.communicate(timeout=30)
        assert self.proc.returncode == 0, err
        self.status = json.loads(out.strip().splitlines()[-1])
        assert self.status["core"] == self.core


@pytest.fixture
def monitor(bus_kind, tmp_path):
    nvm = tmp_path / "dtc.bin"
    kind = ProcessMonitor if bus_kind.cli_args else InProcessMonitor
    m = kind(bus_kind, nvm, "python")
    try:
        yield m
    finally:
        m.close()


def test_two_operation_cycles_confirm_p0106_p0507_with_mil(bus_kind, monitor):
    _two_cycles_clear(bus_kind, monitor)


@pytest.mark.parametrize("core", ["c", "fixed", "c-fixed"])
def test_two_operation_cycles_on_the_other_cores(core, request, tmp_path):
    """The same on the C port's monitor and on the fixed-point monitor in Python and in C, on the virtual bus
    (`idlemon monitor --core c` in its own process on a hub: test_learned_hil.py)."""
    if core == "c":
        request.getfixturevalue("c_library")
    elif core == "c-fixed":
        request.getfixturevalue("c_fixed_library")
    ch = unique_channel("v")
    kind = BusKind("virtual", {"interface": "virtual", "channel": ch}, {"interface": "virtual", "channel": ch}, [])
    m = InProcessMonitor(kind, tmp_path / "dtc.bin", core)
    try:
        _two_cycles_clear(kind, m)
        assert m.mon.status()["core"] == core
    finally:
        m.close()


def _two_cycles_clear(bus_kind, monitor):
    ecu_bus = bus_kind.open_ecu()
    tester_bus = bus_kind.open_rx()
    notifier = can.Notifier(tester_bus, [], timeout=0.05)
    client = ObdClient(tester_bus, notifier, timeout=2.0)
    try:
        monitor.wait_for(_run_ecu(ecu_bus, [ROW], first_cycle=1))
        after_one = _obd(client, "dtc"), _obd(client, "pending")
        n = _run_ecu(ecu_bus, [ROW], first_cycle=2)
        monitor.wait_for(2 * n)
        after_two = _obd(client, "dtc")
        assert _obd(client, "clear") == {"cleared": True}
        after_clear = _obd(client, "dtc"), _obd(client, "permanent")
    finally:
        client.close()
        notifier.stop()
        tester_bus.shutdown()
        ecu_bus.shutdown()
    confirmed1, pending1 = after_one
    assert confirmed1["dtcs"] == [] and confirmed1["mil"] is False  # pending after the first cycle only
    assert sorted(c["code"] for c in pending1["dtcs"]) == ["P0106", "P0507"]
    assert sorted(c["code"] for c in after_two["dtcs"]) == ["P0106", "P0507"]
    assert after_two["mil"] is True
    cleared, permanent = after_clear
    assert cleared["dtcs"] == [] and cleared["mil"] is False  # a clear (04) empties mode 03 ...
    assert sorted(c["code"] for c in permanent["dtcs"]) == ["P0106", "P0507"]  # ... but not mode 0A


def test_harness_injected_valve_fault_gives_pending_p0507_only(bus_kind, tmp_path):
    healthy = S.from_args(seed=2, cold=0.3, duration=60.0).table[0]
    ecu_bus, mon_bus, harness_bus = bus_kind.open_ecu(), bus_kind.open_rx(), bus_kind.open_rx()
    mon = MonitorEcu(mon_bus, clock="sim", serve_obd=False).start()
    # the fast ECU is paused after 10 s of the cycle (max_slots), the harness frame sent, then it runs on:
    # no race between the harness frame and a fast-forwarded simulator
    ecu = SimulatorEcu(ecu_bus, [healthy], realtime=False, off_time_s=0.5, max_slots=2000)
    try:
        ecu.run()
        send_harness(harness_bus, 0, valve=F.CMD_ON)
        ecu.max_slots = None
        ecu.run()
        n = ecu.counters.sent[F.SENSOR_ID]
        mon.wait_received(n)
        st = mon.status()
    finally:
        mon.stop()
        for b in (ecu_bus, mon_bus, harness_bus):
            b.shutdown()
    assert ecu.counters.harness_ok == 1
    assert st["dtcs"]["P0507"] & 0x04  # pending
    assert st["dtcs"]["P0106"] & 0x05 == 0  # never failed
    assert st["dtcs"]["U0100"] & 0x05 == 0
    assert st["supervision"]["used"] == n


def test_sensor_silence_sets_u0100_without_fault_dtcs(bus_kind, tmp_path):
    healthy = S.from_args(seed=3, cold=0.0, duration=6.0).table[0]
    ecu_bus, mon_bus = bus_kind.open_ecu(), bus_kind.open_rx()
    mon = MonitorEcu(mon_bus, clock="sim", serve_obd=False, tick_s=0.02).start()
    try:
        n = _run_ecu(ecu_bus, [healthy])
        # the ECU's run ends with the ignition off: start another cycle and then stop sending mid-cycle
        ecu = SimulatorEcu(ecu_bus, [healthy], realtime=False, first_cycle=2, max_slots=400)
        ecu.run()
        deadline = time.monotonic() + 10
        while not mon.status()["dtcs"]["U0100"] & 0x01 and time.monotonic() < deadline:
            time.sleep(0.05)
        st = mon.status()
    finally:
        mon.stop()
        ecu_bus.shutdown()
        mon_bus.shutdown()
    assert n > 0
    assert st["dtcs"]["U0100"] & 0x05 == 0x05  # testFailed + pending
    assert st["dtcs"]["P0507"] & 0x05 == 0 and st["dtcs"]["P0106"] & 0x05 == 0
    assert st["supervision"]["timeouts"] == 1
