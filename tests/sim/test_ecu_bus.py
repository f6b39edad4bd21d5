"""The simulator ECU on a bus: the same suite on virtual, through a python-can-remote hub, and on vcan0.

Every frame that arrives must be the frame the offline schedule (EcuCore, checked against the plant in
test_ecu_core.py) produces, byte for byte; cycle times must match the DBC; harness frames must act; failures
(full buffers, broken buses, bad arguments) must be counted or reported, never silent.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from idlemon.firmware.core import frames as F
from idlemon.simbench import ecu as sim_ecu
from idlemon.simbench import scenarios as S

from ..buses import BusKind, drain, unique_channel

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks")]

ROOT = Path(__file__).parent.parent.parent
DB = cantools.database.load_file(str(ROOT / "dbc" / "idlemon.dbc"), strict=True)


def rows_for(n_cycles=2, duration=2.5, **kw):
    """The rows `idlemon ecu --cycles n` builds from one scenario: each cycle with seed + i."""
    base = S.from_args(duration=duration, **kw).table[0]
    out = []
    for i in range(n_cycles):
        r = base.copy()
        r[S.COL_SEED] += i
        out.append(r)
    return out


def reference_frames(rows, off_time_s, truth=True):
    core = sim_ecu.EcuCore(rows, off_time_s=off_time_s, truth=truth)
    return [(fid, data) for slot in iter(core.step, None) for fid, data in slot]


def frames_of(msgs):
    return [(m.arbitration_id, bytes(m.data)) for m in msgs if not m.is_error_frame]


def check_decodes(frames):
    """Every frame decodes with cantools; E2E frames have a right CRC and a counter that steps by one."""
    prev = {}
    for fid, data in frames:
        DB.decode_message(fid, data)
        if fid in (F.SENSOR_ID, F.STATUS_ID):
            un = F.unpack_sensors(data) if fid == F.SENSOR_ID else F.unpack_status(data)
            assert un.status == F.E2E_OK
            if fid == F.STATUS_ID:
                assert F.counter_check(prev.get(fid, -1), un.counter)[0] in (F.CNT_OK, F.CNT_INITIAL)
                prev[fid] = un.counter


def test_fast_run_arrives_complete_and_byte_identical(bus_kind: BusKind):
    rows = rows_for(2, valve_fault_at=1.0, load_pulses=[(0.5, 1.5)])
    ref = reference_frames(rows, 0.2)
    with bus_kind.open_rx() as rx, bus_kind.open_ecu() as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=False, off_time_s=0.2).start()
        assert ecu.join(timeout=60)
        got = frames_of(drain(rx, quiet_s=0.5))
    assert ecu.counters.frames_sent == len(ref) and ecu.counters.frames_failed == 0
    assert len(got) == len(ref)
    assert got == ref
    check_decodes(got)
    s = ecu.summary()
    assert s["done"] and s["frames_per_s"] > 0 and s["cycles_done"] == 2


@pytest.mark.timing
def test_realtime_cycle_times_match_the_dbc(bus_kind: BusKind):
    rows = rows_for(1, duration=3.0)
    n_slots = 300  # 1.5 s
    with bus_kind.open_rx() as rx, bus_kind.open_ecu() as bus:
        # resync_s: no schedule restart within the test, even on a loaded machine (it would shift the offsets)
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=True, max_slots=n_slots, resync_s=10.0).start()
        assert ecu.join(timeout=30)
        msgs = drain(rx, quiet_s=0.5)
    period = {m.frame_id: m.cycle_time / 1000.0 for m in DB.messages if m.cycle_time}
    for fid in (F.SENSOR_ID, F.STATUS_ID, F.TRUTH_ID):
        ts = np.array([m.timestamp for m in msgs if m.arbitration_id == fid])
        assert len(ts) == (n_slots if fid != F.STATUS_ID else n_slots // 20)
        iv = np.diff(ts)
        # the median interval is the pacing
        assert np.median(iv) == pytest.approx(period[fid], abs=max(0.001, 0.05 * period[fid])), fid
    # no drift: deadlines are t0 + k * 5 ms, never "now + 5 ms", so the offset ts[k] - k * 5 ms does not grow
    # (a drifting loop gains its per-slot overhead, ~0.1 ms, each slot: ~15 ms over 150 slots)
    ts = np.array([m.timestamp for m in msgs if m.arbitration_id == F.SENSOR_ID])
    off = ts - np.arange(len(ts)) * period[F.SENSOR_ID]
    half = len(off) // 2
    assert abs(np.median(off[half:]) - np.median(off[:half])) < 0.003
    tm = ecu.summary()["timing"]
    assert tm["n"] == n_slots - 1
    assert set(tm["period_jitter_us"]) == {"median", "p99", "max"}


def wait_for(rx, pred, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = rx.recv(timeout=0.1)
        if m is not None and pred(m):
            return m
    raise AssertionError("the expected frame did not arrive")


def test_harness_frames_act_on_the_running_ecu(bus_kind: BusKind):
    rows = rows_for(2, duration=3.0, cold=0.0)
    with bus_kind.open_rx() as rx, bus_kind.open_ecu() as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=True, off_time_s=0.2).start()
        try:
            wait_for(rx, lambda m: m.arbitration_id == F.SENSOR_ID)
            sim_ecu.send_harness(rx, 0, valve=F.CMD_ON, load=F.CMD_ON, load_nm=5.0)
            t = wait_for(rx, lambda m: m.arbitration_id == F.TRUTH_ID and F.unpack_truth(m.data).valve_fault)
            assert F.unpack_truth(t.data).load_nm == pytest.approx(5.0)
            bad = bytearray(F.pack_harness(1, pressure_cmd=F.CMD_ON)[0])
            bad[0] ^= 0xFF
            rx.send(can.Message(arbitration_id=F.HARNESS_ID, data=bad, is_extended_id=False))
            sim_ecu.send_harness(rx, 2, cycle=F.CYCLE_END)
            wait_for(rx, lambda m: m.arbitration_id == F.STATUS_ID and not F.unpack_status(m.data).ignition_on)
            st = wait_for(rx, lambda m: m.arbitration_id == F.STATUS_ID and F.unpack_status(m.data).ignition_on)
            assert F.unpack_status(st.data).operation_cycle == 2
            # the forced valve fault and the extra load carry over into the new operation cycle
            t = wait_for(rx, lambda m: m.arbitration_id == F.TRUTH_ID)
            tr = F.unpack_truth(t.data)
            assert tr.valve_fault and tr.load_nm == pytest.approx(5.0) and not tr.pressure_fault
        finally:
            ecu.stop()
    c = ecu.counters
    assert (c.harness_ok, c.harness_bad_crc, c.harness_counter_errors) == (2, 1, 1)


def test_ecu_in_another_process(bus_kind: BusKind, tmp_path):
    if not bus_kind.cli_args:
        pytest.skip("the virtual interface does not cross processes (the remote and socketcan cases do)")
    rows = rows_for(2, duration=2.5, cold=0.0, pressure_fault_at=1.0)
    ref = reference_frames(rows, 0.2)
    cmd = [
        sys.executable,
        "-m",
        "idlemon.tools.cli",
        "ecu",
        *bus_kind.cli_args,
        "--fast",
        "--duration",
        "2.5",
        "--warm",
        "--pressure-fault-at",
        "1.0",
        "--cycles",
        "2",
        "--off-time",
        "0.2",
        "--json",
        str(tmp_path / "s.json"),
    ]
    with bus_kind.open_rx() as rx:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
        got = frames_of(drain(rx, quiet_s=0.5))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["done"] and summary["send_errors"] == {}
    assert summary["sent"] == {"0x100": 1000, "0x200": 54, "0x6F8": 1000}
    assert got == ref
    assert "throughput:" in proc.stdout


def test_realtime_ecu_process_stops_on_sigterm_with_a_summary(bus_kind: BusKind, tmp_path):
    if not bus_kind.cli_args:
        pytest.skip("the virtual interface does not cross processes (the remote and socketcan cases do)")
    cmd = [
        sys.executable,
        "-m",
        "idlemon.tools.cli",
        "ecu",
        *bus_kind.cli_args,
        "--realtime",
        "--scenario",
        "fig3-faulty",
        "--json",
        str(tmp_path / "s.json"),
    ]
    with bus_kind.open_rx() as rx:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        try:
            wait_for(rx, lambda m: m.arbitration_id == F.SENSOR_ID, timeout=60)
            sim_ecu.send_harness(rx, 0, valve=F.CMD_ON)
            wait_for(rx, lambda m: m.arbitration_id == F.TRUTH_ID and F.unpack_truth(m.data).valve_fault)
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        drain(rx, quiet_s=0.2)
    assert proc.returncode == 0, err
    assert "(stopped early)" in out and "period jitter" in out
    assert "harness: valve fault on" in err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["harness_ok"] == 1 and not s["done"] and s["timing"]["n"] > 0


# --- failures: counted and reported, never silent ---


def test_full_receive_queue_is_counted_not_fatal():
    ch = unique_channel("full")
    rows = rows_for(1, duration=2.5)
    ref = reference_frames(rows, 0.2)
    with (
        can.Bus(interface="virtual", channel=ch, rx_queue_size=16) as rx,
        can.Bus(interface="virtual", channel=ch) as bus,
    ):
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=False, off_time_s=0.2, send_timeout_s=0.0)
        ecu.run()
        got = frames_of(drain(rx, quiet_s=0.05))
    c = ecu.counters
    assert c.frames_sent == 16 and c.frames_failed == len(ref) - 16
    assert got == ref[:16]
    assert any("failed" in t for _, t in c.events)
    assert ecu.summary()["send_errors"]["0x100"] > 0


class FlakyBus(can.BusABC):
    """A bus whose transmit buffer is full for every third frame, or that breaks down after n frames."""

    def __init__(self, fail_every=3, break_after=None, **kw):
        super().__init__(channel="flaky", **kw)
        self.n = 0
        self.fail_every = fail_every
        self.break_after = break_after
        self.sent = []
        self.channel_info = "flaky"

    def send(self, msg, timeout=None):
        self.n += 1
        if self.break_after is not None and self.n > self.break_after:
            raise RuntimeError("the adapter went away")
        if self.fail_every and self.n % self.fail_every == 0:
            raise can.CanOperationError("Transmit buffer full")
        self.sent.append((msg.arbitration_id, bytes(msg.data)))

    def _recv_internal(self, timeout):
        if timeout:
            time.sleep(min(timeout, 0.001))
        return None, False


def test_send_buffer_full_is_counted_per_frame_and_the_run_goes_on():
    rows = rows_for(1, duration=2.5)
    ref = reference_frames(rows, 0.2)
    with FlakyBus() as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=False, off_time_s=0.2)
        ecu.run()
    c = ecu.counters
    assert c.frames_failed == len(ref) // 3 and c.frames_sent == len(ref) - len(ref) // 3
    assert bus.sent == [f for i, f in enumerate(ref, start=1) if i % 3]
    assert ecu.done


def test_an_exception_ends_the_thread_loudly(caplog):
    rows = rows_for(1, duration=2.5)
    with FlakyBus(fail_every=0, break_after=10) as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=False).start()
        with pytest.raises(RuntimeError, match="went away"):
            ecu.join(timeout=30)
        assert "simulator ECU stopped at slot" in caplog.text  # logged even if nobody joins
        assert isinstance(ecu.error, RuntimeError) and not ecu.running
        with pytest.raises(RuntimeError, match="went away"):
            ecu.stop()


def test_cli_reports_a_bus_that_breaks(monkeypatch, capsys):
    from idlemon.tools import busargs, cli

    monkeypatch.setattr(busargs, "open_bus", lambda args, **kw: FlakyBus(fail_every=3, break_after=100))
    rc = cli.main(["ecu", "--fast", "--warm", "--duration", "2.5"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "error: RuntimeError: the adapter went away" in err
    assert "NOT SENT (buffer full / bus error): 0x" in out and "stopped early" in out


def test_cli_fast_run_and_summary(capsys):
    ch = unique_channel("cli")
    with can.Bus(interface="virtual", channel=ch) as rx:
        rc = __import__("idlemon.tools.cli", fromlist=["main"]).main(
            [
                "ecu",
                "-i",
                "virtual",
                "-c",
                ch,
                "--fast",
                "--warm",
                "--duration",
                "2.5",
                "--cycles",
                "3",
                "--off-time",
                "0.1",
                "--no-truth",
                "--json",
                "-",
            ]
        )
        got = frames_of(drain(rx, quiet_s=0.1))
    out = capsys.readouterr().out
    assert rc == 0
    assert got == reference_frames(rows_for(3, duration=2.5, cold=0.0), 0.1, truth=False)
    summary = json.loads(out[out.index("{") :])
    assert summary["cycles_done"] == 3 and summary["sent"] == {"0x100": 1500, "0x200": 78}


class StallingBus(FlakyBus):
    """Takes 0.3 s to send its 10th frame (a preempted process, a blocking driver)."""

    def send(self, msg, timeout=None):
        super().send(msg, timeout)
        if self.n == 10:
            time.sleep(0.3)


@pytest.mark.timing
def test_realtime_falling_behind_is_counted_and_the_schedule_restarts():
    rows = rows_for(1, duration=2.5)
    with StallingBus(fail_every=0) as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=True, max_slots=60)
        ecu.run()
    c, tm = ecu.counters, ecu.timing.summary()
    # the 0.3 s stall restarts the schedule once; a loaded machine may add a real stall of its own, also counted
    behind = [slot for slot, t in c.events if "behind schedule" in t]
    assert c.resyncs == len(behind) >= 1 and c.late_slots >= 1
    assert behind[0] <= 12  # the stall of the 10th frame is the first one counted
    assert tm["lateness_us"]["max"] > 250_000 and tm["period_jitter_us"]["max"] > 250_000
    assert c.slots == 60 and c.frames_failed == 0


def test_harness_command_line_reaches_a_running_ecu(hub, capsys):
    from idlemon.tools import cli

    rows = rows_for(1, duration=3.0, cold=0.0)
    with can.Bus(interface="virtual", channel=hub.channel) as rx, can.Bus(interface="remote", channel=hub.url) as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=True).start()
        try:
            wait_for(rx, lambda m: m.arbitration_id == F.SENSOR_ID)
            assert cli.main(["harness", "-i", "remote", "-c", hub.url, "--valve", "on", "--load", "4.5"]) == 0
            t = wait_for(rx, lambda m: m.arbitration_id == F.TRUTH_ID and F.unpack_truth(m.data).valve_fault)
            assert F.unpack_truth(t.data).load_nm == pytest.approx(4.5)
        finally:
            ecu.stop()
    assert ecu.counters.harness_ok == 1
    assert "sent HarnessCommand 0x6F0" in capsys.readouterr().out


@pytest.mark.timing
def test_speed_paces_faster_than_real_time():
    ch = unique_channel("speed")
    rows = rows_for(1, duration=3.0)
    with can.Bus(interface="virtual", channel=ch) as rx, can.Bus(interface="virtual", channel=ch) as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=True, speed=10.0, max_slots=400, resync_s=10.0)
        ecu.run()
        msgs = drain(rx, quiet_s=0.2)
    ts = np.array([m.timestamp for m in msgs if m.arbitration_id == F.SENSOR_ID])
    assert len(ts) == 400
    # paced (the deadline of slot 399 is t0 + 399 * 0.5 ms), and far faster than real time (which takes 2 s);
    # a median-interval check would be at the mercy of catch-up bursts on a loaded machine at 0.5 ms periods
    assert 0.19 <= ts[-1] - ts[0] < 1.5  # (the first frame may itself be a little late)
    assert ecu.timing.summary()["period_us"] == pytest.approx(500.0)
    with pytest.raises(sim_ecu.ConfigError, match="speed"):
        sim_ecu.SimulatorEcu(bus, rows, speed=0.0)
