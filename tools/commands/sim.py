"""`idlemon sim`: simulate one run and write it (npz, csv, or a CAN log: blf, asc, log, trc)."""

from __future__ import annotations

import sys
from pathlib import Path

from idlemon.tools.scenario_args import add_scenario_arguments, scenario_from_args

from idlemon.errors import ConfigError

CAN_LOG_SUFFIXES = (".blf", ".asc", ".log", ".trc")


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("sim", help="simulate one run (npz, csv, or a CAN log of the DBC frames)")
    add_scenario_arguments(p)
    p.add_argument("--out", required=True, metavar="FILE", help="output: .npz, .csv, or .blf/.asc/.log/.trc")
    p.add_argument("--plot", metavar="PNG", help="also plot the known variables (like the paper's Figure 3)")
    p.add_argument("--states-plot", metavar="PNG", help="also plot the true states (like Figure 2)")
    p.set_defaults(func=run)


def run(args) -> int:
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix not in (".npz", ".csv", *CAN_LOG_SUFFIXES):
        raise ConfigError(
            "out", f"unknown output type {out.suffix!r}: use .npz, .csv, .blf, .asc, .log or .trc"
        )
    sc = scenario_from_args(args)
    from idlemon.simbench import plant, runio

    if suffix in CAN_LOG_SUFFIXES:
        from idlemon.simbench import canlog

        canlog.write_can_log(sc.table[0], out)
        print(f"wrote {out}")
        if not (args.plot or args.states_plot):
            return 0
    # the plots (and the npz/csv files) come from the batch kernel, which gives the same samples as the ECU
    b = plant.simulate_batch(sc.table, keep_truth=True)
    if suffix == ".npz":
        runio.save_npz(b, out)
    elif suffix == ".csv":
        runio.save_csv(b, out)
    if suffix not in CAN_LOG_SUFFIXES:
        print(f"wrote {out}: {b.t.size} samples from {b.t[0]:.3f} s to {b.t[-1]:.3f} s ({sc.name or 'custom'})")
    if b.stalled[0]:
        print(f"warning: the engine stalled (speed below 300 rpm) at {b.stall_t[0]:.3f} s", file=sys.stderr)
    if args.plot or args.states_plot:
        from idlemon.simbench import plots

        if args.plot:
            plots.plot_runs([(sc.name or "run", b)], Path(args.plot))
            print(f"wrote {args.plot}")
        if args.states_plot:
            plots.plot_states(b, Path(args.states_plot), sc.name or "run")
            print(f"wrote {args.states_plot}")
    return 0
