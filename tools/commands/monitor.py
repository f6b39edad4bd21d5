"""`idlemon monitor`: the monitor ECU on a bus, until SIGINT/SIGTERM (or --duration)."""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import threading
import time

from idlemon.tools import busargs

from idlemon.errors import ConfigError


def add_core_argument(p) -> None:
    """``--core``: which monitor core runs under the host layer (monitor_ecu.CORES)."""
    from idlemon.firmware.host.monitor_ecu import CORES

    p.add_argument("--core", choices=CORES, default="python",
                   help="python: the jitted Python core (default); c: the C port (firmware_c/, float32; "
                        "build it with `make cport`); fixed: the fixed-point core (integer only, jitted Python); "
                        "c-fixed: its C build (firmware_c/fixed/, `make cport`)")  # fmt: skip


def check_core(name: str) -> None:
    """Before anything opens: a C core whose library is not built (or does not match) is a ConfigError (exit 2)
    naming the command that builds it."""
    if name not in ("c", "c-fixed"):
        return
    from idlemon.firmware.host import c_monitor
    from idlemon.firmware.host.c_core import CLibraryMissing
    from idlemon.firmware.host.c_fixed import FixedLib

    try:
        if name == "c":
            c_monitor.library()
        else:
            FixedLib()
    except CLibraryMissing as exc:
        raise ConfigError("core", f"{name}: {exc}") from exc


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("monitor", help="run the monitor ECU: detectors, DTC memory, OBD server, recording")
    busargs.add_bus_arguments(p)
    p.add_argument("--nvm", metavar="FILE",
                   help="DTC memory image, read at start and written on every change; learned values in FILE.learn")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--rerun", metavar="FILE.rrd", help="write a rerun recording")
    rec.add_argument("--rerun-spawn", action="store_true", help="stream to a rerun viewer it starts")
    rec.add_argument("--rerun-connect", metavar="ADDR",
                     help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")  # fmt: skip
    p.add_argument("--clock", choices=("bus", "sim"), default="bus",
                   help="bus: frame timestamps (real time, default); sim: simulated time for `idlemon ecu --fast`")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S wall-clock seconds")
    p.add_argument("--report-every", type=float, default=10.0, metavar="S",
                   help="print the counters every S seconds (0 = never)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the final status as JSON")
    p.add_argument("--estimator", action="store_true",
                   help="also run the fault estimator beside the paper's detectors (calibration monitor."
                        "estimator_enabled; the DTC sources stay; every core), its learned values kept in FILE.learn "
                        "with the others")  # fmt: skip
    add_core_argument(p)
    p.set_defaults(func=run)


def open_recording(args):
    from idlemon.firmware.host.monitor_ecu import CHANNELS
    from idlemon.firmware.host.recording import RerunLog

    if args.rerun:
        return RerunLog(list(CHANNELS), path=args.rerun)
    if args.rerun_spawn:
        return RerunLog(list(CHANNELS), spawn=True)
    if args.rerun_connect:
        if "127.0.0.1" not in args.rerun_connect and "localhost" not in args.rerun_connect:
            raise ConfigError("rerun_connect", "only viewers on 127.0.0.1 (loopback) are allowed")
        return RerunLog(list(CHANNELS), connect=args.rerun_connect)
    return None


def run(args) -> int:
    from idlemon.firmware.host.monitor_ecu import MonitorEcu, obd_bus_for

    if args.duration is not None and not args.duration > 0:
        raise ConfigError("duration", f"must be > 0 seconds, got {args.duration}")
    if not (args.report_every >= 0 and math.isfinite(args.report_every)):
        raise ConfigError("report-every", f"must be >= 0 seconds (0 = never), got {args.report_every}")
    check_core(args.core)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    bus = busargs.open_bus(args)
    try:  # the diagnostic receive path: a second connection filtered to the OBD request IDs
        obd_bus = obd_bus_for(dict(busargs.bus_config(args), ignore_config=True))
    except Exception as exc:  # an interface that allows one handle: diagnostics share the monitor's connection
        obd_bus = None
        print(f"OBD requests share the monitor's bus connection ({type(exc).__name__}: {exc})", file=sys.stderr)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    mon = None
    try:
        mon = MonitorEcu(bus, nvm_path=args.nvm, recording=open_recording(args), clock=args.clock,
                         obd_bus=obd_bus, core=args.core, estimator=args.estimator)  # fmt: skip
        if mon.nvm is not None and mon.nvm.load_message:
            print(f"nvm: {mon.nvm.load_message}", file=sys.stderr)
        if mon.learn_nvm is not None and mon.learn_nvm.load_message:
            print(f"nvm: {mon.learn_nvm.load_message}", file=sys.stderr)
            if args.estimator:
                print(f"nvm: {mon.estimator_learned_text()}", file=sys.stderr)
        mon.start()
        print(f"monitor ({args.core} core) on {busargs.describe(busargs.bus_config(args))}, clock {args.clock}; "
              "Ctrl-C stops", file=sys.stderr)  # fmt: skip
        t0 = last = time.monotonic()
        while not stop.wait(0.2):
            now = time.monotonic()
            if args.duration is not None and now - t0 >= args.duration:
                break
            if args.report_every and now - last >= args.report_every:
                last = now
                s = mon.status()
                dtcs = ", ".join(f"{k}=0x{v:02X}" for k, v in s["dtcs"].items())
                print(f"frames {s['supervision']['rx']} used {s['supervision']['used']}, DTCs {dtcs}, "
                      f"MIL {'ON' if s['mil'] else 'off'}", file=sys.stderr)  # fmt: skip
    finally:
        if mon is not None:
            mon.stop()
        bus.shutdown()
        if obd_bus is not None:
            obd_bus.shutdown()
    s = mon.status()
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print(json.dumps(s))
    return 0
