"""simbench/canlog.py: the ECU's frames through python-can's log writers; cantools and can.player read them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
import pytest
from idlemon.firmware.core import frames as F
from idlemon.simbench import canlog
from idlemon.simbench import ecu as sim_ecu
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError

from ..buses import drain, unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

ROOT = Path(__file__).parent.parent.parent
DBC = ROOT / "dbc" / "idlemon.dbc"


@pytest.fixture(scope="module")
def row():
    return S.from_args(duration=2.5, cold=1.0, valve_fault_at=1.0).table[0].copy()


def reference(rows, off=1.0):
    core = sim_ecu.EcuCore(rows, off_time_s=off)
    out = []
    while (slot := core.step()) is not None:
        out += [(round((core.slot - 1) * sim_ecu.SLOT_S, 6), fid, data) for fid, data in slot]
    return out


@pytest.mark.parametrize("suffix", canlog.SUFFIXES)
def test_each_format_reads_back_with_the_scheduled_timestamps(tmp_path, row, suffix):
    path = tmp_path / f"run{suffix}"
    counters = canlog.write_can_log(row, path)
    ref = reference([row])
    assert sum(counters.sent.values()) == len(ref)
    got = [(round(m.timestamp, 6), m.arbitration_id, bytes(m.data)) for m in can.LogReader(path)]
    assert got == ref


def test_cycles_repeat_the_row_with_new_seeds(tmp_path, row):
    path = tmp_path / "two.log"
    canlog.write_can_log(row, path, cycles=2, off_time_s=0.5, truth=False)
    r2 = row.copy()
    r2[S.COL_SEED] += 1
    core_ref = [(f, d) for t, f, d in reference([row, r2], off=0.5) if f != F.TRUTH_ID]
    got = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(path)]
    assert got == core_ref


def test_candump_log_decodes_with_cantools_cli(tmp_path, row):
    path = tmp_path / "run.log"
    canlog.write_can_log(row, path)
    text = path.read_text()
    assert (
        text.splitlines()[0]
        == "(0.000000) vcan0 200#" + F.pack_status(0, True, True, False, 1, 20.0, 0.0)[0].hex().upper() + " T"
    )
    with open(path) as fh:
        proc = subprocess.run(
            [sys.executable, "-m", "cantools", "decode", str(DBC)], stdin=fh, capture_output=True, text=True, timeout=60
        )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("EngineSensors(") == 500
    assert proc.stdout.count("EngineStatus(") == 25 + 10
    assert proc.stdout.count("SimTruth(") == 500
    assert "ValveFaultActive: Present" in proc.stdout and "IgnitionOn: Off" in proc.stdout
    assert "ManifoldPressure:" in proc.stdout and " kPa" in proc.stdout


def test_can_player_replays_a_blf(tmp_path, row, monkeypatch):
    import can.player

    path = tmp_path / "run.blf"
    canlog.write_can_log(row, path, truth=False)
    ch = unique_channel("player")
    with can.Bus(interface="virtual", channel=ch) as rx:
        monkeypatch.setattr(sys, "argv", ["can.player", "-i", "virtual", "-c", ch, "--ignore-timestamps", str(path)])
        can.player.main()
        got = [(m.arbitration_id, bytes(m.data)) for m in drain(rx, quiet_s=0.1)]
    assert got == [(f, d) for _, f, d in reference([row]) if f != F.TRUTH_ID]


def test_unknown_suffix_and_unwritable_path(tmp_path, row):
    with pytest.raises(ConfigError, match="CAN logs are"):
        canlog.write_can_log(row, tmp_path / "x.mf4")
    with pytest.raises(ConfigError, match="cannot write"):
        canlog.write_can_log(row, tmp_path / "no" / "such" / "dir.log")


def test_idlemon_sim_writes_can_logs(tmp_path, capsys):
    from idlemon.tools import cli

    out = tmp_path / "fig.asc"
    assert cli.main(["sim", "--warm", "--duration", "2.5", "--out", str(out)]) == 0
    msgs = list(can.LogReader(out))
    assert sum(m.arbitration_id == F.SENSOR_ID for m in msgs) == 500
