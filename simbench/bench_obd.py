"""Benchmark: OBD request -> complete answer latency while sensor frames stream at 200 Hz.

Set-up, all in this process: the monitor ECU's OBD server (``ObdServer`` on its own bus and notifier, with a
listener standing in for the monitor that decodes every sensor frame), a sender streaming EngineSensors
frames at ``--rate`` Hz on deadlines (no drift), and the tester (``ObdClient``) on a third bus. Transport
``virtual`` (python-can virtual bus) or ``hub`` (python-can-remote hub on 127.0.0.1, every party a websocket
client, as across processes).

Per request kind (03 with 3 DTCs = 2 frames + flow control; 01 0C = single frame; 09 02 = 3 frames) it prints
the median, p99 and max of (a) request sent -> complete answer returned by the client and (b) request frame ->
first answer frame seen on the tester's bus (J1979 P2, limit 50 ms). Figures, no asserts.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time

import can
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.obd_isotp import ObdServer
from idlemon.tools.tester.obd_client import ObdClient

REQUESTS = {
    "03 (3 DTCs, 2 frames)": (b"\x03", True),
    "01 0C (1 frame)": (b"\x01\x0c", True),
    "09 02 VIN (3 frames)": (b"\x09\x02", True),
    "03 physical": (b"\x03", False),
}
P2_LIMIT_MS = 50.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--requests", type=int, default=300, help="requests per kind (default 300)")
    parser.add_argument("--rate", type=float, default=200.0, help="sensor frame rate in Hz (default 200)")
    parser.add_argument(
        "--transport",
        choices=("virtual", "hub"),
        default="virtual",
        help="virtual bus in-process, or a python-can-remote hub on 127.0.0.1",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _memory() -> dtc.DtcState:
    st = dtc.init(dtc.make_cal(TABLE))
    for cycle in range(2):
        dtc.operation_cycle_start(st)
        for i, t in ((dtc.PRESSURE, 100), (dtc.VALVE, 200), (dtc.LOST_COMM, 300), (dtc.LOST_COMM, 1300)):
            dtc.report(st, i, True, 10_000 * cycle + t, 22.5, 800.0, 0.0, 4.9, 85.0)
    return st


class _FirstAnswer(can.Listener):
    """On the tester's bus: perf_counter of the first 0x7E8 frame after ``arm()``."""

    def __init__(self, rx_id: int):
        self.rx_id = rx_id
        self.t = None
        self._armed = False

    def arm(self) -> None:
        self.t, self._armed = None, True

    def on_message_received(self, msg: can.Message) -> None:
        if self._armed and msg.arbitration_id == self.rx_id:
            self.t, self._armed = time.perf_counter(), False


class _Monitor(can.Listener):
    """Stands in for the monitor: decodes every sensor frame (the work it does on the same notifier)."""

    def __init__(self):
        self.frames = 0
        self.bad = 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id == F.SENSOR_ID:
            self.frames += 1
            try:
                F.unpack_sensors(bytes(msg.data))
            except Exception:
                self.bad += 1


def _stream(bus: can.BusABC, rate: float, stop: threading.Event, sent: list) -> None:
    period = 1.0 / rate
    t0 = time.perf_counter()
    k = 0
    while not stop.is_set():
        data, _ = F.pack_sensors(k & 0xF, 22.46, 800.0, 4.93)
        bus.send(can.Message(arbitration_id=F.SENSOR_ID, data=data, is_extended_id=False))
        k += 1
        sent[0] = k
        delay = t0 + k * period - time.perf_counter()
        if delay > 0:
            stop.wait(delay)


def _pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def measure(requests: int = 300, rate: float = 200.0, transport: str = "virtual") -> dict:
    hub = hub_thread = None
    if transport == "hub":
        from can_remote.server import RemoteServer

        hub = RemoteServer("127.0.0.1", 0, interface="virtual", channel="bench-obd-hub")
        hub_thread = threading.Thread(target=hub.serve_forever, kwargs=dict(poll_interval=0.05), daemon=True)
        hub_thread.start()
        kwargs = dict(interface="remote", channel=f"ws://127.0.0.1:{hub.server_port}/")
    else:
        kwargs = dict(interface="virtual", channel="bench-obd")
    st = _memory()
    lock = threading.RLock()
    ecu_bus, tester_bus, sender_bus = can.Bus(**kwargs), can.Bus(**kwargs), can.Bus(**kwargs)
    monitor = _Monitor()
    ecu_notifier = can.Notifier(ecu_bus, [monitor], timeout=0.02)
    first = _FirstAnswer(int(TABLE["frames"]["obd_response_id"].value))
    tester_notifier = can.Notifier(tester_bus, [first], timeout=0.02)
    live = obd_service.Live(map_kpa=22.46, rpm=800.0, coolant_c=85.0, iac_pct=4.93)
    server = ObdServer(ecu_bus, ecu_notifier, lambda: st, lambda: live, lock=lock)
    server.start()
    client = ObdClient(tester_bus, tester_notifier, timeout=1.0)
    stop, sent = threading.Event(), [0]
    streamer = threading.Thread(target=_stream, args=(sender_bus, rate, stop, sent), daemon=True)
    streamer.start()
    results = {}
    try:
        time.sleep(0.2)
        for name, (req, functional) in REQUESTS.items():
            total, p2, timeouts = [], [], 0
            for _ in range(requests):
                first.arm()
                t0 = time.perf_counter()
                ans = client.request(req, functional)
                t1 = time.perf_counter()
                if ans is None:
                    timeouts += 1
                    continue
                total.append((t1 - t0) * 1e3)
                if first.t is not None:
                    p2.append((first.t - t0) * 1e3)
                time.sleep(0.002)
            results[name] = dict(
                n=len(total),
                timeouts=timeouts,
                answer_median_ms=statistics.median(total),
                answer_p99_ms=_pct(total, 0.99),
                answer_max_ms=max(total),
                p2_median_ms=statistics.median(p2) if p2 else None,
                p2_p99_ms=_pct(p2, 0.99) if p2 else None,
                p2_max_ms=max(p2) if p2 else None,
                p2_over_limit=sum(1 for x in p2 if x > P2_LIMIT_MS),
            )
    finally:
        stop.set()
        streamer.join(timeout=2)
        client.close()
        server.stop()
        tester_notifier.stop()
        ecu_notifier.stop()
        for b in (ecu_bus, tester_bus, sender_bus):
            b.shutdown()
        if hub is not None:
            hub.shutdown()
            hub.server_close()
            hub_thread.join(timeout=2)
    duration = sum(r["n"] for r in results.values())
    return dict(
        transport=transport,
        rate_hz=rate,
        requests_per_kind=requests,
        sensor_frames_sent=sent[0],
        sensor_frames_seen_by_monitor=monitor.frames,
        server_errors=server.errors,
        p2_limit_ms=P2_LIMIT_MS,
        kinds=results,
        answers=duration,
    )


def run(args: argparse.Namespace) -> int:
    if args.requests < 1 or args.rate <= 0:
        from idlemon.errors import ConfigError

        raise ConfigError("requests" if args.requests < 1 else "rate", "must be positive")
    res = measure(args.requests, args.rate, args.transport)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(
        f"OBD latency on {res['transport']}, sensor frames at {res['rate_hz']:g} Hz "
        f"({res['sensor_frames_sent']} sent, {res['sensor_frames_seen_by_monitor']} seen by the monitor "
        f"listener), {res['requests_per_kind']} requests per kind"
    )
    print(
        f"{'request':<24} {'answer median':>14} {'p99':>8} {'max':>8}   "
        f"{'P2 median':>10} {'p99':>8} {'max':>9}  >50ms  timeouts"
    )
    for name, r in res["kinds"].items():
        print(
            f"{name:<24} {r['answer_median_ms']:>11.3f} ms {r['answer_p99_ms']:>5.3f} ms "
            f"{r['answer_max_ms']:>5.2f} ms"
            f"   {r['p2_median_ms']:>7.3f} ms {r['p2_p99_ms']:>5.3f} ms {r['p2_max_ms']:>6.2f} ms"
            f"  {r['p2_over_limit']:>5}  {r['timeouts']:>8}"
        )
    print(f"J1979 P2 limit: {P2_LIMIT_MS:g} ms; server ISO-TP errors: {res['server_errors']}")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(run(p.parse_args()))
