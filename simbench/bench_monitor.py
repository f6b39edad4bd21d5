"""Monitor throughput: sensor frames per second through the monitor ECU on the virtual bus, lost frames, and the
cost of the rerun recording (ratio side by side in one run).

The frames of a Figure 3 run are queued in the monitor's bus first, then the monitor starts and drains them: the
time is the monitor's own (notifier thread, supervision, both detectors, DTC memory, OBD listeners, recording),
not shared with a sender in the same interpreter."""

from __future__ import annotations

import json
import tempfile
import time
import uuid
from pathlib import Path

import can
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S


def add_arguments(parser) -> None:
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds of frames (default 120)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per case, interleaved; the best is kept")
    parser.add_argument("--json", action="store_true", help="print JSON only")


def _messages(seconds: float) -> list[can.Message]:
    """The Figure 3 faulty run as the simulator ECU sends it: status every 100 ms, sensors every 5 ms."""
    sc = S.named("fig3-faulty")
    sc.table[0, S.COL_DURATION] = seconds
    b = plant.simulate_batch(sc.table, t_keep=0.0)
    msgs = []
    for k in range(b.t.size):
        if k % 20 == 0:
            data, _ = F.pack_status(k // 20, True, True, False, 1, 80.0, k * 0.005)
            msgs.append(can.Message(arbitration_id=F.STATUS_ID, data=data, is_extended_id=False))
        data, _ = F.pack_sensors(k % 16, b.y1[0, k], b.y2[0, k], b.theta[0, k])
        msgs.append(can.Message(arbitration_id=F.SENSOR_ID, data=data, is_extended_id=False))
    return msgs


def _one(msgs: list[can.Message], n_sensor: int, recording: bool, obd: bool, tmp: Path) -> dict:
    from idlemon.firmware.host.monitor_ecu import CHANNELS, MonitorEcu
    from idlemon.firmware.host.recording import RerunLog

    channel = f"bench-{uuid.uuid4().hex[:8]}"
    tx = can.Bus(interface="virtual", channel=channel)
    rx = can.Bus(interface="virtual", channel=channel)
    rec = RerunLog(list(CHANNELS), path=tmp / f"{channel}.rrd") if recording else None
    mon = MonitorEcu(rx, recording=rec, clock="sim", serve_obd=obd)  # compiled and warmed up here
    try:
        for m in msgs:  # queued in the monitor's bus before it starts: the timing is the monitor's alone
            tx.send(m)
        t0 = time.perf_counter()
        mon.start()
        mon.wait_received(n_sensor, timeout=120.0)
        dt = time.perf_counter() - t0
        got = int(mon.core.sup[SV.S_N_RX])
        used = int(mon.core.sup[SV.S_N_USED])
    finally:
        mon.stop()
        tx.shutdown()
        rx.shutdown()
    return {"frames_per_s": n_sensor / dt, "seconds": dt, "sent": n_sensor, "received": got, "used": used,
            "lost": n_sensor - got, "recording": recording, "obd_server": obd}  # fmt: skip


def measure(seconds: float, repeat: int = 3) -> dict:
    msgs = _messages(seconds)
    n_sensor = sum(1 for m in msgs if m.arbitration_id == F.SENSOR_ID)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        _one(msgs[:2000], sum(1 for m in msgs[:2000] if m.arbitration_id == F.SENSOR_ID), True, True, tmp)  # warm up
        cases = {"bare": (False, False), "obd_server": (False, True), "obd_server_and_rerun": (True, True)}
        runs: dict[str, dict] = {}
        for _ in range(max(1, repeat)):  # interleaved, best of each: this machine is shared and noisy
            for name, (rec, obd) in cases.items():
                r = _one(msgs, n_sensor, recording=rec, obd=obd, tmp=tmp)
                if name not in runs or r["frames_per_s"] > runs[name]["frames_per_s"] or r["lost"]:
                    r["lost"] = max(r["lost"], runs.get(name, {}).get("lost", 0))
                    runs[name] = r
    base = runs["obd_server"]["frames_per_s"]
    return {"runs": runs, "rerun_slowdown": base / runs["obd_server_and_rerun"]["frames_per_s"],
            "target_frames_per_s": 20_000}  # fmt: skip


def run(args) -> int:
    res = measure(args.seconds, args.repeat)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"monitor ECU on the virtual bus draining {args.seconds:g} s of queued frames, best of {args.repeat}")
    for name, r in res["runs"].items():
        print(f"  {name:22} {r['frames_per_s']:9,.0f} sensor frames/s  ({r['frames_per_s'] * 0.005:5.0f}x real time)"
              f"  sent {r['sent']}, received {r['received']}, lost {r['lost']}")  # fmt: skip
    print(f"  rerun recording slows the monitor by {res['rerun_slowdown']:.2f}x (target <= 2x); "
          f"throughput target >= {res['target_frames_per_s']:,} frames/s")  # fmt: skip
    return 0
