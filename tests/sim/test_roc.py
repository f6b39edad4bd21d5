"""The ROC of the FDI evaluation: the usual curve (detection and false alarm each counted on its own) and the
run-level scoring beside it."""

from __future__ import annotations

import numpy as np
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import fdi_plots


def _sweep():
    rng = np.random.default_rng(1)
    n = 400
    onset = np.where(np.arange(n) % 2 == 0, 100, -1)
    pre = np.abs(rng.normal(1.0, 0.5, n))  # healthy statistic maxima
    win = np.where(onset >= 0, np.abs(rng.normal(4.0, 1.0, n)), 0.0)  # maxima in the 5 s after the onset
    return E.roc(pre, win, onset), pre, win, onset


def test_usual_roc_rises_with_false_alarms_and_the_run_level_one_falls_with_early_alarms():
    r, pre, win, onset = _sweep()
    th = r["thresholds"]
    assert np.all(np.diff(th) > 0)
    # as the threshold falls, the usual detection and the false alarms never fall
    assert np.all(np.diff(r["pd_separate"]) <= 1e-12) and np.all(np.diff(r["pfa"]) <= 1e-12)
    assert r["pd_separate"][0] == 1.0 and r["pfa"][0] == 1.0  # lowest threshold: everything alarms
    # run-level: an early alarm is not a detection, so at the lowest threshold nothing is detected
    assert r["pd"][0] == 0.0 and np.all(r["pd"] <= r["pd_separate"] + 1e-12)
    i = len(th) // 2
    has = onset >= 0
    assert r["pd_separate"][i] == np.mean(win[has] >= th[i])
    assert r["pd"][i] == np.mean((win[has] >= th[i]) & (pre[has] < th[i]))


def test_roc_figure_is_written_with_the_tuned_point_on_the_usual_curve(tmp_path):
    r, *_ = _sweep()
    h = r["threshold"]
    x, y, y_run = fdi_plots.roc_point(r, h)
    assert 0.0 <= x <= 5.0 and y >= 95.0 and y_run <= y
    result = {"faults": {"valve": {"threshold": h}}}
    p = tmp_path / "roc.png"
    fdi_plots.roc_figure(p, {"valve": r}, result, "ROC")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
