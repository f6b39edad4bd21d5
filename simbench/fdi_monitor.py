"""The paper protocol's test runs through the whole monitor step: each run's samples encoded as the simulator ECU
encodes them (EngineSensors frames: scaling, rolling counter, CRC) and handed to ``monitor.step`` one frame at a
time; the first alarm of each detector is read from the step's output (model-based decision bits) and from the
data-driven detector's alarm ticks. ``idlemon bench fdi --monitor-step`` rates the test set this way."""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import lda_detector, live, model_fdi, monitor

_VALVE_BITS = model_fdi.D_VALVE | model_fdi.D_VALVE_LOW
_PRESS_BITS = model_fdi.D_PRESS


@nb.njit(cache=True, parallel=True)
def _batch(y1, y2, th, si0, sf0, ci, cf, first_model, first_lda, verdict_bad):
    n, k_n = y1.shape
    sensor_id = F.SENSOR_ID
    for i in nb.prange(n):
        si = si0.copy()
        sf = sf0.copy()
        lf = np.empty(live.NLF, np.float64)
        li = np.empty(live.NLI, np.int32)
        out = np.empty(monitor.NOUT, np.float64)
        buf = np.zeros(8, np.uint8)
        V = monitor.views(si, sf, ci, cf)
        first_model[i, 0] = -1
        first_model[i, 1] = -1
        bad = 0
        for k in range(k_n):
            F.pack_sensors_k(buf, k, y1[i, k], y2[i, k], th[i, k])
            monitor.step_v(si, ci, lf, li, out, V, sensor_id, 8, buf, 5 * k)
            if out[monitor.O_VERDICT] >= 3:  # SV.V_REJ_DLC and above: the frame did not reach the detectors
                bad += 1
            mb = np.int64(out[monitor.O_MODEL_BITS])
            if first_model[i, 0] < 0 and (mb & _VALVE_BITS) != 0:
                first_model[i, 0] = k
            if first_model[i, 1] < 0 and (mb & _PRESS_BITS) != 0:
                first_model[i, 1] = k
        l_si = V[monitor.V_LSI]
        first_lda[i, 0] = l_si[lda_detector.I_ALARM_V]  # the monitor's tick is the sample index (from 0)
        first_lda[i, 1] = l_si[lda_detector.I_ALARM_P]
        verdict_bad[i] = bad


def first_alarms(y1: np.ndarray, y2: np.ndarray, theta: np.ndarray, m_cal: np.ndarray, l_cal: np.ndarray,
                 dtype=np.float64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Each run [n, K] through a fresh monitor with these detector calibrations: (first model-based alarm frame
    [n, 2], first data-driven alarm frame [n, 2], frames the supervision rejected [n]); -1 = no alarm."""
    core = monitor.MonitorCore(np.asarray(l_cal, dtype=np.float64), dtype=dtype)  # the data-driven detector
    # initialised with l_cal (its reference); the model-based detector's calibration is read per frame only
    core.m_cal[:] = m_cal
    core.l_cal[:] = l_cal
    n = y1.shape[0]
    fm = np.empty((n, 2), np.int64)
    fl = np.empty((n, 2), np.int64)
    bad = np.empty(n, np.int64)
    _batch(np.ascontiguousarray(y1, dtype=np.float64), np.ascontiguousarray(y2, dtype=np.float64),
           np.ascontiguousarray(theta, dtype=np.float64), core.si, core.sf, core.ci, core.cf,
           fm, fl, bad)  # fmt: skip
    return fm, fl, bad
