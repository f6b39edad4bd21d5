"""`idlemon ecu`: the engine simulator as an ECU on a CAN bus (DBC frames, operation cycles, harness frame).

Sends EngineSensors + SimTruth every 5 ms and EngineStatus every 100 ms (dbc/idlemon.dbc), listens for
HarnessCommand frames, and prints what it did (frames, send errors, saturated values, harness events, pacing
jitter) at the end. Ctrl-C or SIGTERM ends the run after the current slot, with the summary.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading

import numpy as np
from idlemon.simbench import scenarios as S
from idlemon.tools import busargs
from idlemon.tools.scenario_args import add_scenario_arguments, scenario_rows

from idlemon.errors import ConfigError


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("ecu", help="run the engine simulator as an ECU on a CAN bus",
                              description=__doc__.splitlines()[0])  # fmt: skip
    busargs.add_bus_arguments(p)
    add_scenario_arguments(p)
    g = p.add_argument_group("ECU")
    mode = g.add_mutually_exclusive_group()
    mode.add_argument("--realtime", dest="realtime", action="store_true", default=True,
                      help="pace the frames at 5 ms against a monotonic clock (default)")  # fmt: skip
    mode.add_argument("--fast", dest="realtime", action="store_false",
                      help="send as fast as the bus takes the frames")  # fmt: skip
    g.add_argument("--speed", type=float, default=None, metavar="X",
                   help="realtime at X times real time (slots every 5 ms / X; default 1): faster than real "
                        "time but paced, e.g. for receivers that cannot take --fast")  # fmt: skip
    g.add_argument("--cycles", type=int, default=None, metavar="N",
                   help="operation cycles (ignition on/off) to run (default 1, or the file's [[cycle]]s)")
    g.add_argument("--off-time", type=float, default=1.0, metavar="S",
                   help="ignition-off time after each cycle, s (status frames only; default 1)")  # fmt: skip
    g.add_argument("--first-cycle", type=int, default=1, metavar="N",
                   help="operation cycle number of the first cycle (default 1)")  # fmt: skip
    g.add_argument("--no-truth", dest="truth", action="store_false", help="do not send SimTruth frames")
    g.add_argument("--send-timeout", type=float, default=None, metavar="S",
                   help="how long one send may wait for room in a full buffer before the frame is counted as "
                        "not sent (default: 0 in realtime, 1 s in fast mode)")  # fmt: skip
    g.add_argument("--spin-us", type=float, default=None, metavar="US",
                   help="realtime: busy-wait the last US microseconds before each deadline (default 0)")
    g.add_argument("--max-seconds", type=float, default=None, metavar="S",
                   help="stop after S seconds of simulated time (slots), whatever the scenario says")
    g.add_argument("--dbc", metavar="FILE", default=None,
                   help="DBC to check the frame codec against before starting (default: the packaged one)")
    g.add_argument("--json", metavar="FILE", help="also write the summary as JSON ('-' = stdout)")
    g.add_argument("-q", "--quiet", action="store_true", help="print events only at the end")
    p.set_defaults(func=run)


def cycle_rows(args: argparse.Namespace) -> list[np.ndarray]:
    """One scenario row per operation cycle, from the scenario arguments and --cycles."""
    from idlemon.simbench import scenario_file

    rows, _ = scenario_rows(args)
    return scenario_file.cycle_rows(rows, args.cycles)


def _fmt_summary(d: dict) -> list[str]:
    lines = [
        f"mode {d['mode']}, {d['wall_s']:.2f} s wall, {d['slots']} slots, {d['samples']} samples, "
        f"cycles {d['cycles_started']} started / {d['cycles_done']} completed"
        + ("" if d["done"] else " (stopped early)"),
        "frames sent: " + (", ".join(f"{k} {v}" for k, v in sorted(d["sent"].items())) or "none"),
    ]
    if d.get("frames_per_s") is not None:
        lines.append(f"throughput: {d['frames_per_s']:.0f} frames/s")
    if d["send_errors"]:
        lines.append("NOT SENT (buffer full / bus error): "
                     + ", ".join(f"{k} {v}" for k, v in sorted(d["send_errors"].items())))  # fmt: skip
    if d["range_events"]:
        lines.append("sent saturated with range flag: "
                     + ", ".join(f"{k} {v}" for k, v in sorted(d["range_events"].items())))  # fmt: skip
    harn = [f"{k[8:]} {d[k]}" for k in ("harness_ok", "harness_bad_crc", "harness_bad_dlc", "harness_bad_cmd",
                                        "harness_counter_errors") if d[k]]  # fmt: skip
    if harn:
        lines.append("harness frames: " + ", ".join(harn))
    if d["stalls"]:
        lines.append(f"WARNING: the engine stalled in {d['stalls']} cycle(s)")
    tm = d.get("timing")
    if tm and tm.get("n"):
        pj, lt = tm["period_jitter_us"], tm["lateness_us"]
        lines.append(f"period jitter |T - {tm['period_us'] / 1000:g} ms| (us): median {pj['median']:.0f}, "
                     f"p99 {pj['p99']:.0f}, "
                     f"max {pj['max']:.0f}; mean period {tm['period_mean_us']:.2f} us")  # fmt: skip
        lines.append(f"lateness vs schedule (us): median {lt['median']:.0f}, p99 {lt['p99']:.0f}, "
                     f"max {lt['max']:.0f}; late slots {d['late_slots']}, resyncs {d['resyncs']}")
    return lines


def run(args: argparse.Namespace) -> int:
    from idlemon.dbc import loader
    from idlemon.simbench import ecu as sim_ecu

    loader.load_checked(args.dbc)  # refuse to start on a DBC that does not load or does not match the codec
    rows = cycle_rows(args)
    if not (math.isfinite(args.off_time) and args.off_time >= 0.1):
        raise ConfigError("off-time", f"must be at least 0.1 s, got {args.off_time}")
    if args.spin_us is not None and not args.realtime:
        raise ConfigError("spin-us", "busy-waits before --realtime deadlines; --fast has none")
    spin_us = 0.0 if args.spin_us is None else args.spin_us
    if not (math.isfinite(spin_us) and 0 <= spin_us <= 5000):
        raise ConfigError("spin-us", f"must be in [0, 5000] us, got {args.spin_us}")
    if args.speed is not None and not args.realtime:
        raise ConfigError("speed", "paces --realtime; --fast is not paced")
    speed = 1.0 if args.speed is None else args.speed
    if not (math.isfinite(speed) and 0.0 < speed <= 1000.0):
        raise ConfigError("speed", f"must be in (0, 1000], got {speed}")
    st = args.send_timeout
    if st is not None and not (math.isfinite(st) and 0 <= st <= 60):
        raise ConfigError("send-timeout", f"must be in [0, 60] s, got {args.send_timeout}")
    max_slots = None
    if args.max_seconds is not None:
        if not (math.isfinite(args.max_seconds) and args.max_seconds > 0):
            raise ConfigError("max-seconds", f"must be a positive number, got {args.max_seconds}")
        max_slots = int(round(args.max_seconds / sim_ecu.SLOT_S))
    out = sys.stdout

    def on_event(slot: int, text: str) -> None:
        if not args.quiet:
            print(f"[{slot * sim_ecu.SLOT_S:9.3f} s] {text}", file=sys.stderr, flush=True)

    config = busargs.bus_config(args)
    with busargs.open_bus(args) as bus:
        ecu = sim_ecu.SimulatorEcu(bus, rows, realtime=args.realtime, truth=args.truth, off_time_s=args.off_time,
                             spin_s=spin_us * 1e-6, send_timeout_s=args.send_timeout, speed=speed,
                             max_slots=max_slots, first_cycle=args.first_cycle,
                             on_event=on_event)  # fmt: skip
        dur = sum(r[S.COL_DURATION] for r in rows)
        mode = ("realtime" if speed == 1.0 else f"realtime x{speed:g}") if args.realtime else "fast"
        print(f"idlemon ecu on {busargs.describe(config)}: {len(rows)} cycle(s), {dur:g} s with the ignition "
              f"on, {mode}; Ctrl-C stops", file=out, flush=True)  # fmt: skip
        old = None
        if threading.current_thread() is threading.main_thread():
            old = signal.signal(signal.SIGTERM, lambda *_: ecu.request_stop())
        rc = 0
        try:
            ecu.run()
        except KeyboardInterrupt:
            rc = 130
        except Exception as exc:  # the bus failed under us: say so, with the summary of what was sent
            print(f"idlemon ecu: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            rc = 1
        finally:
            if old is not None:
                signal.signal(signal.SIGTERM, old)
    summary = ecu.summary()
    if args.quiet and summary["events"]:
        for ev in summary["events"]:
            print(ev, file=sys.stderr)
    for line in _fmt_summary(summary):
        print(line, file=out)
    if args.json:
        text = json.dumps(summary, indent=1)
        if args.json == "-":
            print(text, file=out)
        else:
            with open(args.json, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
    return rc
