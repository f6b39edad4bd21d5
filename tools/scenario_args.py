"""Command-line arguments that choose one run: a named scenario, a TOML file, or explicit settings."""

from __future__ import annotations

import argparse
import math

from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError


def _pulse(text: str) -> tuple[float, float]:
    try:
        on, off = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"load pulse must be ON:OFF in seconds, got {text!r}") from None
    return on, off


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("scenario (a name, a file, or explicit settings)")
    g.add_argument("--scenario", metavar="NAME", help=f"named scenario: {', '.join(sorted(S.NAMED))}")
    g.add_argument("--scenario-file", metavar="FILE.toml", help="scenario from a TOML file")
    g.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    g.add_argument("--valve-fault-at", type=float, metavar="S", help="IAC valve bias fault onset, s")
    g.add_argument("--pressure-fault-at", type=float, metavar="S", help="MAP sensor bias fault onset, s")
    g.add_argument("--load-pulse", type=_pulse, action="append", default=[], metavar="ON:OFF",
                   help="10 Nm load pulse from ON to OFF s (up to 2)")  # fmt: skip
    cold = g.add_mutually_exclusive_group()
    cold.add_argument("--cold", type=float, default=None, metavar="Z",
                      help="cold start, extra friction level 0..1 (default 1 = the coldest)")  # fmt: skip
    cold.add_argument("--warm", action="store_true", help="warm start (no extra friction)")
    g.add_argument("--kv0", type=float, default=1.0, help="volumetric efficiency factor (default 1)")
    g.add_argument("--duration", type=float, default=P.DURATION_S, help="run length, s (default 120)")
    g.add_argument("--load-nm", type=float, default=P.LOAD_NM, help="load pulse torque, Nm (default 10)")
    g.add_argument(
        "--noise", type=float, default=1.0, help="sensor noise scale (1 = the paper's SNRs, 0 = none)"
    )


def scenario_from_args(args: argparse.Namespace) -> S.Scenarios:
    explicit = (args.valve_fault_at is not None or args.pressure_fault_at is not None or args.load_pulse
                or args.cold is not None or args.warm)  # fmt: skip
    if sum(bool(x) for x in (args.scenario, args.scenario_file, explicit)) > 1:
        raise ConfigError(
            "scenario", "give a --scenario name, a --scenario-file, or explicit settings, not several"
        )
    for name in (
        "seed",
        "valve_fault_at",
        "pressure_fault_at",
        "kv0",
        "duration",
        "noise",
        "cold",
        "load_nm",
    ):
        v = getattr(args, name)
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(name, f"must be a finite number, got {v}")
    if args.scenario:
        return S.named(args.scenario, args.seed)
    if args.scenario_file:
        return S.from_toml(args.scenario_file)
    return S.from_args(
        seed=args.seed, cold=0.0 if args.warm else (1.0 if args.cold is None else args.cold), kv0=args.kv0,
        valve_fault_at=args.valve_fault_at, pressure_fault_at=args.pressure_fault_at,
        load_pulses=args.load_pulse, duration=args.duration, noise=args.noise, load_nm=args.load_nm,
    )  # fmt: skip
