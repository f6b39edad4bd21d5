"""The fixed-point detectors (firmware_py.core.fixed) beside the float32 cores on the same runs.

``FixedModel`` (the model-based detector), ``FixedLda`` (the data-driven one) and ``FixedEstimator`` (the fault
estimator; it also runs the float64 estimator on the same frames and keeps the largest estimate differences)
prepare both cores from the
float reference's tuned thresholds and return, per chunk, the first alarms of the float32 core and of the fixed
one: the Python model (firmware_py/core/fixed) or, with ``c_build``, the C fixed-point build (firmware_c/fixed,
its host library through ctypes, one C call per chunk). Both cores see the same frames: the plant's signals
quantised to the bus's raw integers (0.01 kPa, 0.25 rpm, 0.001 %, round half up, saturated to the DBC ranges);
the fixed-point core takes the raw integers, the float32 core their engineering values (raw x resolution, in
float32). Thresholds and fitted normals are the float
reference's (the paper protocol's validation ROC); only the test runs and a healthy set are rated here.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector, model_fdi
from idlemon.firmware.core.fixed import estimator_q as EQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S


def quantised(chunk: E.Chunk):
    """(raw y1, y2, th int64 [n, K]) and the float32 chunk of their engineering values."""
    r1, r2, r3 = MQ.raw_inputs(chunk.y1, chunk.y2, chunk.theta)
    q = E.Chunk(chunk.t, (r1 * 0.01).astype(np.float32), (r2 * 0.25).astype(np.float32),
                (r3 * 0.001).astype(np.float32), chunk.onset_k, chunk.table, None)  # fmt: skip
    return (r1, r2, r3), q


@nb.njit(cache=True, parallel=True)
def first_alarms_fixed(r1, r2, r3, qc, first):
    """first[i, 0 / 1]: the first frame with a valve (either side) / pressure alarm of the fixed core (-1 none)."""
    for i in nb.prange(r1.shape[0]):
        qs = np.zeros(MQ.NQ, dtype=np.int64)
        ist = np.zeros(model_fdi.NI, dtype=np.int64)
        MQ.reset(qs, ist)
        first[i, 0] = -1
        first[i, 1] = -1
        for k in range(r1.shape[1]):
            d = MQ.step(qs, ist, qc, r1[i, k], r2[i, k], r3[i, k], k)
            if first[i, 0] < 0 and (d & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW)) != 0:
                first[i, 0] = k
            if first[i, 1] < 0 and (d & model_fdi.D_PRESS) != 0:
                first[i, 1] = k


def compare_chunk(chunk: E.Chunk, m32, thresholds: dict, qc: np.ndarray):
    """First alarms [n, 2] of the float32 core and of the fixed core on the chunk's quantised frames."""
    (r1, r2, r3), q = quantised(chunk)
    f32 = m32.statistics(q, thresholds).first
    fq = np.empty_like(f32)
    first_alarms_fixed(r1, r2, r3, qc, fq)
    return f32, fq


def healthy_set(seed: int, n_runs: int) -> np.ndarray:
    """n_runs of the paper's test distribution (loads, noise, valve spread) without faults."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x1D1E, 0xF1]))
    tab = S.paper_runs(rng, n_runs)
    blank = S.blank_row()
    tab[:, S.COL_T_VALVE] = blank[S.COL_T_VALVE]
    tab[:, S.COL_T_PRESS] = blank[S.COL_T_PRESS]
    return tab


def agreement(f32: np.ndarray, fq: np.ndarray, onset: np.ndarray, frame: int = 1) -> dict:
    """Per fault: runs with the same alarm / no alarm, delay differences of runs both detected; ``frame`` is the
    detector's decision period in samples (1 for the model-based detector, the half-frame for the LDA detector:
    "within one frame" is |difference| <= frame samples)."""
    out = {}
    for j, f in enumerate(E.FAULTS):
        a, b = f32[:, j], fq[:, j]
        both = (a >= 0) & (b >= 0)
        d = np.abs(a - b)[both]
        det = both & (onset[:, j] >= 0) & (a >= onset[:, j])
        dd = np.abs(a - b)[det]
        out[f] = {"n_runs": int(a.size), "only_float32": int(((a >= 0) & (b < 0)).sum()),
                  "only_fixed": int(((a < 0) & (b >= 0)).sum()), "both": int(both.sum()),
                  "max_frame_difference": int(d.max(initial=0)) // frame,
                  "n_detected_both": int(det.sum()),
                  "frame_samples": frame,
                  "delay_within_1_frame_pct": float(100.0 * (dd <= frame).mean()) if dd.size else None,
                  "delay_identical_pct": float(100.0 * (dd == 0).mean()) if dd.size else None}  # fmt: skip
    return out


def _c_lib():
    """The C fixed-point build's host library (ConfigError naming `make cport` when it is not built)."""
    from idlemon.firmware.host import c_core, c_fixed

    from idlemon.errors import ConfigError

    try:
        return c_fixed.FixedLib()
    except c_core.CLibraryMissing as e:
        raise ConfigError("core", str(e)) from e


class FixedModel:
    """The model-based detector: float32 core (ModelMethod(float32)) beside model_fdi_q."""

    name = "model"
    frame = 1

    def __init__(self, method, thresholds: dict, c_build: bool = False):
        self.lib = _c_lib() if c_build else None
        self.m32 = type(method)(np.float32)
        self.m32.fits = method.fits
        self.thresholds = thresholds
        self.qc = MQ.make_cal(method.cal(thresholds))
        self.state_bytes = 4 * (MQ.NQ + model_fdi.NI)
        self.calibration_bytes = 4 * MQ.NQC

    def first_alarms(self, chunk: E.Chunk):
        if self.lib is None:
            return compare_chunk(chunk, self.m32, self.thresholds, self.qc)
        from idlemon.firmware.host import c_fixed

        (r1, r2, r3), q = quantised(chunk)
        return self.m32.statistics(q, self.thresholds).first, c_fixed.mfdi_first_alarms(self.lib, self.qc, r1, r2, r3)


class FixedLda:
    """The data-driven detector: lda_detector in float32 beside lda_q, both through the input check."""

    name = "lda"

    def __init__(self, method, thresholds: dict, c_build: bool = False):
        from idlemon.firmware.core.fixed import lda_q as LQ
        from idlemon.simbench.fdi_lda import snap

        hv, hp = snap(thresholds["valve"]), snap(thresholds["pressure"])
        self.cal32 = method.cal_array(hv, hp, dtype=np.float32)
        self.qc = LQ.make_cal(method.cal_array(hv, hp, dtype=np.float64))
        self.frame = int(self.qc[LQ.K_HALF])
        self.lib = _c_lib() if c_build else None
        self.state_bytes = 4 * (LQ.NQL + lda_detector.NI + IC.NI)
        self.calibration_bytes = 4 * LQ.NQLC

    def first_alarms(self, chunk: E.Chunk):
        from idlemon.firmware.core.fixed import lda_q as LQ
        from idlemon.simbench import eval_lda as EL

        (r1, r2, r3), q = quantised(chunk)
        tick0 = int(round(chunk.t[0] / P.TS))
        a32, _ = EL.sample_alarms(self.cal32, q.y1, q.y2, q.theta, tick0)
        if self.lib is None:
            aq = np.empty_like(a32)
            LQ.run_batch(self.qc, r1, r2, r3, tick0, aq)
        else:
            from idlemon.firmware.host import c_fixed

            aq = c_fixed.lda_alarms(self.lib, self.qc, r1, r2, r3, tick0)
        f32 = np.where(a32[:, :2] >= 0, a32[:, :2] - tick0, -1)
        fq = np.where(aq[:, :2] >= 0, aq[:, :2] - tick0, -1)
        return f32, fq


_U_LSB = 0.001 * 2.0**-16  # qspec.U, qspec.P
_P_LSB = 0.01 * 2.0**-16


@nb.njit(cache=True, inline="always")
def _first(first, i, k, d):
    if first[i, 0] < 0 and (d & (FE.D_VALVE | FE.D_VALVE_LOW)) != 0:
        first[i, 0] = k
    if first[i, 1] < 0 and (d & FE.D_PRESS) != 0:
        first[i, 1] = k


@nb.njit(cache=True, parallel=True)
def estimator_side_by_side(r1, r2, r3, qc, cal, cali, fv_given, fp_given, first_q, first_64, err):
    """The fixed-point estimator and the float64 one (on the raw values times their resolutions) on each run:
    first_* [n, 2] the first valve (either side) / MAP alarm frames (-1 none), err [n, 2] the largest |fv_hat| [%]
    and |fp_hat| [kPa] difference over the run's frames. fv_given / fp_given [n, K] (int32, U and P): the
    fixed-point estimates after every frame from another build of the model (the C one), read in place of
    running estimator_q here (first_q is then the caller's and left as it is); of shape [0, 0], estimator_q runs."""
    given = fv_given.shape[0] > 0
    for i in nb.prange(r1.shape[0]):
        qs = np.zeros(EQ.NQE, dtype=np.int64)
        iq = np.zeros(EQ.NQEI, dtype=np.int64)
        EQ.reset(qs, iq)
        st = np.zeros(FE.NF)
        ist = np.zeros(FE.NI, dtype=np.int64)
        FE.reset(st, ist)
        for j in range(2):
            if not given:
                first_q[i, j] = -1
            first_64[i, j] = -1
            err[i, j] = 0.0
        for k in range(r1.shape[1]):
            if given:
                fvq = np.int64(fv_given[i, k])
                fpq = np.int64(fp_given[i, k])
            else:
                dq = EQ.step(qs, iq, qc, r1[i, k], r2[i, k], r3[i, k], k)
                _first(first_q, i, k, dq)
                fvq = qs[EQ.S_FV]
                fpq = qs[EQ.S_FP]
            df = FE.step(st, ist, cal, cali, r1[i, k] * 0.01, r2[i, k] * 0.25, r3[i, k] * 0.001, k)
            _first(first_64, i, k, df)
            ev = abs(fvq * _U_LSB - st[FE.F_FV])
            ep = abs(fpq * _P_LSB - st[FE.F_FP])
            if ev > err[i, 0]:
                err[i, 0] = ev
            if ep > err[i, 1]:
                err[i, 1] = ep


_NONE_GIVEN = np.zeros((0, 0), dtype=np.int32)


class FixedEstimator:
    """The fault estimator: its float32 core beside estimator_q (the rates' comparison, as the other methods), and
    the float64 estimator beside estimator_q on the same frames (decisions and the estimates' largest
    differences, kept in ``vs_float64``); with ``c_build`` the C build's batch loop (idq_est_first_alarms: its
    first alarms and its estimates after every frame) in place of estimator_q."""

    name = "estimator"
    frame = 1

    def __init__(self, method, thresholds: dict, c_build: bool = False):
        self.lib = _c_lib() if c_build else None
        self.m32 = type(method)(np.float32)
        self.m32.fits = method.fits
        m64 = type(method)(np.float64)
        m64.fits = method.fits
        self.thresholds = thresholds
        self.cal64 = m64.cal(thresholds)
        self.cali = FE.make_cal_i()
        self.qc = EQ.make_cal(self.cal64, self.cali)
        self.state_bytes = 4 * (EQ.NQE + EQ.NQEI)
        self.calibration_bytes = 4 * EQ.NQEC
        self.vs_float64 = []

    def first_alarms(self, chunk: E.Chunk):
        (r1, r2, r3), q = quantised(chunk)
        f32 = self.m32.statistics(q, self.thresholds).first
        n = r1.shape[0]
        fq, f64, err = np.empty((n, 2), np.int64), np.empty((n, 2), np.int64), np.empty((n, 2))
        fv = fp = _NONE_GIVEN
        if self.lib is not None:  # the C build's first alarms and estimates; the float64 estimator beside them
            from idlemon.firmware.host import c_fixed

            fq, fv, fp = c_fixed.est_first_alarms(self.lib, self.qc, r1, r2, r3, traces=True)
        estimator_side_by_side(r1, r2, r3, self.qc, self.cal64, self.cali, fv, fp, fq, f64, err)
        self.vs_float64.append((fq, f64, err))
        return f32, fq

    def float64_report(self, onset: np.ndarray) -> dict:
        """The fixed-point estimator against the float64 one over the runs rated so far (call once per table)."""
        fq = np.concatenate([a for a, _, _ in self.vs_float64])
        f64 = np.concatenate([b for _, b, _ in self.vs_float64])
        err = np.concatenate([c for _, _, c in self.vs_float64])
        self.vs_float64 = []
        return {"agreement": agreement(f64, fq, onset),
                "identical_first_alarms_pct": float(100.0 * (fq == f64).all(axis=1).mean()),
                "max_abs_error": {"valve_pct": float(err[:, 0].max()), "pressure_kpa": float(err[:, 1].max())},
                "p99_abs_error": {"valve_pct": float(np.percentile(err[:, 0], 99)),
                                  "pressure_kpa": float(np.percentile(err[:, 1], 99))}}  # fmt: skip



FIXED = {"model": FixedModel, "lda": FixedLda, "estimator": FixedEstimator}
