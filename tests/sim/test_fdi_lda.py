"""The data-driven method in the shared FDI bench (simbench/fdi_lda): its ROC statistic is the detector's own
threshold family, its test alarms come from the sample loop, and `idlemon bench fdi --method lda|all` runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import fdi_lda, plant
from idlemon.simbench import scenarios as S
from idlemon.tools import cli


@pytest.fixture(scope="module")
def chunk():
    sc = S.validation_test_set(seed=21, n_runs=30)
    b = plant.simulate_batch(sc.table)
    return E.Chunk(b.t, b.y1, b.y2, b.theta, E.onset_frames(sc.table, b.t[0]), sc.table)


def test_envelopes_are_the_detector_thresholds(chunk):
    m = fdi_lda.LdaMethod()
    st = m.statistics(chunk, None)
    assert np.all(st.first == -1)
    for h in (0.25, 1.0, 4.0):
        first = m.statistics(chunk, {"valve": h, "pressure": h}).first
        for j in range(2):
            on = chunk.onset_k[:, j]
            fa_env = st.pre[:, j] >= h
            fa_run = (first[:, j] >= 0) & ((on < 0) | (first[:, j] < on))
            assert np.array_equal(fa_env, fa_run), (h, j)
            has = (on >= 0) & ~fa_run
            det_env = st.win[:, j] >= h
            det_run = (first[:, j] >= on) & (first[:, j] <= on + int(E.WINDOW_S / E.TS))
            assert np.array_equal(det_env[has], det_run[has]), (h, j)
    assert (st.win > 0).sum() >= 10


def test_thresholds_snap_up_to_the_grid():
    assert fdi_lda.snap(0.02) == fdi_lda.H_GRID[0]
    assert fdi_lda.snap(1.0) == 1.0 and fdi_lda.snap(1.01) == 1.25
    assert fdi_lda.snap(1e6) == fdi_lda.H_GRID[-1]


def test_fit_reports_the_calibration():
    m = fdi_lda.LdaMethod()
    fits = m.fit(iter(()))
    assert fits["calibration"] == m.calibration["checksum"] and fits["projection"] == "lda_ref"


def test_step_speed_figure_is_reported():
    ns = fdi_lda.LdaMethod().step_ns_per_frame(repeat=2)
    assert ns > 0.0 and math.isfinite(ns)  # a figure only: the speed target belongs to the bench


@pytest.mark.slow
def test_bench_cli_lda_json(capsys, tmp_path):
    rc = cli.main(["bench", "fdi", "--method", "lda", "--n-val", "40", "--n-test", "40", "--json", "--no-progress",
                   "--float32", "--plots", str(tmp_path)])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["method"] == "lda" and doc["paper"]["valve"]["test"]["detection"] == 99.8
    for f in ("valve", "pressure"):
        for s in ("validation", "test"):
            assert 0.0 <= doc["faults"][f][s]["false_alarm"] <= 100.0
    assert doc["float32"]["runs_agreeing"] == 100.0
    assert {p.name for p in tmp_path.iterdir()} >= {"fig11_roc_lda.png", "fig12_clusters_lda.png",
                                                   "fig13_after_lda.png", "fig13b_after_lda_ref.png"}  # fmt: skip
