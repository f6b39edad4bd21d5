"""`idlemon replay LOG`: the monitor run offline over a recorded bus log (blf, asc, candump .log, trc, ...)."""

from __future__ import annotations

import json
from pathlib import Path

from idlemon.errors import ConfigError


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("replay", help="run the monitor offline over a recorded CAN log")
    p.add_argument("log", help="CAN log readable by python-can (blf, asc, log (candump), trc, csv, ...)")
    p.add_argument("--rerun", metavar="FILE.rrd", help="write a rerun recording of the run")
    p.add_argument("--clock", choices=("sim", "bus"), default="sim",
                   help="sim: frame-counted simulated time (default); bus: the log's timestamps")  # fmt: skip
    p.add_argument("--nvm", metavar="FILE", help="DTC memory image to start from and write back")
    p.add_argument("--json", action="store_true", help="print the final status as JSON")
    p.set_defaults(func=run)


def replay(path: str | Path, *, rerun: str | None = None, clock: str = "sim", nvm: str | None = None):
    """Feed every frame of a log to a monitor (no bus, no OBD server); returns the MonitorEcu, stopped."""
    import can
    from idlemon.firmware.host.monitor_ecu import CHANNELS, MonitorEcu
    from idlemon.firmware.host.recording import RerunLog

    p = Path(path)
    if not p.exists():
        raise ConfigError("log", f"{p} does not exist")
    try:
        reader = can.LogReader(str(p))
    except (ValueError, OSError) as exc:
        raise ConfigError("log", f"cannot read {p}: {exc}") from None
    rec = RerunLog(list(CHANNELS), path=rerun) if rerun else None
    mon = MonitorEcu(None, nvm_path=nvm, recording=rec, clock=clock, serve_obd=False)
    n = 0
    try:
        for msg in reader:
            mon.on_message_received(msg)
            n += 1
    except Exception as exc:  # a truncated or corrupt log: report how far it got
        raise ConfigError("log", f"{p}: unreadable after {n} frames: {exc}") from None
    finally:
        reader.stop()
        mon.stop()
    mon.frames_replayed = n
    return mon


def run(args) -> int:
    mon = replay(args.log, rerun=args.rerun, clock=args.clock, nvm=args.nvm)
    s = mon.status()
    s["frames_replayed"] = mon.frames_replayed
    if args.json:
        print(json.dumps({"status": s, "events": mon.events}, indent=2))
        return 0
    for t, text in mon.events:
        print(f"{t:9.3f} s  {text}")
    print(json.dumps(s))
    if args.rerun:
        print(f"wrote {args.rerun}")
    return 0
