"""Every command-line argument a subcommand accepts is used or refused (exit code 2 naming it), never dropped.

One static test per subcommand (every option is read by the code that runs it) and behavioural tests of the
combinations that used to be dropped without a word.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import sys

import numpy as np
import pytest
from idlemon.simbench import runio
from idlemon.simbench import scenarios as S
from idlemon.tools import scenario_args
from idlemon.tools.cli import build_parser, main
from idlemon.tools.commands import ecu as cmd_ecu

# options whose use is implicit, with the reason
IMPLICIT = {("elm327", "pty"): "the other choice of the required pair --pty / --tcp: no --tcp means --pty"}
# modules that read options for the commands (scenario_args reads the names of scenarios.OVERRIDES)
HELPERS = ("idlemon.tools.scenario_args", "idlemon.tools.busargs", "idlemon.simbench.scenarios")


def _subparsers(parser):
    found = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return found[0].choices if found else None


def _loaded(parser):
    """The parser with its arguments (a parser that adds them only when it parses gets them now)."""
    load = getattr(parser, "_loader", None)
    if load is not None:
        parser._loader = None
        load(parser)
    return parser


def _commands():
    out = []
    for name, sp in _subparsers(build_parser()).items():
        group = _subparsers(sp)
        if group is not None:  # a group of subcommands (bench)
            out += [(f"{name} {n}", _loaded(p)) for n, p in group.items()]
        else:
            out.append((name, _loaded(sp)))
    return out


def _names_read(module) -> set[str]:
    """Attribute names and string constants in a module's source (args.X, getattr(args, "X"), vars(args)[X])."""
    tree = ast.parse(inspect.getsource(module))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            names.add(node.attr)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            names.add(node.value)
    return names


COMMANDS = _commands()


@pytest.mark.parametrize(("name", "parser"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_every_option_of_the_subcommand_is_read(name, parser):
    func = parser.get_default("func")
    read = _names_read(sys.modules[func.__module__])
    for helper in HELPERS:
        __import__(helper)
        read |= _names_read(sys.modules[helper])
    unread = [a.dest for a in parser._actions if a.dest not in ("help", "func") and a.dest not in read
              and (name, a.dest) not in IMPLICIT]  # fmt: skip
    assert not unread, f"idlemon {name}: options accepted and never read: {unread}"


def _args(argv):
    sp = _subparsers(build_parser())
    return sp[argv[0]].parse_args(argv[1:])


# --- sim / ecu: settings on top of a named scenario or a file -------------------------------------


def test_sim_applies_duration_seed_noise_kv0_load_and_sizes_on_top_of_a_named_scenario(tmp_path, capsys):
    out = tmp_path / "r.npz"
    argv = ["sim", "--scenario", "fig3-faulty", "--duration", "30", "--seed", "5", "--noise", "0.5", "--kv0",
            "1.01", "--load-nm", "8", "--valve-fault-size", "-0.1", "--pressure-fault-size", "0.5"]  # fmt: skip
    assert main([*argv, "--out", str(out)]) == 0
    b = runio.load_npz(out)
    row = b.table[0]
    ref = S.named("fig3-faulty", 5).table[0]
    assert b.t[-1] == pytest.approx(29.995)
    assert (row[S.COL_SEED], row[S.COL_NOISE], row[S.COL_KV0], row[S.COL_LOAD]) == (5, 0.5, 1.01, 8.0)
    assert (row[S.COL_F_VALVE], row[S.COL_F_PRESS]) == (-0.1, 0.5)
    assert (row[S.COL_T_VALVE], row[S.COL_Z]) == (ref[S.COL_T_VALVE], ref[S.COL_Z]) == (20.0, 1.0)
    # the pressure fault (80 s) and the pulses (40 s, 75 s) lie after the new end: said, not silently dropped
    err = capsys.readouterr().err
    assert row[S.COL_T_PRESS] == row[S.COL_ON1] == np.inf and "before the pressure fault at 80 s" in err


@pytest.mark.parametrize("opt", [["--warm"], ["--cold", "0.5"], ["--valve-fault-at", "3"], ["--load-pulse", "3:4"]])
def test_settings_that_define_a_scenario_are_refused_with_a_name_or_a_file(tmp_path, capsys, opt):
    f = tmp_path / "s.toml"
    f.write_text("seed = 2\n")
    for base in (["--scenario", "fig3-healthy"], ["--scenario-file", str(f)]):
        assert main(["sim", *base, *opt, "--out", str(tmp_path / "x.npz")]) == 2
        assert f"({opt[0]}) cannot be combined with {base[0]}" in capsys.readouterr().err


def test_sim_plots_with_a_can_log_output(tmp_path):
    png = tmp_path / "p.png"
    assert main(["sim", "--warm", "--duration", "4", "--out", str(tmp_path / "r.asc"), "--plot", str(png)]) == 0
    assert (tmp_path / "r.asc").stat().st_size > 0 and png.stat().st_size > 0


def test_ecu_applies_the_settings_on_top_of_every_cycle_of_a_file_and_runs_the_duration_asked(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("[[cycle]]\nvalve_fault_at = 3.0\n[[cycle]]\nwarm = true\n")
    rows = cmd_ecu.cycle_rows(_args(["ecu", "--scenario-file", str(f), "--duration", "20", "--noise", "0",
                                     "--seed", "9", "--valve-fault-size", "-0.2"]))  # fmt: skip
    assert [r[S.COL_DURATION] for r in rows] == [20.0, 20.0] and [r[S.COL_SEED] for r in rows] == [9, 10]
    assert all(r[S.COL_NOISE] == 0.0 and r[S.COL_F_VALVE] == -0.2 for r in rows)
    assert rows[0][S.COL_T_VALVE] == 3.0 and rows[1][S.COL_Z] == 0.0
    assert main(["ecu", "--scenario", "fig3-healthy", "--fast", "--duration", "5", "-q", "--json", "-"]) == 0
    assert '"samples": 1000' in capsys.readouterr().out


def test_monitor_refuses_a_negative_report_period(capsys):
    assert main(["monitor", "--duration", "1", "--report-every", "-1"]) == 2  # it printed every 0.2 s
    assert "error: report-every" in capsys.readouterr().err


def test_ecu_refuses_spin_without_realtime(capsys):
    assert main(["ecu", "--fast", "--duration", "3", "--spin-us", "50"]) == 2
    assert "error: spin-us" in capsys.readouterr().err


def test_explicit_settings_still_validate_against_their_own_duration():
    with pytest.raises(Exception) as exc:
        scenario_args.scenario_from_args(_args(["sim", "--valve-fault-at", "50", "--duration", "40", "--out", "x"]))
    assert getattr(exc.value, "field", "") == "valve_fault_at"


# --- demo, bench ----------------------------------------------------------------------------------


def test_demo_timeline_names_the_scenarios_fault_sizes(capsys):
    from idlemon.tools.commands import demo as cmd_demo

    row, _ = S.with_settings(S.named("fig3-faulty").table[0], valve_fault_size=-0.1)

    class Mon:
        events: list = []

    cmd_demo._timeline(Mon(), [row])
    out = capsys.readouterr().out
    assert "IAC valve fault (-0.1 %) injected" in out and "MAP sensor fault (+1.797 kPa) injected" in out


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["ecu", "--mode", "fast", "--seconds", "3"], "seconds"),
        (["ecu", "--mode", "fast", "--spin-us", "20"], "spin-us"),
        (["ecu", "--mode", "fast", "--no-baseline"], "no-baseline"),
        (["ecu", "--mode", "realtime", "--fast-seconds", "10"], "fast-seconds"),
        (["ecu", "--fast-seconds", "1"], "fast-seconds"),  # was raised to 2.5 s without a word
        (["fdi", "--method", "lda", "--n-fit", "10"], "n-fit"),
        (["fdi", "--n-population", "50"], "n-population"),
        (["fdi", "--population-seed", "3"], "population-seed"),
        (["plant", "--ivp-runs", "0"], "ivp-runs"),
    ],
)
def test_bench_refuses_arguments_its_mode_does_not_use(capsys, argv, field):
    assert main(["bench", *argv]) == 2
    assert f"error: {field}:" in capsys.readouterr().err
