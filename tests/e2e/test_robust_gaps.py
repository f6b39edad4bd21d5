"""Gaps, stalls, a simulator restart and clock jumps (MonitorCore with explicit now_ms, and the sim clock host).

U0100 is due 2.25 s into a silence: the supervision's timeout (1.25 s, detectors frozen, test failing) plus the
DTC memory's fail debounce for U0100 (1.0 s). No gap may become a P0106/P0507, and a fault after the gap must be
detected as in the uninterrupted stream.
"""

from __future__ import annotations

import time

import can
import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import robustness as R
from idlemon.simbench.ecu import SimulatorEcu

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

FAULTY = R.row(seed=2, duration=22.0, valve_at=16.0, pressure_at=19.0)  # gaps from 3 s, at most 10 s long
GAP_AT = 3000
U0100_DUE_MS = 1250 + 1000


def _frames(raw, drop=lambda t, fid: False, shift=lambda t: 0):
    return [R.Frame(t + shift(t), fid, d) for t, fid, d in raw if not drop(t, fid)]


@pytest.fixture(scope="module")
def clean():
    res = R.run(R.CoreRunner(), _frames(R.stream(FAULTY)))
    assert res.first_valve_ms is not None and res.first_pressure_ms is not None
    return res


@pytest.mark.parametrize("gap_ms", [10, 50, 200, 1000, 1240, 1300, 2200, 2300, 5000, 10000])
@pytest.mark.parametrize("what", ["sensors", "all"])
def test_gap_u0100_when_due_no_false_fault_and_detection_after(clean, gap_ms, what):
    ids = (F.SENSOR_ID,) if what == "sensors" else (F.SENSOR_ID, F.STATUS_ID)
    frames_ = _frames(R.stream(FAULTY), drop=lambda t, fid: GAP_AT <= t < GAP_AT + gap_ms and fid in ids)
    runner = R.CoreRunner()
    res = R.run(runner, frames_)  # the watchdog ticks every 50 ms through the gap, as the host's does
    assert res.mismatches == []
    sup = res.supervision
    assert sup["timeouts"] == (1 if gap_ms + 5 > 1250 else 0)
    assert sup["max_gap_ms"] == max(gap_ms + 5, 5)
    u = res.dtcs["U0100"]
    if gap_ms + 5 >= U0100_DUE_MS + 50:  # + one watchdog period
        assert u & dtc.TFTOC and u & dtc.PENDING
    elif gap_ms + 5 < U0100_DUE_MS:
        assert u & R.FAULT_BITS == 0
    if gap_ms + 5 <= 1250:  # bridged: every lost frame counted (the counter wraps: the gap tells how often)
        assert sup["lost_frames"] == gap_ms // 5
    # detectors recover: the faults 9..13 s after the gap are found as in the clean stream
    assert abs(res.first_valve_ms - clean.first_valve_ms) <= 50
    assert abs(res.first_pressure_ms - clean.first_pressure_ms) <= 10
    flags = res.dtcs
    assert flags["P0507"] & dtc.PENDING and flags["P0106"] & dtc.PENDING


def test_healthy_gaps_raise_no_fault_dtc():
    raw = R.stream(R.row(seed=6, duration=20.0))
    gaps = [(2000, 10), (3000, 300), (5000, 1300), (8000, 2600), (13000, 5000)]
    frames_ = _frames(raw, drop=lambda t, fid: fid == F.SENSOR_ID and any(a <= t < a + d for a, d in gaps))
    runner = R.CoreRunner()
    res = R.run(runner, frames_)
    assert res.mismatches == []
    assert res.supervision["timeouts"] == 3
    assert R.false_dtcs(runner.core.dtc, ("P0106", "P0507")) == []
    assert runner.core.dtc.status(dtc.LOST_COMM) & dtc.PENDING


@pytest.mark.parametrize("jump_ms", [60_000, 10_000, -4000, -10_000, -100_000])
def test_clock_jump_no_false_dtc_detection_and_u0100_still_work(clean, jump_ms):
    """The clock steps by jump_ms at 3 s while frames keep coming in sequence (no watchdog tick across it: no
    wall time passed). Afterwards the detectors still work, and a real silence still sets U0100, also when the
    step made the clock negative."""
    shift = lambda t: jump_ms if t >= GAP_AT else 0  # noqa: E731
    frames_ = _frames(R.stream(FAULTY), shift=shift)
    runner = R.CoreRunner()
    res = R.run(runner, frames_, watchdog_ms=10**12)
    assert res.mismatches == []
    assert res.dtcs["U0100"] & R.FAULT_BITS == 0
    assert abs(res.first_valve_ms - jump_ms - clean.first_valve_ms) <= 50
    assert abs(res.first_pressure_ms - jump_ms - clean.first_pressure_ms) <= 10
    # then the sender stops mid-cycle, after the jump
    cut = [f for f in frames_ if f.t_ms < 10_000 + jump_ms]
    runner = R.CoreRunner()
    R.run(runner, cut, watchdog_ms=10**12)
    last = cut[-1].t_ms
    for t in range(last + 50, last + U0100_DUE_MS + 100, 50):
        runner.tick(t)
    assert runner.core.sup[SV.S_TIMED_OUT] == 1
    assert runner.core.dtc.status(dtc.LOST_COMM) & dtc.TF
    assert R.false_dtcs(runner.core.dtc, ("P0106", "P0507")) == []


def test_simulator_restart_mid_cycle_counters_restart():
    """The simulator ECU restarts 6 s into a cycle (its counters and time since start restart, same cycle
    number) after 300 ms of silence; a fault 6 s after the restart is detected."""
    first = [f for f in R.stream(R.row(seed=3, duration=20.0)) if f[0] < 6000]
    second = R.stream(R.row(seed=8, duration=14.0, valve_at=6.0, pressure_at=9.0))
    frames_ = _frames(first) + [R.Frame(t + 6300, fid, d) for t, fid, d in second]
    runner = R.CoreRunner()
    res = R.run(runner, frames_)
    assert res.mismatches == []
    sup = res.supervision
    assert sup["timeouts"] == 0 and sup["late"] + sup["resyncs"] >= 1  # the 300 ms gap is seen
    assert res.dtcs["U0100"] & R.FAULT_BITS == 0
    assert res.first_valve_ms is not None and res.first_valve_ms - 6300 - 6000 < 2000
    assert res.first_pressure_ms is not None and res.first_pressure_ms - 6300 - 9000 < 100
    assert runner.core.dtc.status(dtc.VALVE) & dtc.PENDING and runner.core.dtc.status(dtc.PRESSURE) & dtc.PENDING


def test_sim_clock_host_stalled_simulator_gets_u0100_only():
    """clock="sim" on a virtual bus: the simulator sends 3 s of a cycle and stops (no ignition off); the
    watchdog moves simulated time at wall speed after the timeout: U0100 only, no fault DTC."""
    ch = unique_channel("gap")
    ecu_bus, mon_bus = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    mon = MonitorEcu(mon_bus, clock="sim", serve_obd=False, tick_s=0.02).start()
    try:
        SimulatorEcu(ecu_bus, [R.row(seed=1, duration=20.0)], realtime=False, max_slots=600).run()
        deadline = time.monotonic() + 10
        while not mon.status()["dtcs"]["U0100"] & dtc.TF and time.monotonic() < deadline:
            time.sleep(0.05)
        st = mon.status()
    finally:
        mon.stop()
        ecu_bus.shutdown()
        mon_bus.shutdown()
    assert st["dtcs"]["U0100"] & (dtc.TF | dtc.PENDING) == dtc.TF | dtc.PENDING
    assert st["dtcs"]["P0507"] & R.FAULT_BITS == 0 and st["dtcs"]["P0106"] & R.FAULT_BITS == 0
    assert st["supervision"]["timeouts"] == 1 and st["supervision"]["used"] == 600


def test_frames_lost_before_a_range_flagged_frame_are_counted():
    st, cal = SV.init(), SV.make_cal()
    SV.step_frame(st, cal, 0, SV.E2E_OK, 0, 0)
    assert SV.step_frame(st, cal, 15, SV.E2E_OK, 3, 1) == SV.V_REJ_RANGE  # 1 and 2 lost, 3 saturated
    assert SV.step_frame(st, cal, 20, SV.E2E_OK, 4, 0) == SV.V_USE
    assert SV.counters(st)["lost_frames"] == 2 and st[SV.S_TICK] == 4
