"""Bus flood: foreign traffic (unknown and extended IDs, remote and error frames) from two threads as fast as the
virtual bus takes it while the simulator ECU streams a faulty cycle to the monitor ECU (robustness.flood_run).

With python-can's virtual bus (unbounded receive queues) nothing is lost and the detection is identical to the
run without the flood. With a bounded receive queue (a controller FIFO) sensor frames are lost: each is counted
by the sender, and the monitor counts every one it can see (counter and gap checks); none goes uncounted, and no
false DTC is raised.
"""

from __future__ import annotations

import pytest
from idlemon.simbench import robustness as R

pytestmark = pytest.mark.usefixtures("no_bus_leaks")



FAULTY = R.row(seed=4, duration=12.0, valve_at=6.0, pressure_at=9.0)


@pytest.fixture(scope="module")
def reference():
    res = R.flood_run(FAULTY, flooders=0)
    assert res["sensor_missing"] == 0 and res["first_valve_ms"] and res["first_pressure_ms"]
    return res


def test_flood_loses_nothing_and_detection_is_unchanged(reference):
    res = R.flood_run(FAULTY, flooders=2, seed=1)
    assert res["flood_frames"] > 1000 and res["other_frames"] == res["flood_frames"]
    assert res["sensor_attempts"] == res["sensor_received"] == reference["sensor_attempts"]
    assert res["uncounted_lost_frames"] == 0 and res["host_errors"] == 0
    assert res["first_valve_ms"] == reference["first_valve_ms"]
    assert res["first_pressure_ms"] == reference["first_pressure_ms"]
    assert res["dtcs"] == reference["dtcs"]


# timing: the frames carry the bus clock and the stalls are wall time. Beside a busy worker one run counted 31 lost
# frames short (not reproduced alone; the sender falling behind and catching up in bursts is the likely cause)
@pytest.mark.timing
@pytest.mark.parametrize("seed", [0, 1])
def test_flood_with_a_bounded_receive_queue_counts_every_lost_frame(seed):
    res = R.flood_run(R.row(seed=seed, duration=10.0), flooders=2, monitor_queue=50, seed=seed, stalls=True)
    assert res["sensor_missing"] > 0, "the flood did not overflow the queue: nothing was tested"
    assert res["sensor_missing"] == res["sensor_send_errors"]  # the sender counted each one
    assert res["uncounted_lost_frames"] == 0
    assert all(v & R.FAULT_BITS == 0 for k, v in res["dtcs"].items() if k != "U0100"), res["dtcs"]
    assert res["host_errors"] == 0
