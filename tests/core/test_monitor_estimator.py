"""The fault estimator in the monitor core: off by default (its state untouched, the other detectors' decisions
and the DTC memory as without it), enabled beside the model-based source (the same DTC decisions, its estimates
in the freeze frames and DID FD05), and the estimates it reports against the simulated fault sizes."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core import monitor as M
from idlemon.firmware.host import lda_cal
from idlemon.simbench import robustness as R

VALVE_PCT, MAP_KPA = 0.219, 1.797  # the simulator's default fault sizes (the paper's)


def run(enabled: bool, source: str = "model", cycles: int = 1) -> M.MonitorCore:
    core = M.MonitorCore(lda_cal.load_array())
    core.estimator_enabled = enabled
    if source == "estimator":
        core.src_valve = core.src_pressure = M.SRC_EST
    base = 0
    for cycle_id in range(1, cycles + 1):
        frames_ = R.stream(R.row(seed=1, duration=12.0, cold=0.0, valve_at=3.0, pressure_at=8.0),
                           first_cycle=cycle_id)  # fmt: skip
        for t, fid, data in frames_:
            core.step(fid, data, base + t)
        base += frames_[-1][0] + 1000
    return core


@pytest.fixture(scope="module")
def off():
    return run(False)


@pytest.fixture(scope="module")
def beside():
    return run(True)


def fd05(core) -> list[tuple[int, int, int]]:
    ans = obd_service.handle(b"\x22\xfd\x05", False, core.dtc)
    assert ans[:3] == b"\x62\xfd\x05" and len(ans) == 4 + 6 * ans[3]
    return [struct.unpack_from(">Hhh", ans, 4 + 6 * k) for k in range(ans[3])]


def test_off_by_default_leaves_its_state_and_reports_nothing(off):
    fresh = M.MonitorCore(lda_cal.load_array())
    assert not fresh.estimator_enabled
    assert (off.e_st == fresh.e_st).all() and (off.e_ist == fresh.e_ist).all()
    rows = fd05(off)
    assert {code for code, _, _ in rows} == {0x0507, 0x0106}  # the model-based detector found both faults
    assert all(fv == fp == dtc.FF_NA for _, fv, fp in rows)  # "not available": the estimator did not run
    j = [t[0] for t in dtc.MONITOR_TESTS].index("valve_est")
    assert tuple(off.dtc.m[j, :4]) == (0, 0, 0, 0)


def test_enabled_beside_the_model_source_changes_no_decision(off, beside):
    """Its own decisions are in dec_bits / est_bits, the DTC memory's statuses and freeze frames are the model's."""
    assert beside.ic.tolist() == off.ic.tolist() and (beside.m_st == off.m_st).all()
    cols = [c for c in range(dtc.D_N) if c not in (dtc.D_FF_FV, dtc.D_FF_FP)]
    assert (beside.dtc.d[:, cols] == off.dtc.d[:, cols]).all()
    assert beside.e_ist[M.FE.I_FIRST_V] > 0 and beside.e_ist[M.FE.I_FIRST_P] > 0  # it found both faults too


def test_freeze_frame_estimates_are_those_of_the_failure(beside):
    """A freeze frame takes the estimates when its DTC fails: the MAP bias in full (a step, taken in frames), the
    valve bias on its way up (detected 0.2-0.3 s after the onset, while the estimate converges at 4 rad/s: a
    double pole's step response is 0.19 of the step 0.2 s after it and 0.34 after 0.3 s, less the manifold's lag,
    so between a tenth and a half of the size); the valve's frame shows no MAP bias (that fault came later)."""
    rows = {code: (fv / 100.0, fp / 100.0) for code, fv, fp in fd05(beside)}
    fv, fp = rows[0x0507]
    assert fp == 0.0 and 0.1 * VALVE_PCT < fv < 0.5 * VALVE_PCT, rows
    fv, fp = rows[0x0106]
    assert abs(fp - MAP_KPA) < 0.05 * MAP_KPA and abs(fv - VALVE_PCT) < 0.1 * VALVE_PCT, rows
    ff = {f["code"]: f for f in dtc.freeze_frames(beside.dtc)}
    assert ff[0x0106]["map_bias_kpa"] == fp and ff[0x0507]["valve_bias_pct"] == rows[0x0507][0]


def test_mode06_magnitudes_with_the_estimator_as_source():
    """Two cycles: P0507 and P0106 confirmed by the estimator; E1/84 and E2/81 show its estimates (failed, as
    their DTCs), E1/85 passes (P0506 not failed), in J1979's signed units."""
    core = run(True, "estimator", cycles=2)
    assert dtc.codes_with(core.dtc, dtc.CONFIRMED) == [0x0507, 0x0106]
    res = {(mid, tid): (uasid, v, lo, hi) for mid, tid, uasid, v, lo, hi in dtc.monitor_results(core.dtc)}
    s16 = lambda x: x - 65536 if x >= 32768 else x  # noqa: E731
    uasid, v, lo, hi = res[(0xE1, 0x84)]
    assert uasid == 0xAF and (s16(lo), s16(hi)) == (-600, 5) and abs(s16(v) / 100 - VALVE_PCT) < 0.1 * VALVE_PCT
    uasid, v, lo, hi = res[(0xE2, 0x81)]
    assert uasid == 0xFC and (s16(lo), s16(hi)) == (-15, 15) and abs(s16(v) / 100 - MAP_KPA) < 0.05 * MAP_KPA
    uasid, v, lo, hi = res[(0xE1, 0x85)]
    assert (s16(lo), s16(hi)) == (-5, 600) and s16(lo) <= s16(v) <= s16(hi)
    assert core.mode06_refused == 0 and np.isfinite(core.e_st).all()


def _two_cycles(second: dict) -> M.MonitorCore:
    """The estimator as the source of every DTC; cycle 1 both faults from 3 s / 8 s, cycle 2 as ``second``."""
    core = M.MonitorCore(lda_cal.load_array())
    core.estimator_enabled = True
    core.src_valve = core.src_pressure = M.SRC_EST
    base = 0
    for cycle_id, kw in ((1, dict(valve_at=3.0, pressure_at=8.0)), (2, second)):
        frames_ = R.stream(R.row(seed=4, duration=12.0, cold=0.5, **kw), first_cycle=cycle_id)
        for t, fid, data in frames_:
            core.step(fid, data, base + t)
        base += frames_[-1][0] + 1000
    return core


def test_learned_values_keep_a_persistent_fault_failing():
    """Both faults still there at the next key-on (from t = 0): the key-on check keeps the restored estimates, both
    tests fail again in cycle 2 and both DTCs confirm (without learned values they passed in cycle 2). The valve
    estimate is the restored one, with the flow factor balanced at the restored opening (0.227 % here against
    0.219 %; 0.273 % when the check used the nominal point's flow per %): within 10 %, the MAP bias within 5 %."""
    core = _two_cycles(dict(valve_at=0.0, pressure_at=0.0))
    for code in (0x0507, 0x0106):
        i = next(i for i in range(dtc.N_DTC) if core.dtc.code(i) == code)
        assert core.dtc.status(i) & dtc.CONFIRMED and core.dtc.status(i) & dtc.TFTOC, hex(code)
    assert core.e_ist[M.FE.I_N_KEYON_V] == 1 and core.e_ist[M.FE.I_N_KEYON_P] == 0
    fv, fp = core.e_st[M.FE.F_FV], core.e_st[M.FE.F_FP]
    assert abs(fv - VALVE_PCT) < 0.1 * VALVE_PCT and abs(fp - MAP_KPA) < 0.05 * MAP_KPA


def test_learned_values_let_a_repaired_engine_pass():
    """Valve and MAP sensor repaired while the engine was off: the key-on check finds both gone, nothing fails in
    cycle 2 (no P0506 from the restored MAP bias either: it is not left in the innovation)."""
    core = _two_cycles({})
    assert core.e_ist[M.FE.I_N_KEYON_V] == 0 and core.e_ist[M.FE.I_N_KEYON_P] == 1
    for i in range(dtc.N_DTC):
        assert not core.dtc.status(i) & dtc.TFTOC, hex(core.dtc.code(i))
    assert core.e_ist[M.FE.I_FIRST_V] < 0 and core.e_ist[M.FE.I_FIRST_VL] < 0 and core.e_ist[M.FE.I_FIRST_P] < 0


def test_learned_values_valve_kept_sensor_replaced():
    """The valve fault still there, the MAP sensor replaced: the key-on check tells the valve's signature (the valve
    flow at the restored opening) from the MAP bias kept with the valve repaired, keeps the valve bias and drops the
    MAP bias: P0507 confirms, P0106 does not fail on the new sensor."""
    core = _two_cycles(dict(valve_at=0.0))
    assert core.e_ist[M.FE.I_RESTORED] == 2 and core.e_ist[M.FE.I_N_KEYON_V] == 1
    assert core.e_ist[M.FE.I_N_KEYON_P] == 1 and core.e_ist[M.FE.I_FIRST_P] < 0
    status = {core.dtc.code(i): core.dtc.status(i) for i in range(dtc.N_DTC)}
    assert status[0x0507] & dtc.CONFIRMED and not status[0x0106] & dtc.TFTOC


def test_learned_values_map_kept_valve_repaired_is_undecided():
    """The MAP bias still there, the valve repaired: this drive's key-on flow fits both 'MAP kept, valve repaired' and
    'valve kept, sensor replaced' (no hypothesis keeps what both keep): the check restores nothing, the tests hold
    for the cycle (no DTC fails, none passes) and the learned values stay as they were for the next key-on."""
    core = _two_cycles(dict(pressure_at=0.0))
    given = core.e_learned  # what cycle 2 hands on: cycle 1's values (the sizes found there), not cycle 2's
    assert core.e_ist[M.FE.I_RESTORED] == 3
    assert core.e_ist[M.FE.I_FIRST_V] < 0 and core.e_ist[M.FE.I_FIRST_VL] < 0 and core.e_ist[M.FE.I_FIRST_P] < 0
    for i in range(dtc.N_DTC):
        assert not core.dtc.status(i) & dtc.TFTOC, hex(core.dtc.code(i))
    assert given[M.FE.L_VALID] == 1.0 and abs(given[M.FE.L_FV] - VALVE_PCT) < 0.1 * VALVE_PCT
    assert abs(given[M.FE.L_FP] - MAP_KPA) < 0.05 * MAP_KPA
