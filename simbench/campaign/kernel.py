"""One fused jitted pass per chunk: simulate each run and step both monitors on it, keep per-run summaries.

The plant (``plant.init_state`` / ``plant._advance``) fills a 1 s block of samples at a time; each sample then
goes through the monitor's own ``model_fdi.step`` and ``lda_detector.step`` (input check included), exactly
the calls of the bus monitor's core. No per-sample array leaves the kernel: per run it writes

  first[r, m, j]   tick of the first alarm of method m (0 model-based, 1 data-driven), fault j (0 valve,
                   1 pressure); -1 = none. Ticks count 5 ms samples from t = 0 (the kept data start at TICK0)
  qual[r, m, j]    tick at which that alarm had been on without a break for fail_k[j] ticks (the DTC memory's
                   qualified failure: its fail_ms debounce); -1 = none
  stall[r]         first time below 300 rpm, s (nan = none)

Runs come in engines of ``n_cycles`` consecutive rows (operation cycles of one engine): the first cycle starts
both detectors cold, each later one from the values the previous cycle learned (``model_fdi.learned`` /
``reset_learned``, ``lda_detector.learned`` / ``reset_learned``), as the monitor does across drive cycles.
``run_chunk`` is serial and releases the GIL (a Dask worker thread per chunk); ``run_chunk_parallel`` spreads
the engines over numba's threads (the in-process reference). Both give bit-identical results: every run is
computed from its row alone.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as D
from idlemon.firmware.core import model_fdi as M
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

TICK0 = int(round(P.T_KEEP_S / P.TS))  # first monitored tick (t = 2 s): the plant settles before
BLOCK = 200  # samples simulated per plant call (1 s)
MODEL, LDA = 0, 1
METHODS = ("model", "lda")


@nb.njit(cache=True)
def _engine(table, r0, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall, by1, by2, bth, truth, x, hist,
            rng, mst, mist, lsf, lsi, lic, mlearn, llearn):  # fmt: skip
    for c in range(n_cycles):
        r = r0 + c
        row = table[r]
        plant.init_state(row, x, hist, rng)
        if c == 0:
            M.reset(mst, mist)
            D.init(lsf, lsi, lcal)
        else:
            M.reset_learned(mst, mist, mcal, mlearn)
            D.reset_learned(lsf, lsi, lcal, llearn)
        IC.reset(lic)
        n_total = int(round(row[S.COL_DURATION] / P.TS))
        plant._advance(row, x, hist, rng, TICK0, 1, by1, by2, bth, truth, False, -TICK0)  # settling, not kept
        on_since = np.full((2, 2), -1, dtype=np.int64)
        for m in range(2):
            for j in range(2):
                first[r, m, j] = -1
                qual[r, m, j] = -1
        tick = TICK0
        while tick < n_total:
            nb_ = min(BLOCK, n_total - tick)
            plant._advance(row, x, hist, rng, nb_, 1, by1, by2, bth, truth, False, 0)
            for s in range(nb_):
                d = M.step(mst, mist, mcal, by1[s], by2[s], bth[s], tick)
                D.step(lsf, lsi, lcal, lic, ical, by1[s], by2[s], bth[s], tick)
                for m in range(2):
                    for j in range(2):
                        if m == MODEL:
                            on = (d & ((M.D_VALVE | M.D_VALVE_LOW) if j == 0 else M.D_PRESS)) != 0
                        else:
                            on = lsi[D.I_ALARM_V if j == 0 else D.I_ALARM_P] >= 0
                        if on:
                            if first[r, m, j] < 0:
                                first[r, m, j] = tick
                            if on_since[m, j] < 0:
                                on_since[m, j] = tick
                            if qual[r, m, j] < 0 and tick - on_since[m, j] >= fail_k[j]:
                                qual[r, m, j] = tick
                        else:
                            on_since[m, j] = -1
                tick += 1
        stall[r] = x[plant.X_STALL]
        M.learned(mst, mist, mcal, mlearn)
        D.learned(lsf, lsi, lcal, llearn)


@nb.njit(cache=True)
def _engine_alloc(table, e, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall):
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
    mlearn = np.zeros(M.NL, dtype=mcal.dtype)
    llearn = np.zeros(D.NL, dtype=lcal.dtype)
    _engine(table, e * n_cycles, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall, by1, by2, bth, truth, x,
            hist, rng, mst, mist, lsf, lsi, lic, mlearn, llearn)  # fmt: skip


@nb.njit(cache=True, nogil=True)
def run_chunk(table, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall):
    """Every engine of the table (rows [e * n_cycles, (e + 1) * n_cycles)), one after the other."""
    for e in range(table.shape[0] // n_cycles):
        _engine_alloc(table, e, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall)


@nb.njit(cache=True, parallel=True)
def run_chunk_parallel(table, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall):
    """The same over numba's threads (one engine per thread at a time)."""
    for e in nb.prange(table.shape[0] // n_cycles):
        _engine_alloc(table, e, n_cycles, mcal, lcal, ical, fail_k, first, qual, stall)


def simulate_detect(table: np.ndarray, n_cycles: int, cals: dict, parallel: bool = False) -> dict:
    """Run the fused pass over a scenario table; returns first [n, 2, 2], qual [n, 2, 2], stall [n]."""
    table = np.ascontiguousarray(table, dtype=np.float64)
    if table.shape[0] % n_cycles:
        raise ValueError("the table must hold whole engines (a multiple of n_cycles rows)")
    for row in table:
        S.validate_row(row)
    n = table.shape[0]
    first = np.empty((n, 2, 2), dtype=np.int64)
    qual = np.empty((n, 2, 2), dtype=np.int64)
    stall = np.empty(n)
    fn = run_chunk_parallel if parallel else run_chunk
    fn(table, n_cycles, cals["model"], cals["lda"], cals["input"], cals["fail_k"], first, qual, stall)
    return {"first": first, "qual": qual, "stall": stall}


def monitor_cals(dtype=np.float64) -> dict:
    """The monitor's shipped calibration: model-based fits and thresholds of the table, the data-driven
    calibration file, the input check, and the DTC debounce (fail_ms) per fault in ticks."""
    from idlemon.firmware.core import calibration as CAL
    from idlemon.firmware.host import lda_cal

    fail_ms = [float(CAL.TABLE["dtc"][f"fail_ms_{f}"].value) for f in ("valve", "pressure")]
    fail_k = np.array([int(round(ms / (P.TS * 1e3))) for ms in fail_ms], dtype=np.int64)
    return {"model": M.make_cal(dtype), "lda": lda_cal.cal_array(lda_cal.load(), dtype), "input": IC.make_cal(dtype),
            "fail_k": fail_k}  # fmt: skip
