"""The envelope as scenario settings (CLI, TOML, named scenarios) and the `envelope` population."""

from __future__ import annotations

import json

import numpy as np
import pytest
from idlemon.simbench import envelope as EN
from idlemon.simbench import plant, runio
from idlemon.simbench import populations as POP
from idlemon.simbench import scenario_file as SF
from idlemon.simbench import scenarios as S
from idlemon.tools import cli
from idlemon.tools.commands import ecu as cmd_ecu

from idlemon.errors import ConfigError


def _acc(row, i):
    c = S.COL_ACC + S.ACC_W * i
    return tuple(row[c:c + S.ACC_W])


def test_defaults_are_the_papers_ambient_and_no_accessory():
    row = S.from_args().table[0]
    assert row[S.COL_P_AMB] == 99.79 and row[S.COL_T_AMB] == 298.0
    assert all(_acc(row, i) == (np.inf, 0.0, 0.0, np.inf, 0.0) for i in range(S.N_ACC))
    for name in ("fig3-healthy", "fig3-faulty", "load-step"):
        r = S.named(name).table[0]
        assert r[S.COL_P_AMB] == 99.79 and r[S.COL_T_AMB] == 298.0 and np.isinf(r[S.COL_ACC])


def test_cli_envelope_options_reach_the_row(tmp_path, capsys):
    out = tmp_path / "r.npz"
    argv = ["sim", "--warm", "--duration", "40", "--altitude", "2000", "--ambient-c", "-10", "--accessory", "15@20",
            "--accessory", "8@0:30+1.5", "--accessory", "10@25+2:35", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    row = runio.load_npz(out).table[0]
    assert row[S.COL_P_AMB] == pytest.approx(79.495, abs=1e-3) and row[S.COL_T_AMB] == pytest.approx(263.15)
    assert _acc(row, 0) == (20.0, 0.0, 15.0, np.inf, 0.0)
    assert _acc(row, 1) == (0.0, 0.0, 8.0, 30.0, 1.5)
    assert _acc(row, 2) == (25.0, 2.0, 10.0, 35.0, 0.0)


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["--accessory", "120@30"], "accessories[1].nm"),
        (["--accessory", "5@1", "--accessory", "15@30:20"], "accessories[2].off"),
        (["--accessory", "15@130"], "accessories[1].on"),
        (["--accessory", "1@1", "--accessory", "1@2", "--accessory", "1@3", "--accessory", "1@4"], "accessories"),
        (["--altitude", "9000"], "altitude"),
        (["--ambient-c", "90"], "ambient_c"),
        (["--ambient-kpa", "30"], "ambient_kpa"),
        (["--scenario", "ac-on", "--accessory", "5@3"], "accessory"),
    ],
)
def test_cli_bad_envelope_settings_exit_2_naming_the_field(tmp_path, capsys, argv, field):
    assert cli.main(["sim", *argv, "--out", str(tmp_path / "x.npz")]) == 2
    assert f"error: {field}:" in capsys.readouterr().err


def test_toml_keys_and_ambient_on_top_of_a_named_scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('cold = 0.5\nambient_kpa = 85.0\nambient_c = 35\n'
                 'accessories = [{nm = 15, on = 30}, "8@0:50+1", {nm = 10, on = 40, rise = 2, off = 60, fall = 0.5}]\n'
                 '[[cycle]]\n[[cycle]]\nscenario = "ac-on"\naltitude = 2500\n')  # fmt: skip
    rows = SF.load(p)
    assert rows[0][S.COL_P_AMB] == 85.0 and rows[0][S.COL_T_AMB] == pytest.approx(308.15)
    assert _acc(rows[0], 2) == (40.0, 2.0, 10.0, 60.0, 0.5) and _acc(rows[0], 1) == (0.0, 0.0, 8.0, 50.0, 1.0)
    ac = S.named("ac-on").table[0]
    assert rows[1][S.COL_P_AMB] == pytest.approx(74.68, abs=0.01)
    assert np.array_equal(np.delete(rows[1], S.COL_P_AMB), np.delete(ac, S.COL_P_AMB))
    p.write_text("accessories = [{nm = 15, at = 30}]\n")
    with pytest.raises(ConfigError) as exc:
        SF.load(p)
    assert exc.value.field == "accessories[1].at"
    p.write_text("[[cycle]]\naccessories = [{nm = 15}]\n")
    with pytest.raises(ConfigError) as exc:
        SF.load(p)
    assert exc.value.field == "cycle[1].accessories[1].on"


def test_ecu_cycles_carry_the_envelope():
    args = cli.build_parser().parse_args(["ecu", "--scenario", "accessories", "--ambient-c", "-5", "--cycles", "2"])
    rows = cmd_ecu.cycle_rows(args)
    assert len(rows) == 2 and all(r[S.COL_T_AMB] == pytest.approx(268.15) for r in rows)
    assert _acc(rows[1], 1) == (40.0, 1.0, 10.0, 50.0, 1.0)


def test_ac_on_is_a_15_nm_step():
    b = plant.simulate_batch(S.named("ac-on").table, keep_truth=True)
    on = (b.t >= 30.0) & (b.t < 90.0)
    assert np.all(b.load[0, on] == 15.0) and np.all(b.load[0, ~on] == 0.0) and not b.stalled[0]


def test_envelope_population_draw():
    sc = EN.envelope_set(seed=0, n_runs=500)
    tab = sc.table
    assert tab.shape == (1000, S.NCOL) and np.array_equal(sc.label, np.repeat([0, 1], 500))
    faults = np.isfinite(tab[:, [S.COL_T_VALVE, S.COL_T_PRESS]])
    assert not faults[:500].any() and faults[500:].any(axis=1).all()
    assert 0.4 < faults[500:].all(axis=1).mean() < 0.6  # one or two faults, equally likely
    onsets = tab[:, [S.COL_T_VALVE, S.COL_T_PRESS]][faults]
    assert onsets.min() >= 2.0 and onsets.max() <= EN.LAST_ONSET_S
    alt = EN.altitude_of(sc)
    assert alt.min() >= -1e-6 and alt.max() <= 2500.0 + 1e-6 and alt.max() > 2400.0 and alt.min() < 100.0
    tc = tab[:, S.COL_T_AMB] - 273.15
    assert tc.min() >= -20.0 and tc.max() <= 40.0
    assert tab[:, S.COL_Z].max() > 0.9 and 0.97 <= tab[:, S.COL_KV0].min() and tab[:, S.COL_KV0].max() <= 1.03
    present = np.isfinite(tab[:, [S.COL_ACC + S.ACC_W * i for i in range(S.N_ACC)]])
    assert 0.6 < present.mean() < 0.73
    nm = np.concatenate([tab[present[:, i], S.COL_ACC + S.ACC_W * i + S.ACC_NM] for i in range(S.N_ACC)])
    assert nm.min() >= 5.0 and nm.max() <= 25.0
    for row in tab:  # switching instants of different accessories never coincide
        ev = []
        for i in range(S.N_ACC):
            on, rise, _, off, _ = _acc(row, i)
            ev += [t for t in (on, off) if 0.0 < t < np.inf]
        assert len(ev) < 2 or np.diff(np.sort(ev)).min() >= EN.MIN_GAP_S
    assert np.array_equal(EN.envelope_set(seed=0, n_runs=500).table, tab)


def test_envelope_runs_are_held_out():
    sc = POP.get("envelope").make(0, 1000)
    paper = S.validation_test_set(seed=0, n_runs=2000).table
    training = S.training_set(seed=0, n_per_class=800).table
    assert not set(sc.table[:, S.COL_SEED]) & (set(paper[:, S.COL_SEED]) | set(training[:, S.COL_SEED]))


def test_envelope_population_never_stalls_the_engine():
    sc = EN.envelope_set(seed=0, n_runs=200)
    b = plant.simulate_batch(sc.table)
    assert not b.stalled.any() and b.theta.max() < 15.0
    assert b.n_min.min() > 330.0  # measured 348.7 rpm over the 2000 runs of seed 0


def test_bench_fdi_prints_the_envelope_table_beside_the_paper_protocol(capsys):
    argv = ["bench", "fdi", "--n-val", "20", "--n-test", "20", "--n-fit", "10", "--no-progress", "--json",
            "--population", "envelope", "--n-population", "10"]  # fmt: skip
    assert cli.main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    pop = doc["population"]
    assert pop["population"] == "envelope" and pop["n_runs"] == 20 and pop["healthy"]["n_runs"] == 10
    assert [g["group"] for g in pop["healthy"]["groups"]][:2] == ["no step", "step 0-10 Nm"]
    assert sum(g["n_runs"] for g in pop["healthy"]["groups"][:5]) == 10  # the step groups partition the runs
    assert set(doc["faults"]) == {"valve", "pressure"}  # the paper protocol's table is there too
