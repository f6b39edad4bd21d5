"""Monitor speed: the whole monitor step in a jitted loop (ns per call), and the throughput of the monitor ECU on the
virtual bus (sensor frames per second, lost frames, the cost of the rerun recording side by side in one run).

The step figure: ``monitor.run_frames`` over a recorded faulty two-cycle drive (simbench/monitor_stream.py: frames as
the simulator ECU encodes them, bad frames, foreign IDs, a sensor silence and the watchdog's ticks mixed in), on a
fresh core each repeat; the time per call is the loop's CPU time (the machine is shared: wall time is printed too)
divided by the calls (frames and ticks).

The frames of a Figure 3 run are queued in the monitor's bus first, then the monitor starts and drains them: the
time is the monitor's own (notifier thread, supervision, both detectors, DTC memory, OBD listeners, recording),
not shared with a sender in the same interpreter."""

from __future__ import annotations

import json
import sys
import tempfile
import time
import uuid
from pathlib import Path

import can
import numpy as np
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S


def add_arguments(parser) -> None:
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulated seconds of frames on the bus (default 120; not with --core c)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per case, interleaved; the best is kept")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--step-seconds", type=float, default=60.0,
                        help="simulated seconds per cycle of the step figure's two-cycle drive (default 60)")
    parser.add_argument("--float32", action="store_true",
                        help="also the step figure with the float32 detectors (always with --core c)")
    parser.add_argument("--estimator", action="store_true",
                        help="also the step figures with the fault estimator enabled as the source of every DTC "
                             "(monitor.estimator_enabled is 0 by default: the default figures are without it)")
    parser.add_argument("--core", choices=("python", "c", "fixed"), default="python",
                        help="c: the step figure of the C port's monitor step (its loop entry point in the host "
                             "library, `make cport`) beside the numba step figures, with a check that the C and "
                             "the float32 numba loops end in the same state, bit for bit; fixed: the fixed-point "
                             "monitor's step figures (numba, and its C build's loop) beside the float ones, with "
                             "the same check between its two loops (with --estimator also with its fault estimator "
                             "as the source of every DTC); no bus figures")


def _core(cal, dtype, estimator: bool):
    from idlemon.firmware.core import monitor as M

    core = M.MonitorCore(cal, dtype=dtype)
    if estimator:  # enabled and the source of every DTC
        core.estimator_enabled = True
        core.src_valve = core.src_pressure = M.SRC_EST
    return core


def step_figure(seconds: float = 60.0, repeat: int = 5, dtype=np.float64, estimator: bool = False) -> dict:
    """ns per call of the whole monitor step (both detectors, supervision, DTC memory, mode 06, live values; the
    fault estimator too with ``estimator``, as the DTC source) in the jitted loop over the faulty two-cycle stream;
    best of ``repeat``."""
    from idlemon.firmware.core import dtc
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.host import lda_cal
    from idlemon.simbench import monitor_stream as MS

    s = MS.faulty_two_cycles(seconds=seconds)
    cal = lda_cal.load_array()
    events = np.zeros(s.n, np.int64)
    core = _core(cal, dtype, estimator)
    M.run_frames(*core.args, s.ids, s.dlcs, s.data, s.now_ms, events)  # compiled (or loaded from the cache)
    best_cpu = best_wall = float("inf")
    for _ in range(max(1, repeat)):
        core = _core(cal, dtype, estimator)
        w0, c0 = time.perf_counter(), time.thread_time()
        M.run_frames(*core.args, s.ids, s.dlcs, s.data, s.now_ms, events)
        c1, w1 = time.thread_time(), time.perf_counter()
        best_cpu, best_wall = min(best_cpu, c1 - c0), min(best_wall, w1 - w0)
    n_ticks = s.count(MS.TICK)
    return {"dtype": np.dtype(dtype).name, "estimator": estimator, "calls": s.n, "frames": s.n - n_ticks,
            "ticks": n_ticks, "sensor_frames": s.count(F.SENSOR_ID), "ns_per_call": best_cpu / s.n * 1e9,
            "ns_per_call_wall": best_wall / s.n * 1e9, "target_ns": 150,
            "confirmed": [dtc.dtc_to_str(c) for c in dtc.codes_with(core.dtc, dtc.CONFIRMED)]}  # fmt: skip


def c_step_figure(seconds: float = 60.0, repeat: int = 5, estimator: bool = False) -> dict:
    """ns per call of the C monitor step (firmware_c/monitor.c) in its C loop over the same stream as
    ``step_figure``, on a fresh C state each repeat (best of ``repeat``); then the C state, outputs and event bits
    of every call against a float32 numba run over that stream, bit for bit. Raises c_core.CLibraryMissing when
    the host library is not built."""
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.host import c_core, lda_cal
    from idlemon.simbench import monitor_stream as MS

    dll = c_core.load()
    s = MS.faulty_two_cycles(seconds=seconds)
    core = _core(lda_cal.load_array(dtype=np.float32), np.float32, estimator)
    ev_py = np.zeros(s.n, np.int64)
    M.run_frames(*core.args, s.ids, s.dlcs, s.data, s.now_ms, ev_py)
    ev_c = np.zeros(s.n, np.uint32)
    best_cpu = best_wall = float("inf")
    for _ in range(max(1, repeat)):
        cm = c_core.CMonitor(dll, core)
        ev_c[:] = 0
        w0, c0 = time.perf_counter(), time.thread_time()
        cm.run_frames(s.ids, s.dlcs, s.data, s.now_ms, ev_c)
        c1, w1 = time.thread_time(), time.perf_counter()
        best_cpu, best_wall = min(best_cpu, c1 - c0), min(best_wall, w1 - w0)
    differ = c_core.differences(cm.st, core, dll, cm.cal, cm.est)
    n_ev = int(np.count_nonzero(ev_c.astype(np.int64) != (ev_py & 0xFFFFFFFF)))
    if n_ev:
        differ.append(f"events of {n_ev} calls")
    words = len(bytes(cm.st)) // 4 + (len(bytes(cm.est)) // 4 if cm.est is not None else 0)
    return {"estimator": estimator, "calls": s.n, "ns_per_call": best_cpu / s.n * 1e9,
            "ns_per_call_wall": best_wall / s.n * 1e9, "target_ns": 40, "state_words": words, "differ": differ,
            "library": str(c_core.LIB)}  # fmt: skip


def _fixed_estimator(core, on: bool) -> None:
    """The fault estimator enabled as the source of every DTC (a fixed-point monitor, numba or C)."""
    from idlemon.firmware.core import monitor as M

    if on:
        core.estimator_enabled = True
        arr = core.ci if hasattr(core, "ci") else core._mon  # MonitorQCore's ci, CQMonitorCore's monitor words
        arr[M.MC_SRC_VALVE] = arr[M.MC_SRC_PRESSURE] = M.SRC_EST


def fixed_step_figures(seconds: float = 60.0, repeat: int = 5, estimator: bool = False) -> dict:
    """ns per call of the fixed-point monitor step over the stream of ``step_figure``: the jitted loop
    (monitor_q.run_frames) and the C build's loop (idq_mon_run_frames through c_qmonitor), a fresh state each
    repeat, best of ``repeat``; then the C state words, output, image and every call's events against the numba
    run. ``estimator``: with the fixed-point fault estimator enabled as the source of every DTC (the C host
    library is the build with it, IDQ_WITH_ESTIMATOR), its state words compared too. Raises
    c_core.CLibraryMissing when the C fixed-point library is not built."""
    from idlemon.firmware.core import dtc
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.core.fixed import monitor_q as Q
    from idlemon.firmware.host.c_fixed import FixedLib
    from idlemon.firmware.host.c_qmonitor import CQMonitorCore
    from idlemon.simbench import monitor_stream as MS

    lib = FixedLib()
    s = MS.faulty_two_cycles(seconds=seconds)
    ev = np.zeros(s.n, np.int64)
    q = Q.MonitorQCore()
    _fixed_estimator(q, estimator)
    Q.run_frames(*q.args, s.ids[:100], s.dlcs[:100], s.data[:100], s.now_ms[:100], ev[:100])
    best = {"numba": (float("inf"), float("inf")), "c": (float("inf"), float("inf"))}
    for _ in range(max(1, repeat)):
        q = Q.MonitorQCore()
        _fixed_estimator(q, estimator)
        w0, c0 = time.perf_counter(), time.thread_time()
        Q.run_frames(*q.args, s.ids, s.dlcs, s.data, s.now_ms, ev)
        c1, w1 = time.thread_time(), time.perf_counter()
        best["numba"] = (min(best["numba"][0], c1 - c0), min(best["numba"][1], w1 - w0))
        c = CQMonitorCore(dll=lib)
        _fixed_estimator(c, estimator)
        ids, dl, d8 = (np.ascontiguousarray(s.ids, np.int32), np.ascontiguousarray(s.dlcs, np.int32),
                       np.ascontiguousarray(s.data, np.uint8))  # fmt: skip
        t = np.ascontiguousarray(np.asarray(s.now_ms, np.int64) & 0xFFFFFFFF, np.uint32)
        ev_c = np.zeros(s.n, np.uint32)
        w0, c0 = time.perf_counter(), time.thread_time()
        c._fn["idq_mon_run_frames"](c._pst, c._pcal, ids.ctypes.data, dl.ctypes.data, d8.ctypes.data, t.ctypes.data,
                                    ev_c.ctypes.data, s.n)  # fmt: skip
        c1, w1 = time.thread_time(), time.perf_counter()
        best["c"] = (min(best["c"][0], c1 - c0), min(best["c"][1], w1 - w0))
    c._sync_out()
    differ = []
    if not np.array_equal(c._mi.astype(np.int64) & 0xFFFFFFFF, q.si[:M.NMI] & 0xFFFFFFFF):
        differ.append("the monitor's own words")
    blocks = [("sup", "sup"), ("ic", "ic"), ("m_q", "m_q"), ("m_ist", "m_ist"), ("l_q", "l_q"), ("l_si", "l_si"),
              ("learned", "learned_q"), ("lda_learned", "lda_learned_q")]  # fmt: skip
    for name, attr in blocks:
        if not np.array_equal(getattr(c, attr).astype(np.int64) & 0xFFFFFFFF, Q.SI.view(q.si, name) & 0xFFFFFFFF):
            differ.append(name)
    if estimator:
        for name in ("e_q", "e_ist", "e_learned_q"):
            if not np.array_equal(getattr(c, name).astype(np.int64), getattr(q, name)):
                differ.append(name)
    if c.dtc_image() != dtc.to_image(q.dtc):
        differ.append("the DTC memory's image")
    n_ev = int(np.count_nonzero(ev_c.astype(np.int64) != ev))
    if n_ev:
        differ.append(f"events of {n_ev} calls")
    return {"estimator": estimator, "calls": s.n, "numba_ns": best["numba"][0] / s.n * 1e9,
            "numba_ns_wall": best["numba"][1] / s.n * 1e9, "c_ns": best["c"][0] / s.n * 1e9,
            "c_ns_wall": best["c"][1] / s.n * 1e9, "differ": differ,
            "confirmed": [dtc.dtc_to_str(x) for x in dtc.codes_with(q.dtc, dtc.CONFIRMED)]}  # fmt: skip


def run_fixed(args) -> int:
    from idlemon.firmware.host import c_core

    variants = (False, True) if args.estimator else (False,)
    try:
        fxs = [fixed_step_figures(args.step_seconds, args.repeat, e) for e in variants]
    except c_core.CLibraryMissing as e:
        print(f"idlemon bench monitor --core fixed: {e}", file=sys.stderr)
        return 2
    steps = [step_figure(args.step_seconds, args.repeat, dt, e) for e in variants for dt in (np.float64, np.float32)]
    if args.json:
        doc = {"fixed": fxs[0], "step": steps}
        if args.estimator:
            doc["fixed_estimator"] = fxs[1]
        print(json.dumps(doc, indent=2))
        return 0 if not any(fx["differ"] for fx in fxs) else 1
    st = steps[0]
    print(f"whole monitor step, ns per call, best of {args.repeat} (CPU time; wall in brackets) over {st['calls']:,} "
          f"calls: {st['frames']:,} frames ({st['sensor_frames']:,} sensor, bad ones included) and {st['ticks']:,} "
          f"ticks of a faulty two-cycle drive")  # fmt: skip
    for s in steps:
        est = " + estimator (DTC source)" if s["estimator"] else ""
        print(f"  numba, {s['dtype']} detectors{est}: {s['ns_per_call']:6.1f} ns  ({s['ns_per_call_wall']:.1f})  "
              f"confirmed {', '.join(s['confirmed']) or 'none'}")  # fmt: skip
    for fx in fxs:
        est = " + estimator (DTC source)" if fx["estimator"] else ""
        print(f"  numba, fixed point{est}: {fx['numba_ns']:6.1f} ns  ({fx['numba_ns_wall']:.1f})  confirmed "
              f"{', '.join(fx['confirmed']) or 'none'}")
        print(f"  C fixed point (C loop){est}: {fx['c_ns']:6.1f} ns  ({fx['c_ns_wall']:.1f})")
    rc = 0
    for fx in fxs:
        est = " with the estimator" if fx["estimator"] else ""
        if fx["differ"]:
            print(f"C and numba fixed-point loops{est} DIFFER at the end: {', '.join(fx['differ'])}")
            rc = 1
        else:
            print(f"C and numba fixed-point loops{est} agree: every state word, the DTC image and the event bits of "
                  f"all {fx['calls']:,} calls")  # fmt: skip
    return rc


def run_c(args) -> int:
    from idlemon.firmware.host import c_core

    variants = (False, True) if args.estimator else (False,)
    try:
        cress = [c_step_figure(args.step_seconds, args.repeat, e) for e in variants]
    except c_core.CLibraryMissing as e:
        print(f"idlemon bench monitor --core c: {e}", file=sys.stderr)
        return 2
    steps = [step_figure(args.step_seconds, args.repeat, dt, e) for e in variants for dt in (np.float64, np.float32)]
    cres = cress[0]
    if args.json:
        print(json.dumps({"c": cress, "step": steps}, indent=2))
        return 0 if not any(c["differ"] for c in cress) else 1
    st = steps[0]
    print(f"whole monitor step, ns per call, best of {args.repeat} (CPU time; wall in brackets) over {st['calls']:,} "
          f"calls: {st['frames']:,} frames ({st['sensor_frames']:,} sensor, bad ones included) and {st['ticks']:,} "
          f"ticks of a faulty two-cycle drive")  # fmt: skip
    for s in steps:
        est = " + estimator (DTC source)" if s["estimator"] else ""
        print(f"  numba, {s['dtype']} detectors{est}: {s['ns_per_call']:6.1f} ns  ({s['ns_per_call_wall']:.1f})  "
              f"target <= {s['target_ns']} ns, confirmed {', '.join(s['confirmed']) or 'none'}")  # fmt: skip
    rc = 0
    for cres in cress:
        est = " + estimator" if cres["estimator"] else ""
        print(f"  C (float32, C loop){est}: {cres['ns_per_call']:6.1f} ns  ({cres['ns_per_call_wall']:.1f})  "
              f"target <= {cres['target_ns']} ns  [{cres['library']}]")  # fmt: skip
        if cres["differ"]:
            print(f"C and numba float32 loops{est} DIFFER at the end: {', '.join(cres['differ'])}")
            rc = 1
        else:
            print(f"C and numba float32 loops{est} agree: identical state words ({cres['state_words']} words of the "
                  f"C state, outputs and the event bits of all {cres['calls']:,} calls, bit for bit)")  # fmt: skip
    return rc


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
            "target_frames_per_s": 90_000}  # fmt: skip


def run(args) -> int:
    from idlemon.errors import ConfigError

    if args.core == "c":  # every argument given is used: the bus figures are the Python core's alone
        for name, v in (("seconds", args.seconds), ("float32", args.float32)):
            if v not in (None, False):
                raise ConfigError(name, "is a setting of the bus figures or the python core; --core c does not use it")
        return run_c(args)
    if args.core == "fixed":
        for name, v in (("seconds", args.seconds), ("float32", args.float32)):
            if v not in (None, False):
                raise ConfigError(name, "is a setting of the bus figures or the float cores; --core fixed does not "
                                  "use it")  # fmt: skip
        return run_fixed(args)
    args.seconds = 120.0 if args.seconds is None else args.seconds
    steps = [step_figure(args.step_seconds, args.repeat)]
    if args.float32:
        steps.append(step_figure(args.step_seconds, args.repeat, np.float32))
    if args.estimator:
        steps += [step_figure(args.step_seconds, args.repeat, st_["dtype"], True) for st_ in list(steps)]
    res = measure(args.seconds, args.repeat)
    res["step"] = steps
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    for st in steps:
        est = " with the fault estimator as DTC source" if st["estimator"] else ""
        print(f"whole monitor step, jitted loop ({st['dtype']} detectors{est}): {st['ns_per_call']:.0f} ns per call "
              f"(CPU time; wall {st['ns_per_call_wall']:.0f} ns), target <= {st['target_ns']} ns; best of "
              f"{args.repeat} over {st['calls']:,} calls: {st['frames']:,} frames ({st['sensor_frames']:,} sensor, "
              f"bad ones included) and {st['ticks']:,} ticks of a faulty two-cycle drive, confirmed "
              f"{', '.join(st['confirmed']) or 'none'}")  # fmt: skip
    print(f"monitor ECU on the virtual bus draining {args.seconds:g} s of queued frames, best of {args.repeat}")
    for name, r in res["runs"].items():
        print(f"  {name:22} {r['frames_per_s']:9,.0f} sensor frames/s  ({r['frames_per_s'] * 0.005:5.0f}x real time)"
              f"  sent {r['sent']}, received {r['received']}, lost {r['lost']}")  # fmt: skip
    print(f"  rerun recording slows the monitor by {res['rerun_slowdown']:.2f}x (target <= 2x); "
          f"throughput target >= {res['target_frames_per_s']:,} frames/s bare")  # fmt: skip
    return 0
