"""The fault estimator's learned values survive a crash of the monitor process: `idlemon monitor --estimator --nvm
FILE` sees a valve fault in cycle 1 and stores what it learned in FILE.learn at the cycle's end; the process is
killed (SIGKILL, no shutdown), the file holds the estimator's values; a new process reads them back (and says so),
and with the fault still there from key-on in cycle 2 its key-on check keeps the valve bias: the valve test fails
again (its valve bias estimate is in the file the second process writes), where without them the key-on balance
would take the fault as the engine's own."""

from __future__ import annotations

import signal
import time

import can
import pytest
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import learned_image as LI
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu
from idlemon.tools.tester.obd_client import ObdClient

from ..monitor_process import MonitorProcess

pytestmark = [pytest.mark.usefixtures("no_bus_leaks"),
              pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")]  # fmt: skip


def _drive(hub, row, first_cycle) -> int:
    bus = can.Bus(interface="virtual", channel=hub.channel, receive_own_messages=False)
    try:
        ecu = SimulatorEcu(bus, [row], realtime=False, off_time_s=0.5, first_cycle=first_cycle)
        ecu.run()
        assert ecu.counters.cycles_done == 1 and ecu.counters.frames_failed == 0
        return ecu.counters.sent[F.SENSOR_ID]
    finally:
        bus.shutdown()


def _estimator_values(path):
    vals, status = LI.from_image(path.read_bytes())
    assert status == LI.IMG_OK
    return vals[LI.E0 :]


def test_estimator_learned_values_survive_a_killed_monitor(hub, tmp_path):
    nvm = tmp_path / "dtc.bin"
    learn = tmp_path / "dtc.bin.learn"
    tester = can.Bus(interface="virtual", channel=hub.channel, receive_own_messages=False)
    notifier = can.Notifier(tester, [], timeout=0.05)
    client = ObdClient(tester, notifier, timeout=2.0)
    try:
        mon = MonitorProcess(hub, nvm, "--estimator")
        try:  # cycle 1: the valve fault from 6 s
            n = _drive(hub, S.from_args(seed=2, cold=0.3, duration=12.0, valve_fault_at=6.0).table[0], 1)
            mon.wait_for(client, n)
            deadline = time.monotonic() + 30.0  # the cycle's end stores the learned values
            while time.monotonic() < deadline and not (learn.exists() and _estimator_values(learn)[FE.L_VALID]):
                time.sleep(0.1)
        finally:
            mon.proc.send_signal(signal.SIGKILL)  # a crash: no shutdown, no final save
            mon.proc.communicate(timeout=30)
        assert mon.proc.returncode == -signal.SIGKILL
        e1 = _estimator_values(learn)
        assert e1[FE.L_VALID] == 1.0 and abs(e1[FE.L_FV] - P.F_VALVE) < 0.3 * P.F_VALVE and e1[FE.L_FP] == 0.0

        mon = MonitorProcess(hub, nvm, "--estimator")  # restarted: the values read back into the estimator
        try:
            said = [line for line in mon.stderr if "fault estimator learned values" in line]
            assert said and f"valve bias {e1[FE.L_FV]:+.3f} %" in said[0], mon.stderr
            n = _drive(hub, S.from_args(seed=3, cold=0.0, duration=8.0, valve_fault_at=0.0).table[0], 2)
            mon.wait_for(client, n)
        finally:
            mon.close()  # a clean stop with its final status, as always
    finally:
        client.close()
        notifier.stop()
        tester.shutdown()
    e2 = _estimator_values(learn)  # cycle 2's: the valve test failed again from key-on with the kept estimate
    assert e2[FE.L_VALID] == 1.0 and abs(e2[FE.L_FV] - P.F_VALVE) < 0.3 * P.F_VALVE
