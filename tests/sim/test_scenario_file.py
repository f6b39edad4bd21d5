"""Scenario files of the simulator ECU (TOML, one scenario or [[cycle]]s) and `idlemon ecu` scenario choice."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.simbench import scenario_file
from idlemon.simbench import scenarios as S
from idlemon.tools import cli
from idlemon.tools.commands import ecu as cmd_ecu

from idlemon.errors import ConfigError


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_single_scenario_is_read_like_idlemon_sim(tmp_path):
    p = write(tmp_path, "seed = 4\ncold = 0.5\nvalve_fault_at = 20.0\nload_pulses = [[40, 60]]\n")
    (row,) = scenario_file.load(p)
    ref = S.from_toml(p).table[0]
    assert np.array_equal(row, ref)
    assert row[S.COL_SEED] == 4 and row[S.COL_Z] == 0.5 and row[S.COL_T_VALVE] == 20.0 and row[S.COL_ON1] == 40.0


def test_cycles_with_top_level_defaults(tmp_path):
    p = write(
        tmp_path,
        "cold = 1.0\nduration = 30.0\n[[cycle]]\nvalve_fault_at = 20.0\n[[cycle]]\nwarm = true\n"
        '[[cycle]]\nscenario = "load-step"\n',
    )
    rows = scenario_file.load(p)
    assert len(rows) == 3
    assert rows[0][S.COL_T_VALVE] == 20.0 and rows[0][S.COL_DURATION] == 30.0 and rows[0][S.COL_Z] == 1.0
    assert rows[1][S.COL_Z] == 0.0 and math.isinf(rows[1][S.COL_T_VALVE])
    assert np.array_equal(rows[2], S.named("load-step").table[0])


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("colder = 1\n", "colder"),
        ("cold = 2.0\n", "cold"),
        ('cold = "x"\n', "cold"),
        ("warm = true\ncold = 0.3\n", "warm"),
        ("warm = true\nload_pulses = [[1, 2, 3]]\n", "load_pulses"),
        ("[[cycle]]\nduration = -1.0\n", "cycle[1].duration"),
        ("[[cycle]]\nseed = 1\n[[cycle]]\nbogus = 1\n", "cycle[2].bogus"),
        ('[[cycle]]\nscenario = "fig3-faulty"\nvalve_fault_at = 3.0\n', "cycle[1].valve_fault_at"),
        ("cycle = 3\n", "cycle"),
        ("x = [\n", "scenario-file"),
    ],
)
def test_bad_files_name_the_field(tmp_path, text, field):
    with pytest.raises(ConfigError) as exc:
        scenario_file.load(write(tmp_path, text))
    assert exc.value.field.endswith(field) or field in exc.value.field


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        scenario_file.load(tmp_path / "none.toml")


values = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True),
    st.booleans(),
    st.text(max_size=5),
    st.lists(st.lists(st.floats(-1e3, 1e3), max_size=3), max_size=3),
)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(sorted(scenario_file.KEYS) + ["junk"]), values, max_size=6))
def test_any_settings_give_a_valid_row_or_a_config_error(settings_):
    try:
        row = scenario_file.row_from_settings(settings_)
    except ConfigError:
        return
    S.validate_row(row)


def test_cli_cycles_from_a_file_and_repeated(tmp_path):
    p = write(tmp_path, "duration = 2.5\n[[cycle]]\nwarm = true\n[[cycle]]\ncold = 1.0\n")
    args = cli.build_parser().parse_args(["ecu", "--scenario-file", str(p), "--cycles", "3"])
    rows = cmd_ecu.cycle_rows(args)
    assert [r[S.COL_Z] for r in rows] == [0.0, 1.0, 0.0]
    assert [r[S.COL_SEED] for r in rows] == [0.0, 1.0, 2.0]  # each cycle its own noise


def test_cli_scenario_choice_conflicts(tmp_path, capsys):
    p = write(tmp_path, "seed = 1\n")
    assert cli.main(["ecu", "--fast", "--scenario-file", str(p), "--valve-fault-at", "3"]) == 2
    assert "error: valve_fault_at: (--valve-fault-at) cannot be combined" in capsys.readouterr().err
    assert cli.main(["ecu", "--fast", "--cycles", "0"]) == 2
    assert "error: cycles:" in capsys.readouterr().err
    assert cli.main(["ecu", "--fast", "--off-time", "0.01"]) == 2
    assert "error: off-time:" in capsys.readouterr().err
    assert cli.main(["ecu", "--fast", "--duration", "1.0"]) == 2
    assert "error: duration:" in capsys.readouterr().err
