"""Fault size and sign as scenario parameters: the row, the CLI options, the TOML keys and the harness frame."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import frames as F
from idlemon.simbench import ecu as sim_ecu
from idlemon.simbench import params as P
from idlemon.simbench import plant, runio
from idlemon.simbench import scenario_file as SF
from idlemon.simbench import scenarios as S
from idlemon.tools.cli import main

from idlemon.errors import ConfigError


def test_default_sizes_are_the_papers_and_every_named_scenario_is_unchanged():
    row = S.from_args().table[0]
    assert (row[S.COL_F_VALVE], row[S.COL_F_PRESS]) == (P.F_VALVE, P.F_PRESS) == (0.219, 1.797)
    for name in S.NAMED:
        r = S.named(name).table[0]
        assert (r[S.COL_F_VALVE], r[S.COL_F_PRESS]) == (0.219, 1.797), name


def test_sizes_are_signed_and_validated_by_name():
    row = S.from_args(valve_fault_size=-0.1, pressure_fault_size=-0.9).table[0]
    assert (row[S.COL_F_VALVE], row[S.COL_F_PRESS]) == (-0.1, -0.9)
    with pytest.raises(ConfigError) as exc:
        S.from_args(valve_fault_size=7.0)
    assert exc.value.field == "valve_fault_size"
    with pytest.raises(ConfigError) as exc:
        S.from_args(pressure_fault_size=-25.0)
    assert exc.value.field == "pressure_fault_size"


def _settled_shift(out):
    b = runio.load_npz(out)
    t, th, y1 = b.t, b.theta[0], b.y1[0]
    before, after = (t >= 2.5) & (t < 4.0), t >= 20.0
    return th[after].mean() - th[before].mean(), y1[after].mean() - y1[before].mean(), b.table[0]


@pytest.mark.parametrize("size", [-0.3, 0.15])
def test_cli_valve_size_reaches_the_plant_with_its_sign(tmp_path, size):
    out = tmp_path / "v.npz"
    assert main(["sim", "--warm", "--noise", "0", "--duration", "25", "--valve-fault-at", "4",
                 "--valve-fault-size", str(size), "--out", str(out)]) == 0  # fmt: skip
    d_theta, _, row = _settled_shift(out)
    assert row[S.COL_F_VALVE] == size
    # the idle speed controller closes the loop: the command moves by minus the valve's bias
    assert d_theta == pytest.approx(-size, rel=0.1)


def test_cli_pressure_size_reads_on_the_map_sensor(tmp_path):
    out = tmp_path / "p.npz"
    assert main(["sim", "--warm", "--noise", "0", "--duration", "25", "--pressure-fault-at", "4",
                 "--pressure-fault-size", "-0.9", "--out", str(out)]) == 0  # fmt: skip
    _, d_y1, row = _settled_shift(out)
    assert row[S.COL_F_PRESS] == -0.9
    assert d_y1 == pytest.approx(-0.9, abs=0.02)  # a sensor bias: the plant itself does not move


def test_toml_sizes_alone_and_on_top_of_a_named_scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("valve_fault_at = 10.0\nvalve_fault_size = -0.2\npressure_fault_size = 0.5\n")
    (row,) = SF.load(p)
    assert (row[S.COL_F_VALVE], row[S.COL_F_PRESS], row[S.COL_T_VALVE]) == (-0.2, 0.5, 10.0)
    assert np.array_equal(S.from_toml(p).table[0], row)
    p.write_text('scenario = "fig3-faulty"\npressure_fault_size = -1.0\nseed = 3\n')
    (row,) = SF.load(p)
    ref = S.named("fig3-faulty", 3).table[0].copy()
    ref[S.COL_F_PRESS] = -1.0
    assert np.array_equal(row, ref)
    p.write_text('scenario = "fig3-faulty"\nvalve_fault_size = "big"\n')
    with pytest.raises(ConfigError) as exc:
        SF.load(p)
    assert exc.value.field == "valve_fault_size"
    p.write_text('scenario = "fig3-faulty"\nvalve_fault_at = 3.0\n')  # defines the scenario: refused, not dropped
    with pytest.raises(ConfigError) as exc:
        SF.load(p)
    assert exc.value.field == "valve_fault_at"


def _harness(core, counter=[0], **kw):  # noqa: B006 - a rolling counter shared by the calls of one test run
    data, flags = F.pack_harness(counter[0], **kw)
    counter[0] = (counter[0] + 1) % 16
    assert flags == 0
    return core.harness(data)


def test_harness_frame_carries_the_size_of_a_forced_fault():
    row = S.from_args(duration=3.0, cold=0.0, noise=0.0).table[0]
    core = sim_ecu.EcuCore([row, row], off_time_s=0.2)
    for _ in range(100):
        core.step()
    assert _harness(core, pressure_cmd=F.CMD_ON, pressure_size=-1.2)
    assert core.sim.row[S.COL_F_PRESS] == pytest.approx(-1.2)
    slots = [core.step() for _ in range(150)][-100:]  # past the block of samples computed before the frame
    y1 = [F.unpack_sensors(d).map_kpa for s in slots for f, d in s if f == F.SENSOR_ID]
    ref = plant.Simulator(row).advance(250)["pm"][150:]  # the healthy plant's true pressure
    assert np.mean(y1) - np.mean(ref) == pytest.approx(-1.2, abs=0.02)
    assert _harness(core, valve_cmd=F.CMD_ON, valve_size=-0.3)
    assert core.sim.row[S.COL_F_VALVE] == pytest.approx(-0.3)
    # the size stays with the forced state into the next cycle; a release returns to the scenario's size
    while core.ignition_on:
        core.step()
    while not core.ignition_on:
        core.step()
    assert core.sim.row[S.COL_F_VALVE] == pytest.approx(-0.3) and core.sim.row[S.COL_T_VALVE] == 0.0
    assert _harness(core, valve_cmd=F.CMD_RELEASE)
    assert core.sim.row[S.COL_F_VALVE] == P.F_VALVE and core.sim.row[S.COL_T_VALVE] == np.inf
    assert _harness(core, valve_cmd=F.CMD_ON)  # size 0 in the frame: the scenario's size
    assert core.sim.row[S.COL_F_VALVE] == P.F_VALVE
    # a size without ForceOn is ignored and counted
    bad = core.counters.harness_bad_cmd
    assert _harness(core, valve_cmd=F.CMD_NO_CHANGE, valve_size=0.5)
    assert core.counters.harness_bad_cmd == bad + 1 and core.sim.row[S.COL_F_VALVE] == P.F_VALVE


def test_harness_cli_refuses_a_size_without_on_and_a_size_that_does_not_fit(capsys):
    base = ["harness", "-i", "virtual", "-c", "sizes-test"]
    assert main([*base, "--valve", "off", "--valve-fault-size", "0.1"]) == 2
    assert "error: valve-fault-size" in capsys.readouterr().err
    assert main([*base, "--pressure", "on", "--pressure-fault-size", "12"]) == 2
    assert "error: pressure-fault-size" in capsys.readouterr().err
    assert main([*base, "--valve", "on", "--valve-fault-size", "0.0001"]) == 2
    assert "rounds to 0" in capsys.readouterr().err


def test_a_named_scenario_in_a_file_shortened_by_its_duration_says_what_it_drops(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('scenario = "fig3-faulty"\nduration = 50.0\n')
    notes = []
    (row,) = SF.load(p, notes)
    assert row[S.COL_T_PRESS] == np.inf and row[S.COL_T_VALVE] == 20.0 and row[S.COL_ON1] == 40.0
    assert notes == ["the run ends at 50 s, before the pressure fault at 80 s: it does not happen",
                     "the run ends at 50 s, before load pulse 2 at 75 s: it does not happen"]  # fmt: skip
    assert main(["sim", "--scenario-file", str(p), "--out", str(tmp_path / "x.npz")]) == 0
    assert "before the pressure fault at 80 s" in capsys.readouterr().err
