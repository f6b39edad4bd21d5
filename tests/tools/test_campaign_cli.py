"""`idlemon campaign` and `bench campaign`: bad options are errors naming the option (exit 2); a tiny sweep and
seeds campaign in-process, their JSON, tables and plots."""

from __future__ import annotations

import json

import pytest
from idlemon.tools import cli


@pytest.mark.parametrize("args,field", [
    (["false-alarm", "--runs", "0"], "runs"),
    (["false-alarm", "--runs", "11"], "runs"),  # whole engines of 2 cycles
    (["false-alarm", "--chunk-runs", "7"], "chunk-runs"),
    (["sweep", "--valve-sizes", "0.1,0"], "valve-sizes"),
    (["sweep", "--pressure-sizes", "30"], "pressure-sizes"),
    (["seeds", "--population-runs", "31"], "population-runs"),
    (["false-alarm", "--h-model-valve", "-1"], "h-model-valve"),
    (["false-alarm", "--workers", "0"], "workers"),
    (["false-alarm", "--methods", "model,kalman"], "methods"),
    (["sweep", "--h-estimator-pressure", "0"], "h-estimator-pressure"),
])  # fmt: skip
def test_bad_options_name_the_field(tmp_path, capsys, args, field):
    rc = cli.main(["campaign", *args, "--out", str(tmp_path / "c"), "--scheduler", "none", "--no-progress"])
    assert rc == 2
    assert f"error: {field}:" in capsys.readouterr().err


def test_toml_unknown_key(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("runs = 4\nvalve_size = [0.1]\n")
    rc = cli.main(["campaign", "sweep", "--config", str(cfg), "--out", str(tmp_path / "c"), "--scheduler", "none"])
    assert rc == 2 and "error: valve_size:" in capsys.readouterr().err


def test_tiny_sweep_in_process(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("runs = 6\nchunk_runs = 3\nvalve_sizes = [0.219]\npressure_sizes = [0.3, 1.797]\n")
    out = tmp_path / "sweep"
    rc = cli.main(["campaign", "sweep", "--config", str(cfg), "--out", str(out), "--scheduler", "none", "--json",
                   "--no-progress", "--plots", str(tmp_path / "plots")])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["run"]["chunks_computed"] == 6 and len(list((out / "chunks").glob("*.parquet"))) == 6
    for meth in ("model", "lda"):
        pts = doc["results"]["faults"]["pressure"]["methods"][meth]["points"]
        assert [p["size"] for p in pts] == [0.3, 1.797] and all(p["detection"]["n"] == 6 for p in pts)
        # the paper's size is found in every run (as in the paper protocol), 0.3 kPa by neither method
        assert pts[1]["detection"]["k"] == 6 and pts[0]["detection"]["k"] == 0
    assert (tmp_path / "plots" / "sweep_detection_delay.png").stat().st_size > 10_000
    rc = cli.main(["campaign", "sweep", "--config", str(cfg), "--out", str(out), "--scheduler", "none"])
    text = capsys.readouterr().out
    assert rc == 0 and "nothing recomputed" in text and "minimum detectable" in text
    # computed by other code: read back when finished, never completed
    man = json.loads((out / "manifest.json").read_text())
    man["code"]["sources_sha256"] = "0" * 64
    (out / "manifest.json").write_text(json.dumps(man))
    assert cli.main(["campaign", "sweep", "--config", str(cfg), "--out", str(out), "--scheduler", "none"]) == 0
    capsys.readouterr()
    next((out / "chunks").glob("*.parquet")).unlink()
    rc = cli.main(["campaign", "sweep", "--config", str(cfg), "--out", str(out), "--scheduler", "none", "--resume"])
    assert rc == 2 and "error: out:" in capsys.readouterr().err


def test_every_toml_key_is_an_option():
    from idlemon.simbench.campaign import runner
    from idlemon.tools.commands import campaign

    assert set(campaign.OPTION_KEYS) == runner.TOML_KEYS


@pytest.mark.parametrize("args,field", [(["--rounds", "0"], "rounds"), (["--runs", "1"], "runs"),
                                        (["--methods", "lda,x"], "methods")])  # fmt: skip
def test_bench_campaign_bad_options(capsys, args, field):
    assert cli.main(["bench", "campaign", *args]) == 2
    assert f"error: {field}:" in capsys.readouterr().err
