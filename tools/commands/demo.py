"""`idlemon demo`: the main job. The simulator ECU and the monitor ECU on the in-process virtual bus, the paper's
Figure 3 faulty case over two operation cycles (fast-forwarded), a timeline, what `idlemon obd dtc` prints, and a
rerun recording."""

from __future__ import annotations

import math
import re
import sys
import time
import uuid
from pathlib import Path

import can
from idlemon.firmware.core import frames as F


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("demo", help="the main job: simulator ECU + monitor + OBD query, with a recording",
                              description=__doc__)  # fmt: skip
    p.add_argument("--rerun", default="demo.rrd", metavar="PATH", help="recording to write (default demo.rrd)")
    p.add_argument("--scenario", default="fig3-faulty", help="named scenario of each cycle (default fig3-faulty)")
    p.add_argument("--cycles", type=int, default=2, help="operation cycles (default 2)")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the first cycle (cycle i uses seed + i)")
    p.add_argument("--estimator", action="store_true",
                   help="also run the fault estimator beside the paper's detectors (calibration monitor."
                        "estimator_enabled; the DTC sources stay): its estimates against the true fault sizes in the "
                        "recording's tab 'fault estimator', its magnitudes in mode 06 and the freeze frames")
    p.add_argument("--nvm", metavar="FILE", help="DTC memory image (default: none, the demo starts empty)")
    p.add_argument("--screenshot", metavar="PATH", help="also write the rerun viewer's picture of the recording "
                   "(PNG; headless under Xvfb, needs the Debian packages xvfb and mesa-vulkan-drivers)")
    p.add_argument("--window-size", default="1600x1000", metavar="WxH", help="viewer size for --screenshot")
    from idlemon.tools.commands.monitor import add_core_argument

    add_core_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from idlemon.firmware.host.monitor_ecu import CHANNELS, MonitorEcu
    from idlemon.firmware.host.recording import RerunLog
    from idlemon.simbench import scenarios as S
    from idlemon.simbench.ecu import SimulatorEcu
    from idlemon.tools.commands import obd as cmd_obd
    from idlemon.tools.tester.obd_client import ObdClient

    from idlemon.errors import ConfigError

    if args.screenshot is not None and not re.fullmatch(r"[1-9][0-9]{2,4}x[1-9][0-9]{2,4}", args.window_size):
        raise ConfigError("window-size", f"must be WIDTHxHEIGHT in pixels, e.g. 1600x1000, got {args.window_size!r}")
    if not 1 <= args.cycles <= 20:
        raise ConfigError("cycles", f"must be 1..20, got {args.cycles}")
    from idlemon.tools.commands.monitor import check_core

    check_core(args.core)
    rows = [S.named(args.scenario, args.seed + i).table[0] for i in range(args.cycles)]
    channel = f"idlemon-demo-{uuid.uuid4().hex[:8]}"
    buses = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False) for _ in range(2)]
    ecu_bus, mon_bus = buses
    rec = RerunLog(list(CHANNELS), path=args.rerun)
    sizes = (float(rows[0][S.COL_F_VALVE]), float(rows[0][S.COL_F_PRESS]))  # the recording's true fault sizes
    mon = MonitorEcu(mon_bus, nvm_path=args.nvm, recording=rec, clock="sim", core=args.core, truth_sizes=sizes)
    if args.estimator:
        mon.core.estimator_enabled = True
    print(f"simulator ECU + monitor ({args.core} core) on the virtual bus, {args.cycles} x {args.scenario} "
          "(fast-forwarded)")  # fmt: skip
    t0 = time.monotonic()
    try:
        mon.start()
        ecu = SimulatorEcu(ecu_bus, rows, realtime=False)
        counters = ecu.run()
        sent = counters.sent.get(F.SENSOR_ID, 0)
        mon.wait_received(sent, timeout=60.0)
        # and the status frames after the last sensor frame (the last ignition off): the timeline ends the same
        # way every run
        deadline = time.monotonic() + 10.0
        while mon.core.n_status < counters.sent.get(F.STATUS_ID, 0) and time.monotonic() < deadline:
            time.sleep(0.005)
        wall = time.monotonic() - t0
        status = mon.status()
        print(f"{sent} sensor frames in {wall:.1f} s ({sent / wall:,.0f} frames/s, "
              f"{sent * 0.005 / wall:.0f}x real time); monitor received {status['supervision']['rx']}, "
              f"used {status['supervision']['used']}")  # fmt: skip
        _timeline(mon, rows)
        print("\n$ idlemon obd dtc")
        # the tester plugs in now, as a scan tool would: a bus opened at the start would hold every frame of the
        # run in its queue, ahead of the answers
        tester_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        buses.append(tester_bus)
        notifier = can.Notifier(tester_bus, [], timeout=0.05)
        client = ObdClient(tester_bus, notifier, timeout=1.0)
        try:
            for action in ("dtc", "pending", "permanent"):
                _, text = cmd_obd.ACTION_FUNCS[action](client, True, None)
                print(text if action == "dtc" else f"  ({text.splitlines()[0]})")
        except cmd_obd.NoData as exc:
            print(f"NO DATA ({exc})", file=sys.stderr)
            return 1
        finally:
            client.close()
            notifier.stop()
    finally:
        mon.stop()
        for b in buses:
            b.shutdown()
    path = Path(args.rerun).resolve()
    print(f"\nrecording: {path}\nopen it with:  .venv/bin/rerun {args.rerun}   (or `rerun {args.rerun}`)")
    if args.screenshot:
        from idlemon.firmware.host.recording import ScreenshotUnavailable, screenshot

        try:
            png = screenshot(path, args.screenshot, size=args.window_size)
        except ScreenshotUnavailable as exc:
            print(f"screenshot: {exc}", file=sys.stderr)
            return 1
        print(f"screenshot: {png.resolve()}")
    return 0


def _timeline(mon, rows) -> None:
    """Fault onsets (from the scenario), detections with their delays, DTC and MIL events, in simulated time."""
    from idlemon.simbench import scenarios as S

    starts = [t for t, text in mon.events if "started (ignition on)" in text]
    starts = [0.0] + [t for t in starts if t > 0.0]
    lines = []
    for i, (row, t_start) in enumerate(zip(rows, starts, strict=False)):
        lines.append((t_start, f"cycle {i + 1}: ignition on"))
        for col, name, key in ((S.COL_T_VALVE, f"IAC valve fault ({row[S.COL_F_VALVE]:+g} %)", "valve alarm"),
                               (S.COL_T_PRESS, f"MAP sensor fault ({row[S.COL_F_PRESS]:+g} kPa)",
                                "pressure alarm")):  # fmt: skip
            onset = row[col]
            if not math.isfinite(onset):
                continue
            t_on = t_start + onset
            lines.append((t_on, f"  {name} injected"))
            for method in ("model-based", "data-driven"):
                hit = next((t for t, text in mon.events if text == f"{method} {key} raised" and t >= t_on - 1e-9
                            and (i + 1 >= len(starts) or t < starts[i + 1])), None)  # fmt: skip
                if hit is not None:
                    lines.append((hit, f"  {method} {key}: detected after {hit - t_on:.2f} s"))
                else:
                    lines.append((t_on, f"  {method} {key}: not detected in this cycle"))
    for t, text in mon.events:
        if text.startswith(("P0", "U0", "operation cycle")) and "started" not in text:
            lines.append((t, f"  {text}"))
    print("\ntimeline (simulated time):")
    for t, text in sorted(lines, key=lambda x: x[0]):
        print(f"{t:9.3f} s {text}")
