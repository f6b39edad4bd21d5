"""The work units of each campaign kind: a plan of chunks, and the task that computes one chunk.

A task is a plain importable function of (params, chunk index) that returns per-run columns (numpy arrays):
everything a report needs is recomputed from these, so a stored chunk is final. ``params`` is the campaign's
JSON-ready parameter dict (it is also the manifest's), never an object with state.
"""

from __future__ import annotations

import math

import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S
from idlemon.simbench.campaign import kernel as K
from idlemon.simbench.campaign import rows as R

FAULTS = ("valve", "pressure")
# a twentieth to twice the paper's fault size, finer below half of it, where the fault estimator's smallest
# detectable faults lie (0.15 to 0.3 x)
DEFAULT_FRACTIONS = (0.05, 0.075, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.25, 1.5, 2.0)


def default_sizes(fault: str) -> list[float]:
    """A twentieth to twice the paper's fault size (17 sizes)."""
    return [round(f * R.PAPER_SIZE[fault], 6) for f in DEFAULT_FRACTIONS]


def plan(params: dict) -> list[tuple[int, int]]:
    """(chunk index, runs in it) of the whole campaign."""
    kind = params["kind"]
    if kind == "seeds":
        return [(p, int(params["population_runs"])) for p in range(int(params["runs"]))]
    size = int(params["chunk_runs"])
    n = int(params["runs"])
    subs = [min(size, n - a) for a in range(0, n, size)]
    if kind == "false-alarm":
        return list(enumerate(subs))
    n_points = sum(len(params["sizes"][f]) for f in FAULTS)
    return [(pt * len(subs) + s, subs[s]) for pt in range(n_points) for s in range(len(subs))]


def sweep_point(params: dict, chunk: int) -> tuple[str, float, int, int]:
    """(fault, size, size index, sub-chunk) of a sweep chunk."""
    size = int(params["chunk_runs"])
    n_sub = math.ceil(int(params["runs"]) / size)
    pt, sub = divmod(chunk, n_sub)
    for f in FAULTS:
        sizes = params["sizes"][f]
        if pt < len(sizes):
            return f, float(sizes[pt]), pt, sub
        pt -= len(sizes)
    raise IndexError(chunk)


def methods(params: dict) -> tuple[str, ...]:
    """The campaign's methods, in the kernel's order (a campaign stored before the choice existed ran the
    paper's two)."""
    chosen = params.get("methods", ["model", "lda"])
    return tuple(m for m in K.METHODS if m in chosen)


def cals(params: dict) -> dict:
    """The monitor's calibration with the campaign's threshold overrides (None = the shipped ones)."""
    from idlemon.firmware.core import fault_estimator as FE
    from idlemon.firmware.core import model_fdi as M
    from idlemon.firmware.host import lda_cal

    c = K.monitor_cals()
    h = params.get("thresholds") or {}
    hm = {f: h[f"model_{f}"] for f in FAULTS if h.get(f"model_{f}") is not None}
    if hm:
        c["model"] = M.make_cal(np.float64, thresholds=hm)
    hl = {f"h_{f}": h[f"lda_{f}"] for f in FAULTS if h.get(f"lda_{f}") is not None}
    if hl:
        c["lda"] = lda_cal.cal_array(lda_cal.load(), np.float64, **hl)
    he = {f: h[f"estimator_{f}"] for f in FAULTS if h.get(f"estimator_{f}") is not None}
    if he:
        c["estimator"] = FE.make_cal(np.float64, thresholds=he)
    return c


def chunk_rows(params: dict, chunk: int, n_runs: int) -> np.ndarray:
    if params["kind"] == "false-alarm":
        return R.false_alarm_rows(int(params["seed"]), chunk, n_runs, int(params["cycles"]))
    fault, size, _, sub = sweep_point(params, chunk)
    return R.sweep_rows(int(params["seed"]), sub, n_runs, fault, size)


def run_chunk(params: dict, chunk: int, n_runs: int, parallel: bool = False) -> dict[str, np.ndarray]:
    """Compute one chunk: per-run columns."""
    if params["kind"] == "seeds":
        return population_task(params, chunk)
    table = chunk_rows(params, chunk, n_runs)
    n_cycles = int(params["cycles"]) if params["kind"] == "false-alarm" else 1
    meths = methods(params)
    res = K.simulate_detect(table, n_cycles, cals(params), parallel=parallel, methods=meths)
    cols: dict[str, np.ndarray] = {"chunk": np.full(n_runs, chunk, dtype=np.int64),
                                   "index": np.arange(n_runs, dtype=np.int64),
                                   "cycle": np.arange(n_runs, dtype=np.int64) % n_cycles}  # fmt: skip
    for i, name in enumerate(S.COLUMN_NAMES):
        cols[name] = table[:, i].copy()
    for m, meth in enumerate(K.METHODS):
        if meth not in meths:
            continue
        for j, f in enumerate(FAULTS):
            cols[f"{meth}_{f}_first"] = res["first"][:, m, j].copy()
            cols[f"{meth}_{f}_qual"] = res["qual"][:, m, j].copy()
    if "estimator" in meths:  # the estimated fault sizes: 10 s after the onset, and at the end of the run
        for q, name in enumerate(ESTIMATE_COLUMNS):
            cols[name] = res["mag"][:, q].copy()
    cols["stall_t"] = res["stall"]
    if params["kind"] == "false-alarm":
        cols.update(dtc_view(res["qual"], n_cycles, table, meths))
    return cols


ESTIMATE_COLUMNS = ("estimator_valve_est10", "estimator_pressure_est10", "estimator_valve_end",
                    "estimator_pressure_end")  # fmt: skip


def dtc_view(qual: np.ndarray, n_cycles: int, table: np.ndarray,
             meths: tuple[str, ...] = K.METHODS) -> dict[str, np.ndarray]:  # fmt: skip
    """What the monitor's DTC memory (firmware_py.dtc) makes of each engine's cycles, per method: the status
    byte of P0507 (valve) and P0106 (pressure) at the end of each cycle, just before the cycle-end update (so
    a cycle that failed still shows its pending bit). A cycle: start, a passing report 2 s in and another
    pass_ms later (the test completes), then, if the method's alarm qualified, a failing report at that tick
    and another fail_ms later; then the cycle end."""
    from idlemon.firmware.core import calibration as CAL
    from idlemon.firmware.core import dtc

    dcal = dtc.make_cal()
    tick_ms = P.TS * 1e3
    out = {}
    pass_ms = {f: float(CAL.TABLE["dtc"][f"pass_ms_{f}"].value) for f in FAULTS}
    fail_ms = {f: float(CAL.TABLE["dtc"][f"fail_ms_{f}"].value) for f in FAULTS}
    idx = {"valve": dtc.VALVE, "pressure": dtc.PRESSURE}
    n = qual.shape[0]
    for m, meth in enumerate(K.METHODS):
        if meth not in meths:
            continue
        status = {f: np.zeros(n, dtype=np.int64) for f in FAULTS}
        for e in range(n // n_cycles):
            st = dtc.init(dcal)
            for c in range(n_cycles):
                r = e * n_cycles + c
                dtc.operation_cycle_start(st)
                for j, f in enumerate(FAULTS):
                    t0 = int(K.TICK0 * tick_ms)
                    dtc.report(st, idx[f], False, t0)
                    dtc.report(st, idx[f], False, t0 + int(pass_ms[f]))
                    q = int(qual[r, m, j])
                    if q >= 0:
                        tq = max(int(q * tick_ms), t0 + int(pass_ms[f]) + 1)
                        dtc.report(st, idx[f], True, tq)
                        dtc.report(st, idx[f], True, tq + int(fail_ms[f]))
                    status[f][r] = int(st.d[idx[f], dtc.D_STATUS])
                dtc.operation_cycle_end(st, warm_up=bool(table[r, S.COL_Z] > 0.0))
        for f in FAULTS:
            out[f"dtc_{meth}_{f}"] = status[f]
    return out


def population_task(params: dict, p: int) -> dict[str, np.ndarray]:
    """The paper protocol on population `seed + p`: each method tuned on its validation half, rated on its
    test half (simbench.bench_fdi.evaluate); one row per method x fault x set with the rates."""
    from idlemon.simbench import bench_fdi as B

    seed = int(params["seed"]) + p
    n = int(params["population_runs"])
    half = n // 2
    sc = S.validation_test_set(seed=seed, n_runs=2 * half)
    val, test = sc.table[:half], sc.table[half:]
    rows: dict[str, list] = {k: [] for k in ("population", "pop_seed", "method", "fault", "set", "threshold",
                                             "false_alarm", "detection", "missed", "late", "delay_median_s",
                                             "delay_p95_s", "isolation", "n_runs", "n_with_fault",
                                             "n_false_alarm", "n_detected")}  # fmt: skip
    for meth in methods(params):
        res = B.evaluate(B._method(meth), val, test, min(250, half), int(params["chunk_runs"]), progress=False)
        for f in FAULTS:
            for s in ("validation", "test"):
                r = res["faults"][f][s]
                rows["population"].append(p)
                rows["pop_seed"].append(seed)
                rows["method"].append(meth)
                rows["fault"].append(f)
                rows["set"].append(s)
                rows["threshold"].append(float(res["faults"][f]["threshold"]))
                for k in ("false_alarm", "detection", "missed", "late", "delay_median_s", "delay_p95_s"):
                    rows[k].append(float(r[k]))
                rows["isolation"].append(float(r.get("isolation", float("nan"))))
                for k in ("n_runs", "n_with_fault", "n_false_alarm", "n_detected"):
                    rows[k].append(int(r[k]))
    return {k: np.asarray(v) for k, v in rows.items()}
