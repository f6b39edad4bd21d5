"""A scan tool polling the monitor while the engine ECU is silent must not hide the silence: only sensor and
status frames end it, so U0100 fails after the frame timeout although OBD requests keep arriving."""

from __future__ import annotations

import time

import can
import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")


def test_obd_requests_during_silence_do_not_prevent_u0100():
    ch = unique_channel("quiet")
    ecu_bus, mon_bus, tester_bus = (can.Bus(interface="virtual", channel=ch) for _ in range(3))
    mon = MonitorEcu(mon_bus, clock="sim", tick_s=0.02).start()
    try:
        row = S.from_args(seed=4, cold=0.0, duration=10.0).table[0]
        SimulatorEcu(ecu_bus, [row], realtime=False, max_slots=400).run()  # 2 s of the cycle, then silence
        assert mon.wait_received(400, 30.0)
        deadline = time.monotonic() + 6.0  # 1.25 s timeout + 1 s debounce, with margin
        failed = False
        while time.monotonic() < deadline and not failed:
            tester_bus.send(can.Message(arbitration_id=0x7DF, data=b"\x01\x07" + bytes(6), is_extended_id=False))
            time.sleep(0.2)  # the tester's own polling period
            failed = bool(mon.status()["dtcs"]["U0100"] & dtc.TF)
        st = mon.status()
    finally:
        mon.stop()
        for b in (ecu_bus, mon_bus, tester_bus):
            b.shutdown()
    assert failed, st
    assert st["dtcs"]["U0100"] & dtc.PENDING
    assert st["supervision"]["timeouts"] == 1
    assert st["dtcs"]["P0507"] & dtc.TF == 0 and st["dtcs"]["P0106"] & dtc.TF == 0
