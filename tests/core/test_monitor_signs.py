"""Monitor level: the DTC each fault sign sets (P0507 more air, P0506 less air, P0106 either MAP bias), no pending
DTC from a healthy drive with a large accessory load, and the valve test's suspended share."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from idlemon.firmware.core import dtc, monitor
from idlemon.firmware.host import lda_cal
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

sys.path.insert(0, str(Path(__file__).parent))
from test_learned_monitor import Drive  # noqa: E402

CODES = (dtc.VALVE, dtc.VALVE_LOW, dtc.PRESSURE)


def _signals(seed, fv=None, fp=None, **kw):
    row = S.from_args(seed=seed, cold=0.5, duration=60.0, **kw).table[0]
    if fv is not None:
        row[S.COL_F_VALVE] = fv
    if fp is not None:
        row[S.COL_F_PRESS] = fp
    b = plant.simulate_batch(row[None, :], t_keep=0.0)
    return b.y1[0], b.y2[0], b.theta[0]


@pytest.mark.parametrize(
    ("kw", "expected"),
    [
        (dict(valve_fault_at=20.0, fv=0.219), dtc.VALVE),
        (dict(valve_fault_at=20.0, fv=-0.219), dtc.VALVE_LOW),
        (dict(pressure_fault_at=20.0, fp=-1.797), dtc.PRESSURE),
        (dict(pressure_fault_at=20.0, fp=0.9), dtc.PRESSURE),
    ],
)
def test_each_sign_sets_its_own_code(kw, expected):
    drive = Drive(monitor.MonitorCore(lda_cal.load_array()))
    drive.cycle_of(*_signals(2, load_pulses=[(40.0, 50.0)], **kw))
    for idx in CODES:
        pending = bool(drive.status(idx) & dtc.PENDING)
        assert pending == (idx == expected), (dtc.dtc_to_str(drive.core.dtc.code(idx)), kw)


def test_large_load_sets_no_pending_dtc_and_counts_the_suspension():
    core = monitor.MonitorCore(lda_cal.load_array())
    drive = Drive(core)
    sig = _signals(1, load_nm=20.0, load_pulses=[(20.0, 35.0)])
    drive.cycle_of(*sig)
    for idx in CODES:
        st = drive.status(idx)
        assert not st & (dtc.PENDING | dtc.TF), dtc.dtc_to_str(core.dtc.code(idx))
        assert not st & dtc.TNCTOC  # the tests completed (passed) this cycle in spite of the suspension
    pct = core.valve_suspended_pct()
    assert 3.0 < pct < 20.0  # two transients of ~5 s in 60 s
    res = {(m, t): (v, lo, hi) for m, t, _, v, lo, hi in dtc.monitor_results(core.dtc)}
    v, lo, hi = res[(0xE1, 0x81)]  # P0506's deciding test: statistic / threshold, 0.01 per bit, limit 1.00
    assert hi == 100 and v < hi
