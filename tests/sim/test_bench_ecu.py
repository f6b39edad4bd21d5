"""The ECU benchmark runs and prints its figures (it is never a timed assert)."""

from __future__ import annotations

import argparse
import json

import pytest
from idlemon.simbench import bench_ecu

pytestmark = pytest.mark.usefixtures("no_bus_leaks")




def test_bench_ecu_prints_figures(tmp_path, capsys):
    p = argparse.ArgumentParser()
    bench_ecu.add_arguments(p)
    out = tmp_path / "b.json"
    args = p.parse_args(["--seconds", "0.3", "--fast-seconds", "2.5", "--bus", "virtual", "--json", str(out)])
    assert bench_ecu.run(args) == 0
    text = capsys.readouterr().out
    assert "frames/s sent" in text and "|T-5ms| us: median" in text and "sleep    baseline" in text
    res = json.loads(out.read_text())
    fast = next(r for r in res if r["mode"] == "fast")
    assert fast["frames_sent"] == fast["frames_received"] == 500 * 2 + 25 + 1
    rt = next(r for r in res if r["mode"] == "realtime")
    assert rt["slots"] == 60 and set(rt["period_jitter_us"]) == {"median", "p99", "max"}
