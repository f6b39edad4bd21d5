"""``idlemon elm327``: an ELM327 adapter on a pty or loopback TCP port, bridged to a CAN bus.

Scan-tool software that speaks the ELM327 AT/hex protocol (python-OBD, phone apps, PC scan tools) talks to
the bridge; its OBD requests become ISO-TP exchanges on the bus (see tools/tester/elm327.py,
tools/tester/elm327_bridge.py, docs/elm327.md)::

    idlemon elm327 -i remote -c ws://127.0.0.1:54701/ --pty          # prints e.g. /dev/pts/3
    idlemon elm327 -i socketcan -c vcan0 --tcp 127.0.0.1:35000       # the Wi-Fi adapters' port

stdout gets one line, the pty path or ``socket://127.0.0.1:PORT`` (the bound port when PORT is 0); the rest
goes to stderr. Runs until Ctrl-C / SIGTERM (or ``--duration`` seconds).
"""

from __future__ import annotations

import signal
import sys
import threading
import time

from idlemon.tools import busargs
from idlemon.tools.tester.elm327 import PROTOCOL_NAMES, Elm327
from idlemon.tools.tester.elm327_bridge import BusExchange, PtyBridge, TcpBridge, parse_tcp_address

from idlemon.errors import ConfigError


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser(
        "elm327",
        help="ELM327 adapter emulation on a pty or loopback TCP port, bridged to the CAN bus",
        description=__doc__.split("\n\n")[0].split(": ", 1)[1],
    )
    busargs.add_bus_arguments(p)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pty", action="store_true",
                       help="serve on a new pseudo-terminal (its path is printed)")
    where.add_argument("--tcp", metavar="127.0.0.1:PORT",
                       help="serve on a loopback TCP port (Wi-Fi adapters use 35000; 0 = any free port)")
    p.add_argument("--protocol", default="0", metavar="N", type=str.upper,
                   help="protocol stored at power-up: 0 automatic (default), 6/8 CAN 11-bit, 7/9 CAN 29-bit")
    p.add_argument("--voltage", type=float, default=12.6, help="what ATRV reports, in V (default 12.6)")
    p.add_argument("--linefeeds", action="store_true", help="CR LF line ends at power-up (ATL1)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.set_defaults(func=run)


def _validate(args) -> tuple[str, int] | None:
    if args.protocol not in PROTOCOL_NAMES:
        raise ConfigError("protocol", f"{args.protocol!r} is not one of {', '.join(PROTOCOL_NAMES)}")
    if not 0.0 <= args.voltage <= 99.9:
        raise ConfigError("voltage", f"{args.voltage!r} V is outside 0-99.9 V")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError("duration", f"{args.duration!r} must be > 0 s")
    return parse_tcp_address(args.tcp) if args.tcp is not None else None


def run(args) -> int:
    tcp = _validate(args)
    config = busargs.bus_config(args)
    stop = threading.Event()
    bus = busargs.open_bus(args)
    exchange = BusExchange(bus)
    bridge = None
    try:
        engine = Elm327(exchange, voltage=args.voltage, bitrate=int(config.get("bitrate") or 500_000),
                        linefeeds=args.linefeeds, protocol=args.protocol)
        if tcp is None:
            bridge = PtyBridge(engine)
            where = bridge.path
        else:
            bridge = TcpBridge(engine, *tcp)
            host, port = bridge.address
            where = f"socket://{host}:{port}" if ":" not in host else f"socket://[{host}]:{port}"
        bridge.start()
        print(where, flush=True)
        print(f"idlemon elm327: ELM327 bridge on {where}, bus {busargs.describe(config)}; Ctrl-C stops",
              file=sys.stderr, flush=True)
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, lambda *_: stop.set())
        end = None if args.duration is None else time.monotonic() + args.duration
        try:
            while not stop.is_set() and bridge.error is None:
                if end is not None and time.monotonic() >= end:
                    break
                stop.wait(0.1)
        except KeyboardInterrupt:
            pass
        if bridge.error is not None:
            print(f"idlemon elm327: bridge failed: {bridge.error!r}", file=sys.stderr)
            return 1
        print(f"idlemon elm327: {engine.requests} requests, {engine.errors} bus errors, "
              f"{bridge.clients} TCP clients" if tcp else
              f"idlemon elm327: {engine.requests} requests, {engine.errors} bus errors", file=sys.stderr)
        return 0
    finally:
        if bridge is not None:
            bridge.stop()
        exchange.close()
        bus.shutdown()
