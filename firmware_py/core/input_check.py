"""Input check: rejects bad frames before any detector sees them (shared by the model-based and LDA detectors).

One frame = (y1 MAP kPa, y2 speed rpm, theta_cmd %, tick). A frame is REJECTED (nothing downstream may use it)
when any value is NaN/inf, or outside its documented range, or when its tick does not advance (duplicate or
backwards). A frame whose tick jumps ahead (ticks skipped) is ACCEPTED but flagged with its gap, so a detector
can re-anchor its difference memories instead of differentiating across the gap. Every class is counted.

Layout (CMSIS style: the caller owns the arrays; derived nothing, so init only clears the state):

  cal  (float, ``NC``):  C_Y1_MIN, C_Y1_MAX [kPa], C_Y2_MIN, C_Y2_MAX [rpm], C_TH_MIN, C_TH_MAX [%]
  ist  (int64, ``NI``):  I_LAST_TICK   tick of the last accepted frame (-1 = none yet)
                         I_N_OK        frames accepted
                         I_N_NONFINITE frames rejected for NaN / inf
                         I_N_RANGE     frames rejected for a value out of range
                         I_N_TICK      frames rejected because the tick did not advance
                         I_N_SKIPPED   ticks skipped (sum of gap - 1 over accepted frames)
                         I_N_GAPS      accepted frames that followed a gap

``step(ist, cal, y1, y2, th, tick)`` returns a status: ``OK`` (0), or one of ``REJ_NONFINITE``, ``REJ_RANGE``,
``REJ_TICK`` (rejected), or ``GAP`` (accepted after skipped ticks; ``ist[I_GAP]`` holds the gap in ticks,
1 for consecutive frames). Counters and ticks are int64 (at 200 frames/s they cannot wrap).
Use ``accepted(status)`` to test a status.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL

# cal layout
C_Y1_MIN, C_Y1_MAX, C_Y2_MIN, C_Y2_MAX, C_TH_MIN, C_TH_MAX = range(6)
NC = 6

# ist layout
I_LAST_TICK, I_N_OK, I_N_NONFINITE, I_N_RANGE, I_N_TICK, I_N_SKIPPED, I_N_GAPS, I_GAP = range(8)
NI = 8

# status codes
OK = 0
GAP = 1
REJ_NONFINITE = 2
REJ_RANGE = 3
REJ_TICK = 4

def make_cal(dtype=np.float64) -> np.ndarray:
    """The constant array from the "input" entries of the "uio" section of the calibration table."""
    v = CAL.TABLE["uio"]
    cal = np.empty(NC, dtype=dtype)
    cal[C_Y1_MIN] = v["in_y1_min"].value
    cal[C_Y1_MAX] = v["in_y1_max"].value
    cal[C_Y2_MIN] = v["in_y2_min"].value
    cal[C_Y2_MAX] = v["in_y2_max"].value
    cal[C_TH_MIN] = v["in_th_min"].value
    cal[C_TH_MAX] = v["in_th_max"].value
    return cal


def make_state() -> np.ndarray:
    ist = np.zeros(NI, dtype=np.int64)
    reset(ist)
    return ist


@nb.njit(cache=True)
def reset(ist):
    """Forget the last tick and clear every counter."""
    ist[:] = 0
    ist[I_LAST_TICK] = -1
    ist[I_GAP] = 1


@nb.njit(cache=True, inline="always")
def accepted(status):
    return status <= GAP


@nb.njit(cache=True, inline="always")
def step_at(ist, o, cal, c, y1, y2, th, tick):
    """Check one frame; update the counters; return the status (see the module doc)."""
    if not (math.isfinite(y1) and math.isfinite(y2) and math.isfinite(th)):
        ist[o + I_N_NONFINITE] += 1
        return REJ_NONFINITE
    if not (cal[c + C_Y1_MIN] <= y1 <= cal[c + C_Y1_MAX] and cal[c + C_Y2_MIN] <= y2 <= cal[c + C_Y2_MAX]
            and cal[c + C_TH_MIN] <= th <= cal[c + C_TH_MAX]):  # fmt: skip
        ist[o + I_N_RANGE] += 1
        return REJ_RANGE
    last = ist[o + I_LAST_TICK]
    if last >= 0 and tick <= last:
        ist[o + I_N_TICK] += 1
        return REJ_TICK
    gap = 1 if last < 0 else tick - last
    ist[o + I_LAST_TICK] = tick
    ist[o + I_GAP] = gap
    ist[o + I_N_OK] += 1
    if gap > 1:
        ist[o + I_N_SKIPPED] += gap - 1
        ist[o + I_N_GAPS] += 1
        return GAP
    return OK


@nb.njit(cache=True, inline="always")
def step(ist, cal, y1, y2, th, tick):
    return step_at(ist, 0, cal, 0, y1, y2, th, tick)
