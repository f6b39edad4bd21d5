"""The README's main job, as a user runs it: `idlemon demo` prints the timeline, the DTCs, and writes a recording."""

import re

import pytest
from idlemon.firmware.host.recording import read_scalars
from idlemon.tools.cli import main

pytestmark = pytest.mark.usefixtures("no_bus_leaks")




def test_demo_timeline_dtcs_and_recording(tmp_path, capsys):
    rrd = tmp_path / "demo.rrd"
    assert main(["demo", "--rerun", str(rrd)]) == 0
    out = capsys.readouterr().out
    # simulated time is exact: the first cycle ends at 120 s, whatever the wall clock did meanwhile
    assert re.search(r"^\s+120\.000 s\s+operation cycle 1 ended", out, re.M), out
    delays = [float(d) for d in re.findall(r"model-based \w+ alarm: detected after (\d+\.\d+) s", out)]
    assert len(delays) == 4 and max(delays) < 5.0, out  # both faults, both cycles, within the paper's 5 s
    assert "P0507: pending" in out and "P0106: pending" in out
    assert "P0507: confirmed, MIL on" in out and "P0106: confirmed, MIL on" in out
    tester = out.split("$ idlemon obd dtc", 1)[1]
    assert "MIL ON, 2 confirmed DTC(s)" in tester and "P0507" in tester and "P0106" in tester
    assert "monitor received 48000, used 48000" in out
    rec = read_scalars(rrd)
    assert rec["signals/y1_kpa"][0].size == 48000
    assert rec["dtc/mil"][1].max() == 1.0
