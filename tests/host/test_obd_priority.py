"""Diagnostics are served ahead of queued sensor frames: with its own receive path the monitor answers a request
while thousands of sensor frames still wait in its receive queue (byte-exact answer; an ordering, not a timing)."""

import time

import can
import pytest
from idlemon.firmware.core import frames as F
from idlemon.firmware.host.monitor_ecu import MonitorEcu, obd_bus_for
from idlemon.simbench.robustness import confirmed_state

pytestmark = pytest.mark.bus


@pytest.mark.parametrize("own_path", [True, False])
def test_request_answered_before_the_sensor_backlog(request, own_path):
    kwargs = dict(interface="virtual", channel=f"prio-{request.node.name}")
    mon_bus, sender, tester = can.Bus(**kwargs), can.Bus(**kwargs), can.Bus(**kwargs)
    obd_bus = obd_bus_for(kwargs) if own_path else None
    mon = MonitorEcu(mon_bus, clock="sim", obd_bus=obd_bus)
    mon.core.dtc = confirmed_state(mon.core.dtc_cal)
    done = []  # time.time() when the monitor had taken each sensor frame
    receive = mon.on_message_received

    def spy(msg):
        receive(msg)
        if msg.arbitration_id == F.SENSOR_ID:
            done.append(time.time())

    mon.on_message_received = spy
    try:
        mon.start()
        time.sleep(0.2)
        with mon.lock:  # the monitor busy (a slow NVM write would do the same): a backlog builds, then the request
            for k in range(3000):
                sender.send(can.Message(arbitration_id=F.SENSOR_ID, is_extended_id=False,
                                        data=F.pack_sensors(k & 0xF, 22.46, 800.0, 4.93)[0]))  # fmt: skip
            tester.send(can.Message(arbitration_id=0x7DF, is_extended_id=False,
                                    data=bytes.fromhex("02 01 01 55 55 55 55 55")))  # fmt: skip
            time.sleep(0.05)
        while (m := tester.recv(timeout=10.0)) is not None and m.arbitration_id != 0x7E8:
            pass
        # MIL on, 3 DTCs; the CCM bit 40 is set until the P0506 test (not in the stored memory) first reports
        assert m is not None and m.data.hex(" ").upper() in ("06 41 01 83 04 00 00 55", "06 41 01 83 44 00 00 55")
        assert mon.wait_received(3000)
        behind = sum(1 for t in done if t > m.timestamp)  # sensor frames taken after the answer was sent
        if own_path:
            assert behind > 1000, f"the answer waited for the sensor backlog ({behind} frames after it)"
        else:
            assert behind < 100  # sharing the monitor's connection, the request waited behind the backlog
    finally:
        mon.stop()
        for b in (mon_bus, sender, tester, obd_bus):
            if b is not None:
                b.shutdown()
