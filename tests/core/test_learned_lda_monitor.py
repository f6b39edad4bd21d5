"""The data-driven detector keeps its learned healthy reference across operation cycles inside the monitor."""

import numpy as np
import pytest
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector
from idlemon.firmware.core.monitor import MonitorCore
from idlemon.firmware.host import lda_cal
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError


def _cycle(core, now, cycle, **fault):
    """One 60 s warm cycle through MonitorCore; the first tick of each data-driven alarm (or None)."""
    b = plant.simulate_batch(S.from_args(seed=10 + cycle, cold=0.0, duration=60.0, **fault).table, t_keep=0.0)
    status = F.pack_status(0, True, True, False, cycle, 80.0, 0.0)[0]
    core.on_status(now, status)
    for k in range(b.t.size):
        if k % 20 == 0:
            core.on_status(now, status)
        core.on_sensor(now, F.pack_sensors(k % 16, b.y1[0, k], b.y2[0, k], b.theta[0, k])[0])
        now += 5
    first = {n: int(core.l_si[i]) for n, i in (("valve", lda_detector.I_ALARM_V), ("pressure", lda_detector.I_ALARM_P))}
    core.on_status(now, F.pack_status(0, False, False, False, cycle, 80.0, 0.0)[0])
    return now + 1000, first


@pytest.mark.parametrize("kind", ["valve", "pressure"])
def test_fault_from_key_on_named_again_in_the_next_cycle(kind):
    core = MonitorCore(lda_cal.load_array())
    now, first = _cycle(core, 0, 1, **{f"{kind}_fault_at": 40.0})
    assert first[kind] >= 0  # named in cycle 1, after a healthy start
    _, first = _cycle(core, now, 2, **{f"{kind}_fault_at": 0.0})
    other = "pressure" if kind == "valve" else "valve"
    assert first[kind] >= 0 and first[other] < 0  # present from key-on: named again, and not as the other fault

    cold = MonitorCore(lda_cal.load_array())  # without a learned reference the same key-on fault goes unseen
    cold.keep_learned = 0
    _, first = _cycle(cold, 0, 1, **{f"{kind}_fault_at": 0.0})
    assert first[kind] < 0


def test_the_core_takes_the_calibration_as_an_array_and_names_a_bad_one():
    good = lda_cal.load_array()
    assert np.array_equal(MonitorCore(good, dtype=np.float32).l_cal, lda_cal.load_array(dtype=np.float32))
    with pytest.raises(ConfigError, match="lda_cal"):
        MonitorCore(good[:-1])


def test_an_all_zero_calibration_is_refused_at_init_and_the_detector_never_raises_on_one():
    """All-zero constant arrays (the float and the integer one): the core refuses them at construction, naming
    entries out of their declared range; the detector's own step, handed them anyway, rejects every sample
    (counted) instead of dividing by a zero half-frame length."""
    with pytest.raises(ConfigError, match="x0_p=0.0 not in"):
        MonitorCore(np.zeros(lda_detector.NCAL))
    with pytest.raises(ConfigError, match="half=0.0 not in"):
        MonitorCore(lda_cal.load_array(), lda_cal_i=np.zeros(lda_detector.NCI, np.int64))
    for dtype in (np.float64, np.float32):
        sf, si = lda_detector.new_state(dtype)
        cal, cali = np.zeros(lda_detector.NCAL, dtype), np.zeros(lda_detector.NCI, np.int64)
        lda_detector.init(sf, si, cal, cali)
        ist, ical = IC.make_state(), IC.make_cal(dtype)
        for k in range(300):
            st = lda_detector.step(sf, si, cal, cali, ist, ical, dtype(22.5), dtype(800.0), dtype(4.9), k)
            assert st == lda_detector.ST_REJECT
        assert si[lda_detector.I_N_REJECT] == 300 and si[lda_detector.I_N_FRAMES] == 0
