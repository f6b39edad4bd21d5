"""Command-line arguments that choose one run: a named scenario, a TOML file, or explicit settings.

Every argument given is used or refused: with ``--scenario`` or ``--scenario-file``, the settings of
``scenarios.OVERRIDES`` (``--seed``, ``--duration``, ``--noise``, ``--kv0``, ``--load-nm``, the two fault sizes and
the ambient) are applied on top of the scenario, and the settings that define a scenario (start temperature, fault
onsets, load pulses, accessories) are refused with a ConfigError naming the argument (exit code 2).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError


def _pulse(text: str) -> tuple[float, float]:
    try:
        on, off = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"load pulse must be ON:OFF in seconds, got {text!r}") from None
    return on, off


def _accessory(text: str) -> S.Accessory:
    try:
        return S.Accessory.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group(
        "scenario (a name, a file, or explicit settings; --seed, --duration, --noise, --kv0, --load-nm and the "
        "fault sizes also apply on top of a name or a file)"
    )
    g.add_argument("--scenario", metavar="NAME", help=f"named scenario: {', '.join(sorted(S.NAMED))}")
    g.add_argument("--scenario-file", metavar="FILE.toml", help="scenario from a TOML file")
    g.add_argument("--seed", type=int, default=None, help="noise seed (default 0, or the file's)")
    g.add_argument("--valve-fault-at", type=float, metavar="S", help="IAC valve bias fault onset, s")
    g.add_argument("--pressure-fault-at", type=float, metavar="S", help="MAP sensor bias fault onset, s")
    g.add_argument("--valve-fault-size", type=float, default=None, metavar="PCT",
                   help=f"IAC valve fault size, %% opening, signed: + passes more air than commanded, - less "
                        f"(default {P.F_VALVE:g}, the paper's)")  # fmt: skip
    g.add_argument("--pressure-fault-size", type=float, default=None, metavar="KPA",
                   help=f"MAP sensor bias, kPa, signed: + reads high, - reads low (default {P.F_PRESS:g}, the "
                        "paper's)")  # fmt: skip
    g.add_argument("--load-pulse", type=_pulse, action="append", default=[], metavar="ON:OFF",
                   help="10 Nm load pulse from ON to OFF s (up to 2)")  # fmt: skip
    cold = g.add_mutually_exclusive_group()
    cold.add_argument("--cold", type=float, default=None, metavar="Z",
                      help="cold start, extra friction level 0..1 (default 1 = the coldest)")  # fmt: skip
    cold.add_argument("--warm", action="store_true", help="warm start (no extra friction)")
    g.add_argument("--kv0", type=float, default=None, help="volumetric efficiency factor (default 1)")
    g.add_argument("--duration", type=float, default=None, help=f"run length, s (default {P.DURATION_S:g})")
    g.add_argument("--load-nm", type=float, default=None, help=f"load pulse torque, Nm (default {P.LOAD_NM:g})")
    g.add_argument("--noise", type=float, default=None,
                   help="sensor noise scale (1 = the paper's SNRs, 0 = none; default 1)")  # fmt: skip
    e = parser.add_argument_group("envelope (defaults: the paper's ambient, no accessory; the ambient settings also "
                                  "apply on top of a name or a file)")  # fmt: skip
    amb = e.add_mutually_exclusive_group()
    amb.add_argument("--altitude", type=float, default=None, metavar="M",
                     help="ambient pressure of the standard atmosphere at M metres (0: 101.325 kPa, 2500: "
                          "74.68 kPa)")  # fmt: skip
    amb.add_argument("--ambient-kpa", type=float, default=None, metavar="KPA",
                     help="ambient pressure, kPa (default 99.79, the paper's)")  # fmt: skip
    e.add_argument("--ambient-c", type=float, default=None, metavar="C",
                   help="ambient temperature, degC (default 24.85 = 298 K, the paper's)")  # fmt: skip
    e.add_argument("--accessory", type=_accessory, action="append", default=[], metavar="NM@ON[+RISE][:OFF[+FALL]]",
                   help="an accessory load torque (up to 3, they add up): 15@30 a 15 Nm step at 30 s; "
                        "15@30+2:60+0.5 a 2 s ramp on and a 0.5 s ramp off from 60 s; 20@0:45 on from key-on, "
                        "dropped at 45 s")  # fmt: skip


# argument (dest) -> the option as the user typed it
_DEFINING = {"valve_fault_at": "--valve-fault-at", "pressure_fault_at": "--pressure-fault-at",
             "load_pulse": "--load-pulse", "cold": "--cold", "warm": "--warm", "accessory": "--accessory"}  # fmt: skip


def _check_finite(args: argparse.Namespace) -> None:
    for name in ("valve_fault_at", "pressure_fault_at", "cold", *S.OVERRIDES):
        v = getattr(args, name, None)
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(name, f"must be a finite number, got {v}")


def _refuse_defining(args: argparse.Namespace, base: str) -> None:
    for dest, opt in _DEFINING.items():
        if getattr(args, dest, None) not in (None, False, []):
            why = ("it defines the scenario (only --seed, --duration, --noise, --kv0, --load-nm, the fault sizes and "
                   "the ambient ")
            raise ConfigError(dest, f"({opt}) cannot be combined with {base}: {why}apply on top)")


def overrides(args: argparse.Namespace) -> dict:
    """The OVERRIDES settings given on the command line (None where not given)."""
    return {name: getattr(args, name, None) for name in S.OVERRIDES}


def apply_overrides(row: np.ndarray, args: argparse.Namespace, quiet: bool = False) -> np.ndarray:
    """``row`` with the command line's OVERRIDES applied (validated); notes (a shortened run) on stderr."""
    try:
        out, notes = S.with_settings(row, **overrides(args))
    except ConfigError as exc:
        raise ConfigError(exc.field, str(exc).split(": ", 1)[-1]) from None
    if not quiet:
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
    return out


def base_rows(args: argparse.Namespace) -> tuple[list[np.ndarray], str]:
    """The rows of the scenario the arguments name, before overrides (one per cycle for a file), and its name."""
    _check_finite(args)
    if args.scenario and args.scenario_file:
        raise ConfigError("scenario-file", "give a --scenario name or a --scenario-file, not both")
    if args.scenario:
        _refuse_defining(args, "--scenario")
        return [S.named(args.scenario, args.seed or 0).table[0].copy()], args.scenario
    if args.scenario_file:
        _refuse_defining(args, "--scenario-file")
        from pathlib import Path

        from idlemon.simbench import scenario_file

        notes: list[str] = []
        rows = scenario_file.load(args.scenario_file, notes)
        for note in notes:
            print(f"note: {args.scenario_file}: {note}", file=sys.stderr)
        return rows, Path(args.scenario_file).stem
    given = {k: v for k, v in overrides(args).items() if v is not None}
    sc = S.from_args(
        cold=0.0 if args.warm else (1.0 if args.cold is None else args.cold),
        valve_fault_at=args.valve_fault_at, pressure_fault_at=args.pressure_fault_at, load_pulses=args.load_pulse,
        accessories=getattr(args, "accessory", []), **given,
    )  # fmt: skip
    return [sc.table[0].copy()], "custom"


def scenario_rows(args: argparse.Namespace, quiet: bool = False) -> tuple[list[np.ndarray], str]:
    """The validated rows the arguments ask for: the scenario, then every setting given on top of it."""
    rows, name = base_rows(args)
    return [apply_overrides(r, args, quiet) for r in rows], name


def scenario_from_args(args: argparse.Namespace, quiet: bool = False) -> S.Scenarios:
    """One run (``idlemon sim``): a file with several [[cycle]] tables is refused."""
    rows, name = scenario_rows(args, quiet)
    if len(rows) != 1:
        raise ConfigError("scenario-file", f"{args.scenario_file} has {len(rows)} [[cycle]] tables; this command "
                          "runs one (idlemon ecu runs them all)")  # fmt: skip
    return S.Scenarios(rows[0][None, :].copy(), name=name, seed=int(rows[0][S.COL_SEED]))
