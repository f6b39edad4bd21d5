"""The fixed-point model-based detector (firmware_py.core.fixed) beside the float32 core on the same runs.

Both cores see the same frames: the plant's signals quantised to the bus's raw integers (0.01 kPa, 0.25 rpm,
0.001 %, round half up, saturated to the DBC ranges); the fixed-point core takes the raw integers, the float32
core their engineering values (raw x resolution, in float32). Thresholds and fitted normals are the float
reference's (the paper protocol's validation ROC); only the test runs and a healthy set are rated here.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import model_fdi
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.simbench import fdi_eval as E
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


def agreement(f32: np.ndarray, fq: np.ndarray, onset: np.ndarray) -> dict:
    """Per fault: runs with the same alarm / no alarm, delay differences of runs both detected."""
    out = {}
    for j, f in enumerate(E.FAULTS):
        a, b = f32[:, j], fq[:, j]
        both = (a >= 0) & (b >= 0)
        d = np.abs(a - b)[both]
        det = both & (onset[:, j] >= 0) & (a >= onset[:, j])
        dd = np.abs(a - b)[det]
        out[f] = {"n_runs": int(a.size), "only_float32": int(((a >= 0) & (b < 0)).sum()),
                  "only_fixed": int(((a < 0) & (b >= 0)).sum()), "both": int(both.sum()),
                  "max_frame_difference": int(d.max(initial=0)),
                  "n_detected_both": int(det.sum()),
                  "delay_within_1_frame_pct": float(100.0 * (dd <= 1).mean()) if dd.size else None,
                  "delay_identical_pct": float(100.0 * (dd == 0).mean()) if dd.size else None}  # fmt: skip
    return out
