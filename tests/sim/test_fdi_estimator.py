"""The estimator's evaluation: the batch loops agree with the core step per run; magnitudes; `bench estimator` is a
view of the campaigns (their figures, read back), its options checked."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from idlemon.firmware.core import fault_estimator as FE
from idlemon.simbench import estimator_campaign as EC
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S
from idlemon.simbench.campaign import rows as R
from idlemon.simbench.campaign import runner
from idlemon.simbench.fdi_estimator import EstimatorMethod, magnitude_report

from idlemon.errors import ConfigError


def _first_by_step(y1, y2, th, cal):
    st, ist = FE.make_state()
    dec = np.empty(y1.size, np.int64)
    FE.run_frames(st, ist, cal, FE.make_cal_i(), y1, y2, th, np.arange(y1.size, dtype=np.int64), dec)
    out = []
    for bits in (FE.D_VALVE | FE.D_VALVE_LOW, FE.D_PRESS):
        k = np.flatnonzero(dec & bits)
        out.append(int(k[0]) if k.size else -1)
    return out


def test_batch_statistics_equal_the_core_step_run_by_run():
    table = S.validation_test_set(seed=0, n_runs=2000).table[:8]
    b = plant.simulate_batch(table)
    chunk = E.Chunk(b.t, b.y1, b.y2, b.theta, E.onset_frames(table, b.t[0]), table)
    m = EstimatorMethod()
    th = {"valve": 430.64, "pressure": 394.68}
    st = m.statistics(chunk, th)
    cal = m.cal(th)
    for i in range(table.shape[0]):
        assert list(st.first[i]) == _first_by_step(b.y1[i], b.y2[i], b.theta[i], cal)
    has = chunk.onset_k >= 0
    assert (st.first[has] >= chunk.onset_k[has]).all()  # every fault found after its onset, none before
    assert ((st.first >= 0) == has).all()  # and no alarm of a fault the run does not have


def test_bench_estimator_is_a_view_of_the_campaigns(tmp_path, capsys):
    p = argparse.ArgumentParser()
    EC.add_arguments(p)
    args = p.parse_args(["--sweep-runs", "3", "--fa-runs", "2", "--fractions", "1", "--scheduler", "none",
                         "--out", str(tmp_path), "--json", "--no-progress"])  # fmt: skip
    assert EC.run(args) == 0
    doc = json.loads(capsys.readouterr().out)
    for f in ("valve", "pressure"):
        pt = doc["sweep"]["faults"][f]["methods"]["estimator"]["points"][0]
        assert pt["size"] == R.PAPER_SIZE[f] and pt["detection"]["k"] == 3  # the paper's sizes: found in every run
        assert pt["magnitude"]["n"] == 3 and pt["magnitude"]["median_abs_error"] < abs(pt["size"])
    assert doc["false_alarm"]["runs"] == 2 and doc["false_alarm"]["cycles_per_engine"] == 1
    # what `idlemon campaign` reads back from the same directories: the same figures, nothing recomputed
    for kind, params in EC.campaigns(args).items():
        again = runner.run(params, tmp_path / kind, scheduler="none", progress=False)
        assert again["run"]["recomputed"] is False
        key = kind.replace("-", "_")
        assert json.dumps(again["results"], sort_keys=True) == json.dumps(doc[key], sort_keys=True)


def test_magnitude_report_is_relative_to_the_true_sizes():
    table = np.zeros((3, S.NCOL))
    table[:, S.COL_F_VALVE] = [0.2, -0.4, 0.1]
    table[:, S.COL_F_PRESS] = [1.0, 2.0, -1.0]
    mag = np.array([[0.21, np.nan], [-0.36, 2.2], [np.nan, -1.05]])
    rep = magnitude_report(mag, table)
    assert rep["valve"]["n_runs"] == 2 and rep["valve"]["median_rel_error_pct"] == pytest.approx(7.5)
    assert rep["pressure"]["median_abs_error"] == pytest.approx(0.125)


@pytest.mark.parametrize("argv, field", [(["--fractions", "0,1"], "fractions"), (["--fractions", "a"], "fractions"),
                                         (["--fa-runs", "-1"], "fa-runs")])  # fmt: skip
def test_bench_options_are_checked(argv, field):
    p = argparse.ArgumentParser()
    EC.add_arguments(p)
    with pytest.raises(ConfigError) as exc:
        EC.run(p.parse_args(argv))
    assert exc.value.field == field
