"""Benchmark: OBD request -> answer latency of the monitor ECU under load, against a do-nothing responder.

Set-up, all in this process: the monitor ECU (``MonitorEcu``, its OBD server on its own diagnostic receive path,
holding P0507, P0106 and U0100 confirmed), a do-nothing responder (a bare listener on its own bus connection,
filtered to the functional request ID as the monitor's diagnostic path is, that answers every functional request
frame at once with one canned frame on 0x7E9: the bus, the transport and the machine, without ISO-TP or a DTC
memory), the tester (``ObdClient``) on a third connection filtered to the answer IDs (a scan tool's acceptance
filter), and a load:

  sensors  EngineSensors frames at ``--rate`` Hz on deadlines (the default, 200 Hz as on the car);
  fast     the simulator ECU fast-forwarded (``idlemon ecu --fast``): healthy idle cycles as fast as the
           monitor takes them: the simulator sends whenever the monitor's receive queue holds fewer than 2000
           frames (a controller's FIFO), so the monitor always has a backlog of sensor frames to work through.
           Only the simulator waits for that queue: the other nodes' frames are never held by it, as on a CAN
           bus, where a receiver's full FIFO delays nobody's frames (on the virtual bus a bounded queue would
           make every sender wait for the monitor's sensor thread);
  flood    the 200 Hz sensor stream plus two threads sending foreign frames (unknown and extended IDs, remote and
           error frames) as fast as the bus takes them.

Transport ``virtual`` (python-can virtual bus; filtered connections take only their frames into their queues:
``bus_filter``) or ``hub`` (python-can-remote hub on 127.0.0.1, every party a websocket client, as across
processes; the hub applies each client's filters before sending).

Per request kind (03 with 3 DTCs = 2 frames + flow control; 01 0C = single frame; 09 02 = 3 frames; 03 physical)
it prints the median, p99 and max of (a) request sent -> complete answer returned by the client, (b) request
frame -> first answer frame on the tester's bus (J1979 P2, limit 50 ms) and, for functional requests, (c) the
responder's request -> its frame. Figures, no asserts.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import threading
import time

import can
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.core.calibration import TABLE
from idlemon.tools.tester.obd_client import ObdClient

REQUESTS = {
    "03 (3 DTCs, 2 frames)": (b"\x03", True),
    "01 0C (1 frame)": (b"\x01\x0c", True),
    "09 02 VIN (3 frames)": (b"\x09\x02", True),
    "03 physical": (b"\x03", False),
}
LOADS = ("sensors", "fast", "flood")
P2_LIMIT_MS = 50.0
RESPONDER_ID = 0x7E9  # the responder answers as a second ECU would
MONITOR_QUEUE = 2000  # the monitor's receive queue under the fast load (frames)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--requests", type=int, default=300, help="requests per kind (default 300)")
    parser.add_argument("--rate", type=float, default=200.0, help="sensor frame rate in Hz (default 200)")
    parser.add_argument("--load", choices=LOADS, default="sensors",
                        help="sensors: the 200 Hz stream; fast: the simulator fast-forwarded; flood: foreign "
                             "frames as fast as the bus takes them, with the 200 Hz stream")  # fmt: skip
    parser.add_argument(
        "--transport",
        choices=("virtual", "hub"),
        default="virtual",
        help="virtual bus in-process, or a python-can-remote hub on 127.0.0.1",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


class _FirstAnswer(can.Listener):
    """On the tester's bus: perf_counter of the first monitor (0x7E8) and responder frame after ``arm()``."""

    def __init__(self, rx_id: int):
        self.rx_id = rx_id
        self.t = self.t_responder = None
        self._armed = self._armed_responder = False

    def arm(self) -> None:
        self.t = self.t_responder = None
        self._armed = self._armed_responder = True

    def on_message_received(self, msg: can.Message) -> None:
        if self._armed and msg.arbitration_id == self.rx_id:
            self.t, self._armed = time.perf_counter(), False
        elif self._armed_responder and msg.arbitration_id == RESPONDER_ID:
            self.t_responder, self._armed_responder = time.perf_counter(), False


class Responder(can.Listener):
    """Does nothing but answer: every single frame on the functional ID gets one canned frame on 0x7E9 at once.
    It reads a connection filtered to the functional ID through its notifier, like the monitor's diagnostic
    receive path, so it waits for the same transport."""

    def __init__(self, bus: can.BusABC, functional_id: int):
        self.bus = bus
        self.functional_id = functional_id
        self.answered = 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id == self.functional_id and msg.data and msg.data[0] >> 4 == 0 and len(msg.data) > 1:
            self.bus.send(can.Message(arbitration_id=RESPONDER_ID, is_extended_id=False,
                                      data=bytes((0x01, msg.data[1] + 0x40)) + b"\x55" * 6))  # fmt: skip
            self.answered += 1


class _Backpressure:
    """The simulator's bus in the fast load: ``send`` waits while the monitor's receive queue holds ``limit``
    frames, as a sender on a virtual bus with a bounded queue would, without making the other nodes wait too.
    ``recv`` is the bus's own (the simulator reads harness frames)."""

    def __init__(self, bus: can.BusABC, watched, limit: int):
        self.bus, self._q, self._limit = bus, watched, limit

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        q = self._q
        with q.not_full:  # queue.Queue notifies not_full at every get, bounded or not
            while len(q.queue) >= self._limit:
                q.not_full.wait(0.05)
        self.bus.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.bus.recv(timeout)


def _stream(bus: can.BusABC, rate: float, stop: threading.Event, sent: list) -> None:
    """EngineSensors and EngineStatus frames on deadlines (no drift): the 200 Hz load."""
    period = 1.0 / rate
    t0 = time.perf_counter()
    k = 0
    while not stop.is_set():
        data, _ = F.pack_sensors(k & 0xF, 22.46, 800.0, 4.93)
        bus.send(can.Message(arbitration_id=F.SENSOR_ID, data=data, is_extended_id=False))
        if k % 20 == 0:
            st, _ = F.pack_status((k // 20) & 0xF, True, True, False, 1, 85.0, k * period)
            bus.send(can.Message(arbitration_id=F.STATUS_ID, data=st, is_extended_id=False))
        k += 1
        sent[0] = k
        delay = t0 + k * period - time.perf_counter()
        if delay > 0:
            stop.wait(delay)


def _flood(bus: can.BusABC, stop: threading.Event, seed: int, sent: list) -> None:
    from idlemon.simbench.robustness import _flood_frame

    rng = random.Random(seed)
    msgs = [_flood_frame(rng) for _ in range(512)]
    n = 0
    while not stop.is_set():
        try:
            bus.send(msgs[n & 511], timeout=0)
            sent[0] += 1
        except can.CanOperationError:
            pass
        n += 1
        if n & 63 == 0:
            while bus.recv(timeout=0) is not None:  # nobody reads this bus: keep its own queue empty
                pass
            time.sleep(0)


def _pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))] if s else None


def _stats(values) -> dict:
    return dict(median_ms=statistics.median(values) if values else None, p99_ms=_pct(values, 0.99),
                max_ms=max(values) if values else None, n=len(values))  # fmt: skip


def _fast_rows():
    from idlemon.simbench import scenarios as S

    row = S.from_args(seed=0, cold=0.0, duration=60.0).table[0]
    return [row] * 1000  # far more than a run needs: the ECU is stopped when the requests are done


def measure(requests: int = 300, rate: float = 200.0, transport: str = "virtual", load: str = "sensors") -> dict:
    from idlemon.firmware.host.bus_filter import filter_on_delivery
    from idlemon.firmware.host.monitor_ecu import MonitorEcu, obd_bus_for
    from idlemon.simbench.robustness import confirmed_state

    if load not in LOADS:
        raise ValueError(f"load must be one of {LOADS}")
    hub = hub_thread = None
    if transport == "hub":
        from can_remote.server import RemoteServer

        hub = RemoteServer("127.0.0.1", 0, interface="virtual", channel="bench-obd-hub")
        hub_thread = threading.Thread(target=hub.serve_forever, kwargs=dict(poll_interval=0.05), daemon=True)
        hub_thread.start()
        kwargs = dict(interface="remote", channel=f"ws://127.0.0.1:{hub.server_port}/")
    else:
        kwargs = dict(interface="virtual", channel=f"bench-obd-{time.monotonic_ns()}")
    ids = TABLE["frames"]
    functional_id = int(ids["obd_functional_id"].value)

    def only(*fids):  # a connection filtered to these IDs
        flt = [{"can_id": f, "can_mask": 0x7FF, "extended": False} for f in fids]
        return filter_on_delivery(can.Bus(**kwargs, can_filters=flt))

    mon_bus, sender_bus = can.Bus(**kwargs), can.Bus(**kwargs)
    tester_bus = only(int(ids["obd_response_id"].value), RESPONDER_ID)
    responder_bus = only(functional_id)
    obd_bus = obd_bus_for(kwargs)
    flood_buses = [can.Bus(**kwargs) for _ in range(2)] if load == "flood" else []
    mon = MonitorEcu(mon_bus, clock="sim" if load == "fast" else "bus", obd_bus=obd_bus)
    mon.timeline_limit = 0
    with mon.lock:
        mon.core.dtc = confirmed_state(mon.core.dtc_cal)
    responder = Responder(responder_bus, functional_id)
    responder_notifier = can.Notifier(responder_bus, [responder], timeout=0.02)
    first = _FirstAnswer(int(ids["obd_response_id"].value))
    tester_notifier = can.Notifier(tester_bus, [first], timeout=0.02)
    client = ObdClient(tester_bus, tester_notifier, timeout=1.0)
    stop, sent, flood_sent = threading.Event(), [0], [0]
    threads, ecu, stop_problem = [], None, None
    results = {}
    try:
        mon.start()
        if load == "fast":
            from idlemon.simbench.ecu import SimulatorEcu

            paced = _Backpressure(sender_bus, mon_bus.queue, MONITOR_QUEUE) if transport == "virtual" else sender_bus
            ecu = SimulatorEcu(paced, _fast_rows(), realtime=False, truth=False, off_time_s=0.5).start()
        else:
            threads.append(threading.Thread(target=_stream, args=(sender_bus, rate, stop, sent), daemon=True))
        for i, b in enumerate(flood_buses):
            threads.append(threading.Thread(target=_flood, args=(b, stop, i, flood_sent), daemon=True))
        for th in threads:
            th.start()
        time.sleep(0.5)
        for req, functional in REQUESTS.values():  # warm-up (first calls compile and fill caches): not measured
            for _ in range(5):
                client.request(req, functional)
        t_start = time.perf_counter()
        rx_start = int(mon.core.sup[SV.S_N_RX])
        for name, (req, functional) in REQUESTS.items():
            total, p2, base, timeouts = [], [], [], 0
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
                if functional:  # the responder's frame may come after the monitor's answer: wait for it
                    wait_until = time.perf_counter() + 0.5
                    while first.t_responder is None and time.perf_counter() < wait_until:
                        time.sleep(0.0005)
                    if first.t_responder is not None:
                        base.append((first.t_responder - t0) * 1e3)
                time.sleep(0.002)
            results[name] = dict(
                n=len(total),
                timeouts=timeouts,
                answer=_stats(total),
                p2=_stats(p2),
                p2_over_limit=sum(1 for x in p2 if x > P2_LIMIT_MS),
                responder=_stats(base),
            )
        seconds = time.perf_counter() - t_start
        rx = int(mon.core.sup[SV.S_N_RX]) - rx_start
        backlog = mon_bus.queue.qsize() if hasattr(mon_bus, "queue") else None
        server_errors = mon.obd.errors
    finally:
        stop.set()
        if ecu is not None:
            try:
                ecu.stop(timeout=30.0)  # through the hub its last sends may wait for the websocket
            except RuntimeError as exc:
                stop_problem = str(exc)
        for th in threads:
            th.join(timeout=2)
        client.close()
        mon.stop()
        tester_notifier.stop()
        responder_notifier.stop()
        for b in (mon_bus, obd_bus, tester_bus, responder_bus, sender_bus, *flood_buses):
            b.shutdown()
        if hub is not None:
            hub.shutdown()
            hub.server_close()
            hub_thread.join(timeout=2)
    return dict(
        transport=transport,
        load=load,
        rate_hz=rate if load != "fast" else None,
        requests_per_kind=requests,
        seconds=round(seconds, 1),
        sensor_frames_per_s=round(rx / seconds) if seconds > 0 else None,
        monitor_backlog_end=backlog,
        foreign_frames=flood_sent[0],
        responder_answers=responder.answered,
        server_errors=server_errors,
        p2_limit_ms=P2_LIMIT_MS,
        simulator_stop_problem=stop_problem,
        kinds=results,
    )


def _f(x, w=7):
    return f"{x:>{w}.2f}" if x is not None else f"{'-':>{w}}"


def run(args: argparse.Namespace) -> int:
    if args.requests < 1 or args.rate <= 0:
        from idlemon.firmware.core.errors import ConfigError

        raise ConfigError("requests" if args.requests < 1 else "rate", "must be positive")
    res = measure(args.requests, args.rate, args.transport, args.load)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    load = {"sensors": f"sensor frames at {args.rate:g} Hz", "fast": "the simulator ECU fast-forwarded",
            "flood": f"a foreign-frame flood ({res['foreign_frames']:,} frames) and sensor frames at "
                     f"{args.rate:g} Hz"}[args.load]  # fmt: skip
    print(f"OBD latency on {res['transport']} under {load}: the monitor processed {res['sensor_frames_per_s']:,} "
          f"sensor frames/s; {res['requests_per_kind']} requests per kind, {res['seconds']} s")  # fmt: skip
    print(f"{'request (ms)':<24} {'answer median':>13} {'p99':>7} {'max':>7} | {'P2 median':>9} {'p99':>7} "
          f"{'max':>7} >50ms | {'responder median':>16} {'p99':>7} {'max':>7} | timeouts")  # fmt: skip
    for name, r in res["kinds"].items():
        a, p, b = r["answer"], r["p2"], r["responder"]
        print(f"{name:<24} {_f(a['median_ms'], 13)} {_f(a['p99_ms'])} {_f(a['max_ms'])} | {_f(p['median_ms'], 9)} "
              f"{_f(p['p99_ms'])} {_f(p['max_ms'])} {r['p2_over_limit']:>5} | {_f(b['median_ms'], 16)} "
              f"{_f(b['p99_ms'])} {_f(b['max_ms'])} | {r['timeouts']:>8}")  # fmt: skip
    print(f"J1979 P2 limit: {P2_LIMIT_MS:g} ms; server ISO-TP errors: {res['server_errors']}; monitor receive "
          f"backlog at the end: {res['monitor_backlog_end']} frames")  # fmt: skip
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(run(p.parse_args()))
