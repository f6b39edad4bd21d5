"""`idlemon bench fdi --core fixed`: the fixed-point core beside the float32 core, and its argument checks."""

from __future__ import annotations

import json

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
    assert fx["step_ns_per_frame"] > 0 and fx["state_bytes"] == 4 * (41 + 26)


def test_bench_fdi_core_fixed_bad_args():
    assert cli.main(["bench", "fdi", "--method", "lda", "--core", "fixed", "--no-progress"]) == 2
    assert cli.main(["bench", "fdi", "--n-healthy", "5", "--no-progress"]) == 2
    assert cli.main(["bench", "fdi", "--core", "fixed", "--n-healthy", "-1", "--no-progress"]) == 2
