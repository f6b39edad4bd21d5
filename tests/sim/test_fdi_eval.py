"""The shared evaluation protocol: rate definitions, ROC pick, and a small `bench fdi` run (JSON schema)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from idlemon.simbench import fdi_eval as E
from idlemon.tools import cli

W = int(E.WINDOW_S / E.TS)


def test_rate_definitions():
    onset = np.array([-1, -1, 100, 100, 100, 100, 100])
    other = np.array([-1, 50, -1, -1, -1, -1, -1])
    first = np.array([-1, 60, 50, 100, 100 + W, 101 + W, -1])
    r = E.rates(first, onset, other)
    # false alarms: run 1 (no fault, alarm) and run 2 (alarm before onset), over all 7 runs
    assert r["n_false_alarm"] == 2 and r["false_alarm"] == pytest.approx(200 / 7)
    # detections: runs 3 (delay 0) and 4 (delay exactly 5 s); late: run 5; missed: run 6
    assert r["n_detected"] == 2 and r["detection"] == pytest.approx(40.0)
    assert r["late"] == pytest.approx(20.0) and r["missed"] == pytest.approx(20.0)
    assert r["delay_median_s"] == pytest.approx(2.5)
    # isolation: run 1 has only the other fault and alarms after its onset
    assert r["n_other_fault_only"] == 1 and r["isolation_error"] == 100.0


def test_misses_lists_the_runs_with_an_error_and_what_it_was():
    from idlemon.simbench import scenarios as S

    tab = np.tile(S.blank_row(), (6, 1))
    t0 = 2.0
    on = np.array([[100, -1], [-1, 19], [100, 200], [-1, -1], [-1, 50], [300, -1]])
    first = np.array([[105, -1], [60, -1], [90, 201], [-1, 7], [-1, 52], [301 + W, -1]])
    for i, (v, p) in enumerate(on):
        tab[i, S.COL_T_VALVE] = t0 + v * E.TS if v >= 0 else np.inf
        tab[i, S.COL_T_PRESS] = t0 + p * E.TS if p >= 0 else np.inf
    rows = E.misses(first, on, tab, t0)
    got = {r["run"]: (r["valve"]["error"], r["pressure"]["error"]) for r in rows}
    # run 0 and run 4 are right; run 1: the valve test named the MAP fault, which its own test missed
    assert got == {1: ("misisolated", "missed"), 2: ("before onset", None), 3: (None, "false alarm"), 5: ("late", None)}
    r1 = next(r for r in rows if r["run"] == 1)
    assert r1["pressure"]["onset_frame"] == 19 and r1["pressure"]["size"] == S.blank_row()[S.COL_F_PRESS]
    assert r1["valve"]["first_alarm_s"] == pytest.approx(t0 + 60 * E.TS) and r1["valve"]["onset_s"] is None
    text = E.misses_text("estimator", rows, t0)
    assert text.splitlines()[0].startswith("method estimator: 4 run(s) of the test half with an error")
    line = "run     1: valve misisolated (no fault, first alarm 2.300 s); pressure missed (onset 2.095 s = frame 19"
    assert line in text


def test_roc_picks_the_separating_threshold():
    rng = np.random.default_rng(0)
    n = 400
    onset = np.where(np.arange(n) % 2 == 0, 1000, -1)
    pre = rng.uniform(0, 10, n)  # healthy maxima below 10
    win = np.where(onset >= 0, rng.uniform(50, 100, n), 0.0)
    r = E.roc(pre, win, onset)
    assert r["min_error"] == 0.0
    assert 10 <= r["threshold"] <= 50
    # with overlap, the chosen point is the minimum of the average error on the curve
    pre[:20] = 80
    r = E.roc(pre, win, onset)
    err = 0.5 * (r["pfa"] + 1 - r["pd"])
    assert r["min_error"] == pytest.approx(err.min())
    assert r["min_error"] > 0


def test_rates_from_envelopes_agree_with_first_alarms():
    onset = np.array([100, -1, 100])
    st = E.ChunkStats(pre=np.array([[1.0, 0], [9.0, 0], [1.0, 0]]), win=np.array([[20.0, 0], [0, 0], [3.0, 0]]),
                      env=np.zeros((3, 2, 300)), first=np.zeros((3, 2), np.int64))  # fmt: skip
    st.env[0, 0, 4:] = 20.0  # crosses 5 at 4 envelope steps
    st.env[2, 0, 150:] = 30.0  # crosses only after the window: late
    r = E.rates_from_envelopes(st, 0, 5.0, onset, np.array([-1, -1, -1]))
    assert r["n_false_alarm"] == 1 and r["n_detected"] == 1
    assert r["late"] == pytest.approx(50.0)
    assert r["delay_median_s"] == pytest.approx(4 * E.ENV_STEP * E.TS)
    assert "isolation" not in r
    # with pre_other: run 1 has only the other fault (onset 50) and its alarm came after that onset
    st.pre_other = np.array([[1.0, 0], [2.0, 0], [1.0, 0]])
    r = E.rates_from_envelopes(st, 0, 5.0, onset, np.array([-1, 50, -1]))
    assert r["n_other_fault_only"] == 1 and r["isolation_error"] == 100.0


def test_bench_fdi_small_json(capsys):
    rc = cli.main(["bench", "fdi", "--method", "model", "--n-val", "60", "--n-test", "60", "--n-fit", "40",
                   "--json", "--no-progress", "--float32"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["method"] == "model" and doc["seed"] == 0
    for f in ("valve", "pressure"):
        d = doc["faults"][f]
        assert set(("validation", "test", "threshold")) <= set(d)
        for s in ("validation", "test"):
            assert {"false_alarm", "detection", "missed", "late", "delay_median_s", "delay_p95_s"} <= set(d[s])
        assert "isolation" in d["test"]
        assert d["test"]["detection"] >= 90.0 and d["test"]["false_alarm"] <= 5.0
    assert doc["paper"]["valve"]["test"]["false_alarm"] == 4.6
    assert doc["float32"]["runs_agreeing"] >= 95.0
    assert doc["step_ns_per_frame"] > 0


def test_bench_fdi_bad_args():
    assert cli.main(["bench", "fdi", "--n-val", "3", "--no-progress"]) == 2
