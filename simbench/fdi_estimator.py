"""The fault estimator (firmware_py.core.fault_estimator) as a method of the shared FDI evaluation (fdi_eval).

Its statistic per fault is the larger of the two CUSUMs on that fault's estimate (valve: fv_hat, pressure:
fp_hat). fit() measures the healthy spread of the valve estimate on validation runs (the CUSUM's scale); the
alternatives are the calibration table's (docs/estimator.md); the thresholds come from the shared ROC. Beside the
rates, ``magnitudes`` reads both estimates 10 s after each fault's onset against the true sizes of the run.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import fault_estimator as FE
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import run_stats as RS
from idlemon.simbench import scenarios as S

_NO_ALARM = math.inf
_SMAX_TUNING = 1e9  # no clamp while tuning: the envelopes must not saturate
MAG_DELAY_S = 10.0  # the magnitudes are read this long after the onset


class EstimatorMethod:
    """Fault estimates (observer + jump test + step GLR) -> CUSUMs on the estimates."""

    name = "estimator"

    def __init__(self, dtype=np.float64):
        self.dtype = dtype
        self.fits = None  # fault -> {"sigma": ...} (None: the calibration table's)
        self.samples = None

    def cal(self, thresholds: dict | None) -> np.ndarray:
        fits = {f: dict(d) for f, d in (self.fits or {}).items()}
        h = {f: (_NO_ALARM if thresholds is None else thresholds[f]) for f in E.FAULTS}
        for f in E.FAULTS:
            fits.setdefault(f, {})
            fits[f]["smax"] = _SMAX_TUNING if thresholds is None else 2.0 * h[f]
        return FE.make_cal(self.dtype, thresholds=h, fits=fits)

    def _run(self, chunk: E.Chunk, cal: np.ndarray, trace: bool):
        n, k = chunk.y1.shape
        first = np.empty((n, 2), np.int64)
        pre = np.empty((n, 2))
        win = np.empty((n, 2))
        n_env = int(round(E.WINDOW_S / E.TS)) // E.ENV_STEP * 3
        env = np.empty((n, 2, n_env))
        pre_oth = np.empty((n, 2))
        mag = np.empty((n, 2))
        tv = np.empty((n if trace else 0, k))
        y1, y2, th = (np.ascontiguousarray(a, dtype=self.dtype) for a in (chunk.y1, chunk.y2, chunk.theta))
        mag_k = int(round(MAG_DELAY_S / E.TS))
        run_batch(y1, y2, th, cal, FE.make_cal_i(), chunk.onset_k, int(round(E.WINDOW_S / E.TS)), E.ENV_STEP, mag_k,
                  first, pre, win, env, pre_oth, mag, tv)  # fmt: skip
        return E.ChunkStats(pre, win, env, first, pre_oth), tv, mag

    def fit(self, chunks) -> dict:
        """The healthy spread of the valve estimate: frames after the warm-up and before any onset (and the
        first 10 s of the run left out: the key-on flow balance settles), pooled over the chunks."""
        cal = self.cal(None)
        acc = []
        rng = np.random.default_rng(0)
        for chunk in chunks:
            _, tv, _ = self._run(chunk, cal, trace=True)
            n, k = tv.shape
            kk = np.arange(k)[None, :]
            first_on = np.where(chunk.onset_k >= 0, chunk.onset_k, k).min(axis=1)[:, None]
            healthy = (kk >= int(round(1.0 / E.TS))) & (kk < first_on)
            s = tv[healthy]
            acc.append(rng.choice(s, size=min(s.size, 200_000), replace=False))
        s = np.concatenate(acc)
        sigma = float(np.sqrt(np.mean(s * s)))  # about zero: the transfer into the flow factor centres it
        self.fits = {"valve": {"sigma": sigma}}
        self.samples = {"valve": (s[:50_000], np.array([np.nan]))}
        p = FE.test_params()
        return {"valve": {"sigma": sigma, "mean": float(s.mean()), "alt": p["valve"]["alt"]},
                "pressure": {"sigma": p["pressure"]["sigma"], "alt": p["pressure"]["alt"]}}  # fmt: skip

    def statistics(self, chunk: E.Chunk, thresholds: dict | None) -> E.ChunkStats:
        st, _, _ = self._run(chunk, self.cal(thresholds), trace=False)
        return st

    def magnitudes(self, chunk: E.Chunk, thresholds: dict) -> tuple[np.ndarray, np.ndarray]:
        """([n, 2] the valve estimate [%] and the MAP estimate [kPa] 10 s after each fault's onset (nan: no
        onset, or the run ends sooner), [n, 2] the first alarm frames)."""
        st, _, mag = self._run(chunk, self.cal(thresholds), trace=False)
        return mag, st.first

    def step_ns_per_frame(self, repeat: int = 20) -> float:
        return step_ns_per_frame(self.dtype, repeat=repeat)


def magnitude_report(mag: np.ndarray, table: np.ndarray) -> dict:
    """Median absolute error of the estimates 10 s after onset, in units and in % of the true size, per fault."""
    out = {}
    for j, (f, col) in enumerate((("valve", S.COL_F_VALVE), ("pressure", S.COL_F_PRESS))):
        ok = np.isfinite(mag[:, j])
        true = table[ok, col]
        err = np.abs(mag[ok, j] - true)
        rel = 100.0 * err / np.abs(true)
        out[f] = {"n_runs": int(ok.sum()),
                  "median_abs_error": float(np.median(err)) if err.size else None,
                  "median_rel_error_pct": float(np.median(rel)) if rel.size else None,
                  "p95_rel_error_pct": float(np.percentile(rel, 95)) if rel.size else None,
                  "unit": "%" if f == "valve" else "kPa"}  # fmt: skip
    return out


def both_faults_report(first: np.ndarray, onset: np.ndarray) -> dict:
    """Runs with both faults: both named, each by its own detector at or after its own onset and within 5 s of
    it, and neither named before its onset (a MAP bias taken as the valve, or the reverse, fails this)."""
    both = (onset >= 0).all(axis=1)
    w = int(round(E.WINDOW_S / E.TS))
    ok = both.copy()
    for j in range(2):
        ok &= (first[:, j] >= onset[:, j]) & (first[:, j] <= onset[:, j] + w)
    return {"n_runs": int(both.sum()), "n_correct": int(ok.sum()),
            "correct_pct": 100.0 * ok.sum() / both.sum() if both.any() else None}  # fmt: skip


def step_ns_per_frame(dtype=np.float64, n_frames: int = 23600, repeat: int = 20) -> float:
    """fault_estimator.step (input check included) in the jitted single-run loop, ns per frame (median)."""
    return RS.block_step_ns(FE, dtype, n_frames, repeat)


# ---- the batch evaluation: the core's step over many runs, in parallel (the layout of fdi_model.run_batch) ----
@nb.njit(cache=True, parallel=True)
def run_batch(y1, y2, th, cal, cali, onset_k, win_k, env_step, mag_k, first, pre, win, env, pre_oth, mag, trace_fv):
    n_runs, n_k = y1.shape
    n_env = env.shape[2]
    for i in nb.prange(n_runs):
        st = np.zeros(FE.NF, dtype=cal.dtype)
        ist = np.zeros(FE.NI, dtype=np.int64)
        _run_one(st, ist, cal, cali, y1[i], y2[i], th[i], onset_k[i], win_k, env_step, mag_k, first[i], pre[i], win[i],
                 env[i], pre_oth[i], mag[i], n_env, n_k, trace_fv, i)  # fmt: skip


@nb.njit(cache=True)
def _run_one(st, ist, cal, cali, y1, y2, th, onset_k, win_k, env_step, mag_k, first, pre, win, env, pre_oth, mag, n_env,
             n_k, trace_fv, i):  # fmt: skip
    FE.reset(st, ist)
    run_max = np.zeros(2)
    RS.start(first, pre, win, env, pre_oth, run_max)
    mag[0] = np.nan
    mag[1] = np.nan
    keep = trace_fv.shape[0] > i
    for k in range(n_k):
        d = FE.step(st, ist, cal, cali, y1[k], y2[k], th[k], k)
        RS.track(k, 0, max(st[FE.F_CV], st[FE.F_CVL]), (d & (FE.D_VALVE | FE.D_VALVE_LOW)) != 0, onset_k, win_k,
                 env_step, first, pre, win, env, pre_oth, run_max)  # fmt: skip
        RS.track(k, 1, max(st[FE.F_CP], st[FE.F_CPL]), (d & FE.D_PRESS) != 0, onset_k, win_k, env_step, first, pre,
                 win, env, pre_oth, run_max)  # fmt: skip
        if onset_k[0] >= 0 and k - onset_k[0] == mag_k:
            mag[0] = st[FE.F_FV]
        if onset_k[1] >= 0 and k - onset_k[1] == mag_k:
            mag[1] = st[FE.F_FP]
        if keep:
            trace_fv[i, k] = st[FE.F_FV]
