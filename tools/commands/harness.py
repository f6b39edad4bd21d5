"""`idlemon harness`: send one HarnessCommand frame to a running simulator ECU (fault / load injection).

Examples (the ECU on a hub or vcan0, this command on the same bus):
    idlemon harness -i remote -c ws://127.0.0.1:54701/ --valve on
    idlemon harness -i socketcan -c vcan0 --load 10 --pressure release
    idlemon harness -i socketcan -c vcan0 --end-cycle
"""

from __future__ import annotations

import argparse
import math

from idlemon.tools import busargs

from idlemon.errors import ConfigError

_FAULT = {"on": 2, "off": 1, "release": 3}


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("harness", help="send a fault/load injection frame to a running simulator ECU",
                              description=__doc__.splitlines()[0])  # fmt: skip
    busargs.add_bus_arguments(p)
    g = p.add_argument_group("command (one frame; fields not given are left unchanged)")
    g.add_argument("--valve", choices=sorted(_FAULT), help="IAC valve fault: force on/off, or release to the scenario")
    g.add_argument("--pressure", choices=sorted(_FAULT), help="MAP sensor bias fault: on/off/release")
    g.add_argument("--valve-fault-size", type=float, metavar="PCT",
                   help="with --valve on: signed size, %% opening (+ more air, - less; default the scenario's)")
    g.add_argument("--pressure-fault-size", type=float, metavar="KPA",
                   help="with --pressure on: signed MAP bias, kPa (default the scenario's)")  # fmt: skip
    g.add_argument("--load", metavar="NM|off", help="extra load torque in Nm (-100..100), or off")
    g.add_argument("--end-cycle", action="store_true", help="end the current operation cycle (ignition off)")
    g.add_argument("--counter", type=int, default=0, metavar="N", help="rolling counter value 0..15 (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from idlemon.firmware.core import frames as F
    from idlemon.simbench.ecu import send_harness

    if not 0 <= args.counter <= 15:
        raise ConfigError("counter", f"must be in 0..15, got {args.counter}")
    load_cmd, load_nm = F.CMD_NO_CHANGE, 0.0
    if args.load is not None:
        if args.load.lower() == "off":
            load_cmd = F.CMD_OFF
        else:
            try:
                load_nm = float(args.load)
            except ValueError:
                raise ConfigError("load", f"a torque in Nm or 'off', got {args.load!r}") from None
            if not math.isfinite(load_nm):
                raise ConfigError("load", f"must be finite, got {args.load}")
            load_cmd = F.CMD_ON
    valve = _FAULT.get(args.valve, F.CMD_NO_CHANGE)
    pressure = _FAULT.get(args.pressure, F.CMD_NO_CHANGE)
    cycle = F.CYCLE_END if args.end_cycle else F.CMD_NO_CHANGE
    for name, size, cmd in (("valve-fault-size", args.valve_fault_size, valve),
                            ("pressure-fault-size", args.pressure_fault_size, pressure)):  # fmt: skip
        if size is not None and cmd != F.CMD_ON:
            raise ConfigError(name, f"goes with --{name.split('-')[0]} on")
    if (valve, pressure, load_cmd, cycle) == (0, 0, 0, 0):
        raise ConfigError("harness", "nothing to send: give --valve, --pressure, --load or --end-cycle")
    with busargs.open_bus(args) as bus:
        send_harness(bus, args.counter, valve=valve, pressure=pressure, load=load_cmd, load_nm=load_nm,
                     cycle=cycle, valve_size=args.valve_fault_size,
                     pressure_size=args.pressure_fault_size)  # fmt: skip
    print(f"sent HarnessCommand 0x{F.HARNESS_ID:03X} on {busargs.describe(busargs.bus_config(args))}")
    return 0
