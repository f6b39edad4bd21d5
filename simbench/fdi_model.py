"""The model-based method (firmware_py.core.model_fdi) as a method of the shared FDI evaluation (fdi_eval)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import model_fdi
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import run_stats as RS

_NO_ALARM = math.inf
_SMAX_TUNING = 1e9  # no clamp while tuning: the envelopes must not saturate


class ModelMethod:
    """UIO + SMO residuals, CUSUM per fault; fit = normal fits of the residuals on validation runs."""

    name = "model"

    def __init__(self, dtype=np.float64):
        self.dtype = dtype
        self.fits = None  # fault -> {mu0, mu1, sigma} (None: the calibration table's)
        self.samples = None  # for the Figure-10 plot: fault -> (healthy sample, faulty sample)

    def cal(self, thresholds: dict | None) -> np.ndarray:
        fits = {f: dict(d) for f, d in (self.fits or {}).items()}
        h = {f: (_NO_ALARM if thresholds is None else thresholds[f]) for f in E.FAULTS}
        for f in E.FAULTS:
            fits.setdefault(f, {})
            fits[f]["smax"] = _SMAX_TUNING if thresholds is None else 2.0 * h[f]
        return model_fdi.make_cal(self.dtype, thresholds=h, fits=fits)

    def _run(self, chunk: E.Chunk, cal: np.ndarray, trace: bool):
        n, k = chunk.y1.shape
        first = np.empty((n, 2), np.int64)
        pre = np.empty((n, 2))
        win = np.empty((n, 2))
        n_env = int(round(E.WINDOW_S / E.TS)) // E.ENV_STEP * 3  # 15 s of envelope after onset
        env = np.empty((n, 2, n_env))
        pre_oth = np.empty((n, 2))
        tv = np.empty((n if trace else 0, k))
        tp = np.empty((n if trace else 0, k))
        y1, y2, th = (np.ascontiguousarray(a, dtype=self.dtype) for a in (chunk.y1, chunk.y2, chunk.theta))
        run_batch(y1, y2, th, cal, model_fdi.make_cal_i(), chunk.onset_k, int(round(E.WINDOW_S / E.TS)), E.ENV_STEP,
                  first, pre, win, env, pre_oth, tv, tp)  # fmt: skip
        return E.ChunkStats(pre, win, env, first, pre_oth), tv, tp

    def fit(self, chunks) -> dict:
        """Normal fits per fault: healthy = frames before the fault's onset (after the warm-up), faulty = the
        first 5 s after it; pooled sigma. Frames in the first 0.5 s after the other fault's onset are left out."""
        cal = self.cal(None)
        acc = {f: ([], []) for f in E.FAULTS}
        rng = np.random.default_rng(0)
        win = int(round(E.WINDOW_S / E.TS))
        for chunk in chunks:
            _, tv, tp = self._run(chunk, cal, trace=True)
            n, k = tv.shape
            kk = np.arange(k)[None, :]
            warm = kk >= 2 * int(model_fdi.make_cal_i()[model_fdi.KI_N_WARM])
            for j, (f, tr) in enumerate(zip(E.FAULTS, (tv, tp), strict=False)):
                on = chunk.onset_k[:, j][:, None]
                oth = chunk.onset_k[:, 1 - j][:, None]
                near_other = (oth >= 0) & (kk >= oth) & (kk < oth + 100)
                healthy = warm & ((on < 0) | (kk < on)) & ~near_other
                faulty = (on >= 0) & (kk >= on) & (kk < on + win)
                h_s, f_s = tr[healthy], tr[faulty]
                # keep a bounded random subsample per chunk (the fit needs means and variances only)
                acc[f][0].append(rng.choice(h_s, size=min(h_s.size, 200_000), replace=False))
                if f_s.size:
                    acc[f][1].append(rng.choice(f_s, size=min(f_s.size, 200_000), replace=False))
        fits, self.samples = {}, {}
        for f in E.FAULTS:
            h_s = np.concatenate(acc[f][0])
            f_s = np.concatenate(acc[f][1]) if acc[f][1] else np.array([np.nan])
            mu0, s0 = float(h_s.mean()), float(h_s.std())
            mu1, s1 = float(np.nanmean(f_s)), float(np.nanstd(f_s))
            fits[f] = {"mu0": mu0, "mu1": mu1, "sigma": math.sqrt(0.5 * (s0 * s0 + s1 * s1)),
                       "sigma0": s0, "sigma1": s1}  # fmt: skip
            self.samples[f] = (h_s[:50_000], f_s[:50_000])
        self.fits = {f: {k: d[k] for k in ("mu0", "mu1", "sigma")} for f, d in fits.items()}
        return fits

    def statistics(self, chunk: E.Chunk, thresholds: dict | None) -> E.ChunkStats:
        st, _, _ = self._run(chunk, self.cal(thresholds), trace=False)
        return st


# ---- the batch evaluation: the core's step (model_fdi.step) over many runs, in parallel ----
# per-run outputs of run_batch: for each fault j (0 valve, 1 pressure)
#   first[i, j]   first alarm frame index (-1 = none)
#   pre[i, j]     max of the CUSUM statistic over frames [0, onset_k[i, j]) (whole run if no onset)
#   win[i, j]     max over [onset_k, onset_k + win_k) (0 if no onset)
#   env[i, j, m]  running max of the statistic from onset_k, sampled every env_step frames (m < env.shape[2])
#   pre_oth[i, j] max over [0, onset_k[i, 1 - j]) (the other fault's onset; whole run if none): isolation
@nb.njit(cache=True, parallel=True)
def run_batch(y1, y2, th, cal, cali, onset_k, win_k, env_step, first, pre, win, env, pre_oth, trace_rv, trace_rpb):
    n_runs, n_k = y1.shape
    n_env = env.shape[2]
    for i in nb.prange(n_runs):
        st = np.zeros(model_fdi.NF, dtype=cal.dtype)
        ist = np.zeros(model_fdi.NI, dtype=np.int64)
        _run_one(st, ist, cal, cali, y1[i], y2[i], th[i], onset_k[i], win_k, env_step, first[i], pre[i], win[i],
                 env[i], pre_oth[i], n_env, n_k, trace_rv, trace_rpb, i)  # fmt: skip


@nb.njit(cache=True)
def _run_one(st, ist, cal, cali, y1, y2, th, onset_k, win_k, env_step, first, pre, win, env, pre_oth, n_env, n_k,
             trace_rv, trace_rpb, i):  # fmt: skip
    model_fdi.reset(st, ist)
    run_max = np.zeros(2)
    RS.start(first, pre, win, env, pre_oth, run_max)
    keep = trace_rv.shape[0] > i
    for k in range(n_k):
        d = model_fdi.step(st, ist, cal, cali, y1[k], y2[k], th[k], k)
        # either side of each test
        hit_v = (d & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW)) != 0
        RS.track(k, 0, max(st[model_fdi.F_CV], st[model_fdi.F_CVL]), hit_v, onset_k, win_k, env_step, first, pre, win,
                 env, pre_oth, run_max)  # fmt: skip
        RS.track(k, 1, max(st[model_fdi.F_CP], st[model_fdi.F_CPL]), (d & model_fdi.D_PRESS) != 0, onset_k, win_k,
                 env_step, first, pre, win, env, pre_oth, run_max)  # fmt: skip
        if keep:
            trace_rv[i, k] = st[model_fdi.F_RV]
            trace_rpb[i, k] = st[model_fdi.F_RPB]
