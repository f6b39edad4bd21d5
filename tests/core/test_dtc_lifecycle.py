"""DTC memory life cycle over simulated operation cycles (firmware_py/core/dtc.py), status bytes hand-checked.

Status bits: 01 TF, 02 TFTOC, 04 pending, 08 confirmed, 10 TNCSLC, 20 TFSLC, 40 TNCTOC, 80 WIR (MIL).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE

FREEZE = dict(map_kpa=22.46, rpm=800.0, speed_kph=0.0, iac_pct=4.93, coolant_c=85.0)
CYCLE_MS = 3000  # reports every 5 ms for 3 s: longer than every pass/fail debounce time


@pytest.fixture(scope="module")
def cal():
    return dtc.make_cal(TABLE)


def run_cycle(st, failing=(), tested=(0, 1, 2), warm_up=True, t0=0):
    """One operation cycle: every tested entry reports each 5 ms, failing ones report failed."""
    dtc.operation_cycle_start(st)
    for t in range(t0, t0 + CYCLE_MS, 5):
        for i in tested:
            dtc.report(st, i, i in failing, t, **FREEZE)
    return dtc.operation_cycle_end(st, warm_up)


def statuses(st):
    return [st.status(i) for i in range(dtc.N_DTC)]


def test_fresh_memory_is_not_completed(cal):
    st = dtc.init(cal)
    assert statuses(st) == [0x50, 0x50, 0x50, 0x50]
    assert dtc.codes_with(st, dtc.CONFIRMED) == [] and dtc.permanent_codes(st) == []
    assert [dtc.dtc_to_str(st.code(i)) for i in range(dtc.N_DTC)] == ["P0507", "P0106", "U0100", "P0506"]


def test_two_trip_confirmation_mil_off_and_aging(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    assert st.status(dtc.VALVE) == 0x50
    ev = dtc.report(st, dtc.VALVE, True, 10, **FREEZE)
    assert ev == dtc.EV_FAILED | dtc.EV_PENDING
    assert st.status(dtc.VALVE) == 0x27  # TF TFTOC pending TFSLC
    dtc.operation_cycle_end(st, True)
    assert st.status(dtc.VALVE) == 0x27 and dtc.codes_with(st, dtc.CONFIRMED) == []
    assert dtc.codes_with(st, dtc.PENDING) == [0x0507]

    dtc.operation_cycle_start(st)
    assert st.status(dtc.VALVE) == 0x65  # TFTOC cleared, TNCTOC set
    ev = dtc.report(st, dtc.VALVE, True, 20, **FREEZE)
    assert ev & dtc.EV_CONFIRMED and ev & dtc.EV_MIL_ON
    assert st.status(dtc.VALVE) == 0xAF
    assert dtc.mil_on(st) and dtc.permanent_codes(st) == [0x0507]
    dtc.operation_cycle_end(st, True)

    # three passing cycles: pending drops after the first, MIL off after the third
    run_cycle(st, failing=())
    assert st.status(dtc.VALVE) == 0xA8 and dtc.mil_on(st)
    run_cycle(st)
    assert st.status(dtc.VALVE) == 0xA8
    ev = run_cycle(st)
    assert ev[dtc.VALVE] & dtc.EV_MIL_OFF and ev[dtc.VALVE] & dtc.EV_PERMANENT_ERASED
    assert st.status(dtc.VALVE) == 0x28 and not dtc.mil_on(st) and dtc.permanent_codes(st) == []
    assert dtc.codes_with(st, dtc.CONFIRMED) == [0x0507]

    # aging: 40 warm-up cycles (non-warm-up cycles do not count)
    for _ in range(5):
        run_cycle(st, warm_up=False)
    for _ in range(39):
        run_cycle(st)
    assert dtc.codes_with(st, dtc.CONFIRMED) == [0x0507] and len(dtc.freeze_frames(st)) == 1
    ev = run_cycle(st)
    assert ev[dtc.VALVE] & dtc.EV_ERASED
    assert st.status(dtc.VALVE) == 0x20 and dtc.codes_with(st, dtc.CONFIRMED) == []
    assert dtc.freeze_frames(st) == []


def test_pending_only_then_passing_cycle_drops_pending_and_freeze_frame(cal):
    st = dtc.init(cal)
    run_cycle(st, failing=(dtc.PRESSURE,))
    assert st.status(dtc.PRESSURE) == 0x27 and len(dtc.freeze_frames(st)) == 1
    ev = run_cycle(st)
    assert ev[dtc.PRESSURE] & dtc.EV_ERASED
    assert st.status(dtc.PRESSURE) == 0x20
    assert dtc.codes_with(st, dtc.PENDING) == [] and dtc.freeze_frames(st) == []
    run_cycle(st, failing=(dtc.PRESSURE,))  # a new first failing cycle: pending again, not confirmed
    assert st.status(dtc.PRESSURE) == 0x27


def test_untested_cycle_keeps_the_failing_cycle_count(cal):
    st = dtc.init(cal)
    run_cycle(st, failing=(dtc.VALVE,))
    run_cycle(st, tested=(dtc.PRESSURE, dtc.LOST_COMM))  # the valve test does not run
    assert st.status(dtc.VALVE) == 0x65  # still pending, not completed this cycle
    run_cycle(st, failing=(dtc.VALVE,))
    assert st.status(dtc.VALVE) == 0xAF


def test_clear_keeps_permanent_until_the_monitor_passes_again(cal):
    st = dtc.init(cal)
    for _ in range(2):
        run_cycle(st, failing=(dtc.VALVE, dtc.PRESSURE))
    assert dtc.codes_with(st, dtc.CONFIRMED) == [0x0507, 0x0106]
    dtc.set_monitor_result(st, 0xE1, 0x80, 20.0, 0.0, 14.7)
    dtc.clear(st)
    assert statuses(st) == [0x50, 0x50, 0x50, 0x50]
    assert dtc.codes_with(st, dtc.CONFIRMED) == [] and dtc.freeze_frames(st) == []
    assert dtc.permanent_codes(st) == [0x0507, 0x0106]
    assert dtc.monitor_results(st)[0][3:] == (0, 0, 0)
    # a cycle in which only the pressure test runs and passes erases only P0106's permanent entry
    ev = run_cycle(st, tested=(dtc.PRESSURE,))
    assert ev[dtc.PRESSURE] & dtc.EV_PERMANENT_ERASED
    assert dtc.permanent_codes(st) == [0x0507]
    run_cycle(st, tested=(dtc.VALVE,), failing=(dtc.VALVE,))
    assert dtc.permanent_codes(st) == [0x0507]  # a failing cycle keeps it
    run_cycle(st)
    assert dtc.permanent_codes(st) == []


def test_time_debounce_of_lost_communication(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    for t in range(0, 1000, 100):
        assert dtc.report(st, dtc.LOST_COMM, True, 5000 + t) == dtc.EV_NONE
    assert st.status(dtc.LOST_COMM) == 0x50
    assert dtc.report(st, dtc.LOST_COMM, True, 6000) == dtc.EV_FAILED | dtc.EV_PENDING
    # passing reports must hold 1000 ms before the test counts as passed
    assert dtc.report(st, dtc.LOST_COMM, False, 6100) == dtc.EV_NONE
    assert dtc.report(st, dtc.LOST_COMM, True, 6200) == dtc.EV_NONE  # failing again restarts nothing
    assert dtc.report(st, dtc.LOST_COMM, False, 6300) == dtc.EV_NONE
    assert dtc.report(st, dtc.LOST_COMM, False, 7300) == dtc.EV_PASSED
    assert st.status(dtc.LOST_COMM) == 0x26  # failed this cycle, no longer failing now


def test_freeze_frame_stored_at_pending_and_refreshed_at_confirmation(cal):
    q = int(cal.c[dtc.PRESSURE, dtc.C_FAIL_TICKS])  # the pressure test's fail debounce, in ticks
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    dtc.report(st, dtc.PRESSURE, True, 100 - q, map_kpa=30.0, rpm=700.0, speed_kph=0, iac_pct=4.0, coolant_c=50)
    dtc.report(st, dtc.PRESSURE, True, 100, map_kpa=24.26, rpm=801.0, speed_kph=0, iac_pct=4.9, coolant_c=60)
    dtc.report(st, dtc.PRESSURE, True, 105, map_kpa=99.0, rpm=9999.0, speed_kph=0, iac_pct=50, coolant_c=0)
    dtc.operation_cycle_end(st, False)
    ff = dtc.freeze_frames(st)
    assert ff == [  # the values when the failure qualified, not before or after
        dict(index=1, code=0x0106, map_kpa=24.26, rpm=801.0, speed_kph=0, iac_pct=4.9, coolant_c=60, tick=100,
             valve_bias_pct=None, map_bias_kpa=None)  # the fault estimator's estimates: not given, not available
    ]
    dtc.operation_cycle_start(st)
    dtc.report(st, dtc.VALVE, True, 200, map_kpa=22.5, rpm=846.25, speed_kph=3, iac_pct=4.72, coolant_c=-50)
    dtc.report(st, dtc.PRESSURE, True, 300 - q, map_kpa=25.0, rpm=790.0, speed_kph=0, iac_pct=4.0, coolant_c=80)
    dtc.report(st, dtc.PRESSURE, True, 300, map_kpa=24.3, rpm=799.75, speed_kph=0, iac_pct=4.95, coolant_c=88)
    ff = dtc.freeze_frames(st)
    assert [f["code"] for f in ff] == [0x0106, 0x0507]  # storage order
    assert ff[0]["map_kpa"] == 24.3 and ff[0]["rpm"] == 799.75 and ff[0]["tick"] == 300
    assert ff[1]["coolant_c"] == -40  # saturated to the PID 05 range


def test_mode06_encoding_and_saturation(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    assert dtc.set_monitor_result(st, 0xE1, 0x80, 0.35, 0.0, 1.0) == dtc.MON_OK  # passing, P0507 not failed
    # failing while U0100 has not failed: kept as candidate (held), clipped to 65535 ms (still above 250)
    assert dtc.set_monitor_result(st, 0xE3, 0x80, 70000.0, 0.0, 250.0) == dtc.MON_SATURATED | dtc.MON_HELD
    assert dtc.set_monitor_result(st, 0xE9, 0x80, 1.0, 0.0, 2.0) == dtc.MON_UNKNOWN
    res = dtc.monitor_results(st)
    assert res[0] == (0xE1, 0x80, 0x03, 35, 0, 100)
    assert res[1] == (0xE2, 0x80, 0x03, 0, 0, 0)
    assert res[2] == (0xE3, 0x80, 0x10, 0, 0, 0)  # not qualified yet: "not completed"
    dtc.report(st, dtc.LOST_COMM, True, 0)
    dtc.report(st, dtc.LOST_COMM, True, 1000)  # U0100 qualifies: the held failing result is published
    assert dtc.monitor_results(st)[2] == (0xE3, 0x80, 0x10, 65535, 0, 250)
    # limits that do not fit the UASID, a value that clipping would turn into a pass: refused, nothing stored
    assert dtc.set_monitor_result(st, 0xE3, 0x80, 12.0, 0.0, 70000.0) == dtc.MON_REFUSED
    assert dtc.set_monitor_result(st, 0xE3, 0x80, 70000.0, 0.0, 65535.0) == dtc.MON_REFUSED
    assert dtc.set_monitor_result(st, 0xE1, 0x80, float("nan"), 0.0, 1.0) == dtc.MON_REFUSED
    assert dtc.monitor_results(st)[2] == (0xE3, 0x80, 0x10, 65535, 0, 250)
    # a value above its limit by less than one bit is encoded one bit above it: the raw verdict is the same
    assert dtc.set_monitor_result(st, 0xE1, 0x80, 1.003, 0.0, 1.0) == dtc.MON_HELD
    assert st.m[0, dtc.M_C_VALUE] == 101
    assert not dtc.limits_fit(cal, 0xE3, 0x80, 0.0, 65535.0) and dtc.limits_fit(cal, 0xE3, 0x80, 0.0, 1250.0)


def test_bad_index_is_reported_not_raised(cal):
    st = dtc.init(cal)
    assert dtc.report(st, 7, True, 0) == dtc.EV_BAD_INDEX
    assert dtc.report(st, -1, True, 0) == dtc.EV_BAD_INDEX
    assert statuses(st) == [0x50, 0x50, 0x50, 0x50]


def test_cycle_start_while_open_counts_the_interrupted_cycle(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    dtc.report(st, dtc.VALVE, True, 0)
    dtc.operation_cycle_start(st)  # power lost before ignition off: the failing cycle still counts
    dtc.report(st, dtc.VALVE, True, 10)
    assert st.status(dtc.VALVE) == 0xAF


def test_restart_inside_the_same_cycle_resumes_it(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st, cycle_id=7)
    dtc.report(st, dtc.VALVE, True, 0)
    back, status = dtc.from_image(dtc.to_image(st), cal)  # the monitor restarts during cycle 7
    assert status == dtc.IMG_OK and back.g[dtc.G_CYCLE_ID] == 7
    gen = back.generation
    ev = dtc.operation_cycle_start(back, cycle_id=7)
    assert list(ev) == [dtc.EV_RESUMED] * dtc.N_DTC and back.generation == gen
    assert back.status(dtc.VALVE) == 0x27  # still the first failing cycle: not confirmed
    dtc.report(back, dtc.VALVE, True, 10)
    assert back.status(dtc.VALVE) == 0x27
    dtc.operation_cycle_start(back, cycle_id=8)  # a new cycle (ignition-off frame missed): the old one counted
    dtc.report(back, dtc.VALVE, True, 20)
    assert back.status(dtc.VALVE) == 0xAF
    dtc.operation_cycle_end(back, True)
    assert back.g[dtc.G_CYCLE_ID] == dtc.NO_CYCLE_ID
    dtc.operation_cycle_start(back, cycle_id=8)  # same number after a proper end: a new cycle, not a resume
    assert back.status(dtc.VALVE) == 0xED


def test_generation_moves_only_with_persistent_changes(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    g = st.generation
    for t in range(0, 100, 5):
        dtc.report(st, dtc.PRESSURE, True, t)
    assert st.generation == g + 1
    dtc.set_monitor_result(st, 0xE2, 0x80, 1.0, 0.0, 2.0)
    assert st.generation == g + 1


@settings(max_examples=60, deadline=None)
@given(
    hst.lists(hst.tuples(hst.integers(0, 3), hst.integers(0, dtc.N_DTC - 1), hst.booleans(), hst.integers(0, 2000)),
              max_size=60)
)
def test_jitted_kernels_match_the_python_reference(ops):
    """The numba kernels and their plain-Python bodies agree on random operation sequences."""
    cal = dtc.make_cal(TABLE)
    a, b = dtc.init(cal), dtc.init(cal)
    tick = 0
    for kind, idx, flag, dt in ops:
        tick += dt
        if kind <= 1:
            ra = dtc._report_k(a.d, a.g, cal.c, idx, flag, tick, 22.0, 800.0, 0.0, 4.9, 80.0, 0.1, 1.8)
            rb = dtc._report_k.py_func(b.d, b.g, cal.c, idx, flag, tick, 22.0, 800.0, 0.0, 4.9, 80.0, 0.1, 1.8)
            assert ra == rb
        elif kind == 2:
            ea, eb = np.zeros(dtc.N_DTC, np.int64), np.zeros(dtc.N_DTC, np.int64)
            dtc._cycle_end_k(a.d, a.g, cal.c, flag, ea)
            dtc._cycle_end_k.py_func(b.d, b.g, cal.c, flag, eb)
            assert (ea == eb).all()
        else:
            dtc._cycle_start_k(a.d, a.g)
            dtc._cycle_start_k.py_func(b.d, b.g)
        assert (a.d == b.d).all() and (a.g == b.g).all()
