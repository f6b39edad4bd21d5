"""The fault estimator in the fixed-point monitor (core/fixed/monitor_q.py): as the source of every DTC it gives the
float64 monitor's DTC memory (statuses, mode 06 results and freeze-frame estimates to one raw count) over two cycles
with both faults, and through the learned values' key-on check in each repair case; switched off, the monitor's
state and calibration words are those of the build without it."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core.fixed import monitor_q as Q
from idlemon.firmware.host import lda_cal
from idlemon.simbench import robustness as R


def _cores():
    f = M.MonitorCore(lda_cal.load_array())  # float64
    q = Q.MonitorQCore()
    for c in (f, q):
        c.estimator_enabled = True
        c.src_valve = c.src_pressure = M.SRC_EST
    return f, q


def _drive(cores, cycles):
    base = 0
    for cycle_id, row in cycles:
        frames_ = R.stream(row, first_cycle=cycle_id)
        for t, fid, data in frames_:
            for c in cores:
                c.step(fid, data, base + t)
        base += frames_[-1][0] + 1000


def _same_memory(f, q):
    assert [f.dtc.status(i) for i in range(dtc.N_DTC)] == [q.dtc.status(i) for i in range(dtc.N_DTC)]
    assert dtc.monitor_results(f.dtc) and len(dtc.monitor_results(f.dtc)) == len(dtc.monitor_results(q.dtc))
    for a, b in zip(dtc.monitor_results(f.dtc), dtc.monitor_results(q.dtc), strict=True):
        assert a[:3] == b[:3] and a[4:] == b[4:] and abs(a[3] - b[3]) <= 1, (a, b)  # value within one raw count
    ff = [c for c in range(dtc.D_N) if c in (dtc.D_FF_FV, dtc.D_FF_FP)]
    assert np.abs(f.dtc.d[:, ff] - q.dtc.d[:, ff]).max() <= 1
    rest = [c for c in range(dtc.D_N) if c not in ff]
    assert (f.dtc.d[:, rest] == q.dtc.d[:, rest]).all()


@pytest.fixture(scope="module")
def both_faults():
    f, q = _cores()
    row = R.row(seed=1, duration=12.0, cold=0.0, valve_at=3.0, pressure_at=8.0)
    _drive((f, q), ((1, row), (2, row)))
    return f, q


def test_estimator_as_source_gives_the_float_monitors_memory(both_faults):
    f, q = both_faults
    assert dtc.codes_with(q.dtc, dtc.CONFIRMED) == [0x0507, 0x0106]
    _same_memory(f, q)
    for s in (FE.I_FIRST_V, FE.I_FIRST_VL, FE.I_FIRST_P, FE.I_N_JUMP, FE.I_N_GLR, FE.I_RESTORED):
        assert abs(int(q.e_ist[s]) - int(f.e_ist[s])) <= (1 if s in (FE.I_FIRST_V, FE.I_FIRST_P) else 0), s
    assert q.e_ist[Q.EQ.I_N_SAT] == 0 and q.mode06_refused == f.mode06_refused == 0
    q.sync_floats()
    assert abs(q.e_st[FE.F_FV] - f.e_st[FE.F_FV]) < 1e-4 and abs(q.e_st[FE.F_FP] - f.e_st[FE.F_FP]) < 1e-4
    assert np.abs(q.e_learned - f.e_learned).max() < 1e-4 and q.e_learned[FE.L_VALID] == f.e_learned[FE.L_VALID]


@pytest.mark.parametrize("second", [dict(valve_at=0.0, pressure_at=0.0), {}, dict(valve_at=0.0),
                                    dict(pressure_at=0.0)])  # fmt: skip
def test_learned_values_through_the_key_on_check_as_the_float_monitor(second):
    """Cycle 1 both faults; cycle 2 both kept / both repaired / the sensor replaced / the valve repaired: the same
    key-on outcome and DTC memory."""
    f, q = _cores()
    _drive((f, q), ((1, R.row(seed=4, duration=12.0, cold=0.5, valve_at=3.0, pressure_at=8.0)),
                    (2, R.row(seed=4, duration=12.0, cold=0.5, **second))))  # fmt: skip
    for s in (FE.I_RESTORED, FE.I_N_KEYON_V, FE.I_N_KEYON_P):
        assert q.e_ist[s] == f.e_ist[s], s
    _same_memory(f, q)


def test_off_leaves_the_words_of_the_build_without_it():
    """Off (the default): si / ci as they were before the estimator (its arrays apart), its arrays untouched, and
    the freeze frames' estimate fields not available."""
    q = Q.MonitorQCore()
    assert not q.estimator_enabled and Q.NSI == Q.SI.size and q.si.size == Q.NSI
    se0 = q.se.copy()
    _drive((q,), ((1, R.row(seed=1, duration=6.0, cold=0.0, valve_at=2.0)),))
    assert (q.se == se0).all()
    assert all(q.dtc.d[i, dtc.D_FF_FV] == dtc.FF_NA for i in range(dtc.N_DTC) if q.dtc.status(i) & dtc.TFTOC)
