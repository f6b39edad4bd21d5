"""``tick_s=None``: no wall-clock watchdog, for a stream faster than real time on the bus clock (the flood bench's
fast-forwarded simulator). A pause of the sender in wall time is then no silence; with the watchdog it is one."""

from __future__ import annotations

import time

import can
import pytest
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")


@pytest.mark.parametrize("tick_s, timeouts", [(None, 0), (0.02, 1)])
def test_wall_pause_of_a_fast_sender_is_a_silence_only_with_the_watchdog(tick_s, timeouts):
    ch = unique_channel("nowd")
    ecu_bus = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
    mon_bus = can.Bus(interface="virtual", channel=ch)
    mon = MonitorEcu(mon_bus, clock="bus", serve_obd=False, tick_s=tick_s).start()
    try:
        row = S.from_args(seed=4, cold=0.0, duration=10.0).table[0]
        SimulatorEcu(ecu_bus, [row], realtime=False, max_slots=200).run()  # 1 s of the cycle, fast
        assert mon.wait_received(200, 30.0)
        time.sleep(0.3)  # the sender paused for 15 sensor timeouts of wall time
        st = mon.status()
    finally:
        mon.stop()
        for b in (ecu_bus, mon_bus):
            b.shutdown()
    assert st["supervision"]["rx"] == 200 and st["supervision"]["lost_frames"] == 0
    assert st["supervision"]["timeouts"] == timeouts
