"""`idlemon bench fdi --core fixed|c-fixed`: the fixed-point cores beside the float32 cores, and the argument
checks."""

from __future__ import annotations

import json

import pytest
from idlemon.firmware.host import c_core, c_fixed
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


def test_bench_fdi_core_fixed_bad_args():
    assert cli.main(["bench", "fdi", "--n-healthy", "5", "--no-progress"]) == 2
    assert cli.main(["bench", "fdi", "--core", "fixed", "--n-healthy", "-1", "--no-progress"]) == 2
