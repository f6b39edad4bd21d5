"""`idlemon bench estimator`: the fault estimator beside the paper's two methods on the campaigns' runs.

The same scenario rows as `idlemon campaign` (``campaign.rows``: the paper's disturbances drawn from each chunk's
identity, common random numbers across the grid points of a sweep), one fused jitted pass per batch: the plant
fills 1 s of samples at a time and every sample goes through ``model_fdi.step``, ``lda_detector.step`` and
``fault_estimator.step`` with their shipped calibrations (the paper protocol's seed-0 thresholds). Two parts:

- sweep: per fault and size, N runs with only that fault (onset ~ U(2, 115) s): detection within 5 s with exact
  95 % bounds, delay, isolation (the other fault's detector silent from the onset on), and the minimum detectable
  fault of each method (the smallest grid size from which every larger one is detected in >= 99 % of the runs;
  "certified": the same on the lower bound), as `idlemon campaign sweep` defines it;
- false-alarm: N healthy runs (one operation cycle each, every detector starting cold): runs with an alarm per
  method and fault, with the exact 95 % interval.
"""

from __future__ import annotations

import argparse
import json
import time

import numba as nb
import numpy as np
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as D
from idlemon.firmware.core import model_fdi as M
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S
from idlemon.simbench.campaign import report as CR
from idlemon.simbench.campaign import rows as R
from idlemon.simbench.campaign import stats as ST

from idlemon.errors import ConfigError

TICK0 = int(round(P.T_KEEP_S / P.TS))
BLOCK = 200
METHODS = ("model", "lda", "estimator")
NAMES = {"model": "model-based", "lda": "data-driven", "estimator": "estimator"}
FRACTIONS = (0.05, 0.075, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.25, 1.5, 2.0)


@nb.njit(cache=True)
def _row(table, r, mcal, lcal, ical, ecal, first, stall):
    by1 = np.empty(BLOCK)
    by2 = np.empty(BLOCK)
    bth = np.empty(BLOCK)
    truth = np.empty((plant.NTRUTH, 0))
    x = np.empty(plant.NX)
    hist = np.empty(plant.NH)
    rng = np.zeros(1, dtype=np.uint64)
    mst = np.zeros(M.NF, dtype=mcal.dtype)
    mist = np.zeros(M.NI, dtype=np.int64)
    lsf = np.zeros(D.NF, dtype=lcal.dtype)
    lsi = np.zeros(D.NI, dtype=np.int64)
    lic = np.empty(IC.NI, dtype=np.int64)
    est = np.zeros(FE.NF, dtype=ecal.dtype)
    eist = np.zeros(FE.NI, dtype=np.int64)
    row = table[r]
    plant.init_state(row, x, hist, rng)
    M.reset(mst, mist)
    D.init(lsf, lsi, lcal)
    IC.reset(lic)
    FE.reset(est, eist)
    for m in range(3):
        for j in range(2):
            first[r, m, j] = -1
    n_total = int(round(row[S.COL_DURATION] / P.TS))
    plant._advance(row, x, hist, rng, TICK0, 1, by1, by2, bth, truth, False, -TICK0)  # settling, not kept
    tick = TICK0
    while tick < n_total:
        nb_ = min(BLOCK, n_total - tick)
        plant._advance(row, x, hist, rng, nb_, 1, by1, by2, bth, truth, False, 0)
        for s in range(nb_):
            d = M.step(mst, mist, mcal, by1[s], by2[s], bth[s], tick)
            D.step(lsf, lsi, lcal, lic, ical, by1[s], by2[s], bth[s], tick)
            de = FE.step(est, eist, ecal, by1[s], by2[s], bth[s], tick)
            for j in range(2):
                if first[r, 0, j] < 0 and (d & ((M.D_VALVE | M.D_VALVE_LOW) if j == 0 else M.D_PRESS)) != 0:
                    first[r, 0, j] = tick
                if first[r, 1, j] < 0 and lsi[D.I_ALARM_V if j == 0 else D.I_ALARM_P] >= 0:
                    first[r, 1, j] = tick
                if first[r, 2, j] < 0 and (de & ((FE.D_VALVE | FE.D_VALVE_LOW) if j == 0 else FE.D_PRESS)) != 0:
                    first[r, 2, j] = tick
            tick += 1
    stall[r] = x[plant.X_STALL]


@nb.njit(cache=True, parallel=True)
def run_rows(table, mcal, lcal, ical, ecal, first, stall):
    """Every row of the table (one run each), over numba's threads: first[r, method, fault] alarm ticks."""
    for r in nb.prange(table.shape[0]):
        _row(table, r, mcal, lcal, ical, ecal, first, stall)


def cals() -> dict:
    from idlemon.firmware.host import lda_cal

    return {"model": M.make_cal(np.float64), "lda": lda_cal.cal_array(lda_cal.load(), np.float64),
            "input": IC.make_cal(np.float64), "estimator": FE.make_cal(np.float64)}  # fmt: skip


def simulate(table: np.ndarray, c: dict) -> tuple[np.ndarray, np.ndarray]:
    table = np.ascontiguousarray(table, dtype=np.float64)
    first = np.empty((table.shape[0], 3, 2), dtype=np.int64)
    stall = np.empty(table.shape[0])
    run_rows(table, c["model"], c["lda"], c["input"], c["estimator"], first, stall)
    return first, stall


def _point(first: np.ndarray, table: np.ndarray, j: int) -> dict:
    """Rates of fault j per method over runs that have only that fault."""
    t_on = table[:, S.COL_T_VALVE if j == 0 else S.COL_T_PRESS]
    on = np.ceil((t_on - P.T_KEEP_S) / P.TS - 1e-9).astype(np.int64)
    out = {}
    for m, meth in enumerate(METHODS):
        fk = np.where(first[:, m, j] >= 0, first[:, m, j] - TICK0, -1)
        ok = np.where(first[:, m, 1 - j] >= 0, first[:, m, 1 - j] - TICK0, -1)
        det = (fk >= on) & (fk <= on + int(round(E.WINDOW_S / E.TS)))
        early = (fk >= 0) & (fk < on)
        wrong = ok >= on
        delays = (fk[det] - on[det]) * P.TS
        out[meth] = {"detection": ST.proportion(int(det.sum()), det.size),
                     "alarm_before_onset": int(early.sum()),
                     "isolation": ST.proportion(int((~wrong).sum()), wrong.size),
                     "delay_s": ST.quantiles(delays)}  # fmt: skip
    return out


def sweep(seed: int, runs: int, sizes: dict, c: dict, progress=None) -> dict:
    out = {"runs_per_point": runs, "faults": {}}
    for j, f in enumerate(E.FAULTS):
        pts = []
        for s in sizes[f]:
            tab = R.sweep_rows(seed, 0, runs, f, float(s))
            first, _ = simulate(tab, c)
            pts.append({"size": float(s), **_point(first, tab, j)})
            if progress:
                progress(f, s)
        fd = {"unit": "%" if f == "valve" else "kPa", "paper_size": R.PAPER_SIZE[f], "points": pts, "methods": {}}
        for meth in METHODS:
            mp = [p[meth] for p in pts]
            fd["methods"][meth] = {"min_detectable": CR._mdf(sizes[f], mp, "pct"),
                                   "min_detectable_certified": CR._mdf(sizes[f], mp, "lo_pct")}  # fmt: skip
        out["faults"][f] = fd
    return out


def false_alarm(seed: int, runs: int, c: dict, chunk: int = 2000) -> dict:
    n_alarm = np.zeros((3, 2), dtype=np.int64)
    n_any = np.zeros(3, dtype=np.int64)
    stalled = 0
    for i, a in enumerate(range(0, runs, chunk)):
        tab = R.false_alarm_rows(seed, i, min(chunk, runs - a), 1)
        first, stall = simulate(tab, c)
        n_alarm += (first >= 0).sum(axis=0)
        n_any += (first >= 0).any(axis=2).sum(axis=0)
        stalled += int(np.isfinite(stall).sum())
    out = {"runs": runs, "monitored_hours": runs * (P.DURATION_S - P.T_KEEP_S) / 3600.0, "stalled_runs": stalled,
           "methods": {}}  # fmt: skip
    for m, meth in enumerate(METHODS):
        out["methods"][meth] = {f: ST.proportion(int(n_alarm[m, j]), runs) for j, f in enumerate(E.FAULTS)}
        out["methods"][meth]["either"] = ST.proportion(int(n_any[m]), runs)
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sweep-runs", type=int, default=400, help="runs per sweep grid point (default 400; 0: no sweep)")
    p.add_argument("--fa-runs", type=int, default=10000,
                   help="healthy runs of the false-alarm part (default 10000; 0: none)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="campaign seed of the rows (default 0)")
    p.add_argument("--fractions", default=None, metavar="A,B,..",
                   help="sweep sizes as multiples of the paper's fault sizes (default "
                        + ",".join(f"{x:g}" for x in FRACTIONS) + ")")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the results as JSON")


def _fractions(text: str | None) -> list[float]:
    if text is None:
        return list(FRACTIONS)
    try:
        fr = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ConfigError("fractions", f"not a list of numbers: {text!r}") from exc
    if not fr or any(not (0 < abs(x) <= 3) for x in fr):
        raise ConfigError("fractions", "each must be non-zero and at most 3 in magnitude")
    return sorted(set(fr))


def run(args) -> int:
    if args.sweep_runs < 0:
        raise ConfigError("sweep-runs", "must be >= 0")
    if args.fa_runs < 0:
        raise ConfigError("fa-runs", "must be >= 0")
    fr = _fractions(args.fractions)
    sizes = {f: [round(x * R.PAPER_SIZE[f], 6) for x in fr] for f in E.FAULTS}
    c = cals()
    doc: dict = {"seed": args.seed}
    t0 = time.perf_counter()
    if args.sweep_runs:
        doc["sweep"] = sweep(args.seed, args.sweep_runs, sizes, c)
        doc["sweep"]["seconds"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    if args.fa_runs:
        doc["false_alarm"] = false_alarm(args.seed, args.fa_runs, c)
        doc["false_alarm"]["seconds"] = time.perf_counter() - t1
    doc["seconds"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(_text(doc))
    return 0


def _text(doc: dict) -> str:
    lines = []
    if "sweep" in doc:
        sw = doc["sweep"]
        lines.append(f"sweep: {sw['runs_per_point']} runs per size, detection within 5 s (%), isolation (%) "
                     f"[{sw['seconds']:.0f} s]")  # fmt: skip
        for f, fd in sw["faults"].items():
            lines.append(f"{f} ({fd['unit']}; paper {fd['paper_size']:g}):  size  " + "  ".join(
                f"{NAMES[m]:>20}" for m in METHODS))  # fmt: skip
            for p in fd["points"]:
                cells = [f"{p[m]['detection']['pct']:6.2f} iso {p[m]['isolation']['pct']:6.2f}" for m in METHODS]
                lines.append(f"  {p['size']:>8.4g} x{p['size'] / fd['paper_size']:<5.3g} " + "  ".join(
                    f"{c:>20}" for c in cells))  # fmt: skip
            for m in METHODS:
                md = fd["methods"][m]
                mdf = md["min_detectable"]
                cert = md["min_detectable_certified"]
                size = "none" if mdf is None else f"{mdf:g} {fd['unit']} ({mdf / fd['paper_size']:.3g} x paper)"
                lines.append(f"  minimum detectable, {NAMES[m]}: {size}, certified "
                             + ("none" if cert is None else f"{cert:g}"))  # fmt: skip
    if "false_alarm" in doc:
        fa = doc["false_alarm"]
        lines.append(f"false alarms: {fa['runs']} healthy runs ({fa['monitored_hours']:.0f} engine-hours, "
                     f"{fa['stalled_runs']} stalled) [{fa['seconds']:.0f} s]; runs with an alarm, "
                     "% [exact 95 %]")  # fmt: skip
        for m in METHODS:
            cells = []
            for k in ("valve", "pressure", "either"):
                pr = fa["methods"][m][k]
                cells.append(f"{k} {pr['k']} = {pr['pct']:.4f} [{pr['lo_pct']:.4f}, {pr['hi_pct']:.4f}]")
            lines.append(f"  {NAMES[m]:<12} " + "; ".join(cells))
    lines.append(f"total {doc['seconds']:.1f} s")
    return "\n".join(lines)
