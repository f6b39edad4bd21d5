"""Figures of a finished campaign, recomputed from the stored per-run columns, and their human tables."""

from __future__ import annotations

import math

import numpy as np
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import params as P
from idlemon.simbench.campaign import kernel as K
from idlemon.simbench.campaign import stats as ST
from idlemon.simbench.campaign import tasks as T

FAULTS = T.FAULTS
METHOD_NAMES = {"model": "model-based", "lda": "data-driven", "estimator": "estimator"}
DTC_CODES = {"valve": "P0507", "pressure": "P0106"}
PENDING, CONFIRMED, WIR = 0x04, 0x08, 0x80
DETECT_PROB = 99.0  # % detection that makes a fault size "detectable"


def monitored_s(params: dict) -> float:
    return P.DURATION_S - P.T_KEEP_S


def false_alarm(cols: dict, params: dict) -> dict:
    """Per method and fault: runs with a false alarm (any alarm: every run is healthy), the rate per run and per
    engine-hour with exact bounds; the DTC view per two-cycle sequence (engine)."""
    n = cols["index"].size
    n_cycles = int(params["cycles"])
    hours = n * monitored_s(params) / 3600.0
    per_hour = 3600.0 / monitored_s(params)
    out = {"runs": int(n), "engines": int(n // n_cycles), "cycles_per_engine": n_cycles,
           "monitored_hours": hours, "methods": {}}  # fmt: skip
    for meth in T.methods(params):
        d = {}
        any_alarm = np.zeros(n, dtype=bool)
        for f in FAULTS:
            fa = cols[f"{meth}_{f}_first"] >= 0
            any_alarm |= fa
            pr = ST.proportion(int(fa.sum()), n)
            d[f] = {"per_run": pr, "per_engine_hour": {k: pr[k] / 100.0 * per_hour for k in ("pct", "lo_pct",
                                                                                             "hi_pct")}}  # fmt: skip
            d[f]["per_engine_hour"] = {"rate": d[f]["per_engine_hour"]["pct"],
                                       "lo": d[f]["per_engine_hour"]["lo_pct"],
                                       "hi": d[f]["per_engine_hour"]["hi_pct"]}  # fmt: skip
            st = cols[f"dtc_{meth}_{f}"].reshape(-1, n_cycles)
            n_eng = st.shape[0]
            d[f]["dtc"] = {
                "code": DTC_CODES[f],
                "false_pending": ST.proportion(int(((st & PENDING) != 0).any(axis=1).sum()), n_eng),
                "false_confirmed": ST.proportion(int(((st & CONFIRMED) != 0).any(axis=1).sum()), n_eng),
                "false_mil": ST.proportion(int(((st & WIR) != 0).any(axis=1).sum()), n_eng),
            }
        d["either_fault"] = {"per_run": ST.proportion(int(any_alarm.sum()), n)}
        if meth == "estimator":  # what the estimates read in healthy runs at the end of each run
            d["healthy_estimates"] = {f: _spread(cols[f"estimator_{f}_end"]) for f in FAULTS}
        out["methods"][meth] = d
    out["stalled_runs"] = int(np.isfinite(cols["stall_t"]).sum())
    return out


def _spread(v: np.ndarray) -> dict:
    """Median, 99th percentile and largest of |v| over the finite values."""
    a = np.abs(v[np.isfinite(v)])
    if not a.size:
        return {"n": 0, "median_abs": math.nan, "p99_abs": math.nan, "max_abs": math.nan}
    return {"n": int(a.size), "median_abs": float(np.median(a)), "p99_abs": float(np.percentile(a, 99)),
            "max_abs": float(a.max())}  # fmt: skip


def _magnitude(cols: dict, f: str, size: float) -> dict:
    """The estimator's estimate of fault f 10 s after its onset against the true size: median absolute error
    (the fault's unit and % of the size) and the 95th percentile of the relative error."""
    v = cols[f"estimator_{f}_est10"]
    v = v[np.isfinite(v)]
    if not v.size:
        return {"n": 0, "median": math.nan, "median_abs_error": math.nan, "median_rel_error_pct": math.nan,
                "p95_rel_error_pct": math.nan}  # fmt: skip
    err = np.abs(v - size)
    return {"n": int(v.size), "median": float(np.median(v)), "median_abs_error": float(np.median(err)),
            "median_rel_error_pct": float(100.0 * np.median(err) / abs(size)),
            "p95_rel_error_pct": float(100.0 * np.percentile(err, 95) / abs(size))}  # fmt: skip


def _rates(cols: dict, meth: str, f: str) -> tuple[dict, np.ndarray]:
    j = FAULTS.index(f)
    onset_t = cols["t_valve" if f == "valve" else "t_press"]
    on = np.where(np.isfinite(onset_t), np.ceil((onset_t - P.T_KEEP_S) / P.TS - 1e-9), -1).astype(np.int64)
    first = cols[f"{meth}_{f}_first"]
    first_k = np.where(first >= 0, first - K.TICK0, -1)
    other = cols[f"{meth}_{FAULTS[1 - j]}_first"]
    other_k = np.where(other >= 0, other - K.TICK0, -1)
    r = E.rates(first_k, on, np.full_like(on, -1))
    det = (first_k >= on) & (first_k <= on + int(round(E.WINDOW_S / E.TS))) & (first_k >= 0)
    delays = (first_k[det] - on[det]) * P.TS
    wrong = (other_k >= on)  # the other fault's detector alarms at or after the onset: the wrong fault named
    return {"detection": ST.proportion(r["n_detected"], r["n_with_fault"]),
            "false_alarm_before_onset": ST.proportion(r["n_false_alarm"], r["n_runs"]),
            "late_pct": r["late"], "missed_pct": r["missed"],
            "delay_s": ST.quantiles(delays), "isolation": ST.proportion(int((~wrong).sum()), wrong.size)}, det


def sweep(cols: dict, params: dict) -> dict:
    """Per fault, size and method: detection within 5 s with bounds, delay quantiles, isolation; and the
    minimum detectable fault per method (smallest size from which every larger grid size reaches 99 %
    detection; and the same on the lower 95 % bound, the size certified by this many runs)."""
    out = {"runs_per_point": int(params["runs"]), "faults": {}}
    for f in FAULTS:
        sizes = [float(s) for s in params["sizes"][f]]
        fd = {"sizes": sizes, "paper_size": T.R.PAPER_SIZE[f], "unit": "% opening" if f == "valve" else "kPa",
              "methods": {}}  # fmt: skip
        f_col = cols["f_valve" if f == "valve" else "f_press"]
        t_col = cols["t_valve" if f == "valve" else "t_press"]
        for meth in T.methods(params):
            pts = []
            for s in sizes:
                sel = np.isfinite(t_col) & (f_col == s)
                sub = {k: v[sel] for k, v in cols.items()}
                r, _ = _rates(sub, meth, f)
                r["size"] = s
                if meth == "estimator":
                    r["magnitude"] = _magnitude(sub, f, s)
                pts.append(r)
            fd["methods"][meth] = {"points": pts, "min_detectable": _mdf(sizes, pts, "pct"),
                                   "min_detectable_certified": _mdf(sizes, pts, "lo_pct"),
                                   "sizes_detected": [s for s, p in zip(sizes, pts, strict=True)
                                                      if p["detection"]["pct"] >= DETECT_PROB]}  # fmt: skip
            neg = [(s, p) for s, p in zip(sizes, pts, strict=True) if s < 0]
            if neg and any(s > 0 for s in sizes):  # both signs: the negative side too
                fd["methods"][meth]["min_detectable_negative"] = _mdf(*map(list, zip(*neg, strict=True)), "pct")
        out["faults"][f] = fd
    return out


def _mdf(sizes, pts, key: str) -> float | None:
    """The smallest |size| of the grid's positive sizes (or, with only negative ones, of those) from which every
    larger one reaches DETECT_PROB on `key` (the estimate, or its lower bound); None if the largest does not."""
    sign = 1.0 if any(s > 0 for s in sizes) else -1.0
    best = None
    for s, p in sorted(((s, p) for s, p in zip(sizes, pts, strict=True) if s * sign > 0), key=lambda t: -abs(t[0])):
        if p["detection"][key] >= DETECT_PROB:
            best = s
        else:
            break
    return best


SEED_FIGURES = ("false_alarm", "detection", "delay_median_s", "isolation")


def seeds(cols: dict, params: dict) -> dict:
    """Mean, standard deviation and range over populations of each Table-2 figure (test halves), per method
    and fault; thresholds too."""
    out = {"populations": int(np.unique(cols["population"]).size),
           "runs_per_population": int(params["population_runs"]), "methods": {}}
    for meth in T.methods(params):
        md = {}
        for f in FAULTS:
            fd = {}
            for s in ("test", "validation"):
                sel = (cols["method"] == meth) & (cols["fault"] == f) & (cols["set"] == s)
                fs = {}
                for k in SEED_FIGURES + ("threshold",):
                    v = cols[k][sel].astype(np.float64)
                    v = v[np.isfinite(v)]
                    fs[k] = {"mean": float(v.mean()) if v.size else math.nan,
                             "std": float(v.std(ddof=1)) if v.size > 1 else math.nan,
                             "min": float(v.min()) if v.size else math.nan,
                             "max": float(v.max()) if v.size else math.nan, "n": int(v.size)}  # fmt: skip
                fd[s] = fs
            md[f] = fd
        out["methods"][meth] = md
    return out


REPORTS = {"false-alarm": false_alarm, "sweep": sweep, "seeds": seeds}


# ---------------------------------------------------------------- tables
def _b(p: dict, digits: int = 3) -> str:
    return f"{p['pct']:.{digits}f} [{p['lo_pct']:.{digits}f}, {p['hi_pct']:.{digits}f}]"


def table(kind: str, res: dict) -> str:
    if kind == "false-alarm":
        rows = [f"false alarms: {res['runs']} healthy runs ({res['engines']} engines x {res['cycles_per_engine']} "
                f"cycles, {res['monitored_hours']:.1f} monitored engine-hours); % [exact 95 % bounds]",
                f"{'method':<12} {'fault':<9} {'per run %':>26} {'per engine-hour':>24} "
                f"{'pending %':>22} {'confirmed/MIL %':>22}"]  # fmt: skip
        for meth, d in res["methods"].items():
            for f in FAULTS:
                h = d[f]["per_engine_hour"]
                dt = d[f]["dtc"]
                rows.append(f"{METHOD_NAMES[meth]:<12} {f:<9} {_b(d[f]['per_run']):>26} "
                            f"{h['rate']:>7.4f} [{h['lo']:.4f}, {h['hi']:.4f}] {_b(dt['false_pending']):>22} "
                            f"{_b(dt['false_mil']):>22}")  # fmt: skip
        rows.append("pending/confirmed/MIL: per engine over its cycles (the DTC memory's two-trip logic); "
                    "MIL = confirmed for these DTCs")
        he = res["methods"].get("estimator", {}).get("healthy_estimates")
        if he:
            rows.append("estimator's estimates at the end of the healthy runs, |estimate| median / p99 / max: valve "
                        f"{he['valve']['median_abs']:.4f} / {he['valve']['p99_abs']:.4f} / {he['valve']['max_abs']:.4f}"
                        f" %, MAP {he['pressure']['median_abs']:.4f} / {he['pressure']['p99_abs']:.4f} / "
                        f"{he['pressure']['max_abs']:.4f} kPa")  # fmt: skip
        return "\n".join(rows)
    if kind == "sweep":
        rows = [f"fault-size sweep: {res['runs_per_point']} runs per point; detection within 5 s %"
                " [exact 95 % bounds], median delay s, isolation %; estimator: median error of its estimate 10 s "
                "after the onset, % of the size"]  # fmt: skip
        for f, fd in res["faults"].items():
            rows.append(f"{f} ({fd['unit']}; paper size {fd['paper_size']})")
            head = []
            for m in fd["methods"]:
                head.append(f"{METHOD_NAMES[m] + ' det':>26} {'delay':>6} {'iso':>6}" + (f" {'err%':>5}" if m ==
                            "estimator" else ""))  # fmt: skip
            rows.append(f"{'size':>8} " + " ".join(head))
            for i, s in enumerate(fd["sizes"]):
                cells = []
                for m, md in fd["methods"].items():
                    p = md["points"][i]
                    c = f"{_b(p['detection'], 2):>26} {p['delay_s']['p50']:>6.2f} {p['isolation']['pct']:>6.1f}"
                    if m == "estimator":
                        c += f" {p['magnitude']['median_rel_error_pct']:>5.1f}"
                    cells.append(c)
                rows.append(f"{s:>8.4g} " + " ".join(cells))
            for m, md in fd["methods"].items():
                rows.append(f"  minimum detectable ({DETECT_PROB:g} % detection at it and every larger size), "
                            f"{METHOD_NAMES[m]}: {md['min_detectable']} (on the lower 95 % bound: "
                            f"{md['min_detectable_certified']}); sizes detected >= {DETECT_PROB:g} %: "
                            f"{', '.join(f'{s:.4g}' for s in md['sizes_detected']) or 'none'}")
        return "\n".join(rows)
    rows = [f"paper protocol over {res['populations']} populations of {res['runs_per_population']} runs "
            "(test halves; mean +- sd [min, max])"]
    for meth, md in res["methods"].items():
        for f, fd in md.items():
            t = fd["test"]
            cells = "  ".join(f"{k} {t[k]['mean']:.3g}+-{t[k]['std']:.2g} [{t[k]['min']:.3g}, {t[k]['max']:.3g}]"
                              for k in SEED_FIGURES)  # fmt: skip
            rows.append(f"{METHOD_NAMES[meth]:<12} {f:<9} {cells}")
    return "\n".join(rows)
