"""Helpers of the data-driven evaluation: the detector's jitted batch loops, its speed, and an ablation study.

``half_alarms`` runs the classifier over precomputed half-frame means (cheap: threshold sweeps), ``sample_alarms``
the full per-sample step (input check + frames + classifier) that the monitor runs; a test checks that both give
the same alarms. ``ablation`` compares variants of the detector on the same validation/test runs, each with its
own thresholds tuned on the validation half (one common threshold for both faults, minimum average error), with
the shared definitions of fdi_eval: the paper's classifier (fixed healthy reference), the run-referenced one
without the speed gate, with the paper's LDA projection, and the default. Run it with
``python -m idlemon.simbench.eval_lda [--seed S] [--json]``; ``idlemon bench fdi --method lda`` is the protocol.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numba as nb
import numpy as np
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector
from idlemon.firmware.host import lda_cal
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import lda_train as T
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

TICK0 = int(round(P.T_KEEP_S / P.TS))  # tick of the first kept sample (t = 2 s)


# ---- the batch loops: the core's single-run drivers (lda_detector.run_one, halves_one) over runs ----


@nb.njit(cache=True, parallel=True)
def run_batch(cal, cali, ical, y1, y2, theta, tick0, alarms, counters, sf_proto, si_proto):
    """Step every run of [n, K] sample arrays from tick0; alarms[n, 3] = valve tick, pressure tick, detect tick;
    counters[n, 4] = rejected samples, missed ticks, short frames, gated frames. sf/si_proto give the dtypes."""
    n = y1.shape[0]
    for r in nb.prange(n):
        sf = np.empty_like(sf_proto)
        si = np.empty_like(si_proto)
        ist = np.empty(IC.NI, dtype=np.int64)
        lda_detector.run_one(cal, cali, ical, y1[r], y2[r], theta[r], tick0, sf, si, ist)
        alarms[r, 0] = si[lda_detector.I_ALARM_V]
        alarms[r, 1] = si[lda_detector.I_ALARM_P]
        alarms[r, 2] = si[lda_detector.I_DETECT]
        counters[r, 0] = si[lda_detector.I_N_REJECT]
        counters[r, 1] = si[lda_detector.I_N_MISSED]
        counters[r, 2] = si[lda_detector.I_N_SHORT]
        counters[r, 3] = si[lda_detector.I_N_GATED]


@nb.njit(cache=True, parallel=True)
def halves_batch(cal, cali, hp, ht, hn, n_per_half, tick0, alarms, sf_proto, si_proto):
    """halves_one over runs: hp, ht, hn [n, H]; alarms[n, 3] as run_batch."""
    n = hp.shape[0]
    for r in nb.prange(n):
        sf = np.empty_like(sf_proto)
        si = np.empty_like(si_proto)
        lda_detector.halves_one(cal, cali, hp[r], ht[r], hn[r], n_per_half, tick0, sf, si)
        alarms[r, 0] = si[lda_detector.I_ALARM_V]
        alarms[r, 1] = si[lda_detector.I_ALARM_P]
        alarms[r, 2] = si[lda_detector.I_DETECT]


def half_alarms(cal_arr: np.ndarray, hp: np.ndarray, ht: np.ndarray, hn: np.ndarray, tick0: int = TICK0,
                cali: np.ndarray | None = None) -> np.ndarray:
    """The classifier over (uncentred) half-frame means [n, H] of runs starting at tick0: alarm ticks [n, 3]
    (valve, pressure, last stage-1 detection; -1 = none), by halves_batch. cali: the integer constants
    (lda_cal.cal_int; default the table's)."""
    cali = lda_detector.make_cal_i() if cali is None else cali
    hpc = np.ascontiguousarray(hp - float(cal_arr[lda_detector.K_X0_P]))
    htc = np.ascontiguousarray(ht - float(cal_arr[lda_detector.K_X0_T]))
    hnc = np.ascontiguousarray(hn - float(cal_arr[lda_detector.K_N_SET]))
    al = np.empty((hp.shape[0], 3), dtype=np.int64)
    sf, si = lda_detector.new_state(cal_arr.dtype)
    halves_batch(cal_arr, cali, hpc, htc, hnc, int(cali[lda_detector.KI_HALF]), tick0, al, sf, si)
    return al


def simulate_halves(table: np.ndarray, chunk: int = 400):
    """Half-frame means (y1, theta, y2) [n, H] of simulated runs."""
    return T.simulate_frames(table, chunk=chunk, reduce=T.half_means)


def sample_alarms(cal_arr: np.ndarray, y1, y2, theta, tick0: int = TICK0, ical=None, cali=None):
    """The monitor's per-sample step over [n, K] runs: alarm ticks [n, 3] and counters [n, 4]
    (rejected samples, missed ticks, short frames, gated frames), by run_batch."""
    ical = IC.make_cal(cal_arr.dtype) if ical is None else ical
    cali = lda_detector.make_cal_i() if cali is None else cali
    al = np.empty((y1.shape[0], 3), dtype=np.int64)
    cn = np.empty((y1.shape[0], 4), dtype=np.int64)
    sf, si = lda_detector.new_state(cal_arr.dtype)
    run_batch(cal_arr, cali, ical, y1, y2, theta, tick0, al, cn, sf, si)
    return al, cn


def step_ns_per_frame(cal: dict, dtype=np.float64, repeat: int = 20) -> float:
    """Median time of lda_detector.step (with the input check) per sensor frame in the jitted single-run loop,
    on the paper's Figure-3 faulty run (23,600 samples)."""
    b = plant.simulate_batch(S.named("fig3-faulty").table)
    y1, y2, th = (np.ascontiguousarray(a[0]) for a in (b.y1, b.y2, b.theta))
    c = lda_cal.cal_array(cal, dtype)
    ci = lda_cal.cal_int(cal)
    ical = IC.make_cal(dtype)
    sf, si = lda_detector.new_state(dtype)
    ist = np.empty(IC.NI, dtype=np.int64)
    lda_detector.run_one(c, ci, ical, y1, y2, th, TICK0, sf, si, ist)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        lda_detector.run_one(c, ci, ical, y1, y2, th, TICK0, sf, si, ist)
        times.append(time.perf_counter() - t)
    return 1e9 * float(np.median(times)) / y1.size


VARIANTS = {
    # name: (calibration overrides, description)
    "paper": ({"projection": "lda", "alpha": 0.0, "n_init": 0, "n_gate": 0.0}, "the paper's LDA, fixed healthy mean"),
    "paper+gate": ({"projection": "lda", "alpha": 0.0, "n_init": 0}, "... with the speed gate"),
    "symmetric gate": ({"n_gate_hi": 20.0}, "run-referenced, speed gate +-20 rpm"),
    "referenced, no gate": ({"n_gate": 0.0}, "run-referenced, no speed gate"),
    "referenced, paper LDA": ({"projection": "lda"}, "run-referenced with the paper's LDA projection"),
    "default": ({}, "run-referenced projection and reference, speed gate (the shipped calibration)"),
}
GRID = (0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def _rates(al: np.ndarray, table: np.ndarray) -> dict:
    on = E.onset_frames(table, P.T_KEEP_S)
    first = np.where(al[:, :2] >= 0, al[:, :2] - TICK0, -1)
    return {f: E.rates(first[:, j], on[:, j], on[:, 1 - j]) for j, f in enumerate(E.FAULTS)}


def _err(r: dict) -> float:
    return sum(r[f]["false_alarm"] + 100.0 - r[f]["detection"] for f in E.FAULTS) / 4.0


def ablation(seed: int = 0, n_val: int = 1000, n_test: int = 1000, cal: dict | None = None) -> dict:
    """Each variant tuned on validation (common h for both faults, h2 from the calibration), rated on test."""
    cal = lda_cal.load() if cal is None else cal
    n = 2 * max(n_val, n_test)
    sc = S.validation_test_set(seed=seed, n_runs=n)
    val, test = sc.table[:n_val], sc.table[n // 2 : n // 2 + n_test]
    fv = simulate_halves(val)
    ft = simulate_halves(test)
    out = {}
    for name, (ov, desc) in VARIANTS.items():
        best = None
        for h in GRID:
            c = lda_cal.cal_array(cal, np.float64, h_valve=h, h_pressure=h, **ov)
            r = _rates(half_alarms(c, *fv, cali=lda_cal.cal_int(cal, **ov)), val)
            if best is None or _err(r) < best[0] - 1e-12:
                best = (_err(r), h, r)
        c = lda_cal.cal_array(cal, np.float64, h_valve=best[1], h_pressure=best[1], **ov)
        rt = _rates(half_alarms(c, *ft, cali=lda_cal.cal_int(cal, **ov)), test)
        out[name] = {"description": desc, "h": best[1], "validation": best[2], "test": rt}
    return {"seed": seed, "n_val": n_val, "n_test": n_test, "variants": out}


def ablation_table(res: dict) -> str:
    rows = [f"seed {res['seed']}: each variant tuned on {res['n_val']} validation runs, rated on {res['n_test']} "
            "test runs (%)", f"{'variant':24s}{'h':>6s}{'valve det':>10s}{'valve FA':>9s}{'press det':>10s}"
            f"{'press FA':>9s}"]  # fmt: skip
    for name, v in res["variants"].items():
        t = v["test"]
        rows.append(f"{name:24s}{v['h']:6.2f}{t['valve']['detection']:10.2f}{t['valve']['false_alarm']:9.2f}"
                    f"{t['pressure']['detection']:10.2f}{t['pressure']['false_alarm']:9.2f}")  # fmt: skip
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m idlemon.simbench.eval_lda", description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-val", type=int, default=1000)
    ap.add_argument("--n-test", type=int, default=1000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = ablation(args.seed, args.n_val, args.n_test)
    print(json.dumps(res, indent=1, default=float) if args.json else ablation_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())


def side_by_side(results: dict, paper: dict) -> str:
    """`bench fdi --method all`: each method's test figures beside the paper's, one line per fault and source."""
    rows = ["side by side, test set (%; delay in s):",
            f"{'fault':<9} {'source':<24} {'false alarm':>11} {'detection':>9} {'delay med':>9}"]  # fmt: skip
    for f in E.FAULTS:
        for name, res in results.items():
            pp = paper.get(name, {}).get(f, {}).get("test")
            if pp:
                rows.append(f"{f:<9} {'paper, ' + name:<24} {pp['false_alarm']:>11.2f} {pp['detection']:>9.2f} "
                            f"{'-':>9}")  # fmt: skip
            t = res["faults"][f]["test"]
            rows.append(f"{f:<9} {'idlemon, ' + name:<24} {t['false_alarm']:>11.2f} {t['detection']:>9.2f} "
                        f"{t['delay_median_s']:>9.2f}")  # fmt: skip
    return "\n".join(rows)
