"""U0100: the engine ECU's frames stop mid-drive (a pulled connector). The ECU under test must set U0100 after its
frame timeout and must not blame the silence on the valve or the MAP sensor. The wait is in wall-clock seconds:
with the simulator silent, only the ECU under test's own clock runs.
"""

import pytest


@pytest.mark.hil_scenario(cold=0.3, duration=20, cycles=2)
def test_pulled_connector_sets_u0100_only(hil):
    hil.drive(8.0)
    hil.pull_connector()
    hil.wait_for("U0100", "pending", within_s=6)  # 1.25 s frame timeout + 1 s debounce, with margin
    hil.expect(pending=["U0100"], confirmed=[], mil=False)
    hil.plug_connector()
    hil.drive(3.0)  # frames back: the detectors restart, no P0507/P0106 from the gap
    hil.expect(pending=["U0100"], confirmed=[])
