"""No false DTC: a healthy engine over two operation cycles, with accessory load pulses from the scenario and from
the harness (an air-conditioning compressor, a power-steering pump). The tester is asked every simulated second.
"""

import pytest


@pytest.mark.hil_scenario(cold=1.0, duration=30, cycles=2, load_pulses=[[5, 9]])
def test_healthy_drive_with_load_pulses_sets_no_dtc(hil):
    hil.drive(10.0, no_dtc=True)  # cold start, the scenario's 10 Nm pulse at 5-9 s
    hil.load_pulse(10.0, on_s=14.0, off_s=20.0)  # the harness switches a 10 Nm load on and off
    hil.drive(9.0, no_dtc=True)
    hil.finish_cycle()
    hil.inject(load_nm=-5.0)  # a load that lightens the engine (negative torque) through cycle 2
    hil.drive(25.0, no_dtc=True)
    hil.expect(confirmed=[], pending=[], permanent=[], mil=False)
