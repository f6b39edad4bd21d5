"""Clear (service 04) and permanent DTCs: a confirmed P0507 is cleared from mode 03 with the MIL off, but stays a
permanent DTC (mode 0A), also across a power cycle of the ECU, until its monitor has passed again in a cycle.
"""

import pytest


@pytest.mark.hil_scenario(cold=0.3, duration=20, cycles=3)
def test_clear_keeps_permanent_until_the_monitor_passes(hil):
    hil.inject(valve=True, at=12.0)
    hil.wait_for("P0507", "pending", within_s=5)
    hil.finish_cycle()
    hil.wait_for("P0507", "confirmed", within_s=5)
    hil.expect(confirmed=["P0507"], permanent=["P0507"], mil=True)
    hil.release(valve=True)  # the valve is repaired
    hil.clear_dtcs()
    hil.expect(confirmed=[], pending=[], permanent=["P0507"], mil=False)
    hil.power_cycle()  # the memory survives the supply
    hil.expect(confirmed=[], permanent=["P0507"], mil=False)
    hil.finish_cycle()  # the rest of cycle 2: the monitor runs and passes
    hil.drive(5.0)
    hil.wait_for("P0507", "permanent", present=False, within_s=1)
    hil.expect(confirmed=[], pending=[], permanent=[], mil=False)
