"""One-sided CUSUM (Page) test of a Gaussian mean shift, on the log-likelihood ratio of two fitted normals.

With the residual fitted as N(mu0, sigma) when healthy and N(mu1, sigma) when faulty (pooled sigma), the
per-sample log-likelihood ratio is  l(r) = (mu1 - mu0) / sigma^2 * (r - (mu0 + mu1) / 2), and

    s[k] = min(s_max, max(0, s[k-1] + l(r[k])))      alarm while s[k] >= h

The fitted parameters are calibrations (section "cusum_model"); h is set by the ROC on the validation set.
``hold`` freezes the statistic (used after bad input and during observer warm-up).

cal (``NC``): C_GAIN = (mu1 - mu0)/sigma^2 [1/unit^2 of r], C_MID = (mu0 + mu1)/2 [unit of r], C_H [-],
C_SMAX [-] (the clamp, >= h, so that the statistic fits a fixed-point format; the alarm clears at most
(s_max - h) / l_min samples after the residual returns to healthy).
state (``NS``): S_S the statistic [-], in [0, s_max] by the clamp (its declared range in a composition is the
calibration's s_max). Layouts ``CALIB`` and ``STATE`` declared below.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core.layout import Layout

CALIB = Layout("CUSUM calibration")
C_GAIN = CALIB.add("gain", "f", "1/unit^2", -1e9, 1e9, "(mu1 - mu0) / sigma^2, per unit of r squared")
C_MID = CALIB.add("mid", "f", "unit", -1e6, 1e6, "(mu0 + mu1) / 2, in the residual's unit")
C_H = CALIB.add("h", "f", "-", 0.0, 1e30, "alarm threshold")
# "no threshold" (an infinite h, tuning runs): 2**99 = 6.3e29, the same number in float32 and float64 and inside
# the declared 1e30 bound in both (1e30 itself rounds up to 1.0000000150e30 in float32); no statistic reaches it
NO_THRESHOLD = 2.0**99
C_SMAX = CALIB.add("smax", "f", "-", 0.0, 1e30, "clamp of the statistic (>= h)")
NC = CALIB.size

STATE = Layout("CUSUM state")
S_S = STATE.add("s", "f", "-", 0.0, 1e30, "the statistic, in [0, smax] (the calibration's clamp)")
NS = STATE.size


def make_cal(mu0: float, mu1: float, sigma: float, h: float, s_max: float, dtype=np.float64) -> np.ndarray:
    if not sigma > 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    if not s_max >= h:
        raise ValueError(f"s_max ({s_max}) must be >= h ({h})")
    cal = np.empty(NC, dtype=dtype)
    cal[C_GAIN] = (mu1 - mu0) / sigma**2
    cal[C_MID] = 0.5 * (mu0 + mu1)
    cal[C_H] = h
    cal[C_SMAX] = s_max
    return cal


@nb.njit(cache=True)
def init(st, cal):
    st[S_S] = cal[C_H] - cal[C_H]


@nb.njit(cache=True)
def reset(st, cal):
    init(st, cal)


@nb.njit(cache=True, inline="always")
def step_at(st, o, cal, c, r):
    """Update with one residual sample; return True while the statistic is at or above the threshold."""
    s = st[o + S_S] + cal[c + C_GAIN] * (r - cal[c + C_MID])
    if s < np.float32(0.0):
        s = s - s
    if s > cal[c + C_SMAX]:
        s = cal[c + C_SMAX]
    st[o + S_S] = s
    return s >= cal[c + C_H]


@nb.njit(cache=True, inline="always")
def alarm_at(st, o, cal, c):
    return st[o + S_S] >= cal[c + C_H]


@nb.njit(cache=True, inline="always")
def step(st, cal, r):
    return step_at(st, 0, cal, 0, r)


@nb.njit(cache=True, inline="always")
def alarm(st, cal):
    return alarm_at(st, 0, cal, 0)
