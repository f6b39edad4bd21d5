"""`idlemon bench estimator-cycles --both` and `idlemon bench estimator-floor` on tiny budgets, in process: the
repair cases make no false DTC, healthy runs raise no valve alarm, and bad sizes name their field."""

from __future__ import annotations

import re

from idlemon.tools import cli


def test_repair_cases_make_no_false_dtc(capsys):
    # one engine per row: 20 size/sign rows per repair case; before the key-on check refused tied hypotheses, the
    # "sensor replaced" case made a false P0106 in about a fifth of its engines
    assert cli.main(["bench", "estimator-cycles", "--both", "--engines", "1", "--seed", "31"]) == 0
    out = capsys.readouterr().out
    totals = dict(re.findall(r"repaired (\w+)\s*: \d+ engines, (\d+) false DTCs", out))
    assert set(totals) == {"none", "valve", "sensor", "both"}, out
    assert all(v == "0" for v in totals.values()), out


def test_floor_healthy_runs_raise_no_valve_alarm(capsys):
    assert cli.main(["bench", "estimator-floor", "--runs", "3", "--fault-runs", "2", "--seed", "23"]) == 0
    out = capsys.readouterr().out
    alarms = re.findall(r"runs with a valve alarm \((shipped|scaled midpoint)\): (\d+) of (\d+)", out)
    assert len(alarms) == 4, out  # two populations, two midpoints
    assert all(a == "0" and n == "3" for kind, a, n in alarms if kind == "shipped"), out
    # the bias rows: the largest one (1.5 times the shipped test's smallest detected bias) is seen at the shipped
    # midpoint within 5 s in both populations
    rows = re.findall(r"^\s+0\.066 %\s+([\d.]+) %", out, re.M)
    assert len(rows) == 2 and all(float(r) >= 50.0 for r in rows), out


def test_bad_engine_count_names_the_field(capsys):
    assert cli.main(["bench", "estimator-cycles", "--both", "--engines", "0"]) == 2
    assert "engines" in capsys.readouterr().err
