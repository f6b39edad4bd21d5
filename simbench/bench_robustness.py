"""Robustness soak: fuzzed frames, gaps and clock steps, bus floods, fuzzed OBD requests and ISO-TP abuse, SIGKILLs;
prints what was tried and what happened (crashes, hangs, false DTCs, lost DTCs, uncounted lost frames: all 0).

Every phase drives the monitor's own code (simbench/robustness.py has the mutators and checks):
  frames   healthy 20 s cycles (8 seeds) through the monitor host's receive path with bad frames of every kind
           mixed in (robustness.KINDS); every frame's verdict checked, counters must add up, no DTC may fail.
           Every 4th run is faulty instead, garbage only before the faults: the first alarms must stay within
           50 ms (valve) / 10 ms (pressure) of the clean stream's.
  gaps     sensor silences 10 ms .. 10 s and clock steps of -100 s .. +60 s in a faulty cycle (MonitorCore).
  flood    simulator + monitor ECUs on a virtual bus flooded with foreign frames, unbounded and bounded queues.
  requests the OBD service handler on random requests (up to 4095 bytes), every answer checked (J1979 layout)
  isotp    every first byte 00-FF on every DLC 0-8 on both request IDs against the running monitor holding
           confirmed DTCs (its memory image compared before and after each block), then raw ISO-TP abuse rounds
           on a virtual bus, a normal request after every 50.
  kills    SIGKILL of a monitor host that keeps storing DTCs, at random points (a fresh process, fork per kill).
  envelope the first healthy runs of the `envelope` population (simbench/envelope.py: altitude, ambient
           temperature, accessory steps, ramps and drops; 120 s each) through the monitor host's receive path with
           a few bad frames mixed in: every verdict checked, and the false DTCs counted (``envelope_false_dtcs``,
           target 0; reported beside the all-zero keys, not among them, until the detectors hold there).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core import frames as F
from idlemon.simbench import robustness as R

from idlemon.errors import ConfigError

# what must be 0 (crashes, hangs, false and lost DTCs, uncounted lost frames first, then the finer checks)
ZERO_KEYS = ("crashes", "hangs", "false_dtcs", "lost_dtcs", "uncounted_lost_frames", "verdict_mismatches",
             "counter_mismatches", "invalid_answers", "detection_changed", "detection_lost", "u0100_wrong",
             "memory_changed")  # fmt: skip
FAULTY_ROW = dict(seed=4, duration=16.0, valve_at=9.0, pressure_at=13.0)  # the flood phase's faulty cycle


def add_arguments(parser) -> None:
    parser.add_argument("--frames", type=int, default=1_000_000, help="bad frames to mix in (default 10^6)")
    parser.add_argument("--requests", type=int, default=100_000, help="fuzzed OBD requests (default 10^5)")
    parser.add_argument("--kills", type=int, default=1000, help="SIGKILLs of the persisting monitor (default 1000)")
    parser.add_argument("--isotp", type=int, default=2000, help="ISO-TP abuse rounds on the bus (default 2000)")
    parser.add_argument("--floods", type=int, default=4, help="flooded simulator runs (default 4)")
    parser.add_argument("--envelope", type=int, default=20,
                        help="healthy runs of the envelope population (120 s each, default 20)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print JSON only")


def _frames_phase(n_bad: int, seed: int, out: dict) -> None:
    tried = out["tried"]
    healthy = [R.stream(R.row(seed=100 + s, duration=20.0, cold=(s % 4) / 4)) for s in range(8)]
    faulty = [R.stream(R.row(seed=200 + s, duration=20.0, valve_at=12.0, pressure_at=16.0)) for s in range(2)]
    clean = [R.run(R.CoreRunner(), R.Fuzzer(0, rate=0.0).mix(f)) for f in faulty]
    dev_v = dev_p = 0
    done, k = 0, 0
    no_replay = tuple(x for x in R.KINDS if x != "replay")
    while done < n_bad:
        fz_seed = seed * 1_000_003 + k
        if k % 4 == 3:
            i = (k // 4) % len(faulty)
            fz = R.Fuzzer(fz_seed, rate=1.0)
            runner = R.HostRunner()
            res = R.run(runner, fz.mix(faulty[i], 0, 10_000))
            if res.first_valve_ms is None or res.first_pressure_ms is None:
                out["detection_lost"] += 1
            else:
                dv = abs(res.first_valve_ms - clean[i].first_valve_ms)
                dp = abs(res.first_pressure_ms - clean[i].first_pressure_ms)
                dev_v, dev_p = max(dev_v, dv), max(dev_p, dp)
                out["detection_changed"] += dv > 50 or dp > 10
            out["faulty_runs"] += 1
        else:
            kinds = no_replay if k % 4 == 1 else R.KINDS
            fz = R.Fuzzer(fz_seed, rate=2.0, kinds=kinds)
            runner = R.HostRunner()
            res = R.run(runner, fz.mix(healthy[k % len(healthy)]))
            false = R.false_dtcs(runner.core.dtc)
            out["false_dtcs"] += len(false)
            if false and len(out["examples"]) < 10:
                out["examples"].append(f"run {k}: false {false}")
            out["healthy_runs"] += 1
            out["healthy_tests_completed"] += all(
                runner.core.dtc.status(i) & dtc.TNCTOC == 0 for i in (dtc.VALVE, dtc.PRESSURE))  # fmt: skip
        out["crashes"] += res.crashes + runner.ecu.errors
        out["verdict_mismatches"] += len(res.mismatches)
        probs = R.counter_problems(res, fz.tried)
        out["counter_mismatches"] += len(probs)
        for p in (res.mismatches[:2] + probs[:2]) if len(out["examples"]) < 10 else []:
            out["examples"].append(f"run {k}: {p}")
        for kind, n in fz.tried.items():
            tried[f"frame_{kind}"] = tried.get(f"frame_{kind}", 0) + n
            done += n
        tried["frames_genuine"] = tried.get("frames_genuine", 0) + res.frames - sum(fz.tried.values())
        k += 1
    out["runs"] = k
    out["max_alarm_shift_ms"] = {"valve": dev_v, "pressure": dev_p}


def _gaps_phase(out: dict) -> None:
    tried = out["tried"]
    raw = R.stream(R.row(seed=2, duration=22.0, valve_at=16.0, pressure_at=19.0))
    clean = R.run(R.CoreRunner(), [R.Frame(*x) for x in raw])
    cases = [("gap", g) for g in (10, 20, 50, 100, 200, 500, 1000, 1240, 1260, 2000, 2240, 2300, 3000, 5000, 10000)]
    cases += [("jump", j) for j in (-100_000, -10_000, -4000, -100, 100, 4000, 10_000, 60_000)]
    for kind, v in cases:
        if kind == "gap":
            fr = [R.Frame(t, fid, d) for t, fid, d in raw if not (3000 <= t < 3000 + v and fid == F.SENSOR_ID)]
            runner = R.CoreRunner()
            res = R.run(runner, fr)
            u = res.dtcs["U0100"]
            due = v + 5 >= 2250 + 50
            if due != bool(u & dtc.PENDING) and not (2250 <= v + 5 < 2300):
                out["u0100_wrong"] += 1
                out["examples"].append(f"gap {v} ms: U0100 0x{u:02X}")
            shift = 0
        else:
            fr = [R.Frame(t + (v if t >= 3000 else 0), fid, d) for t, fid, d in raw]
            runner = R.CoreRunner()
            res = R.run(runner, fr, watchdog_ms=10**12)
            shift = v
            if res.dtcs["U0100"] & R.FAULT_BITS:
                out["false_dtcs"] += 1
                out["examples"].append(f"clock step {v} ms: U0100 0x{res.dtcs['U0100']:02X}")
        tried[f"{kind}s"] = tried.get(f"{kind}s", 0) + 1
        out["crashes"] += res.crashes
        out["verdict_mismatches"] += len(res.mismatches)
        ok = (res.first_valve_ms is not None and res.first_pressure_ms is not None
              and abs(res.first_valve_ms - shift - clean.first_valve_ms) <= 50
              and abs(res.first_pressure_ms - shift - clean.first_pressure_ms) <= 10)  # fmt: skip
        if not ok:
            out["detection_changed"] += 1
            out["examples"].append(f"{kind} {v}: alarms {res.first_valve_ms} {res.first_pressure_ms}")


def _flood_phase(n: int, seed: int, out: dict) -> None:
    tried = out["tried"]
    ref = R.flood_run(R.row(**FAULTY_ROW), flooders=0)
    runs = []
    for k in range(n):
        bounded = k % 2 == 1
        r = R.row(seed=k, duration=16.0) if bounded else R.row(**FAULTY_ROW)
        res = R.flood_run(r, flooders=2, monitor_queue=150 if bounded else 0, seed=seed + k, stalls=bounded)
        tried["flood_frames"] = tried.get("flood_frames", 0) + res["flood_frames"]
        tried["flood_runs"] = tried.get("flood_runs", 0) + 1
        # lost frames the monitor could see but did not count, plus any the sender did not count either
        out["uncounted_lost_frames"] += res["uncounted_lost_frames"]
        out["uncounted_lost_frames"] += max(0, res["sensor_missing"] - res["sensor_send_errors"])
        out["crashes"] += res["host_errors"]
        if not bounded:
            alarms = [res["first_valve_ms"], res["first_pressure_ms"]]
            if alarms != [ref["first_valve_ms"], ref["first_pressure_ms"]]:
                out["detection_changed"] += 1
                out["examples"].append(f"flood {k}: alarms {alarms}, the reference's "
                                       f"{[ref['first_valve_ms'], ref['first_pressure_ms']]}")  # fmt: skip
        else:
            out["false_dtcs"] += sum(1 for c, v in res["dtcs"].items() if c != "U0100" and v & R.FAULT_BITS)
        keep = ("flood_frames_per_s", "sensor_attempts", "sensor_missing", "sensor_send_errors", "counted_missing",
                "lost_before_first_received", "lost_after_last_received", "uncounted_lost_frames", "first_valve_ms",
                "first_pressure_ms")  # fmt: skip
        runs.append({k2: res[k2] for k2 in keep} | {"bounded_queue": bounded, "supervision": res["supervision"]})
    # the reference run's own counts and supervision telemetry, so that a changed detection can be traced to it
    ref_keep = ("sensor_attempts", "sensor_missing", "sensor_send_errors", "counted_missing", "uncounted_lost_frames",
                "host_errors")  # fmt: skip
    out["flood"] = {"reference_alarms_ms": [ref["first_valve_ms"], ref["first_pressure_ms"]],
                    "reference": {k2: ref[k2] for k2 in ref_keep} | {"supervision": ref["supervision"]},
                    "runs": runs}  # fmt: skip


def _requests_phase(n: int, seed: int, out: dict) -> None:
    rng = random.Random(seed)
    cal = dtc.make_cal()
    ocal = obd_service.make_cal()
    sids = [0x01, 0x02, 0x03, 0x04, 0x06, 0x07, 0x09, 0x0A, 0x22]
    pids = [0, 1, 2, 5, 0x0B, 0x0C, 0x0D, 0x1C, 0x20, 0x30, 0x40, 0x41, 0x4C, 0xE0, 0xE1, 0xE3, 0xFD]
    states = [R.random_dtc_state(s, cal) for s in range(32)]
    bad = 0
    for i in range(n):
        k = rng.randrange(4)
        if k == 0:
            req = rng.randbytes(rng.choice((rng.randint(0, 8), rng.randint(0, 64), rng.randint(0, 4095))))
        elif k == 1:
            req = bytes([rng.choice(sids)]) + rng.randbytes(rng.randint(0, 8))
        elif k == 2:
            req = bytes([rng.choice(sids)] + [rng.choice(pids) for _ in range(rng.randint(0, 8))])
        else:
            req = bytes([rng.randrange(256)])
        functional = rng.random() < 0.5
        st = states[i % len(states)]
        live = obd_service.Live(map_kpa=rng.choice((float("nan"), rng.uniform(-1e3, 1e3))), rpm=rng.uniform(-1e5, 1e5),
                        coolant_c=rng.uniform(-300, 300), iac_pct=rng.uniform(-1e3, 1e3),
                        engine_running=rng.random() < 0.5)  # fmt: skip
        try:
            ans = obd_service.handle(req, functional, st, live, ocal)
        except Exception as exc:
            out["crashes"] += 1
            out["examples"].append(f"request {req[:16].hex()}: {exc!r}")
            continue
        p = R.j1979_problem(req, functional, ans)
        if p is not None:
            bad += 1
            if len(out["examples"]) < 10:
                out["examples"].append(f"request {req[:16].hex()}: {p}")
    out["tried"]["obd_requests"] = n
    out["invalid_answers"] = bad


def _uds_requests_phase(n: int, seed: int, out: dict) -> None:
    """The diagnostic dispatcher (J1979 and OBD on UDS, as the monitor serves them) on fuzzed requests: UDS
    services 10 14 19 22 3E with their sub-functions, DTC numbers and DID lists, and random bytes."""
    from idlemon.firmware.core import uds_service

    rng = random.Random(seed + 1)
    cal = dtc.make_cal()
    ocal, ucal = obd_service.make_cal(), uds_service.make_cal()
    tests_per_mid: dict[int, int] = {}
    for mid in cal.mon[:, 0]:
        tests_per_mid[int(mid)] = tests_per_mid.get(int(mid), 0) + 1
    subs = [0x00, 0x01, 0x02, 0x03, 0x04, 0x06, 0x0A, 0x42, 0x55, 0x14, 0x80, 0x81, 0x82, 0xC2, 0xD5]
    dids = [0xF400, 0xF401, 0xF405, 0xF40B, 0xF40C, 0xF40D, 0xF41C, 0xF420, 0xF430, 0xF441, 0xF44C, 0xF600, 0xF6E0,
            0xF6E1, 0xF6E2, 0xF6E3, 0xF800, 0xF802, 0xF804, 0xF806, 0xF80A, 0xFD00, 0xFD01, 0xFD02, 0xFD03, 0xF190]
    codes = [b"\x05\x07\x00", b"\x01\x06\x00", b"\xc1\x00\x00", b"\x05\x07\x29", b"\xff\xff\x33", b"\xff\xff\xff"]
    states = [R.random_dtc_state(s, cal) for s in range(32)]
    bad = 0
    for i in range(n):
        k = rng.randrange(5)
        if k == 0:
            req = rng.randbytes(rng.choice((rng.randint(0, 8), rng.randint(0, 64), rng.randint(0, 4095))))
        elif k == 1:
            req = bytes([rng.choice((0x10, 0x19, 0x3E)), rng.choice(subs)]) + rng.randbytes(rng.randint(0, 4))
        elif k == 2:
            req = bytes([0x19, rng.choice(subs)]) + rng.choice(codes) + bytes([rng.choice((0, 1, 4, 0xFE, 0xFF))])
        elif k == 3:
            req = b"\x22" + b"".join(rng.choice(dids).to_bytes(2, "big") for _ in range(rng.randint(0, 8)))
            req = req + rng.randbytes(1) if rng.random() < 0.1 else req
        else:
            req = bytes([rng.choice((0x14, 0x19))]) + rng.choice(codes) + rng.randbytes(rng.randint(0, 1))
        functional = rng.random() < 0.5
        st = states[i % len(states)]
        before = dtc.to_image(st)
        live = obd_service.Live(map_kpa=rng.choice((float("nan"), rng.uniform(-1e3, 1e3))), rpm=rng.uniform(-1e5, 1e5),
                        coolant_c=rng.uniform(-300, 300), iac_pct=rng.uniform(-1e3, 1e3),
                        engine_running=rng.random() < 0.5)  # fmt: skip
        try:
            ans = uds_service.handle(req, functional, st, live, ocal, ucal)
        except Exception as exc:
            out["crashes"] += 1
            out["examples"].append(f"UDS request {req[:16].hex()}: {exc!r}")
            continue
        p = R.uds_problem(req, functional, ans, tests_per_mid)
        if p is None and ans not in (b"\x54", b"\x44") and dtc.to_image(st) != before:
            p = "the DTC memory changed without an accepted clear"
        if p is not None:
            bad += 1
            if len(out["examples"]) < 10:
                out["examples"].append(f"UDS request {req[:16].hex()}: {p}")
    out["tried"]["uds_requests"] = n
    out["invalid_answers"] += bad


def _isotp_phase(n: int, seed: int, out: dict) -> None:
    import logging

    import can
    from idlemon.firmware.host.monitor_ecu import MonitorEcu

    logging.getLogger("isotp").setLevel(logging.ERROR)  # every abuse round is a protocol warning: counted below

    rng = random.Random(seed)
    ch = f"bench-isotp-{os.getpid()}"
    mon_bus = can.Bus(interface="virtual", channel=ch)
    t_bus = can.Bus(interface="virtual", channel=ch)
    mon = MonitorEcu(mon_bus, clock="sim").start()

    def send(data, fid=0x7E0, ext=False):
        t_bus.send(can.Message(arbitration_id=fid, data=bytes(data), is_extended_id=ext))

    def pad(b):
        return bytes(b) + b"\x55" * (8 - len(b))

    def serving() -> bool:
        while t_bus.recv(timeout=0) is not None:
            pass
        send(pad([2, 1, 0]))
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            m = t_bus.recv(timeout=0.05)
            if m is not None and m.arbitration_id == 0x7E8 and m.data[0] == 6 and m.data[1] == 0x41:
                return True
        return False

    kinds = ("ff_no_cf", "wrong_sn", "missing_cf", "fc_abuse", "wrong_id", "garbage_pci", "request_flood")
    counts = dict.fromkeys(kinds, 0)
    try:
        if n > 0:
            _first_byte_sweep(mon, send, serving, rng, out)
        for i in range(n):
            kind = kinds[i % len(kinds)]
            counts[kind] += 1
            if kind == "ff_no_cf":
                ln = rng.randint(8, 4095)
                send([0x10 | ln >> 8, ln & 0xFF, *rng.randbytes(6)])
            elif kind == "wrong_sn":
                send([0x1F, 0xFF, *rng.randbytes(6)])
                send(pad([0x20 | rng.choice((0, 2, 3, 15)), *rng.randbytes(7)]))
            elif kind == "missing_cf":
                send([0x10, 100, *rng.randbytes(6)])
                for sn in (1, 2, 4):
                    send(pad([0x20 | sn, *rng.randbytes(7)]))
            elif kind == "fc_abuse":
                send(pad([2, 9, 2]))
                send(pad([0x30 | rng.randrange(16), rng.randrange(256), rng.randrange(256)]))
            elif kind == "wrong_id":
                fid = rng.choice((0x7E1, 0x7E7, 0x7E8, 0x7DE, 0x7EF))
                send(pad([2, 1, 0]), fid=fid)
                send(pad([2, 1, 0]), fid=rng.choice((0x7E0, 0x7DF, 0x18DB33F1)), ext=True)
            elif kind == "garbage_pci":
                send(rng.randbytes(rng.randint(0, 8)), fid=rng.choice((0x7E0, 0x7DF)))
            else:
                for _ in range(50):
                    send(pad([2, 9, 2]))
            if i % 50 == 49 or i == n - 1:
                if not serving():
                    out["hangs"] += 1
                    out["examples"].append(f"isotp round {i} ({kind}): no answer to 01 00 within 3 s")
                out["tried"]["isotp_checks"] = out["tried"].get("isotp_checks", 0) + 1
        out["isotp_server"] = {"requests": mon.obd.requests, "answers": mon.obd.answers, "silent": mon.obd.silent,
                               "abandoned": getattr(mon.obd, "abandoned", None), "isotp_errors": mon.obd.errors,
                               "tx_queue_end": mon.obd.sender.tx_queue.qsize(),
                               "threads_alive": all(t.is_alive() for t in mon.obd._threads)}  # fmt: skip
        if not out["isotp_server"]["threads_alive"]:
            out["crashes"] += 1
    finally:
        mon.stop()
        mon_bus.shutdown()
        t_bus.shutdown()
    for k, v in counts.items():
        out["tried"][f"isotp_{k}"] = v


def _first_byte_sweep(mon, send, serving, rng, out: dict) -> None:
    """Every first byte (the PCI) 00-FF on every DLC 0-8 on 0x7E0 and 0x7DF, against a memory with confirmed
    DTCs: the memory image must be the same after each (ID, DLC) block, and the server still answer. Two passes:
    the other bytes ``01 04 01 04 ..`` (a clear request behind any PCI that a misparse could unwrap, e.g. the CAN
    FD escape ``00 01 04``), then random bytes (never the one well-formed clear, the single frame ``01 04``)."""
    with mon.lock:
        mon.core.dtc = R.confirmed_state(mon.core.dtc_cal)
        before = dtc.to_image(mon.core.dtc)
    sent = 0
    for fid, filler in ((0x7E0, "clear"), (0x7DF, "clear"), (0x7E0, "random"), (0x7DF, "random")):
        for dlc in range(9):
            for b0 in range(256 if dlc else 1):
                if filler == "clear":
                    rest = bytearray(b"\x01\x04\x01\x04\x01\x04\x01"[: max(0, dlc - 1)])
                else:
                    rest = bytearray(rng.randbytes(max(0, dlc - 1)))
                if b0 == 0x01 and rest and rest[0] == 0x04:
                    rest[0] = 0x05
                send(bytes((b0,)) + bytes(rest) if dlc else b"", fid=fid)
                sent += 1
            ok = serving()
            with mon.lock:
                now = dtc.to_image(mon.core.dtc)
            if now != before:
                out["memory_changed"] += 1
                out["examples"].append(f"first-byte sweep {fid:03X} DLC {dlc}: the DTC memory changed")
                with mon.lock:
                    mon.core.dtc = R.confirmed_state(mon.core.dtc_cal)
            if not ok:
                out["hangs"] += 1
                out["examples"].append(f"first-byte sweep {fid:03X} DLC {dlc}: no answer to 01 00 within 3 s")
    out["tried"]["isotp_first_byte_frames"] = sent


def _kills_phase(n: int, seed: int, out: dict) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "dtc.bin"
        cmd = [sys.executable, "-m", "idlemon.simbench.robustness", "kills", str(path), "--kills", str(n),
               "--seed", str(seed), "--max-delay", "0.15"]  # fmt: skip
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=60 + 2.0 * n)
        except subprocess.TimeoutExpired:
            out["hangs"] += 1
            return
    if p.returncode != 0:
        out["crashes"] += 1
        out["examples"].append(f"kill soak exited {p.returncode}: {p.stderr[-300:]}")
        return
    res = json.loads(p.stdout)
    out["tried"]["kills"] = res["kills"]
    out["lost_dtcs"] += res["lost_dtcs"]
    out["crashes"] += res["crashes"]
    out["hangs"] += res["hangs"]
    out["kills"] = {k: res[k] for k in ("acked_writes", "bad_images", "load_statuses", "learned_load_statuses",
                                        "last_confirmed_mask")}  # fmt: skip
    out["examples"] += res["problems"][:5]


ENVELOPE_BAD_RATE = 0.05  # bad frames per genuine frame in the envelope runs (the frames phase fuzzes hard)


def _envelope_phase(n: int, seed: int, out: dict) -> None:
    from idlemon.simbench import envelope

    tried = out["tried"]
    tried["envelope_runs"] = 0
    if n == 0:
        return
    sc = envelope.envelope_set(seed, n)  # the first n rows are healthy
    by_code: dict[str, int] = {}
    no_replay = tuple(x for x in R.KINDS if x != "replay")  # a replay resynchronises: covered by the frames phase
    for k in range(n):
        fz = R.Fuzzer(seed * 1_000_003 + 7_000_000 + k, rate=ENVELOPE_BAD_RATE, kinds=no_replay)
        runner = R.HostRunner()
        res = R.run(runner, fz.mix(R.stream(sc.table[k])))
        false = R.false_dtcs(runner.core.dtc)
        for c in false:
            by_code[c] = by_code.get(c, 0) + 1
        out["envelope_false_dtcs"] += len(false)
        out["envelope_runs_with_false_dtc"] += bool(false)
        out["crashes"] += res.crashes + runner.ecu.errors
        out["verdict_mismatches"] += len(res.mismatches)
        probs = R.counter_problems(res, fz.tried)
        out["counter_mismatches"] += len(probs)
        tried["envelope_bad_frames"] = tried.get("envelope_bad_frames", 0) + sum(fz.tried.values())
        tried["envelope_runs"] += 1
    out["envelope_false_dtcs_by_code"] = by_code


def measure(frames: int, requests: int, kills: int, isotp: int, floods: int, seed: int, envelope: int = 0) -> dict:
    out = {"tried": {}, "crashes": 0, "hangs": 0, "false_dtcs": 0, "lost_dtcs": 0, "uncounted_lost_frames": 0,
           "verdict_mismatches": 0, "counter_mismatches": 0, "invalid_answers": 0, "detection_changed": 0,
           "detection_lost": 0, "u0100_wrong": 0, "memory_changed": 0, "runs": 0, "healthy_runs": 0,
           "healthy_tests_completed": 0,
           "faulty_runs": 0, "envelope_false_dtcs": 0, "envelope_runs_with_false_dtc": 0, "seconds": {},
           "examples": []}  # fmt: skip
    t_all = time.perf_counter()
    for name, fn in (("frames", lambda: _frames_phase(frames, seed, out)), ("gaps", lambda: _gaps_phase(out)),
                     ("flood", lambda: _flood_phase(floods, seed, out)),
                     ("requests", lambda: _requests_phase(requests, seed, out)),
                     ("uds", lambda: _uds_requests_phase(requests, seed, out)),
                     ("isotp", lambda: _isotp_phase(isotp, seed, out)),
                     ("kills", lambda: _kills_phase(kills, seed, out)),
                     ("envelope", lambda: _envelope_phase(envelope, seed, out))):  # fmt: skip
        t0 = time.perf_counter()
        fn()
        out["seconds"][name] = round(time.perf_counter() - t0, 1)
    out["seconds"]["total"] = round(time.perf_counter() - t_all, 1)
    out["all_zero"] = all(out[k] == 0 for k in ZERO_KEYS)
    return out


def run(args) -> int:
    for name in ("frames", "requests", "kills", "isotp", "floods", "envelope"):
        if getattr(args, name) < 0:
            raise ConfigError(name, f"must be >= 0, got {getattr(args, name)}")
    res = measure(args.frames, args.requests, args.kills, args.isotp, args.floods, args.seed, args.envelope)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0 if res["all_zero"] else 1
    t = res["tried"]
    n_frames = sum(v for k, v in t.items() if k.startswith("frame_"))
    print(f"robustness soak (seed {args.seed}), {res['seconds']['total']:.0f} s: " +
          ", ".join(f"{k} {v:.0f} s" for k, v in res["seconds"].items() if k != "total"))  # fmt: skip
    print(
        f"  frames   {n_frames:,} bad frames in {t.get('frames_genuine', 0):,} genuine ones, {res['runs']} runs "
        f"({res['healthy_runs']} healthy, {res['healthy_tests_completed']} with both tests completed; "
        f"{res['faulty_runs']} faulty after garbage, alarm shift max {res['max_alarm_shift_ms']})"
    )
    print("           by kind: " + ", ".join(f"{k[6:]} {v:,}" for k, v in t.items() if k.startswith("frame_")))
    print(f"  gaps     {t.get('gaps', 0)} silences 10 ms..10 s, {t.get('jumps', 0)} clock steps")
    print(f"  flood    {t.get('flood_runs', 0)} runs, {t.get('flood_frames', 0):,} foreign frames")
    print(
        f"  requests {t.get('obd_requests', 0):,} fuzzed OBD requests; isotp {t.get('isotp_checks', 0)} checks after "
        f"{sum(v for k, v in t.items() if k.startswith('isotp_') and k[6:] not in ('checks', 'first_byte_frames')):,}"
        " abuse rounds"
    )
    print(f"  uds      {t.get('uds_requests', 0):,} fuzzed requests to the J1979 + OBD-on-UDS dispatcher")
    print(f"           first-byte sweep: {t.get('isotp_first_byte_frames', 0):,} frames (00-FF x DLC 0-8 x 2 IDs x 2), "
          f"DTC memory changed {res['memory_changed']} times")
    print(f"  kills    {t.get('kills', 0)} SIGKILLs, {res.get('kills', {}).get('acked_writes', 0)} acknowledged writes")
    print(f"  envelope {t.get('envelope_runs', 0)} healthy envelope runs ({t.get('envelope_bad_frames', 0):,} bad "
          f"frames mixed in): false DTCs {res['envelope_false_dtcs']} in "
          f"{res['envelope_runs_with_false_dtc']} runs {res.get('envelope_false_dtcs_by_code', {})} (target 0)")
    verdict = "  (all 0)" if res["all_zero"] else "  NOT ALL 0"
    print("  result   " + ", ".join(f"{k} {res[k]}" for k in ZERO_KEYS) + verdict)
    for e in res["examples"][:10]:
        print(f"           {e}")
    return 0 if res["all_zero"] else 1
