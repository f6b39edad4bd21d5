"""FDI evaluation as in the paper (ROC-tuned thresholds on validation runs, rates on test runs)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError

METHODS = ("model", "lda", "estimator", "all")
CORES = ("python", "c", "fixed", "c-fixed")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", choices=METHODS, default="model", help="which detector(s) (default model)")
    p.add_argument("--seed", type=int, default=0, help="scenario seed of the validation/test set (default 0)")
    p.add_argument("--n-val", type=int, default=1000, help="validation runs (default 1000)")
    p.add_argument("--n-test", type=int, default=1000, help="test runs (default 1000)")
    p.add_argument("--n-fit", type=int, default=None,
                   help="validation runs used to fit the model-based residual normals (default 250)")  # fmt: skip
    p.add_argument("--chunk", type=int, default=200, help="runs simulated at a time (memory ~ 0.6 MB per run)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--plots", metavar="DIR", help="write Figures 8-11 as PNG files into DIR")
    p.add_argument("--float32", action="store_true",
                   help="also run the test set with the float32 core and compare the alarm frames")
    p.add_argument("--core", choices=CORES, default="python",
                   help="python: the float cores (default); c: the whole evaluation through the C port's batch "
                        "loops (float32, model and lda methods; build it with `make cport`), every figure the "
                        "Python float32 methods' (--dtype float32); fixed: also rate the fixed-point core (integer "
                        "only, from the raw CAN signals) beside the float32 core on the same quantised test runs, at "
                        "the float reference's thresholds (all three methods; the estimator also beside its float64 "
                        "core: decisions and the estimates' differences); c-fixed: the same with the C fixed-point "
                        "build (firmware_c/fixed, `make cport`, its batch loops) in place of the Python fixed-point "
                        "model (all three methods)")  # fmt: skip
    p.add_argument("--dtype", choices=("float64", "float32"), default=None,
                   help="the Python methods' arithmetic (default float64; --core c is float32)")  # fmt: skip
    p.add_argument("--n-healthy", type=int, default=0, metavar="N",
                   help="with --core fixed or c-fixed: also run N healthy runs (the test distribution without "
                        "faults) through both cores and count the false alarms of either (default 0)")  # fmt: skip
    p.add_argument("--misses", action="store_true",
                   help="also list the test runs (and a --population's runs) each method got wrong (missed, "
                        "late, alarmed before the onset, false alarm, misisolated): run index, its faults' onsets, "
                        "sizes and first alarms, cold start and load pulses (in --json: \"misses\")")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--monitor-step", action="store_true",
                   help="rate the test runs through the whole monitor step (each sample encoded as an EngineSensors "
                        "frame as the simulator ECU sends it, both detectors, supervision, DTC memory) instead of "
                        "the detector's own batch loop")  # fmt: skip
    from idlemon.simbench import populations

    p.add_argument("--population", default="paper", choices=list(populations.REGISTRY), metavar="NAME",
                   help="also rate the detectors (thresholds from the paper's validation set) on this population "
                        "and report it by group beside the paper protocol: "
                        + "; ".join(f"{k}: {v.description}" for k, v in populations.REGISTRY.items())
                        + " (default paper: the paper protocol only)")  # fmt: skip
    p.add_argument("--n-population", type=int, default=None, metavar="N",
                   help="runs of the population (default 1000)")  # fmt: skip
    p.add_argument("--population-seed", type=int, default=None, metavar="S",
                   help="seed of the population's runs (default --seed)")  # fmt: skip


def _method(name: str, dtype=np.float64):
    if name == "model":
        from idlemon.simbench.fdi_model import ModelMethod

        return ModelMethod(dtype)
    if name == "lda":
        try:
            from idlemon.simbench.fdi_lda import LdaMethod  # provided by the data-driven detector
        except ImportError as exc:
            raise ConfigError("method", f"the lda method is not available ({exc})") from exc
        return LdaMethod(dtype)
    if name == "estimator":
        from idlemon.simbench.fdi_estimator import EstimatorMethod

        return EstimatorMethod(dtype)
    raise ConfigError("method", f"unknown method {name!r}")


def _chunks(table: np.ndarray, size: int, bar=None, keep_truth: bool = False):
    for a in range(0, table.shape[0], size):
        rows = table[a:a + size]
        b = plant.simulate_batch(rows, keep_truth=keep_truth)
        yield E.Chunk(b.t, b.y1, b.y2, b.theta, E.onset_frames(rows, b.t[0]), rows, b if keep_truth else None)
        if bar is not None:
            bar.update(rows.shape[0])


def _bar(total: int, desc: str, off: bool):
    if off:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="run", file=sys.stderr, leave=False)


def _step_stats(method, chunk: E.Chunk, thresholds: dict) -> E.ChunkStats:
    """The test runs' first alarms of ``method`` through the whole monitor step (simbench/fdi_monitor.py), with the
    method's tuned calibration and the other detector's shipped one."""
    from idlemon.firmware.core import model_fdi
    from idlemon.firmware.host import lda_cal
    from idlemon.simbench import fdi_monitor

    if method.name not in ("model", "lda"):  # not a detector of the monitor step: its own batch loop
        return method.statistics(chunk, thresholds)
    dtype = getattr(method, "dtype", np.float64)
    if method.name == "model":
        m_cal, l_cal = method.cal(thresholds), lda_cal.load_array(dtype=dtype)
    else:
        from idlemon.simbench.fdi_lda import snap

        m_cal = model_fdi.make_cal(dtype)
        l_cal = method.cal_array(snap(thresholds["valve"]), snap(thresholds["pressure"]), dtype=dtype)
    fm, fl, _ = fdi_monitor.first_alarms(chunk.y1, chunk.y2, chunk.theta, m_cal, l_cal, dtype)
    n = chunk.y1.shape[0]
    z = np.zeros((n, 2))
    return E.ChunkStats(z, z, np.zeros((n, 2, 0)), fm if method.name == "model" else fl)


def evaluate(method, val: np.ndarray, test: np.ndarray, n_fit: int, chunk: int, progress: bool = True,
             float32: bool = False, monitor_step: bool = False, misses: bool = False) -> dict:  # fmt: skip
    """Fit, tune on validation, rate on test. Returns the result dict of one method (JSON-ready)."""
    t0 = time.perf_counter()
    out: dict = {"method": method.name}
    bar = _bar(min(n_fit, len(val)), f"{method.name}: fit", not progress)
    fits = method.fit(_chunks(val[:n_fit], chunk, bar))
    if bar is not None:
        bar.close()
    out["fits"] = fits
    timing = {"fit_s": time.perf_counter() - t0}
    bar = _bar(len(val), f"{method.name}: validation", not progress)
    vst = E.concat([method.statistics(c, None) for c in _chunks(val, chunk, bar)])
    if bar is not None:
        bar.close()
    timing["validation_s"] = time.perf_counter() - t0 - timing["fit_s"]
    von = E.onset_frames(val, P.T_KEEP_S)
    thresholds, rocs = {}, {}
    for j, f in enumerate(E.FAULTS):
        rocs[f] = E.roc(vst.pre[:, j], vst.win[:, j], von[:, j])
        thresholds[f] = rocs[f]["threshold"]
    bar = _bar(len(test), f"{method.name}: test", not progress)
    rate = (lambda m, c: _step_stats(m, c, thresholds)) if monitor_step else (lambda m, c: m.statistics(c, thresholds))
    tst = E.concat([rate(method, c) for c in _chunks(test, chunk, bar)])
    if bar is not None:
        bar.close()
    timing["test_s"] = time.perf_counter() - t0 - timing["fit_s"] - timing["validation_s"]
    ton = E.onset_frames(test, P.T_KEEP_S)
    faults = {}
    for j, f in enumerate(E.FAULTS):
        faults[f] = {
            "validation": E.rates_from_envelopes(vst, j, thresholds[f], von[:, j], von[:, 1 - j]),
            "test": E.rates(tst.first[:, j], ton[:, j], ton[:, 1 - j]),
            "threshold": thresholds[f],
            "validation_min_error": rocs[f]["min_error"],
        }
        te = faults[f]["test"]
        faults[f]["test"]["false_alarm_ci95"] = E.binomial_ci(te["n_false_alarm"], te["n_runs"])
        faults[f]["test"]["detection_ci95"] = E.binomial_ci(te["n_detected"], te["n_with_fault"])
    out["faults"] = faults
    if misses:
        out["misses"] = E.misses(tst.first, ton, test, P.T_KEEP_S)
    out["seconds"] = time.perf_counter() - t0
    out["timing"] = timing
    out["test_through"] = "monitor step" if monitor_step and method.name in ("model", "lda") else "detector batch loop"
    if float32 and hasattr(method, "dtype"):
        m32 = type(method)(np.float32)
        m32.fits = method.fits
        bar = _bar(len(test), f"{method.name}: float32", not progress)
        t32 = E.concat([rate(m32, c) for c in _chunks(test, chunk, bar)])
        if bar is not None:
            bar.close()
        d = np.abs(t32.first - tst.first)
        same = ((t32.first < 0) == (tst.first < 0)) & ((tst.first < 0) | (d <= 1))
        both = (t32.first >= 0) & (tst.first >= 0)
        out["float32"] = {"runs_agreeing": float(100.0 * same.all(axis=1).mean()),
                          "max_frame_difference": int(d[both].max(initial=0))}  # fmt: skip
    method._rocs = rocs
    method._vst = vst
    return out


def fixed_report(method, res: dict, test: np.ndarray, n_healthy: int, seed: int, chunk: int,
                 progress: bool = True, c_build: bool = False) -> dict:  # fmt: skip
    """The method's fixed-point core (the C build with c_build) beside its float32 core on the quantised test runs
    (and n_healthy healthy runs), at the float reference's thresholds (simbench/fdi_fixed.py)."""
    from idlemon.simbench import fdi_fixed

    thresholds = {f: res["faults"][f]["threshold"] for f in E.FAULTS}
    fx = fdi_fixed.FIXED[method.name](method, thresholds, c_build)
    t0 = time.perf_counter()
    out: dict = {"note": "both cores on the same frames quantised to the bus's raw integers",
                 "fixed_core": "C fixed-point build (firmware_c/fixed)" if c_build else "Python fixed-point model",
                 "frame_samples": fx.frame}  # fmt: skip
    for label, table in (("test", test), ("healthy", fdi_fixed.healthy_set(seed, n_healthy) if n_healthy else None)):
        if table is None:
            continue
        bar = _bar(len(table), f"{method.name} fixed vs float32: {label}", not progress)
        pairs = [fx.first_alarms(c) for c in _chunks(table, chunk, bar)]
        if bar is not None:
            bar.close()
        f32 = np.concatenate([a for a, _ in pairs])
        fq = np.concatenate([b for _, b in pairs])
        on = E.onset_frames(table, P.T_KEEP_S)
        r = {"n_runs": len(table), "agreement": fdi_fixed.agreement(f32, fq, on, fx.frame)}
        if hasattr(fx, "float64_report"):
            r["vs_float64"] = fx.float64_report(on)
        if label == "test":
            r["float32"] = {f: E.rates(f32[:, j], on[:, j], on[:, 1 - j]) for j, f in enumerate(E.FAULTS)}
            r["fixed"] = {f: E.rates(fq[:, j], on[:, j], on[:, 1 - j]) for j, f in enumerate(E.FAULTS)}
        else:
            r["false_alarms"] = {f: {"float32": int((f32[:, j] >= 0).sum()), "fixed": int((fq[:, j] >= 0).sum()),
                                     "fixed_not_float32": int(((fq[:, j] >= 0) & (f32[:, j] < 0)).sum())}
                                 for j, f in enumerate(E.FAULTS)}  # fmt: skip
        out[label] = r
    out["seconds"] = time.perf_counter() - t0
    if not c_build:
        out["step_ns_per_frame"] = (fixed_step_ns_per_frame() if method.name == "model"
                                    else fixed_estimator_step_ns_per_frame(fx.qc) if method.name == "estimator"
                                    else fixed_lda_step_ns_per_frame(fx.qc))  # fmt: skip
    elif method.name == "estimator":
        out["c_step_ns_per_frame"] = c_fixed_estimator_step_ns_per_frame(fx.lib, fx.qc)
    out["state_bytes"] = fx.state_bytes
    out["calibration_bytes"] = fx.calibration_bytes
    return out


def fixed_lda_step_ns_per_frame(qc: np.ndarray, repeat: int = 20) -> float:
    """Time of the fixed-point LDA step (raw input check included) in its jitted single-run loop, ns per frame."""
    from idlemon.firmware.core.fixed import lda_q as LQ
    from idlemon.firmware.core.fixed import model_fdi_q as MQ
    from idlemon.simbench.eval_lda import TICK0

    b = plant.simulate_batch(S.named("fig3-faulty").table)
    r1, r2, r3 = (np.ascontiguousarray(a[0]) for a in MQ.raw_inputs(b.y1, b.y2, b.theta))
    qf, si, ist = LQ.new_state()
    LQ.run_one(qc, r1, r2, r3, TICK0, qf, si, ist)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        LQ.run_one(qc, r1, r2, r3, TICK0, qf, si, ist)
        times.append(time.perf_counter() - t)
    return 1e9 * float(np.median(times)) / r1.size


def fixed_estimator_step_ns_per_frame(qc: np.ndarray, repeat: int = 20) -> float:
    """Time of the fixed-point estimator step (raw input check included) in its jitted single-run loop, ns/frame."""
    from idlemon.firmware.core.fixed import estimator_q as EQ

    return _fixed_loop_ns(EQ, qc, None, repeat)


def c_fixed_estimator_step_ns_per_frame(lib, qc: np.ndarray, repeat: int = 20) -> float:
    """Time of the C fixed-point estimator step (idq_est_step in its C loop, idq_est_run_frames) over one
    fig3-faulty run, median of repeats from a reset, ns per frame."""
    from idlemon.firmware.core.fixed import estimator_q as EQ
    from idlemon.firmware.core.fixed import model_fdi_q as MQ
    from idlemon.firmware.host.c_fixed import i32, ptr

    b = plant.simulate_batch(S.named("fig3-faulty").table)
    r1, r2, r3 = (i32(a[0]) for a in MQ.raw_inputs(b.y1, b.y2, b.theta))
    ticks = np.arange(r1.size, dtype=np.int32)
    dec = np.empty(r1.size, np.int32)
    qs, ist, q = np.zeros(EQ.NQE, np.int32), np.zeros(EQ.NQEI, np.int32), i32(qc)
    times = []
    for _ in range(repeat + 1):  # the first: warm-up
        lib.est_reset(ptr(qs), ptr(ist))
        t = time.perf_counter()
        lib.est_run_frames(ptr(qs), ptr(ist), ptr(q), ptr(r1), ptr(r2), ptr(r3), ptr(ticks), ptr(dec), r1.size)
        times.append(time.perf_counter() - t)
    return 1e9 * float(np.median(times[1:])) / r1.size


def fixed_step_ns_per_frame(n_frames: int = 23600, repeat: int = 20) -> float:
    """Time of the fixed-point step in its jitted single-run loop (median of repeats), ns per frame."""
    from idlemon.firmware.core.fixed import model_fdi_q as MQ

    return _fixed_loop_ns(MQ, MQ.make_cal(), n_frames, repeat)


def _fixed_loop_ns(block, qc: np.ndarray, n_frames: int | None, repeat: int) -> float:
    """Median time of ``block.run_frames`` (a fixed-point block with make_state / reset / run_frames over the raw
    inputs) over the first ``n_frames`` frames of one fig3-faulty run (all of them if None), ns per frame."""
    from idlemon.firmware.core.fixed import model_fdi_q as MQ

    b = plant.simulate_batch(S.named("fig3-faulty").table)
    r1, r2, r3 = (np.ascontiguousarray(a[0, :n_frames]) for a in MQ.raw_inputs(b.y1, b.y2, b.theta))
    ticks = np.arange(r1.size, dtype=np.int64)
    dec = np.empty(r1.size, np.int64)
    qs, ist = block.make_state()
    block.run_frames(qs, ist, qc, r1, r2, r3, ticks, dec)
    times = []
    for _ in range(repeat):
        block.reset(qs, ist)
        t = time.perf_counter()
        block.run_frames(qs, ist, qc, r1, r2, r3, ticks, dec)
        times.append(time.perf_counter() - t)
    return 1e9 * float(np.median(times)) / r1.size


def _fixed_table(fx: dict, method: str = "model") -> str:
    fr = fx.get("frame_samples", 1)
    per = "" if fr == 1 else f"; one frame = {fr} samples, the detector's decision period"
    lines = [f"method {method}: fixed-point core ({fx.get('fixed_core', 'Python fixed-point model')}) beside the "
             "float32 core (" + fx["note"]
             + f"; the float reference's thresholds{per})"]  # fmt: skip
    t = fx["test"]
    lines.append(f"{'fault':<9} {'core':<8} {'false alarm':>11} {'detection':>9} {'missed':>7} {'late':>6} "
                 f"{'delay med/p95 s':>16}  {'runs FA/det':>11}")  # fmt: skip
    for f in E.FAULTS:
        for core in ("float32", "fixed"):
            r = t[core][f]
            lines.append(f"{f:<9} {core:<8} {r['false_alarm']:>11.2f} {r['detection']:>9.2f} {r['missed']:>7.2f} "
                         f"{r['late']:>6.2f} {r['delay_median_s']:>7.3f}/{r['delay_p95_s']:<8.3f}  "
                         f"{r['n_false_alarm']:>5}/{r['n_detected']:<5}")  # fmt: skip
    for label in ("test", "healthy"):
        if label not in fx:
            continue
        for f, a in fx[label]["agreement"].items():
            dl = "-" if a["delay_within_1_frame_pct"] is None else f"{a['delay_within_1_frame_pct']:.2f} %"
            di = "-" if a["delay_identical_pct"] is None else f"{a['delay_identical_pct']:.2f} %"
            lines.append(f"{label} ({fx[label]['n_runs']} runs), {f}: alarm only float32 {a['only_float32']}, only "
                         f"fixed {a['only_fixed']}, both {a['both']} (max first-alarm difference "
                         f"{a['max_frame_difference']} frames); detected by both {a['n_detected_both']}: delay "
                         f"within one frame {dl}, identical {di}")  # fmt: skip
    for label in ("test", "healthy"):
        v = fx.get(label, {}).get("vs_float64")
        if v is None:
            continue
        mx, p99 = v["max_abs_error"], v["p99_abs_error"]
        lines.append(f"{label}: fixed point against float64 on the same frames: identical first alarms in "
                     f"{v['identical_first_alarms_pct']:.2f} % of runs; "
                     + "; ".join(f"{f} only float64 {a['only_float32']}, only fixed {a['only_fixed']}, max "
                                 f"difference {a['max_frame_difference']} frames" for f, a in v["agreement"].items())
                     + f"; estimates' largest difference over all frames: valve {mx['valve_pct']:.2e} % (p99 of "
                     f"runs {p99['valve_pct']:.2e}), MAP {mx['pressure_kpa']:.2e} kPa "
                     f"({p99['pressure_kpa']:.2e})")  # fmt: skip
    if "healthy" in fx:
        fa = fx["healthy"]["false_alarms"]
        lines.append(f"healthy ({fx['healthy']['n_runs']} runs) false alarms: "
                     + "; ".join(f"{f} float32 {d['float32']}, fixed {d['fixed']}, fixed not float32 "
                                 f"{d['fixed_not_float32']}" for f, d in fa.items()))  # fmt: skip
    step = ""
    if "step_ns_per_frame" in fx:
        step = f"fixed step: {fx['step_ns_per_frame']:.1f} ns/frame (jitted loop, host CPU); "
    elif "c_step_ns_per_frame" in fx:
        step = f"C fixed step: {fx['c_step_ns_per_frame']:.1f} ns/frame (C loop, host CPU); "
    lines.append(f"{step}state {fx['state_bytes']} bytes, calibration {fx['calibration_bytes']} bytes (int32)")
    return "\n".join(lines)


DETECT_S = 10.0  # detection window of the population report, s
TARGET_MIN_SIZE = 0.5  # the detection target holds for |size| >= this x the paper's
TARGET_DETECTION = 99.0  # %


def _group_stats(first: np.ndarray, onset: np.ndarray, j: int, mask: np.ndarray) -> dict:
    """Detection of fault j by its own detector within DETECT_S, alarms before its onset, misisolation (runs with
    fault j only in which the OTHER detector alarms at or after j's onset) and delays, over the runs of mask."""
    w = int(round(DETECT_S / E.TS))
    on, fj, fo = onset[:, j], first[:, j], first[:, 1 - j]
    has = mask & (on >= 0)
    single = has & (onset[:, 1 - j] < 0)
    before = has & (fj >= 0) & (fj < on)
    det = has & (fj >= on) & (fj <= on + w)
    late = has & (fj > on + w)
    missed = has & (fj < 0)
    mis = single & (fo >= 0) & (fo >= on)
    delays = (fj[det] - on[det]) * E.TS
    n = int(has.sum())
    return {  # None (JSON null) where a group has no run / no detection
        "n_runs": n, "n_single": int(single.sum()), "n_detected": int(det.sum()),
        "detection": 100.0 * det.sum() / n if n else None,
        "n_before_onset": int(before.sum()), "n_late": int(late.sum()), "n_missed": int(missed.sum()),
        "n_misisolated": int(mis.sum()),
        "delay_median_s": float(np.median(delays)) if delays.size else None,
        "delay_p95_s": float(np.percentile(delays, 95)) if delays.size else None,
    }  # fmt: skip


def population_report(first: np.ndarray, pop, sc: S.Scenarios) -> dict:
    """The per-group report of a population from the first alarm frames [n, 2] of the tuned detectors."""
    from idlemon.simbench import populations

    onset = E.onset_frames(sc.table, P.T_KEEP_S)
    out: dict = {"population": pop.name, "description": pop.description, "n_runs": len(sc),
                 "detect_within_s": DETECT_S, "faults": {}}  # fmt: skip
    everything = np.ones(len(sc), bool)
    targets: dict = {"misisolated": 0, "detection": {}}
    for j, f in enumerate(E.FAULTS):
        groups = [{"group": label, **_group_stats(first, onset, j, m)} for label, m in pop.breakdown(sc, j)]
        out["faults"][f] = {"groups": groups, "all": _group_stats(first, onset, j, everything)}
        targets["misisolated"] += out["faults"][f]["all"]["n_misisolated"]
        mult = populations.size_multiple(sc, j)
        for sign, sgn in (("+", 1.0), ("-", -1.0)):
            st = _group_stats(first, onset, j, sgn * mult >= TARGET_MIN_SIZE)
            if st["n_runs"]:
                targets["detection"][f"{f} {sign}"] = {"n_runs": st["n_runs"], "detection": st["detection"]}
    healthy = (onset < 0).all(axis=1)
    fa = {f: int((healthy & (first[:, j] >= 0)).sum()) for j, f in enumerate(E.FAULTS)}
    out["healthy"] = {"n_runs": int(healthy.sum()), "n_false_alarm": fa}
    if pop.healthy_breakdown is not None:  # where the false alarms of the healthy runs happen
        out["healthy"]["groups"] = [
            {"group": label, "n_runs": int((healthy & m).sum()),
             "n_false_alarm": {f: int((healthy & m & (first[:, j] >= 0)).sum()) for j, f in enumerate(E.FAULTS)}}
            for label, m in pop.healthy_breakdown(sc)]  # fmt: skip
    det_ok = all(d["detection"] >= TARGET_DETECTION for d in targets["detection"].values())
    targets["met"] = bool(targets["misisolated"] == 0 and det_ok and targets["detection"])
    out["targets"] = targets
    return out


def rate_population(method, thresholds: dict, sc: S.Scenarios, chunk: int, progress: bool = True) -> np.ndarray:
    """First alarm frames [n, 2] (-1 none) of the method with the given thresholds on the population's runs."""
    bar = _bar(len(sc), f"{method.name}: {sc.name}", not progress)
    st = E.concat([method.statistics(c, thresholds) for c in _chunks(sc.table, chunk, bar)])
    if bar is not None:
        bar.close()
    return st.first


def _population_table(rep: dict, method: str) -> str:
    lines = [f"method {method}, population {rep['population']} ({rep['n_runs']} runs: {rep['description']}); "
             f"thresholds from the paper's validation set; detection = the fault's own detector within "
             f"{rep['detect_within_s']:g} s of the onset"]  # fmt: skip
    lines.append(f"{'fault':<9} {'group':<12} {'runs':>5} {'detected':>9} {'%':>7} {'before':>6} "
                 f"{'late':>5} {'missed':>6} {'misisol.':>9} {'delay med/p95 s':>16}")  # fmt: skip
    for f in E.FAULTS:
        for g in [*rep["faults"][f]["groups"], {"group": "all", **rep["faults"][f]["all"]}]:
            if not g["n_runs"]:
                continue
            delay = "-" if g["delay_median_s"] is None else f"{g['delay_median_s']:.3f}/{g['delay_p95_s']:.3f}"
            lines.append(f"{f:<9} {g['group']:<12} {g['n_runs']:>5} {g['n_detected']:>9} {g['detection']:>7.2f} "
                         f"{g['n_before_onset']:>6} {g['n_late']:>5} {g['n_missed']:>6} "
                         f"{g['n_misisolated']:>4}/{g['n_single']:<4} {delay:>16}")  # fmt: skip
    h = rep["healthy"]
    lines.append(f"healthy runs {h['n_runs']}: false alarms "
                 + ", ".join(f"{f} {n}" for f, n in h["n_false_alarm"].items())
                 + (" (" + ", ".join(f"{f} {100.0 * n / h['n_runs']:.2f} %" for f, n in h["n_false_alarm"].items())
                    + " of the runs)" if h["n_runs"] else ""))  # fmt: skip
    for g in h.get("groups", []):
        if g["n_runs"]:
            lines.append(f"  {g['group']:<16} {g['n_runs']:>5} runs: false alarms "
                         + ", ".join(f"{f} {n}" for f, n in g["n_false_alarm"].items()))  # fmt: skip
    t = rep["targets"]
    det = ", ".join(f"{k} {d['detection']:.2f} % of {d['n_runs']}" for k, d in t["detection"].items())
    lines.append(f"targets: misisolated runs {t['misisolated']} (target 0); detection within "
                 f"{rep['detect_within_s']:g} s for |size| >= {TARGET_MIN_SIZE:g} x the paper's: {det} "
                 f"(target >= {TARGET_DETECTION:g} %): {'met' if t['met'] else 'NOT met'}")  # fmt: skip
    return "\n".join(lines)


def step_ns_per_frame(dtype=np.float64, n_frames: int = 23600, repeat: int = 20) -> float:
    """Time of model_fdi.step in the jitted single-run loop (median of repeats), ns per frame."""
    from idlemon.firmware.core import model_fdi
    from idlemon.simbench import run_stats

    return run_stats.block_step_ns(model_fdi, dtype, n_frames, repeat)


def _table(res: dict, paper: dict) -> str:
    lines = [f"method {res['method']}: thresholds from the validation ROC (minimum average error), rates in %"]
    lines.append(f"{'fault':<9} {'set':<10} {'false alarm':>11} {'detection':>9} {'missed':>7} {'late':>6} "
                 f"{'delay med/p95 s':>16} {'isolation':>9}  {'paper FA/det':>12}")  # fmt: skip
    for f in E.FAULTS:
        for s in ("validation", "test"):
            r = res["faults"][f][s]
            pp = paper.get(f, {}).get(s)
            ps = f"{pp['false_alarm']:.1f}/{pp['detection']:.1f}" if pp else "-"
            iso = f"{r['isolation']:.1f}" if "isolation" in r and not math.isnan(r["isolation"]) else "-"
            lines.append(f"{f:<9} {s:<10} {r['false_alarm']:>11.2f} {r['detection']:>9.2f} {r['missed']:>7.2f} "
                         f"{r['late']:>6.2f} {r['delay_median_s']:>7.3f}/{r['delay_p95_s']:<8.3f} {iso:>9}  "
                         f"{ps:>12}")  # fmt: skip
        lines.append(f"{'':<9} threshold h = {res['faults'][f]['threshold']:.4g}")
    return "\n".join(lines)


def run(args) -> int:
    for name in ("n_val", "n_test"):
        if getattr(args, name) < 10:
            raise ConfigError(name.replace("_", "-"), "needs at least 10 runs")
    if args.chunk < 1:
        raise ConfigError("chunk", "must be positive")
    if args.method == "lda" and args.n_fit is not None:
        raise ConfigError("n-fit", "fits the model-based method's residuals; the lda method fits nothing")
    n_fit = 250 if args.n_fit is None else args.n_fit
    if n_fit < 1:
        raise ConfigError("n-fit", f"must be >= 1, got {n_fit}")
    if args.n_healthy < 0 or (args.n_healthy and args.core not in ("fixed", "c-fixed")):
        raise ConfigError("n-healthy", "must be >= 0 and goes with --core fixed or c-fixed")
    if args.core == "c-fixed":  # before any simulation: the C build's library must be there
        from idlemon.simbench import fdi_fixed

        fdi_fixed._c_lib()
    dtype = np.float32 if args.dtype == "float32" else np.float64
    skipped = {}
    if args.core == "c":
        _check_c(args)
        dtype = np.float32
    t_all = time.perf_counter()
    n_half = max(args.n_val, args.n_test)
    sc = S.validation_test_set(seed=args.seed, n_runs=2 * n_half)
    val = sc.table[:args.n_val]
    test = sc.table[n_half:n_half + args.n_test]
    names = ("model", "lda", "estimator") if args.method == "all" else (args.method,)
    if args.core == "c" and "estimator" in names:
        names = tuple(n for n in names if n != "estimator")
        skipped["estimator"] = "no C version of the fault estimator yet (the C monitor step has both paper methods)"
    from idlemon.simbench import populations

    pop = populations.get(args.population)
    pop_sc = None
    if pop.name == "paper":  # the paper population is the paper protocol's test set, already rated
        for name in ("n_population", "population_seed"):
            if getattr(args, name) is not None:
                raise ConfigError(name.replace("_", "-"), "goes with --population NAME other than paper (the paper "
                                  "population is the test set: --n-test, --seed)")  # fmt: skip
    else:
        n_pop = 1000 if args.n_population is None else args.n_population
        if n_pop < 10:
            raise ConfigError("n-population", "needs at least 10 runs")
        pseed = args.seed if args.population_seed is None else args.population_seed
        pop_sc = pop.make(pseed, n_pop)
    results = {}
    for name in names:
        if args.core == "c":
            from idlemon.simbench import fdi_c

            m = fdi_c.method(name)
        else:
            m = _method(name, dtype)
        results[name] = evaluate(m, val, test, min(n_fit, args.n_val), args.chunk, not args.no_progress,
                                 args.float32, args.monitor_step, args.misses)  # fmt: skip
        if hasattr(m, "magnitudes"):  # the estimates 10 s after onset against the true sizes, test set
            th = {f: results[name]["faults"][f]["threshold"] for f in E.FAULTS}
            results[name]["magnitudes"] = _magnitudes(m, th, test, args.chunk)
        if args.core in ("fixed", "c-fixed"):
            results[name]["fixed"] = fixed_report(m, results[name], test, args.n_healthy, args.seed, args.chunk,
                                                  not args.no_progress, args.core == "c-fixed")  # fmt: skip
        if pop_sc is not None:
            th = {f: results[name]["faults"][f]["threshold"] for f in E.FAULTS}
            first = rate_population(m, th, pop_sc, args.chunk, not args.no_progress)
            results[name]["population"] = population_report(first, pop, pop_sc)
            if args.misses:
                results[name]["population"]["misses"] = E.misses(first, E.onset_frames(pop_sc.table, P.T_KEEP_S),
                                                                 pop_sc.table, P.T_KEEP_S)  # fmt: skip
        results[name]["step_ns_per_frame"] = (m.step_ns_per_frame() if hasattr(m, "step_ns_per_frame")
                                              else step_ns_per_frame(dtype))  # fmt: skip
        if args.plots:
            from idlemon.simbench import fdi_plots

            fdi_plots.write_all(Path(args.plots), m, results[name])
    total = time.perf_counter() - t_all
    doc = {"seed": args.seed, "n_val": args.n_val, "n_test": args.n_test, "seconds": total,
           "core": "c" if args.core == "c" else "python", "dtype": np.dtype(dtype).name}  # fmt: skip
    if skipped:
        doc["skipped"] = skipped
    if len(names) == 1:
        r = results[names[0]]
        doc = {"method": names[0], **doc, "faults": r["faults"], "paper": E.PAPER.get(names[0], {}),
               "fits": r["fits"], "step_ns_per_frame": r["step_ns_per_frame"], "timing": r["timing"]}  # fmt: skip
        if "float32" in r:
            doc["float32"] = r["float32"]
        if "fixed" in r:
            doc["fixed"] = r["fixed"]
        if "population" in r:
            doc["population"] = r["population"]
        if "magnitudes" in r:
            doc["magnitudes"] = r["magnitudes"]
        if "misses" in r:
            doc["misses"] = r["misses"]
    else:
        doc = {"method": "all", **doc, "methods": results, "paper": E.PAPER}
    if args.json:
        print(json.dumps(doc, indent=2, default=_jsonable))
    else:
        for name in names:
            print(_table(results[name], E.PAPER.get(name, {})))
            if "fixed" in results[name]:
                print(_fixed_table(results[name]["fixed"], name))
            if "population" in results[name]:
                print(_population_table(results[name]["population"], name))
                if "misses" in results[name]["population"]:
                    print(E.misses_text(name, results[name]["population"]["misses"], P.T_KEEP_S,
                                        f"population {pop_sc.name}"))  # fmt: skip
            if results[name].get("step_ns_per_frame"):
                loop = "C loop" if args.core == "c" else "jitted loop"
                print(f"step: {results[name]['step_ns_per_frame']:.1f} ns/frame ({loop}, {np.dtype(dtype).name})")
            if "magnitudes" in results[name]:
                print(_magnitude_lines(results[name]["magnitudes"]))
            if "float32" in results[name]:
                print(f"float32 core: {results[name]['float32']['runs_agreeing']:.2f} % of test runs with the same "
                      f"alarms within one frame")  # fmt: skip
            if "misses" in results[name]:
                print(E.misses_text(name, results[name]["misses"], P.T_KEEP_S))
        if "model" in names:
            print(f"paper ({E.PAPER['model']['source']}): model-based test set pressure 100/0, valve 100/4.6 "
                  "(detection/false alarm %)")  # fmt: skip
        if "lda" in names:
            print(f"paper ({E.PAPER['lda']['source']}): data-driven test set pressure 99.04/0, valve 99.8/0.8 "
                  "(detection/false alarm %)")  # fmt: skip
        if len(names) > 1:  # both methods and the paper side by side
            from idlemon.simbench.eval_lda import side_by_side

            print(side_by_side(results, E.PAPER))
        for name, why in skipped.items():
            print(f"{name}: not run ({why})")
        print(f"total {total:.1f} s")
    return 0


def _check_c(args) -> None:
    """--core c: the arguments it goes with, and its library."""
    if args.method == "estimator":
        raise ConfigError("core", "the fault estimator has no C version yet: --core c runs the model-based and "
                          "data-driven methods (--method model, lda or all)")  # fmt: skip
    if args.dtype == "float64":
        raise ConfigError("dtype", "the C port is float32 (--core c goes with --dtype float32 or none)")
    for flag, why in (("float32", "--core c is float32 already (compare it with --core python --dtype float32)"),
                      ("monitor_step", "the monitor step route runs the Python step (simbench/fdi_monitor.py)")):
        if getattr(args, flag):
            raise ConfigError(flag.replace("_", "-"), f"does not go with --core c: {why}")
    from idlemon.firmware.host.c_core import CLibraryMissing
    from idlemon.simbench import fdi_c

    try:
        fdi_c.library()
    except CLibraryMissing as exc:
        raise ConfigError("core", f"c: {exc}") from exc


def _magnitudes(method, thresholds: dict, table: np.ndarray, chunk: int) -> dict:
    from idlemon.simbench.fdi_estimator import both_faults_report, magnitude_report

    res = [method.magnitudes(c, thresholds) for c in _chunks(table, chunk)]
    rep = magnitude_report(np.concatenate([r[0] for r in res]), table)
    rep["both_faults"] = both_faults_report(np.concatenate([r[1] for r in res]), E.onset_frames(table, P.T_KEEP_S))
    return rep


def _magnitude_lines(rep: dict) -> str:
    out = []
    for f, r in rep.items():
        if f == "both_faults":
            if r["n_runs"]:
                out.append(f"both faults in a run: {r['n_correct']} of {r['n_runs']} = {r['correct_pct']:.2f} % with "
                           "each named by its own test within 5 s of its onset and neither before")  # fmt: skip
            continue
        if not r["n_runs"]:
            continue
        out.append(f"magnitude {f}: 10 s after onset, median |error| {r['median_abs_error']:.4f} {r['unit']} = "
                   f"{r['median_rel_error_pct']:.2f} % of the size (p95 {r['p95_rel_error_pct']:.1f} %), "
                   f"{r['n_runs']} test runs")  # fmt: skip
    return "\n".join(out)


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
