"""Test populations of `idlemon bench fdi --population`: the registry, the `sizes` draw, the per-group report."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.simbench import bench_fdi, populations
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError


def test_paper_population_is_the_paper_test_half():
    sc = populations.get("paper").make(0, 50)
    ref = S.validation_test_set(seed=0, n_runs=100).table[50:]
    assert np.array_equal(sc.table, ref)


def test_sizes_population_draws_both_signs_over_the_range_from_held_out_seeds():
    sc = populations.get("sizes").make(0, 600)
    paper = S.validation_test_set(seed=0, n_runs=2000).table
    training = S.training_set(seed=0, n_per_class=100).table
    assert not set(sc.table[:, S.COL_SEED]) & (set(paper[:, S.COL_SEED]) | set(training[:, S.COL_SEED]))
    for j in (0, 1):
        m = populations.size_multiple(sc, j)
        assert np.all((np.abs(m) >= 0.25 - 1e-12) & (np.abs(m) <= 3.0 + 1e-12))
        assert 0.4 < (m > 0).mean() < 0.6
        # log-uniform: about as many runs below as above the paper's size ln(1/0.25) / ln(12) = 0.56
        assert 0.48 < (np.abs(m) < 1.0).mean() < 0.64
    on = sc.table[:, [S.COL_T_VALVE, S.COL_T_PRESS]]
    assert np.nanmax(np.where(np.isfinite(on), on, np.nan)) <= populations.SIZES_LAST_ONSET_S
    # the disturbance columns follow the paper's distribution
    assert sc.table[:, S.COL_KV0].min() >= 0.97 and sc.table[:, S.COL_KV0].max() <= 1.03
    assert np.isfinite(sc.table[:, S.COL_ON1]).all()
    assert np.array_equal(populations.get("sizes").make(0, 600).table, sc.table)  # reproducible from the seed


def test_keyon_population_puts_one_fault_per_run_in_the_first_frames():
    from idlemon.simbench import fdi_eval as E
    from idlemon.simbench import params as P

    sc = populations.get("keyon").make(0, 400)
    on = E.onset_frames(sc.table, P.T_KEEP_S)
    assert ((on >= 0).sum(axis=1) == 1).all() and on.max() == populations.KEYON_FRAMES - 1 and on.max(axis=1).min() == 0
    assert 0.4 < (on[:, 0] >= 0).mean() < 0.6
    for j in (0, 1):
        groups = populations.by_onset_frame(sc, j)
        assert sum(int(m.sum()) for _, m in groups) == int((on[:, j] >= 0).sum())  # every run in one group
        lab, m = groups[3]
        assert lab == "frames 19-20" and set(on[m, j]) <= {19, 20}
    assert np.array_equal(populations.get("keyon").make(0, 400).table, sc.table)


def test_registry_adds_a_population_with_one_call_and_names_unknown_ones():
    def make(seed, n):
        sc = populations.get("paper").make(seed, n)
        sc.table[:, S.COL_NOISE] = 2.0
        return sc

    try:
        pop = populations.register("test-noisy", make, "paper runs with twice the noise")
        assert populations.get("test-noisy") is pop and pop.breakdown(make(0, 10), 0)[0][0] == "all"
        with pytest.raises(ValueError):
            populations.register("test-noisy", make, "again")
    finally:
        populations.REGISTRY.pop("test-noisy", None)
    with pytest.raises(ConfigError) as exc:
        populations.get("nope")
    assert exc.value.field == "population"


def test_size_bins_cover_every_faulty_run_once():
    sc = populations.get("sizes").make(3, 300)
    for j in (0, 1):
        groups = populations.by_size_and_sign(sc, j)
        total = sum(m.astype(int) for _, m in groups)
        has = np.isfinite(sc.table[:, populations.FAULT_COLS[j][0]])
        assert np.array_equal(total, has.astype(int))


def test_report_counts_detection_misisolation_and_alarms_before_onset():
    rows = np.tile(S.blank_row(), (5, 1))
    rows[0, S.COL_T_VALVE] = 50.0  # valve fault, detected 2 s after onset
    rows[1, S.COL_T_VALVE] = 50.0  # valve fault reported as a pressure fault, valve detector silent
    rows[2, S.COL_T_PRESS] = 30.0  # pressure fault, detected after 12 s: late
    rows[3, S.COL_T_PRESS] = 30.0  # pressure fault, pressure alarm before the onset
    rows[1, S.COL_F_VALVE] = -0.6 * P.F_VALVE
    sc = S.Scenarios(rows, name="t")
    k = lambda t: int(round((t - P.T_KEEP_S) / E.TS))  # noqa: E731
    first = np.full((5, 2), -1, np.int64)
    first[0, 0] = k(52.0)
    first[1, 1] = k(51.0)
    first[2, 1] = k(42.0)
    first[3, 1] = k(20.0)
    first[4, 0] = k(80.0)  # healthy run: a valve false alarm
    rep = bench_fdi.population_report(first, populations.REGISTRY["sizes"], sc)
    v, p = rep["faults"]["valve"]["all"], rep["faults"]["pressure"]["all"]
    assert (v["n_runs"], v["n_detected"], v["n_missed"], v["n_misisolated"]) == (2, 1, 1, 1)
    assert v["delay_median_s"] == pytest.approx(2.0)
    assert (p["n_runs"], p["n_detected"], p["n_late"], p["n_before_onset"], p["n_misisolated"]) == (2, 0, 1, 1, 0)
    assert rep["healthy"] == {"n_runs": 1, "n_false_alarm": {"valve": 1, "pressure": 0}}
    neg = next(g for g in rep["faults"]["valve"]["groups"] if g["group"] == "-[0.5,1)")
    assert (neg["n_runs"], neg["n_misisolated"]) == (1, 1)
    assert rep["targets"]["misisolated"] == 1 and not rep["targets"]["met"]
    assert rep["targets"]["detection"]["valve -"] == {"n_runs": 1, "detection": 0.0}


def test_bench_fdi_population_json_has_the_report_beside_the_paper_protocol(capsys):
    import json

    from idlemon.tools.cli import main

    argv = ["bench", "fdi", "--n-val", "20", "--n-test", "20", "--n-fit", "10", "--no-progress", "--json"]
    assert main([*argv, "--population", "sizes", "--n-population", "30"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["faults"]) == {"valve", "pressure"} and doc["population"]["population"] == "sizes"
    groups = doc["population"]["faults"]["valve"]["groups"]
    assert [g["group"][0] for g in groups] == ["+"] * 4 + ["-"] * 4
    assert sum(g["n_runs"] for g in groups) == doc["population"]["faults"]["valve"]["all"]["n_runs"]
    assert main(argv) == 0
    assert "population" not in json.loads(capsys.readouterr().out)  # the paper protocol alone, as before
