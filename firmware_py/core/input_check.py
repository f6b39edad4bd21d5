"""Input check: rejects bad frames before any detector sees them (shared by the model-based and LDA detectors).

One frame = (y1 MAP kPa, y2 speed rpm, theta_cmd %, tick). A frame is REJECTED (nothing downstream may use it)
when any value is NaN/inf, or outside its documented range, or when its tick does not advance (duplicate or
backwards) or negative. A frame whose tick jumps ahead (ticks skipped) is ACCEPTED
but flagged with its gap, so a detector can re-anchor its difference memories instead of differentiating across the
gap. Every class is counted.

Layout (CMSIS style: the caller owns the arrays; derived nothing, so init only clears the state): ``CALIB``
(float, ``NC``: the accepted ranges of y1 [kPa], y2 [rpm], theta_cmd [%]) and ``STATE`` (integers, ``NI``: the
last accepted tick, the counters by reason, the last gap), each entry declared below with its unit and range.

``step(ist, cal, y1, y2, th, tick)`` returns a status: ``OK`` (0), or one of ``REJ_NONFINITE``, ``REJ_RANGE``,
``REJ_TICK`` (rejected; also a negative tick), or ``GAP`` (accepted after skipped ticks;
``ist[I_GAP]`` holds the gap in ticks, 1 for consecutive frames). The arrays are declared once (``CALIB``,
``STATE``: name, type, unit, range); the ticks are non-negative frame counts (int32 range), the counters saturate
at 2**31 - 1.
Use ``accepted(status)`` to test a status.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem
from idlemon.firmware.core.layout import Layout

# cal layout (float, the detectors' type; declared once, offsets from the declaration)
CALIB = Layout("input check calibration")
C_Y1_MIN = CALIB.add("y1_min", "f", "kPa", 0.0, 200.0, "lowest accepted MAP (uio.in_y1_min)")
C_Y1_MAX = CALIB.add("y1_max", "f", "kPa", 0.0, 200.0, "highest accepted MAP (uio.in_y1_max)")
C_Y2_MIN = CALIB.add("y2_min", "f", "rpm", 0.0, 16383.75, "lowest accepted speed (uio.in_y2_min)")
C_Y2_MAX = CALIB.add("y2_max", "f", "rpm", 0.0, 16383.75, "highest accepted speed (uio.in_y2_max)")
C_TH_MIN = CALIB.add("th_min", "f", "%", 0.0, 100.0, "lowest accepted IAC command (uio.in_th_min)")
C_TH_MAX = CALIB.add("th_max", "f", "%", 0.0, 100.0, "highest accepted IAC command (uio.in_th_max)")
NC = CALIB.size

# ist layout (integers)
STATE = Layout("input check state")
_cnt = "saturating at 2**31 - 1"
I_LAST_TICK = STATE.add("last_tick", "i32", "frame", -1, csem.I32_MAX, "tick of the last accepted frame (-1 = none)")
I_N_OK = STATE.add("n_ok", "i32", "frame", 0, csem.I32_MAX, "frames accepted; " + _cnt)
I_N_NONFINITE = STATE.add("n_nonfinite", "i32", "frame", 0, csem.I32_MAX, "rejected for NaN / inf; " + _cnt)
I_N_RANGE = STATE.add("n_range", "i32", "frame", 0, csem.I32_MAX, "rejected for a value out of range; " + _cnt)
I_N_TICK = STATE.add("n_tick", "i32", "frame", 0, csem.I32_MAX, "rejected: the tick did not advance; " + _cnt)
I_N_SKIPPED = STATE.add("n_skipped", "i32", "frame", 0, csem.I32_MAX, "ticks skipped (sum of gap - 1); " + _cnt)
I_N_GAPS = STATE.add("n_gaps", "i32", "frame", 0, csem.I32_MAX, "accepted frames that followed a gap; " + _cnt)
I_GAP = STATE.add("gap", "i32", "frame", 1, csem.I32_MAX, "ticks since the previous accepted frame (1 = none skipped)")
NI = STATE.size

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
        ist[o + I_N_NONFINITE] = csem.sat_add(ist[o + I_N_NONFINITE], 1)
        return REJ_NONFINITE
    if not (cal[c + C_Y1_MIN] <= y1 <= cal[c + C_Y1_MAX] and cal[c + C_Y2_MIN] <= y2 <= cal[c + C_Y2_MAX]
            and cal[c + C_TH_MIN] <= th <= cal[c + C_TH_MAX]):  # fmt: skip
        ist[o + I_N_RANGE] = csem.sat_add(ist[o + I_N_RANGE], 1)
        return REJ_RANGE
    last = ist[o + I_LAST_TICK]
    # not advancing, or negative: last is -1 (none yet) or an accepted tick >= 0, so tick <= last covers both (the
    # detectors then divide and compare only non-negative ticks). The tick is an int32 frame count (int32_t in C;
    # supervision saturates it at 2**31 - 1): a caller passes nothing larger
    if tick <= last:
        ist[o + I_N_TICK] = csem.sat_add(ist[o + I_N_TICK], 1)
        return REJ_TICK
    gap = 1 if last < 0 else tick - last
    ist[o + I_LAST_TICK] = tick
    ist[o + I_GAP] = gap
    ist[o + I_N_OK] = csem.sat_add(ist[o + I_N_OK], 1)
    if gap > 1:
        ist[o + I_N_SKIPPED] = csem.sat_add(ist[o + I_N_SKIPPED], gap - 1)
        ist[o + I_N_GAPS] = csem.sat_add(ist[o + I_N_GAPS], 1)
        return GAP
    return OK


@nb.njit(cache=True, inline="always")
def step(ist, cal, y1, y2, th, tick):
    return step_at(ist, 0, cal, 0, y1, y2, th, tick)
