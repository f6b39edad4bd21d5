"""`idlemon bench fdi --core fixed|c-fixed`: the fixed-point cores beside the float32 cores, the fault estimator's
C batch loop against its Python fixed-point model, and the argument checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core.fixed import estimator_q as EQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.host import c_core, c_fixed
from idlemon.simbench import fdi_fixed as FF
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S
from idlemon.tools import cli


def test_bench_fdi_core_fixed_small_json(capsys):
    rc = cli.main(["bench", "fdi", "--method", "model", "--core", "fixed", "--n-val", "10", "--n-test", "10",
                   "--n-fit", "10", "--n-healthy", "10", "--json", "--no-progress"])  # fmt: skip
    assert rc == 0
    fx = json.loads(capsys.readouterr().out)["fixed"]
    assert fx["test"]["n_runs"] == 10 and fx["healthy"]["n_runs"] == 10
    for f in ("valve", "pressure"):
        a, b = fx["test"]["float32"][f], fx["test"]["fixed"][f]
        assert abs(a["n_detected"] - b["n_detected"]) <= 1 and abs(a["n_false_alarm"] - b["n_false_alarm"]) <= 1
        assert fx["healthy"]["false_alarms"][f]["fixed_not_float32"] == 0
        assert fx["test"]["agreement"][f]["max_frame_difference"] <= 1
    assert fx["step_ns_per_frame"] > 0 and fx["state_bytes"] == 4 * (31 + 26)


def test_bench_fdi_lda_core_c_fixed_small_json(capsys):
    """The data-driven detector's C fixed-point build beside its float32 core (its alarms come at half-frame
    ends: a difference is counted in half-frames)."""
    try:
        c_fixed.FixedLib()
    except c_core.CLibraryMissing as e:
        pytest.skip(f"{e}")
    rc = cli.main(["bench", "fdi", "--method", "lda", "--core", "c-fixed", "--n-val", "10", "--n-test", "10",
                   "--n-healthy", "10", "--json", "--no-progress"])  # fmt: skip
    assert rc == 0
    fx = json.loads(capsys.readouterr().out)["fixed"]
    assert fx["fixed_core"].startswith("C fixed-point build") and fx["frame_samples"] == 50
    assert fx["test"]["n_runs"] == 10 and fx["healthy"]["n_runs"] == 10
    for f in ("valve", "pressure"):
        a, b = fx["test"]["float32"][f], fx["test"]["fixed"][f]
        assert abs(a["n_detected"] - b["n_detected"]) <= 1 and abs(a["n_false_alarm"] - b["n_false_alarm"]) <= 1
        assert fx["healthy"]["false_alarms"][f]["fixed_not_float32"] == 0
        assert fx["test"]["agreement"][f]["max_frame_difference"] <= 1
    assert fx["state_bytes"] == 4 * (14 + 18 + 8)


def test_bench_fdi_estimator_core_fixed_small_json(capsys):
    """The fault estimator's fixed-point model beside its float32 core, and beside its float64 core on the same
    frames (decisions and the estimates' largest differences); its C build (--core c-fixed, when built) prints the
    same figures."""
    argv = ["bench", "fdi", "--method", "estimator", "--n-val", "10", "--n-test", "10", "--n-healthy", "10",
            "--json", "--no-progress"]  # fmt: skip
    assert cli.main([*argv, "--core", "fixed"]) == 0
    fx = json.loads(capsys.readouterr().out)["fixed"]
    try:
        c_fixed.FixedLib()
    except c_core.CLibraryMissing:
        pass
    else:
        assert cli.main([*argv, "--core", "c-fixed"]) == 0
        cx = json.loads(capsys.readouterr().out)["fixed"]
        assert cx["fixed_core"].startswith("C fixed-point build") and cx["c_step_ns_per_frame"] > 0
        timing = ("fixed_core", "seconds", "step_ns_per_frame", "c_step_ns_per_frame")
        assert {k: v for k, v in cx.items() if k not in timing} == {k: v for k, v in fx.items() if k not in timing}
    assert fx["test"]["n_runs"] == 10 and fx["healthy"]["n_runs"] == 10
    for f in ("valve", "pressure"):
        a, b = fx["test"]["float32"][f], fx["test"]["fixed"][f]
        assert abs(a["n_detected"] - b["n_detected"]) <= 1 and abs(a["n_false_alarm"] - b["n_false_alarm"]) <= 1
        assert fx["healthy"]["false_alarms"][f]["fixed_not_float32"] == 0
    v = fx["test"]["vs_float64"]
    assert v["agreement"]["valve"]["n_runs"] == 10 and v["max_abs_error"]["valve_pct"] < 1e-3
    assert v["max_abs_error"]["pressure_kpa"] < 1e-3 and fx["state_bytes"] == 4 * (109 + 29)


def test_estimator_c_batch_loop_first_alarms_and_estimates_are_the_python_models():
    """The evaluation's C batch loop (idq_est_first_alarms, `bench fdi --method estimator --core c-fixed`) on a small
    paper-protocol population: the same first alarms as the Python fixed-point model run by the bench's kernel, and
    its estimates after every frame, read by that kernel in place of the model's, give the same float64 comparison
    (first alarms, largest estimate differences) to the last bit."""
    try:
        qlib = c_fixed.FixedLib()
    except c_core.CLibraryMissing as e:
        pytest.skip(f"{e}")
    tab = S.paper_runs(np.random.default_rng(23), 6)  # loads, noise, valve spread of the paper's test runs
    tab[:, S.COL_T_VALVE] = [20.0, 35.0, 50.0, 65.0, S.INF, S.INF]  # and each fault in four of them
    tab[:, S.COL_T_PRESS] = [S.INF, S.INF, 40.0, 55.0, 70.0, 85.0]
    b = plant.simulate_batch(tab)
    r1, r2, r3 = MQ.raw_inputs(b.y1, b.y2, b.theta)
    cal, cali = FE.make_cal(), FE.make_cal_i()
    qc = EQ.make_cal(cal, cali)
    fq_c, fv, fp = c_fixed.est_first_alarms(qlib, qc, r1, r2, r3, traces=True)
    assert fv.shape == fp.shape == r1.shape
    out = {}
    for label, given, first in (("python", (FF._NONE_GIVEN, FF._NONE_GIVEN), np.empty((6, 2), np.int64)),
                                ("c", (fv, fp), fq_c.copy())):  # fmt: skip
        f64, err = np.empty((6, 2), np.int64), np.empty((6, 2))
        FF.estimator_side_by_side(r1, r2, r3, qc, cal, cali, *given, first, f64, err)
        out[label] = (first, f64, err)
    assert np.array_equal(out["python"][0], fq_c)
    assert np.array_equal(out["c"][0], fq_c)  # the kernel leaves given first alarms as they are
    assert np.array_equal(out["python"][1], out["c"][1]) and np.array_equal(out["python"][2], out["c"][2])
    assert (fq_c[:, 0] >= 0).sum() >= 4 and (fq_c[:, 1] >= 0).sum() >= 4
    assert 0 < out["c"][2].max() < 1e-3  # fixed point is not float64, and close to it
    fq_1, _, _ = c_fixed.est_first_alarms(qlib, qc, r1, r2, r3, threads=1)  # one thread: the same
    assert np.array_equal(fq_1, fq_c)


def test_bench_fdi_core_fixed_bad_args():
    assert cli.main(["bench", "fdi", "--n-healthy", "5", "--no-progress"]) == 2
    assert cli.main(["bench", "fdi", "--core", "fixed", "--n-healthy", "-1", "--no-progress"]) == 2
