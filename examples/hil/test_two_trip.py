"""Two-trip confirmation: a fault seen in one operation cycle is pending; seen again in the next, it is confirmed
and the MIL comes on. The faults are forced by the harness at 12 s of cycle 1 and stay on (a stuck valve, a
biased sensor): the ECU under test must name them again in cycle 2, soon after key-on.
"""

import pytest
from idlemon.hil import assert_delay, assert_values


@pytest.mark.hil_scenario(cold=0.3, duration=20, cycles=2)
def test_valve_fault_pending_then_confirmed_p0507(hil):
    hil.inject(valve=True, at=12.0)
    det = hil.wait_for("P0507", "pending", within_s=5)
    assert_delay(det.delay_s, max_s=2.0)  # detected within 2 s of the onset
    hil.finish_cycle()  # ignition off, then key-on of cycle 2
    hil.expect(confirmed=[], pending=["P0507"], mil=False)
    det = hil.wait_for("P0507", "confirmed", within_s=5)
    assert det.cycle == 2 and det.t_s <= 2.0  # named again within 2 s of key-on
    hil.expect(confirmed=["P0507"], pending=["P0507"], mil=True)
    hil.expect_status("P0507", set=["testFailed", "confirmed", "warningIndicatorRequested"])
    frame = hil.tester.freeze_frame("P0507")  # stored at confirmation, near the idle set point
    assert_values(frame, {"rpm": (800, 150), "map_kpa": (22.5, 4)}, what="P0507 freeze frame")


@pytest.mark.hil_scenario(cold=0.3, duration=20, cycles=2)
def test_pressure_fault_pending_then_confirmed_p0106(hil):
    hil.inject(pressure=True, at=12.0)
    det = hil.wait_for("P0106", "pending", within_s=5)
    assert_delay(det.delay_s, max_s=2.0)
    hil.finish_cycle()
    hil.expect(confirmed=[], pending=["P0106"], mil=False)
    det = hil.wait_for("P0106", "confirmed", within_s=5)
    assert det.cycle == 2 and det.t_s <= 2.0
    hil.expect(confirmed=["P0106"], mil=True)
    frame = hil.tester.freeze_frame("P0106")  # the biased reading: 22.46 kPa at idle + the 1.797 kPa bias
    assert_values(frame, {"map_kpa": (22.46 + 1.797, 1.0)}, what="P0106 freeze frame")
    hil.expect_status("P0507", clear=["testFailed", "pending", "confirmed"])  # the valve never failed
