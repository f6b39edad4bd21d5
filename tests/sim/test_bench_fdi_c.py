"""`idlemon bench fdi --core c`: the paper protocol through the C port's batch loops gives every figure of the
Python float32 methods (small sets), and refuses what it cannot run (the estimator, float64, the monitor-step
route)."""

from __future__ import annotations

import json

import numpy as np
from idlemon.simbench import bench_fdi as B
from idlemon.simbench import scenarios as S
from idlemon.tools import cli

N_VAL, N_TEST, N_FIT = 12, 12, 8


def test_core_c_figures_are_the_python_float32_ones(c_library, capsys):
    rc = cli.main(["bench", "fdi", "--method", "all", "--core", "c", "--n-val", str(N_VAL), "--n-test", str(N_TEST),
                   "--n-fit", str(N_FIT), "--json", "--no-progress"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["core"], doc["dtype"]) == ("c", "float32") and "estimator" in doc["skipped"]
    assert sorted(doc["methods"]) == ["lda", "model"]
    sc = S.validation_test_set(seed=0, n_runs=2 * max(N_VAL, N_TEST))
    val, test = sc.table[:N_VAL], sc.table[N_VAL : N_VAL + N_TEST]
    for name in ("model", "lda"):
        ref = B.evaluate(B._method(name, np.float32), val, test, N_FIT, 200, progress=False)
        got = doc["methods"][name]
        assert json.loads(json.dumps(ref["faults"], default=B._jsonable)) == got["faults"], name
        assert json.loads(json.dumps(ref["fits"], default=B._jsonable)) == got["fits"], name
        assert got["step_ns_per_frame"] > 0
    rates = [doc["methods"][m]["faults"][f]["test"] for m in ("model", "lda") for f in ("valve", "pressure")]
    assert sum(r["n_detected"] for r in rates) >= 8  # the runs carry faults, and the detectors see them


def test_core_c_refuses_what_it_cannot_run(c_library, capsys):
    for extra in (["--method", "estimator"], ["--dtype", "float64"], ["--float32"], ["--monitor-step"]):
        assert cli.main(["bench", "fdi", "--core", "c", "--no-progress", *extra]) == 2, extra
    err = capsys.readouterr().err
    assert "fault estimator has no C version" in err and "float32" in err
