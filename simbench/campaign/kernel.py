"""One fused jitted pass per chunk: simulate each run and step the monitors on it, keep per-run summaries.

The plant (``plant.init_state`` / ``plant._advance``) fills a 1 s block of samples at a time; each sample then
goes through the monitor's own step functions, exactly the calls of the bus monitor's core: ``model_fdi.step``
(model-based), ``lda_detector.step`` with the input check (data-driven), ``fault_estimator.step`` (the fault
estimator, a method beyond the paper). ``use[m]`` switches method m off (its columns stay -1 / nan). No
per-sample array leaves the kernel: per run it writes

  first[r, m, j]   tick of the first alarm of method m (METHODS order), fault j (0 valve, 1 pressure); -1 = none.
                   Ticks count 5 ms samples from t = 0 (the kept data start at TICK0)
  qual[r, m, j]    tick at which that alarm had been on without a break for fail_k[j] ticks (the DTC memory's
                   qualified failure: its fail_ms debounce); -1 = none
  mag[r, q]        the fault estimator's estimates: q = 0 / 1 the valve bias [% opening] / MAP bias [kPa] mag_k
                   ticks after that fault's onset (nan: no onset, or the run ends sooner), q = 2 / 3 the same at
                   the end of the run
  stall[r]         first time below 300 rpm, s (nan = none)

Runs come in engines of ``n_cycles`` consecutive rows (operation cycles of one engine): the first cycle starts
the detectors cold, each later one from the values the previous cycle learned (``model_fdi.learned`` /
``reset_learned``, ``lda_detector.learned`` / ``reset_learned``, ``fault_estimator.learned`` / ``reset_learned``),
as the monitor does across drive cycles.
``run_chunk`` spreads the engines over numba's threads and releases the GIL: a Dask worker runs it on one thread
(its task thread), the in-process reference on as many as it has cores. There is one kernel for both because
the plain serial loop over the engines, called from Python, took 1.6 x the CPU time per run of the same engines
in this prange kernel on one thread (measured: 0.50 against 0.31 CPU-s for 40 runs, the same compiled
``_engine``, fresh or cached, main thread or not). Every run is computed from its row alone, so the thread
count never changes a result.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as D
from idlemon.firmware.core import model_fdi as M
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

TICK0 = int(round(P.T_KEEP_S / P.TS))  # first monitored tick (t = 2 s): the plant settles before
BLOCK = 200  # samples simulated per plant call (1 s)
MODEL, LDA, EST = 0, 1, 2
METHODS = ("model", "lda", "estimator")
MAG_DELAY_S = 10.0  # the estimates are read this long after the onset (as in the paper-protocol evaluation)
NMAG = 4


@nb.njit(cache=True, inline="always")
def _track(first, qual, on_since, r, m, j, on, tick, fail_k):
    if on:
        if first[r, m, j] < 0:
            first[r, m, j] = tick
        if on_since[m, j] < 0:
            on_since[m, j] = tick
        if qual[r, m, j] < 0 and tick - on_since[m, j] >= fail_k[j]:
            qual[r, m, j] = tick
    else:
        on_since[m, j] = -1


@nb.njit(cache=True)
def _engine(table, e, n_cycles, use, cals, fail_k, on_tick, mag_k, first, qual, mag, stall):
    """The cycles of engine e (rows [e * n_cycles, (e + 1) * n_cycles)), its work arrays allocated here."""
    mcal, mcali, lcal, lcali, ical, ecal, ecali = cals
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
    mlearn = np.zeros(M.NL, dtype=mcal.dtype)
    llearn = np.zeros(D.NL, dtype=lcal.dtype)
    elearn = np.zeros(FE.NL, dtype=ecal.dtype)
    on_since = np.full((3, 2), -1, dtype=np.int64)
    for c in range(n_cycles):
        r = e * n_cycles + c
        row = table[r]
        plant.init_state(row, x, hist, rng)
        if c == 0:
            M.reset(mst, mist)
            D.init(lsf, lsi, lcal, lcali)
        else:
            M.reset_learned(mst, mist, mcal, mcali, mlearn)
            D.reset_learned(lsf, lsi, lcal, lcali, llearn)
        IC.reset(lic)
        if c == 0:
            FE.reset(est, eist)
        else:
            FE.reset_learned(est, eist, ecal, elearn)
        n_total = int(round(row[S.COL_DURATION] / P.TS))
        plant._advance(row, x, hist, rng, TICK0, 1, by1, by2, bth, truth, False, -TICK0)  # settling, not kept
        on_since[:, :] = -1
        first[r, :, :] = -1
        qual[r, :, :] = -1
        mag[r, :] = np.nan
        m0 = on_tick[r, 0] + mag_k if on_tick[r, 0] >= 0 else -1  # ticks to read the estimates at
        m1 = on_tick[r, 1] + mag_k if on_tick[r, 1] >= 0 else -1
        tick = np.int64(TICK0)  # typed int64 from the start: the literal 400 had numba compile each step twice
        while tick < n_total:
            nb_ = min(BLOCK, n_total - tick)
            plant._advance(row, x, hist, rng, nb_, 1, by1, by2, bth, truth, False, 0)
            for s in range(nb_):
                if use[MODEL]:
                    d = M.step(mst, mist, mcal, mcali, by1[s], by2[s], bth[s], tick)
                    _track(first, qual, on_since, r, MODEL, 0, (d & (M.D_VALVE | M.D_VALVE_LOW)) != 0, tick, fail_k)
                    _track(first, qual, on_since, r, MODEL, 1, (d & M.D_PRESS) != 0, tick, fail_k)
                if use[LDA]:
                    D.step(lsf, lsi, lcal, lcali, lic, ical, by1[s], by2[s], bth[s], tick)
                    _track(first, qual, on_since, r, LDA, 0, lsi[D.I_ALARM_V] >= 0, tick, fail_k)
                    _track(first, qual, on_since, r, LDA, 1, lsi[D.I_ALARM_P] >= 0, tick, fail_k)
                if use[EST]:
                    de = FE.step(est, eist, ecal, ecali, by1[s], by2[s], bth[s], tick)
                    _track(first, qual, on_since, r, EST, 0, (de & (FE.D_VALVE | FE.D_VALVE_LOW)) != 0, tick,
                           fail_k)  # fmt: skip
                    _track(first, qual, on_since, r, EST, 1, (de & FE.D_PRESS) != 0, tick, fail_k)
                    if tick == m0:
                        mag[r, 0] = est[FE.F_FV]
                    if tick == m1:
                        mag[r, 1] = est[FE.F_FP]
                tick += 1
        if use[EST]:
            mag[r, 2] = est[FE.F_FV]
            mag[r, 3] = est[FE.F_FP]
        stall[r] = x[plant.X_STALL]
        if use[MODEL]:
            M.learned(mst, mist, mcal, mcali, mlearn)
        if use[LDA]:
            D.learned(lsf, lsi, lcal, lcali, llearn)
        if use[EST]:
            FE.learned(est, eist, ecal, elearn)


@nb.njit(cache=True, parallel=True, nogil=True)
def run_chunk(table, n_cycles, use, cals, fail_k, on_tick, mag_k, first, qual, mag, stall):
    """Every engine of the table over numba's threads (one engine per thread at a time; with one thread, in the
    calling thread). Releases the GIL."""
    for e in nb.prange(table.shape[0] // n_cycles):
        _engine(table, e, n_cycles, use, cals, fail_k, on_tick, mag_k, first, qual, mag, stall)


def onset_ticks(table: np.ndarray) -> np.ndarray:
    """[n, 2] the first monitored tick at or after each fault's onset (valve, pressure); -1 = no fault."""
    out = np.full((table.shape[0], 2), -1, dtype=np.int64)
    for j, col in enumerate((S.COL_T_VALVE, S.COL_T_PRESS)):
        t = table[:, col]
        ok = np.isfinite(t)
        k = np.ceil((t[ok] - P.T_KEEP_S) / P.TS - 1e-9).astype(np.int64)
        out[ok, j] = TICK0 + np.maximum(k, 0)
    return out


def simulate_detect(table: np.ndarray, n_cycles: int, cals: dict, parallel: bool = False,
                    methods: tuple[str, ...] = METHODS) -> dict:  # fmt: skip
    """Run the fused pass over a scenario table on one thread, or with `parallel` on numba's threads (as many as
    this thread's numba.set_num_threads); returns first [n, 3, 2], qual [n, 3, 2], mag [n, 4], stall [n] (methods
    not in `methods` are not run: their entries -1 / nan)."""
    table = np.ascontiguousarray(table, dtype=np.float64)
    if table.shape[0] % n_cycles:
        raise ValueError("the table must hold whole engines (a multiple of n_cycles rows)")
    for row in table:
        S.validate_row(row)
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f"unknown methods {sorted(unknown)}")
    use = np.array([m in methods for m in METHODS], dtype=np.int64)
    n = table.shape[0]
    first = np.empty((n, 3, 2), dtype=np.int64)
    qual = np.empty((n, 3, 2), dtype=np.int64)
    mag = np.empty((n, NMAG))
    stall = np.empty(n)
    mag_k = int(round(MAG_DELAY_S / P.TS))
    threads = nb.get_num_threads()
    if not parallel:
        nb.set_num_threads(1)  # this thread's launches only (numba's setting is per thread)
    try:
        run_chunk(table, n_cycles, use, (cals["model"], cals["model_i"], cals["lda"], cals["lda_i"], cals["input"],
                                         cals["estimator"], cals["estimator_i"]),
                  cals["fail_k"], onset_ticks(table), mag_k, first, qual, mag, stall)  # fmt: skip
    finally:
        nb.set_num_threads(threads)
    return {"first": first, "qual": qual, "mag": mag, "stall": stall}


def monitor_cals(dtype=np.float64) -> dict:
    """The monitor's shipped calibration: model-based fits and thresholds of the table, the data-driven
    calibration file, the input check, the fault estimator's table entries, and the DTC debounce (fail_ms) per
    fault in ticks."""
    from idlemon.firmware.core import calibration as CAL
    from idlemon.firmware.host import lda_cal

    fail_ms = [float(CAL.TABLE["dtc"][f"fail_ms_{f}"].value) for f in ("valve", "pressure")]
    fail_k = np.array([int(round(ms / (P.TS * 1e3))) for ms in fail_ms], dtype=np.int64)
    lc = lda_cal.load()
    return {"model": M.make_cal(dtype), "model_i": M.make_cal_i(), "lda": lda_cal.cal_array(lc, dtype),
            "lda_i": lda_cal.cal_int(lc), "input": IC.make_cal(dtype), "estimator": FE.make_cal(dtype),
            "estimator_i": FE.make_cal_i(), "fail_k": fail_k}  # fmt: skip
