"""Bad frames mixed into a healthy stream: every frame gets the verdict of its kind, the counters add up, no false
DTC, and a fault after the garbage is detected as in the clean stream (simbench/robustness.py has the mutators).
"""

from __future__ import annotations

import time

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc
from idlemon.firmware.core import frames as F
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import robustness as R

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

HEALTHY = R.row(seed=11, duration=6.0)
FAULTY = R.row(seed=4, duration=16.0, valve_at=9.0, pressure_at=13.0)  # garbage during the first 7 s
NO_REPLAY = tuple(k for k in R.KINDS if k != "replay")


def _check(res, fz, runner):
    assert res.crashes == 0
    assert res.mismatches == [], res.mismatches[:10]
    assert R.counter_problems(res, fz.tried) == []
    assert R.false_dtcs(runner.core.dtc) == []


@settings(max_examples=25, deadline=None)
@given(seed=hst.integers(0, 2**32), rate=hst.sampled_from([0.05, 0.3, 1.0, 3.0]),
       kinds=hst.sets(hst.sampled_from(R.KINDS), min_size=1).map(sorted))  # fmt: skip
def test_any_mix_of_bad_frames_is_counted_by_reason_and_raises_no_dtc(seed, rate, kinds):
    fz = R.Fuzzer(seed, rate=rate, kinds=kinds)
    runner = R.CoreRunner()
    res = R.run(runner, fz.mix(R.stream(HEALTHY)))
    _check(res, fz, runner)
    assert sum(fz.tried.values()) > 0


def test_healthy_tests_complete_under_garbage_so_no_false_dtc_is_not_vacuous():
    fz = R.Fuzzer(3, rate=1.0, kinds=NO_REPLAY)
    runner = R.CoreRunner()
    res = R.run(runner, fz.mix(R.stream(HEALTHY)))
    _check(res, fz, runner)
    for i in (dtc.VALVE, dtc.PRESSURE):  # both tests ran to completion in this cycle, and passed
        assert runner.core.dtc.status(i) & (dtc.TNCTOC | dtc.TNCSLC) == 0
    assert min(fz.tried[k] for k in NO_REPLAY) > 50


def test_every_kind_through_the_host_receive_path():
    fz = R.Fuzzer(5, rate=1.0)
    runner = R.HostRunner()
    res = R.run(runner, fz.mix(R.stream(HEALTHY)))
    _check(res, fz, runner)
    assert min(fz.tried.values()) > 50
    assert runner.ecu.errors == 0


@pytest.mark.parametrize("kinds", [R.KINDS, NO_REPLAY], ids=["all", "no-replay"])
def test_fault_after_garbage_detected_as_in_the_clean_stream(kinds):
    frames_ = R.stream(FAULTY)
    clean = R.run(R.CoreRunner(), R.Fuzzer(0, rate=0.0).mix(frames_))
    assert clean.first_valve_ms is not None and clean.first_pressure_ms is not None
    for seed in range(3):
        fz = R.Fuzzer(seed, rate=0.5, kinds=kinds)
        runner = R.CoreRunner()
        res = R.run(runner, fz.mix(frames_, 0, 7000))
        assert res.mismatches == [] and R.counter_problems(res, fz.tried) == []
        # the detectors restart after each replayed frame (a counter jump): the valve alarm may move by a few
        # frames; the pressure alarm is a one-frame jump test
        assert abs(res.first_valve_ms - clean.first_valve_ms) <= 50
        assert abs(res.first_pressure_ms - clean.first_pressure_ms) <= 10
        flags = R.dtc_flags(runner.core.dtc)
        assert flags["P0507"] & dtc.PENDING and flags["P0106"] & dtc.PENDING and not flags["U0100"] & 0x0F


def test_fuzzed_stream_through_monitor_ecu_on_a_virtual_bus():
    fz = R.Fuzzer(9, rate=1.0)
    frames_ = fz.mix(R.stream(HEALTHY))
    ch = unique_channel("robust")
    # the sender keeps the stream's timestamps (simulated time), the monitor runs on the bus clock
    tx = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
    rx = can.Bus(interface="virtual", channel=ch)
    mon = MonitorEcu(rx, clock="bus", serve_obd=False).start()
    try:
        for fr in frames_:
            tx.send(fr.message())
        n_sensor = sum(1 for f in frames_ if f.fid == F.SENSOR_ID and f.kind not in R.HOST_ONLY_KINDS)
        mon.wait_received(n_sensor)
        time.sleep(0.1)
        st = mon.status()
    finally:
        mon.stop()
        tx.shutdown()
        rx.shutdown()
    sup = st["supervision"]
    assert sup["rx"] == n_sensor
    assert sup["rx"] == sup["used"] + sup["wrong_dlc"] + sup["wrong_crc"] + sup["repeated"] + sup["out_of_range"]
    for kind, name in (("dlc", "wrong_dlc"), ("crc", "wrong_crc"), ("repeat", "repeated"), ("range", "out_of_range")):
        assert sup[name] == fz.tried[kind] > 0
    assert st["other_frames"] == sum(fz.tried[k] for k in R.HOST_ONLY_KINDS)
    assert st["status_frames_bad"] == fz.tried["status_bad"]
    assert st["host_errors"] == 0
    assert all(v & R.FAULT_BITS == 0 for v in st["dtcs"].values()), st["dtcs"]


def test_sim_clock_host_is_not_moved_by_bad_frames():
    """clock="sim" counts 5 ms per sensor frame and 100 ms per status frame: bad and repeated frames must not
    count, or garbage runs the clock ahead (false late frames, gaps, and a step back at each status frame)."""
    raw = R.stream(HEALTHY)
    expected_s = max(t for t, _, _ in raw) / 1000.0
    for rate in (0.0, 3.0):
        ecu = MonitorEcu(R._NullBus(), clock="sim", serve_obd=False)
        for fr in R.Fuzzer(2, rate=rate, kinds=NO_REPLAY).mix(raw):
            ecu.on_message_received(fr.message())
        st = ecu.status()
        assert abs(ecu.sim_time_s - expected_s) <= 0.2, (rate, ecu.sim_time_s, expected_s)
        assert st["supervision"]["max_gap_ms"] <= 100 and st["supervision"]["timeouts"] == 0
        assert all(v & R.FAULT_BITS == 0 for v in st["dtcs"].values())


def test_one_valid_frame_with_a_map_spike_sets_no_p0106():
    """A valid-CRC, next-counter frame whose MAP is 3 kPa too high, once (a 5 ms sensor glitch that E2E cannot
    see): the jump test takes the step in and the step out, the pressure decision is on for 1-2 frames, less than
    the 20 ms fail debounce (calibration dtc.fail_ms_pressure)."""
    out = []
    for t, fid, d in R.stream(HEALTHY):
        if fid == F.SENSOR_ID and t == 4000:
            _, c, _, m, s, i = F.unpack_sensors_raw(d)
            d = F.pack_sensors_raw(c, 0, m + 300, s, i)
        out.append(R.Frame(t, fid, d))
    runner = R.CoreRunner()
    R.run(runner, out)
    assert R.false_dtcs(runner.core.dtc) == []
