"""The simulator ECU's frame schedule (EcuCore) offline: frames = plant samples, cycles, harness, ranges."""

from __future__ import annotations

import math
from pathlib import Path

import cantools
import numpy as np
import pytest
from idlemon.firmware.core import frames as F
from idlemon.simbench import ecu as sim_ecu
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError

DB = cantools.database.load_file(str(Path(__file__).parent.parent.parent / "dbc" / "idlemon.dbc"), strict=True)


def short_row(duration=3.0, **kw):
    kw.setdefault("cold", 1.0)
    return S.from_args(duration=duration, **kw).table[0].copy()


def run_core(core):
    slots = []
    while (out := core.step()) is not None:
        slots.append(out)
    return slots


def decode_all(slots, fid):
    return [DB.decode_message(f, d, decode_choices=False) for s in slots for f, d in s if f == fid]


def test_every_frame_decodes_to_the_plant_sample_within_one_quantisation_step():
    row = short_row(4.0, valve_fault_at=1.0, pressure_fault_at=2.0, load_pulses=[(0.5, 3.0)])
    slots = run_core(sim_ecu.EcuCore([row], off_time_s=0.2))
    ref = plant.Simulator(row).advance(800)
    sens = decode_all(slots, F.SENSOR_ID)
    truth = decode_all(slots, F.TRUTH_ID)
    assert len(sens) == len(truth) == 800
    for key, sig, step in (
        ("y1", "ManifoldPressure", 0.01),
        ("y2", "EngineSpeed", 0.25),
        ("theta", "IacCommand", 0.001),
    ):
        got = np.array([d[sig] for d in sens])
        assert np.max(np.abs(got - ref[key])) <= 0.5 * step + 1e-9, sig
    for key, sig in (("tfd", "TfdTrue"), ("load", "LoadTorque")):
        got = np.array([d[sig] for d in truth])
        assert np.max(np.abs(got - ref[key])) <= 0.005 + 1e-9, sig
    assert [d["SampleIndex"] for d in truth] == list(range(800))
    t = ref["t"]
    assert [d["ValveFaultActive"] for d in truth] == list((t >= 1.0).astype(int))
    assert [d["PressureFaultActive"] for d in truth] == list((t >= 2.0).astype(int))
    assert [d["LoadActive"] for d in truth] == list(((t >= 0.5) & (t < 3.0)).astype(int))


def test_block_size_does_not_change_a_single_byte():
    row = short_row(2.5, valve_fault_at=0.7)
    a = run_core(sim_ecu.EcuCore([row, row], off_time_s=0.3, block=1))
    b = run_core(sim_ecu.EcuCore([row, row], off_time_s=0.3, block=37))
    assert a == b


def test_schedule_counters_and_checksums_over_cycles():
    rows = [short_row(3.0, seed=1), short_row(2.5, seed=2, cold=0.0)]
    core = sim_ecu.EcuCore(rows, off_time_s=0.5, first_cycle=41)
    slots = run_core(core)
    on1, off, on2 = 600, 100, 500
    assert len(slots) == core.total_slots == on1 + off + on2 + off
    sensor_slots = [i for i, s in enumerate(slots) if any(f == F.SENSOR_ID for f, _ in s)]
    status_slots = [i for i, s in enumerate(slots) if any(f == F.STATUS_ID for f, _ in s)]
    c2 = on1 + off
    assert sensor_slots == list(range(on1)) + list(range(c2, c2 + on2))
    # every 100 ms (20 slots), on and off alike, restarting with each phase
    phases = [(0, on1), (on1, off), (c2, on2), (c2 + on2, off)]
    assert status_slots == [a + i for a, n in phases for i in range(0, n, 20)]
    stats = [F.unpack_status(d) for s in slots for f, d in s if f == F.STATUS_ID]
    assert all(x.status == F.E2E_OK for x in stats)
    assert [x.counter for x in stats] == [i % 16 for i in range(len(stats))]
    assert [(x.ignition_on, x.operation_cycle) for x in stats] == (
        [(True, 41)] * 30 + [(False, 41)] * 5 + [(True, 42)] * 25 + [(False, 42)] * 5
    )
    on = [x for x in stats if x.ignition_on]
    assert [x.time_since_start_s for x in on] == pytest.approx(
        [0.1 * i for i in range(30)] + [0.1 * i for i in range(25)]
    )
    assert all(x.engine_running and not x.engine_stalled for x in on)
    assert not any(x.engine_running for x in stats if not x.ignition_on)
    # coolant: cold start 20 C warming over 60 s, warm start 90 C
    assert on[0].coolant_c == pytest.approx(20.0)
    assert on[29].coolant_c == pytest.approx(20.0 + 70 * 2.9 / 60, abs=0.06)
    assert on[30].coolant_c == pytest.approx(90.0)
    sens = [F.unpack_sensors(d) for s in slots for f, d in s if f == F.SENSOR_ID]
    assert all(x.status == F.E2E_OK and x.range_flags == 0 for x in sens)
    # the sensor counter restarts at 0 with each ignition on, +1 per frame otherwise
    assert [x.counter for x in sens] == [i % 16 for i in range(on1)] + [i % 16 for i in range(on2)]
    c = core.counters
    assert (c.cycles_started, c.cycles_done, c.samples, c.slots) == (2, 2, on1 + on2, len(slots))
    assert c.range_events == {} and c.stalls == 0


def test_each_cycle_gets_its_own_plant_and_status_order():
    rows = [short_row(2.5, seed=5), short_row(2.5, seed=6)]
    slots = run_core(sim_ecu.EcuCore(rows, off_time_s=0.1))
    # at the first slot of a cycle the status frame (ignition on) comes before the first sensor frame
    assert [f for f, _ in slots[0]] == [F.STATUS_ID, F.SENSOR_ID, F.TRUTH_ID]
    assert [f for f, _ in slots[520]] == [F.STATUS_ID, F.SENSOR_ID, F.TRUTH_ID]
    assert [f for f, _ in slots[500]] == [F.STATUS_ID]
    assert [f for f, _ in slots[501]] == []
    a = [d for s in slots[:500] for f, d in s if f == F.SENSOR_ID]
    b = [d for s in slots[520:1020] for f, d in s if f == F.SENSOR_ID]
    assert len(a) == len(b) == 500 and a != b  # different seeds, different noise


def test_no_truth():
    slots = run_core(sim_ecu.EcuCore([short_row(2.5)], truth=False))
    assert all(f != F.TRUTH_ID for s in slots for f, _ in s)


def harness(core, counter=[0], **kw):  # noqa: B006 - a rolling counter shared by the calls of one test run
    data, flags = F.pack_harness(counter[0], **kw)
    counter[0] = (counter[0] + 1) % 16
    assert flags == 0
    return core.harness(data)


def step_n(core, n):
    return [core.step() for _ in range(n)]


def truth_of(slot):
    return next(F.unpack_truth(d) for f, d in slot if f == F.TRUTH_ID)


def sens_of(slot):
    return next(F.unpack_sensors(d) for f, d in slot if f == F.SENSOR_ID)


def test_harness_faults_load_release_and_persistence_across_cycles():
    row = short_row(3.0, valve_fault_at=2.0, cold=0.0)
    core = sim_ecu.EcuCore([row, row], off_time_s=0.2)
    step_n(core, 100)
    assert harness(core, valve_cmd=F.CMD_ON, pressure_cmd=F.CMD_ON, load_cmd=F.CMD_ON, load_nm=7.5)
    s = step_n(core, 200)
    t0 = truth_of(s[0])
    assert t0.valve_fault and t0.pressure_fault and t0.load_active and t0.load_nm == pytest.approx(7.5)
    y1_before = np.mean([sens_of(x).map_kpa for x in s[-50:]])
    assert harness(core, pressure_cmd=F.CMD_OFF, load_cmd=F.CMD_OFF)
    s = step_n(core, 20)
    t1 = truth_of(s[0])
    assert t1.valve_fault and not t1.pressure_fault and not t1.load_active
    assert np.mean([sens_of(x).map_kpa for x in s]) < y1_before - 1.0  # the 1.797 kPa bias is gone
    assert harness(core, valve_cmd=F.CMD_OFF)
    assert not truth_of(core.step()).valve_fault
    # the forced valve-off state outlives the ignition-off phase: the scenario's 2.0 s onset is overridden
    rest = run_core(core)
    truths = [F.unpack_truth(d) for s in rest for f, d in s if f == F.TRUTH_ID]
    assert len(truths) == (600 - 321) + 600 and not any(t.valve_fault for t in truths)
    c = core.counters
    assert c.harness_ok == 3 and c.harness_bad_crc == 0


def test_release_returns_to_the_scenario_and_a_forced_fault_starts_the_next_cycle():
    row = short_row(2.5, valve_fault_at=1.0, cold=0.0)
    core = sim_ecu.EcuCore([row, row], off_time_s=0.1)
    step_n(core, 10)
    harness(core, valve_cmd=F.CMD_RELEASE)  # nothing forced: still the scenario
    s = step_n(core, 490)
    assert [truth_of(x).valve_fault for x in s] == [k >= 200 for k in range(10, 500)]
    harness(core, pressure_cmd=F.CMD_ON)  # during the off phase: applies to the next cycle from t = 0
    s = run_core(core)
    truths = [F.unpack_truth(d) for x in s for f, d in x if f == F.TRUTH_ID]
    assert truths[0].sample_index == 0 and all(t.pressure_fault for t in truths)


def test_end_cycle_command():
    core = sim_ecu.EcuCore([short_row(3.0), short_row(3.0)], off_time_s=0.2)
    step_n(core, 50)
    harness(core, cycle_cmd=F.CYCLE_END)
    s = core.step()
    st = next(F.unpack_status(d) for f, d in s if f == F.STATUS_ID)
    assert not st.ignition_on and [f for f, _ in s] == [F.STATUS_ID]
    rest = run_core(core)
    assert len(rest) == 39 + 600 + 40
    assert core.counters.cycles_done == 2


def test_bad_harness_frames_are_counted_and_ignored():
    row = short_row(2.5, cold=0.0)
    core = sim_ecu.EcuCore([row])
    step_n(core, 5)
    good, _ = F.pack_harness(0, valve_cmd=F.CMD_ON)
    bad = bytearray(good)
    bad[2] ^= 0x01
    assert not core.harness(bytes(bad))
    assert not core.harness(good[:7])
    assert not truth_of(core.step()).valve_fault
    assert core.harness(F.pack_harness(5, load_cmd=F.CMD_RELEASE, cycle_cmd=3)[0])  # reserved values
    assert core.harness(F.pack_harness(5)[0])  # repeated counter: applied, counted
    c = core.counters
    assert (
        c.harness_bad_crc,
        c.harness_bad_dlc,
        c.harness_bad_cmd,
        c.harness_counter_errors,
        c.harness_ok,
    ) == (1, 1, 1, 1, 2)
    assert core.step() is not None and core.counters.events


class FakeSim:
    """Stands in for plant.Simulator: returns chosen samples, to drive the ECU outside the plant's ranges."""

    values = {}

    def __init__(self, row):
        self.row = np.array(row, dtype=np.float64)
        self.k = 0

    @property
    def t(self):
        return self.k * 0.005

    @property
    def stalled(self):
        return False

    def advance(self, n):
        t = (self.k + np.arange(n)) * 0.005
        self.k += n
        base = {
            "y1": 22.0,
            "y2": 800.0,
            "theta": 5.0,
            "tfd": 0.0,
            "load": 0.0,
            "n": 800.0,
            "pm": 22.0,
            "tm": 298.0,
        }
        base.update(self.values)
        return {"t": t, **{k: np.full(n, v, dtype=np.float64) for k, v in base.items()}}

    def set_valve_fault(self, on):
        self.row[S.COL_T_VALVE] = self.t if on else math.inf

    def set_pressure_fault(self, on):
        self.row[S.COL_T_PRESS] = self.t if on else math.inf

    def set_load(self, nm):
        self.row[S.COL_EXTRA_LOAD] = nm


@pytest.mark.parametrize(
    ("values", "key", "flag", "signal", "sent"),
    [
        ({"y1": 151.0}, "map", F.SENS_MAP_RANGE, "ManifoldPressure", 150.0),
        ({"y2": -900.0}, "speed", F.SENS_SPEED_RANGE, "EngineSpeed", -500.0),
        ({"theta": math.nan}, "iac", F.SENS_IAC_RANGE, "IacCommand", 0.0),
    ],
)
def test_out_of_range_samples_are_sent_saturated_flagged_and_counted(
    monkeypatch, values, key, flag, signal, sent
):
    monkeypatch.setattr(FakeSim, "values", values)
    monkeypatch.setattr(sim_ecu.plant, "Simulator", FakeSim)
    core = sim_ecu.EcuCore([short_row(2.1)], off_time_s=0.1)
    slots = run_core(core)
    frames = [d for s in slots for f, d in s if f == F.SENSOR_ID]
    assert len(frames) == 420
    for d in frames:
        assert F.unpack_sensors(d).range_flags == flag
        assert DB.decode_message(F.SENSOR_ID, d, decode_choices=False)[signal] == pytest.approx(sent)
    assert core.counters.range_events == {key: 420}
    assert any("outside the DBC range" in t for _, t in core.counters.events)
    assert len(core.counters.events) <= sim_ecu.MAX_EVENTS


def test_truth_and_status_saturation_are_counted(monkeypatch):
    monkeypatch.setattr(FakeSim, "values", {"tfd": 500.0})
    monkeypatch.setattr(sim_ecu.plant, "Simulator", FakeSim)
    core = sim_ecu.EcuCore([short_row(2.1)], off_time_s=0.1)
    run_core(core)
    assert core.counters.range_events == {"truth": 420}


def test_stall_is_reported(monkeypatch):
    monkeypatch.setattr(FakeSim, "values", {"n": 150.0, "y2": 150.0})
    monkeypatch.setattr(sim_ecu.plant, "Simulator", FakeSim)
    core = sim_ecu.EcuCore([short_row(2.1)], off_time_s=0.1)
    slots = run_core(core)
    st = [F.unpack_status(d) for s in slots for f, d in s if f == F.STATUS_ID]
    assert st[0].ignition_on and not st[0].engine_running and st[0].engine_stalled
    assert core.counters.stalls == 1 and any("stalled" in t for _, t in core.counters.events)


def test_coolant_model():
    assert sim_ecu.coolant_c(1.0, 0.0) == pytest.approx(20.0)
    assert sim_ecu.coolant_c(1.0, 30.0) == pytest.approx(55.0)
    assert sim_ecu.coolant_c(1.0, 60.0) == pytest.approx(90.0) == sim_ecu.coolant_c(1.0, 600.0)
    assert sim_ecu.coolant_c(0.0, 0.0) == pytest.approx(90.0)
    assert sim_ecu.coolant_c(0.5, 0.0) == pytest.approx(55.0)


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"off_time_s": 0.05}, "off-time"), ({"off_time_s": math.nan}, "off-time"), ({"block": 0}, "block")],
)
def test_bad_configuration(kw, field):
    with pytest.raises(ConfigError) as exc:
        sim_ecu.EcuCore([short_row(2.1)], **kw)
    assert exc.value.field == field
    with pytest.raises(ConfigError, match="cycles"):
        sim_ecu.EcuCore([])
