"""Simulator ECU on a bus: frames/s in fast mode, period jitter in realtime mode (virtual and hub buses).

Fast: the whole scenario as fast as the bus takes it, a receiver thread counting what arrives. Realtime: the
ECU paced at 5 ms for --seconds; the figures are |period - 5 ms| and the lateness against the deadlines
t0 + k * 5 ms (median, p99, max), next to a bare ``time.sleep`` loop paced the same way on the same machine,
which is the floor any Python pacing can reach there. The hub case runs a python-can-remote server on
127.0.0.1 in this process: ECU -> websocket -> hub -> receiver.
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import can
import numpy as np
from idlemon.simbench import ecu as sim_ecu
from idlemon.simbench import scenarios as S


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=None,
                        help="realtime measurement length, s (default 10)")  # fmt: skip
    parser.add_argument("--fast-seconds", type=float, default=None,
                        help="simulated seconds in the fast run, at least 2.5 (default 120: one scenario)")  # fmt: skip
    parser.add_argument("--bus", choices=("alone", "virtual", "hub", "both", "all"), default="all",
                        help="alone: a virtual bus nobody listens to (the ECU's own cost); virtual: with a "
                             "receiver thread; hub: through python-can-remote; both: virtual+hub; default all")
    parser.add_argument("--mode", choices=("fast", "realtime", "both"), default="both", help="default both")
    parser.add_argument("--spin-us", type=float, default=None, help="realtime: busy-wait before deadlines, us")
    parser.add_argument("--no-baseline", action="store_true", help="skip the bare time.sleep pacing loop")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")


class _Receiver:
    def __init__(self, bus: can.BusABC):
        self.bus = bus
        self.n = 0
        self.t_last = 0.0  # monotonic time of the last frame received
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="bench-rx", daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            if self.bus.recv(timeout=0.1) is not None:
                self.n += 1
                self.t_last = time.monotonic()

    def stop(self, quiet_s: float = 0.3) -> int:
        last, t_end = -1, time.monotonic() + 30.0
        while self.n != last and time.monotonic() < t_end:  # until nothing more arrives
            last = self.n
            time.sleep(quiet_s)
        self._stop.set()
        self._th.join(5)
        return self.n


def _open(kind: str):
    """(ECU bus, receiver bus or None, cleanup) for 'alone', 'virtual' or 'hub'."""
    if kind == "alone":
        return can.Bus(interface="virtual", channel=f"bench-{time.monotonic_ns()}"), None, lambda: None
    if kind == "virtual":
        ch = f"bench-{time.monotonic_ns()}"
        a = can.Bus(interface="virtual", channel=ch)
        b = can.Bus(interface="virtual", channel=ch)
        return a, b, lambda: None
    from can_remote.server import RemoteServer

    ch = f"benchhub-{time.monotonic_ns()}"
    server = RemoteServer("127.0.0.1", 0, interface="virtual", channel=ch)
    th = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    th.start()
    a = can.Bus(interface="remote", channel=f"ws://127.0.0.1:{server.server_port}/")
    b = can.Bus(interface="virtual", channel=ch)

    def cleanup():
        server.shutdown()
        server.server_close()
        th.join(5)

    return a, b, cleanup


def _row(duration: float) -> np.ndarray:
    return S.named("fig3-faulty").table[0].copy() if duration == 120.0 else S.from_args(duration=duration).table[0]


def bench_fast(kind: str, sim_seconds: float) -> dict:
    row = _row(sim_seconds)
    ecu_bus, rx_bus, cleanup = _open(kind)
    try:
        rx = _Receiver(rx_bus) if rx_bus is not None else None
        ecu = sim_ecu.SimulatorEcu(ecu_bus, [row], realtime=False, off_time_s=0.1)
        t0 = time.monotonic()
        ecu.run()
        got = rx.stop() if rx else 0
        e2e_s = rx.t_last - t0 if rx else float("nan")
    finally:
        ecu_bus.shutdown()
        if rx_bus is not None:
            rx_bus.shutdown()
        cleanup()
    c = ecu.counters
    return {"bus": kind, "mode": "fast", "sim_s": sim_seconds, "wall_s": ecu.wall_s, "frames_sent": c.frames_sent,
            "frames_received": got, "send_errors": c.frames_failed, "frames_per_s": c.frames_sent / ecu.wall_s,
            "samples_per_s": c.samples / ecu.wall_s, "realtime_factor": sim_seconds / ecu.wall_s,
            "end_to_end_s": e2e_s, "received_per_s": got / e2e_s if e2e_s > 0 else float("nan")}  # fmt: skip


def bench_realtime(kind: str, seconds: float, spin_s: float) -> dict:
    n_slots = int(round(seconds / sim_ecu.SLOT_S))
    row = _row(max(seconds + 1.0, 3.0))
    ecu_bus, rx_bus, cleanup = _open(kind)
    try:
        rx = _Receiver(rx_bus) if rx_bus is not None else None
        ecu = sim_ecu.SimulatorEcu(ecu_bus, [row], realtime=True, max_slots=n_slots, spin_s=spin_s)
        ecu.run()
        got = rx.stop() if rx else 0
    finally:
        ecu_bus.shutdown()
        if rx_bus is not None:
            rx_bus.shutdown()
        cleanup()
    c = ecu.counters
    return {"bus": kind, "mode": "realtime", "seconds": seconds, "spin_us": spin_s * 1e6, "slots": c.slots,
            "frames_sent": c.frames_sent, "frames_received": got, "late_slots": c.late_slots,
            "resyncs": c.resyncs, **ecu.timing.summary()}  # fmt: skip


def bench_sleep_baseline(seconds: float) -> dict:
    """A bare loop sleeping to deadlines t0 + k * 5 ms: the pacing floor of this machine."""
    n = int(round(seconds / sim_ecu.SLOT_S))
    t = np.empty(n)
    t0 = time.monotonic()
    for k in range(n):
        d = t0 + k * sim_ecu.SLOT_S
        r = d - time.monotonic()
        if r > 0:
            time.sleep(r)
        t[k] = time.monotonic()
    lat = (t - (t0 + np.arange(n) * sim_ecu.SLOT_S)) * 1e6
    dev = np.abs(np.diff(t) - sim_ecu.SLOT_S) * 1e6
    return {"mode": "sleep-baseline", "seconds": seconds,
            "period_jitter_us": {"median": float(np.median(dev)), "p99": float(np.percentile(dev, 99)),
                                 "max": float(dev.max())},
            "lateness_us": {"median": float(np.median(lat)), "p99": float(np.percentile(lat, 99)),
                            "max": float(lat.max())}}  # fmt: skip


def _print(r: dict) -> None:
    if r["mode"] == "fast" and r["bus"] == "alone":
        print(f"fast     {'alone':8s} {r['frames_per_s']:9.0f} frames/s sent, nobody listening ({r['frames_sent']} "
              f"frames; {r['samples_per_s']:.0f} samples/s, {r['realtime_factor']:.1f}x real time)")
        return
    if r["mode"] == "fast":
        print(f"fast     {r['bus']:8s} {r['frames_per_s']:9.0f} frames/s sent, {r['received_per_s']:9.0f} frames/s "
              f"end to end ({r['frames_sent']} frames, {r['frames_received']} received, {r['send_errors']} not "
              f"sent; {r['samples_per_s']:.0f} samples/s, {r['realtime_factor']:.1f}x real time)")  # fmt: skip
        return
    pj, lt = r["period_jitter_us"], r["lateness_us"]
    head = f"realtime {r['bus']:8s}" if r["mode"] == "realtime" else "sleep    baseline"
    print(f"{head} |T-5ms| us: median {pj['median']:7.1f}  p99 {pj['p99']:8.1f}  max {pj['max']:8.1f}   "
          f"lateness us: median {lt['median']:7.1f}  p99 {lt['p99']:8.1f}  max {lt['max']:8.1f}")  # fmt: skip
    if r["mode"] == "realtime":
        print(f"         {'':8s} {r['slots']} slots over {r['seconds']:g} s, mean period {r['period_mean_us']:.2f} us, "
              f"late slots {r['late_slots']}, resyncs {r['resyncs']}, {r['frames_sent']} frames sent, "
              f"{r['frames_received']} received")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from idlemon.errors import ConfigError

    # every argument given is used: the realtime ones are refused with --mode fast and the fast one with realtime
    if args.mode == "fast":
        for name, v in (("seconds", args.seconds), ("spin-us", args.spin_us), ("no-baseline", args.no_baseline)):
            if v not in (None, False):
                raise ConfigError(name, "is a realtime setting; --mode fast does not use it")
    if args.mode == "realtime" and args.fast_seconds is not None:
        raise ConfigError("fast-seconds", "is the fast run's length; --mode realtime does not use it")
    seconds = 10.0 if args.seconds is None else args.seconds
    fast_seconds = 120.0 if args.fast_seconds is None else args.fast_seconds
    spin_us = 0.0 if args.spin_us is None else args.spin_us
    for name, v, lo in (("seconds", seconds, 0.1), ("fast-seconds", fast_seconds, 2.5)):
        if not (np.isfinite(v) and lo <= v <= 3600):
            raise ConfigError(name, f"must be in [{lo:g}, 3600] s, got {v}")
    if not (np.isfinite(spin_us) and 0 <= spin_us <= 5000):
        raise ConfigError("spin-us", f"must be in [0, 5000] us, got {spin_us}")
    kinds = {"both": ("virtual", "hub"), "all": ("alone", "virtual", "hub")}.get(args.bus, (args.bus,))
    results = []
    if args.mode in ("fast", "both"):
        for kind in kinds:
            results.append(bench_fast(kind, fast_seconds))
            _print(results[-1])
    if args.mode in ("realtime", "both"):
        for kind in kinds:
            results.append(bench_realtime(kind, seconds, spin_us * 1e-6))
            _print(results[-1])
        if not args.no_baseline:
            results.append(bench_sleep_baseline(seconds))
            _print(results[-1])
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(run(p.parse_args()))
