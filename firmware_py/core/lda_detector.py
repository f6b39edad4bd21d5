"""Data-driven FDI core (paper section 4): frame means, LDA projection, two-stage CUSUM classifier.

One block with ``init`` / ``step`` / ``reset`` over explicit state and a constant calibration array, jitted with
numba (``cache=True``). The host calls :func:`step` once per received sensor frame (5 ms sample) with
y1 [kPa], y2 [rpm], theta_cmd [%] and the sample's tick count; decisions come back as status bits and in the
state (alarm ticks). No allocation, I/O, clock or exception inside. Bad input (NaN, inf, out of range, a tick
that does not advance) is rejected by the shared ``input_check`` block and only counted here; skipped ticks are
counted and end the half-frames they fall in.

Frames (paper 4.1): 0.5 s frames with 0.25 s increments = two half-frames of ``HALF`` samples. The block keeps
the running sums of the current and the previous half-frame only; when a half-frame closes (its last tick,
``tick % HALF == HALF - 1``, or a later tick arrives) the frame mean is (sum_prev + sum_cur) * inv_n[n_prev +
n_cur] (a table of reciprocals in the calibration: no division per frame), then the current half becomes the
previous one. Half-frames are aligned on ``tick // HALF`` (ticks are non-negative). A frame is used only if both
halves hold at least ``MIN_HALF`` valid samples. Sums are kept of the values minus the calibration's centre (x0),
so that float32 keeps its resolution (and a fixed-point port its range).

Per frame (paper 4.2, Figure 14):
  z = W (x_mean - x0)                       the LDA projection, z1 = discriminant 1, z2 = discriminant 2
  e = z - r                                  r = the healthy reference (see below)
  stage 1: S1 = max(0, S1 + l(e1; 0, dV))    healthy (e1 ~ 0) vs the nearest non-healthy class (valve, e1 ~ dV)
  stage 2: while S1 > 0: l2 = l(e1; dV, dP), SV = max(0, SV - l2), SP = max(0, SP + l2)   valve vs pressure
  S1 >= min(HV, HP) -> non-healthy; the valve alarm is raised once S1 >= HV with SV >= H2 and SV >= SP, the
  pressure alarm once S1 >= HP with SP >= H2 and SP > SV (the thresholds HV, HP are tuned per fault by the ROC);
  S1 back to 0 before that retracts the detection. After a first fault X: r += dX, and S1 tests the other fault
  Y (l(e1; 0, dB - dX)) against HY; reaching it raises Y's alarm (paper: "check if the other fault occurs").
with the normalised log-likelihood ratio of two equal-variance Gaussian classes at levels a (null) and b (alt),
  l(e; a, b) = clip((2 e - a - b) / (b - a), -LCLIP, LCLIP)     (as (2 e - (a + b)) * inv, both precomputed)
(= the Gaussian LLR divided by its expectation under b: -1 at a, +1 at b; the clip bounds what a single
transient frame can contribute). The class levels dV, dP, dB are the LDA class means relative to the healthy
class mean, fitted on the training set (see simbench/lda_train.py).

The reference r: with ALPHA = 0 (the paper's classifier) r is the healthy class mean of the training set,
fixed. With ALPHA > 0 (run-referenced) r starts as the projected mean of the run's first N_INIT half-frames
(0.25 s each: the shorter the start, the fewer runs whose fault begins inside it) and then follows
the run's own healthy level, r += ALPHA * clip(z - r, -RCLIP, RCLIP), on frames with S1 = 0 only. This removes
the per-run offset (volumetric efficiency, warm-up) that the training set shows as within-class spread.

Optional speed gate: with N_GATE > 0, a frame whose mean speed is more than N_GATE rpm below N_SET or N_GATE_HI
rpm above it is a transient (a load switching on dips the speed by 75-90 rpm in a frame mean, switching off
raises it by 85-100 rpm; a valve fault's own bump is +30-42 rpm and must pass), and so are the HOLD frames after
it (the transient's tail: speed back, manifold and controller still settling): they update neither the CUSUMs
nor the reference.

Scaling: inputs in kPa / rpm / %; z is in units of the training set's within-class standard deviation
(|z| <= Z_MAX = lda.z_max for any accepted input: the calibration file check enforces it); the CUSUMs are in
normalised LLR units (about one frame of evidence per unit) and saturate at s_max (calibration, at least the
largest threshold + LCLIP). Layouts ``CALIB``, ``STATE``, ``ISTATE`` are declared below with units and worst-case
ranges (docs/porting.md); the counters saturate at 2**31 - 1.
Works in float32 or float64: the state arrays' dtype is the arithmetic's dtype
(cal must have the same dtype; see lda_cal.cal_array).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core.layout import Layout


def _t(section: str, name: str) -> float:
    return float(CAL.TABLE[section][name].value)


# ---- worst-case ranges (docs/porting.md, "Ranges"): the accepted input box, the largest half-frame, and two
# bounds the calibration file check enforces (lda_cal.validate): |z| <= z_max for any frame mean inside the box,
# |class means| <= z_max
HALF_MAX = 64  # largest half-frame the layout holds (the shipped one: 0.25 s / 5 ms = 50 samples)
HOLD_MAX = 1000  # largest speed-gate hold (frames)
Z_MAX = _t("lda", "z_max")
S_MAX = _t("lda", "s_max")
_Y1 = (_t("uio", "in_y1_min"), _t("uio", "in_y1_max"))
_Y2 = (_t("uio", "in_y2_min"), _t("uio", "in_y2_max"))
_TH = (_t("uio", "in_th_min"), _t("uio", "in_th_max"))
_DY1, _DY2, _DTH = _Y1[1] - _Y1[0], _Y2[1] - _Y2[0], _TH[1] - _TH[0]  # |x - centre| with the centre in the box
_I32 = csem.I32_MAX

# ---- calibration array layout (all scaled values; built by lda_cal.cal_array; declared once) ----
CALIB = Layout("data-driven detector calibration")
K_X0_P = CALIB.add("x0_p", "f", "kPa", _Y1[0], _Y1[1], "centre of the features: y1")
K_X0_T = CALIB.add("x0_t", "f", "%", _TH[0], _TH[1], "centre of the features: theta_cmd")
K_W11 = CALIB.add("w11", "f", "1/kPa", -Z_MAX, Z_MAX, "z1 = w11 (y1 - x0p) + w12 (theta - x0t)")
K_W12 = CALIB.add("w12", "f", "1/%", -Z_MAX, Z_MAX, "")
K_W21 = CALIB.add("w21", "f", "1/kPa", -Z_MAX, Z_MAX, "z2 = w21 (y1 - x0p) + w22 (theta - x0t)")
K_W22 = CALIB.add("w22", "f", "1/%", -Z_MAX, Z_MAX, "")
K_ALPHA = CALIB.add("alpha", "f", "1/frame", 0.0, 1.0, "reference adaptation gain (0 = the paper's fixed reference)")
K_RCLIP = CALIB.add("rclip", "f", "z", 0.0, Z_MAX, "largest reference innovation per frame")
K_RH1 = CALIB.add("rh1", "f", "z", -Z_MAX, Z_MAX, "healthy class mean on z1 (the fixed reference)")
K_RH2 = CALIB.add("rh2", "f", "z", -Z_MAX, Z_MAX, "healthy class mean on z2")
K_DV1 = CALIB.add("dv1", "f", "z", -2 * Z_MAX, 2 * Z_MAX, "valve class mean relative to healthy, z1")
K_DP1 = CALIB.add("dp1", "f", "z", -2 * Z_MAX, 2 * Z_MAX, "pressure class, z1")
K_DB1 = CALIB.add("db1", "f", "z", -2 * Z_MAX, 2 * Z_MAX, "both faults' class, z1")
K_DV2 = CALIB.add("dv2", "f", "z", -2 * Z_MAX, 2 * Z_MAX, "valve class, z2")
K_DP2 = CALIB.add("dp2", "f", "z", -2 * Z_MAX, 2 * Z_MAX, "pressure class, z2")
K_DB2 = CALIB.add("db2", "f", "z", -2 * Z_MAX, 2 * Z_MAX, "both faults' class, z2")
K_HV = CALIB.add("hv", "f", "-", 0.0, S_MAX, "stage-1 threshold naming the valve fault")
K_H2 = CALIB.add("h2", "f", "-", 0.0, S_MAX, "stage-2 threshold (valve vs pressure)")
K_HP = CALIB.add("hp", "f", "-", 0.0, S_MAX, "stage-1 threshold naming the pressure fault")
K_LCLIP = CALIB.add("lclip", "f", "-", 0.0, S_MAX, "clip of the normalised per-frame LLR")
K_N_SET = CALIB.add("n_set", "f", "rpm", _Y2[0], _Y2[1], "idle speed set point (speed gate)")
K_N_GATE = CALIB.add("n_gate", "f", "rpm", 0.0, _DY2, "speed gate below the set point (0 = no speed gate)")
K_N_GATE_HI = CALIB.add("n_gate_hi", "f", "rpm", 0.0, _DY2, "speed gate above the set point")
K_SMAX = CALIB.add("s_max", "f", "-", 0.0, 2 * S_MAX, "saturation of S1, SV, SP (lda.s_max, at least max h + lclip)")
# the normalised LLRs' constants l(e; a, b) = (2 e - (a + b)) / (b - a), as a + b and 1 / (b - a) (no division per
# frame); the file check keeps |b - a| >= DB_MIN
DB_MIN = 0.01
K_INV_DV1 = CALIB.add("inv_dv1", "f", "1/z", -1 / DB_MIN, 1 / DB_MIN,
                      "stage 1, healthy vs valve: 1 / dv1 (a + b = dv1)")
K_APB_VP = CALIB.add("apb_vp", "f", "z", -4 * Z_MAX, 4 * Z_MAX, "stage 2, valve vs pressure: dv1 + dp1")
K_INV_VP = CALIB.add("inv_vp", "f", "1/z", -1 / DB_MIN, 1 / DB_MIN, "... 1 / (dp1 - dv1)")
K_DBV = CALIB.add("dbv", "f", "z", -4 * Z_MAX, 4 * Z_MAX, "after a valve fault, the other: db1 - dv1 (a = 0)")
K_INV_DBV = CALIB.add("inv_dbv", "f", "1/z", -1 / DB_MIN, 1 / DB_MIN, "... 1 / (db1 - dv1)")
K_DBP = CALIB.add("dbp", "f", "z", -4 * Z_MAX, 4 * Z_MAX, "after a pressure fault, the other: db1 - dp1")
K_INV_DBP = CALIB.add("inv_dbp", "f", "1/z", -1 / DB_MIN, 1 / DB_MIN, "... 1 / (db1 - dp1)")
K_INV_N = CALIB.size  # reciprocals of the sample and half-frame counts: inv_n_k = 1 / k (inv_n_0 = 0)
for _k in range(2 * HALF_MAX + 1):
    _doc = "1 / k, the frame means' and the initial reference's divisor" if _k == 1 else ""
    CALIB.add(f"inv_n_{_k}", "f", "-", 0.0, 1.0, _doc)
NCAL = CALIB.size

# ---- integer calibration layout (int64 here, int32_t in a port; built by lda_cal.cal_int) ----
CALIB_I = Layout("data-driven detector integer calibration")
KI_HALF = CALIB_I.add("half", "i32", "sample", 1, HALF_MAX, "samples per half-frame (0.25 s / 5 ms = 50)")
# at least MIN_HALF_LOW: the samples a half-frame needs before it closes with a frame (at most two can have come
# since the last frame's close), so no two consecutive samples both evaluate a frame (docs/monitor.md)
MIN_HALF_LOW = 3
KI_MIN_HALF = CALIB_I.add("min_half", "i32", "sample", MIN_HALF_LOW, HALF_MAX,
                          "minimum valid samples in each half of a frame")
KI_N_INIT = CALIB_I.add("n_init", "i32", "half-frame", 0, 2 * HALF_MAX,
                        "half-frames averaged into the initial reference")
KI_HOLD = CALIB_I.add("hold", "i32", "frame", 0, HOLD_MAX, "frames also skipped after the last gated frame")
KI_N_LEARN = CALIB_I.add("n_learn", "i32", "frame", 0, _I32,
                         "frames a reference must be in use to be kept (lda.learn_min_frames)")
NCI = CALIB_I.size

# ---- float state layout ----
_SP, _ST, _SN = HALF_MAX * _DY1, HALF_MAX * _DTH, HALF_MAX * _DY2
STATE = Layout("data-driven detector float state")
F_SP_CUR = STATE.add("sp_cur", "f", "kPa", -_SP, _SP, "sum of (y1 - x0p) over the current half-frame")
F_ST_CUR = STATE.add("st_cur", "f", "%", -_ST, _ST, "sum of (theta - x0t)")
F_SN_CUR = STATE.add("sn_cur", "f", "rpm", -_SN, _SN, "sum of (y2 - n_set)")
F_SP_PREV = STATE.add("sp_prev", "f", "kPa", -_SP, _SP, "the same over the previous half-frame")
F_ST_PREV = STATE.add("st_prev", "f", "%", -_ST, _ST, "")
F_SN_PREV = STATE.add("sn_prev", "f", "rpm", -_SN, _SN, "")
F_Z1 = STATE.add("z1", "f", "z", -Z_MAX, Z_MAX, "projection of the last frame, discriminant 1")
F_Z2 = STATE.add("z2", "f", "z", -Z_MAX, Z_MAX, "discriminant 2")
F_R1 = STATE.add("r1", "f", "z", -3 * Z_MAX, 3 * Z_MAX, "reference on z1 (within the z range, plus one class shift)")
F_R2 = STATE.add("r2", "f", "z", -3 * Z_MAX, 3 * Z_MAX, "reference on z2")
F_S1 = STATE.add("s1", "f", "-", 0.0, 2 * S_MAX, "stage-1 CUSUM (stage 3 after a first fault), saturated at s_max")
F_SV = STATE.add("sv", "f", "-", 0.0, 2 * S_MAX, "stage-2 CUSUM, valve, saturated at s_max")
F_SPR = STATE.add("sp", "f", "-", 0.0, 2 * S_MAX, "stage-2 CUSUM, pressure, saturated at s_max")
F_NM = STATE.add("nm", "f", "rpm", -_DY2, _DY2, "last frame's mean speed - n_set")
STATE.add("spare_14", "f", "-", 0.0, 0.0, "reserved (0)")
STATE.add("spare_15", "f", "-", 0.0, 0.0, "reserved (0)")
NF = STATE.size

# ---- int state layout ----
_cnt = "; saturating at 2**31 - 1"
ISTATE = Layout("data-driven detector integer state")
I_STARTED = ISTATE.add("started", "i32", "-", 0, 1, "1 once a first sample was accepted")
I_LAST_TICK = ISTATE.add("last_tick", "i32", "frame", -1, _I32, "tick of the last accepted sample")
I_HALF_END = ISTATE.add("half_end", "u32", "frame", 0, _I32 + 1 + 2 * HALF_MAX,
                        "first tick after the current half-frame (uint32_t: up to 2**31 + half past the last tick)")
I_N_CUR = ISTATE.add("n_cur", "i32", "sample", 0, HALF_MAX, "valid samples in the current half")
I_N_PREV = ISTATE.add("n_prev", "i32", "sample", 0, HALF_MAX, "valid samples in the previous half")
I_MODE = ISTATE.add("mode", "i32", "enum", 0, 4, "MODE_*")
I_N_INIT = ISTATE.add("n_init", "i32", "half-frame", 0, 2 * HALF_MAX, "half-frames averaged into the initial reference")
I_FIRST = ISTATE.add("first", "i32", "enum", 0, 2, "first fault named: 0 none, FAULT_VALVE, FAULT_PRESS")
I_ALARM_V = ISTATE.add("alarm_v", "i32", "frame", -1, _I32, "tick of the valve alarm (-1 = none)")
I_ALARM_P = ISTATE.add("alarm_p", "i32", "frame", -1, _I32, "tick of the pressure alarm (-1 = none)")
I_DETECT = ISTATE.add("detect", "i32", "frame", -1, _I32, "tick of the last stage-1 detection (-1 = none)")
I_N_FRAMES = ISTATE.add("n_frames", "i32", "frame", 0, _I32, "frames emitted" + _cnt)
I_N_REJECT = ISTATE.add("n_reject", "i32", "sample", 0, _I32, "samples the input check rejected" + _cnt)
I_N_MISSED = ISTATE.add("n_missed", "i32", "sample", 0, _I32, "ticks missing between accepted samples" + _cnt)
I_N_SHORT = ISTATE.add("n_short", "i32", "frame", 0, _I32, "frames dropped for too few valid samples" + _cnt)
I_N_GATED = ISTATE.add("n_gated", "i32", "frame", 0, _I32, "frames skipped by the speed gate" + _cnt)
I_HALFN = ISTATE.add("halfn", "i32", "sample", 0, HALF_MAX,
                     "samples per half-frame (integer copy of half, set by init)")
I_HOLD = ISTATE.add("hold", "i32", "frame", 0, HOLD_MAX, "frames still to skip after a transient")
NI = ISTATE.size

# The core is compiled without numba's reference counting (NRT): it never allocates, and a call between jitted
# functions that take arrays otherwise costs ~35 ns per call in atomic reference-count updates. A core function
# that tried to allocate would not compile.
_CORE = {"cache": True, "_nrt": False}

MODE_INIT = 0  # learning the run's reference
MODE_HEALTHY = 1  # watching for a first fault
MODE_ISOLATE = 2  # non-healthy detected, deciding valve vs pressure
MODE_OTHER = 3  # first fault named, watching for the other one
MODE_DONE = 4  # both faults named

FAULT_VALVE = 1
FAULT_PRESS = 2

# ---- learned values (kept by the host across operation cycles; see learned / reset_learned) ----
L_R1 = 0  # the run's healthy reference on z1, z2 (fault shifts taken out)
L_R2 = 1
L_VALID = 2  # 1.0: the reference was learned (run-referenced mode, >= n_learn frames after the start); else 0.0
NL = 3

# status bits returned by step
ST_FRAME = 1  # a frame mean was computed
ST_REJECT = 2  # this sample was rejected
ST_GAP = 4  # ticks were missing before this sample
ST_ALARM_V = 8  # valve alarm raised at this sample
ST_ALARM_P = 16  # pressure alarm raised at this sample
ST_SHORT = 32  # a frame was dropped (too few valid samples)


@nb.njit(**_CORE)
def init(sf, si, cal, cali):
    """Set every state field; call once before the first step (and by reset). Returns 0."""
    z = sf.dtype.type(0.0)
    for i in range(sf.shape[0]):
        sf[i] = z
    for i in range(si.shape[0]):
        si[i] = 0
    si[I_LAST_TICK] = -1
    si[I_ALARM_V] = -1
    si[I_ALARM_P] = -1
    si[I_DETECT] = -1
    h = cali[KI_HALF]
    si[I_HALFN] = h if 1 <= h <= HALF_MAX else 0  # 0: an unusable calibration, every sample rejected (counted)
    if cal[K_ALPHA] > z and cali[KI_N_INIT] > 0:
        si[I_MODE] = MODE_INIT
    else:
        si[I_MODE] = MODE_HEALTHY
        sf[F_R1] = cal[K_RH1]
        sf[F_R2] = cal[K_RH2]
    return 0


@nb.njit(**_CORE)
def reset(sf, si, cal, cali):
    """Forget the run (a new driving cycle): the same as init."""
    return init(sf, si, cal, cali)


@nb.njit(**_CORE)
def nllr(e, apb, inv, clip):
    """Normalised equal-variance Gaussian LLR of level b against level a, clipped to [-clip, clip], from the
    precomputed apb = a + b and inv = 1 / (b - a) (calibration: no division per frame)."""
    v = (e + e - apb) * inv
    if v > clip:
        return clip
    if v < -clip:
        return -clip
    return v


@nb.njit(**_CORE)
def _sat01(x, smax):
    """x saturated to [0, smax] (the CUSUM statistics)."""
    if x < smax - smax:
        return smax - smax
    if x > smax:
        return smax
    return x


@nb.njit(**_CORE)
def _close_half(sf, si, cal, cali, tick):
    """Close the current half-frame: emit a frame from prev + cur if both are full enough, then rotate."""
    st = 0
    n_prev = si[I_N_PREV]
    n_cur = si[I_N_CUR]
    if n_prev > 0 or n_cur > 0:
        mh = cali[KI_MIN_HALF]
        if n_prev >= mh and n_cur >= mh:
            inv = cal[K_INV_N + n_prev + n_cur]  # 1 / (n_prev + n_cur), a table entry
            pm = (sf[F_SP_PREV] + sf[F_SP_CUR]) * inv
            tm = (sf[F_ST_PREV] + sf[F_ST_CUR]) * inv
            nm = (sf[F_SN_PREV] + sf[F_SN_CUR]) * inv
            st |= ST_FRAME | frame(sf, si, cal, cali, pm, tm, nm, tick)
        elif n_prev > 0:
            si[I_N_SHORT] = csem.sat_add(si[I_N_SHORT], 1)
            st |= ST_SHORT
    if si[I_MODE] == MODE_INIT and n_cur >= cali[KI_MIN_HALF]:
        inv = cal[K_INV_N + n_cur]
        _init_reference(sf, si, cal, cali, sf[F_SP_CUR] * inv, sf[F_ST_CUR] * inv)
    sf[F_SP_PREV] = sf[F_SP_CUR]
    sf[F_ST_PREV] = sf[F_ST_CUR]
    sf[F_SN_PREV] = sf[F_SN_CUR]
    si[I_N_PREV] = n_cur
    z = sf.dtype.type(0.0)
    sf[F_SP_CUR] = z
    sf[F_ST_CUR] = z
    sf[F_SN_CUR] = z
    si[I_N_CUR] = 0
    si[I_HALF_END] += si[I_HALFN]
    return st


@nb.njit(**_CORE)
def step_checked(sf, si, cal, cali, y1, y2, theta, tick, in_status):
    """One sensor frame already checked by input_check (in_status its status): y1 [kPa], y2 [rpm],
    theta_cmd [%], tick (5 ms count). A rejected sample changes nothing but a counter. Returns ST_* bits."""
    if not IC.accepted(in_status) or si[I_HALFN] == 0:  # halfn 0: half outside 1 .. HALF_MAX (init)
        si[I_N_REJECT] = csem.sat_add(si[I_N_REJECT], 1)
        return ST_REJECT
    st = 0
    if si[I_STARTED] == 1:
        if tick - si[I_LAST_TICK] > 1:  # tick > last (input check): the difference is in [1, 2**31 - 1]
            si[I_N_MISSED] = csem.sat_add(si[I_N_MISSED], tick - si[I_LAST_TICK] - 1)
            st |= ST_GAP
    else:
        si[I_STARTED] = 1
        si[I_HALF_END] = (tick // si[I_HALFN] + 1) * si[I_HALFN]
    si[I_LAST_TICK] = tick
    # half-frames that ended without their last tick (missing or rejected samples)
    while tick >= si[I_HALF_END]:
        st |= _close_half(sf, si, cal, cali, tick)
        if tick >= si[I_HALF_END]:  # a whole half-frame (or more) is missing: restart the frame
            si[I_N_PREV] = 0
            si[I_HALF_END] = (tick // si[I_HALFN] + 1) * si[I_HALFN]
    sf[F_SP_CUR] += y1 - cal[K_X0_P]
    sf[F_ST_CUR] += theta - cal[K_X0_T]
    sf[F_SN_CUR] += y2 - cal[K_N_SET]
    si[I_N_CUR] += 1
    if tick == si[I_HALF_END] - 1:
        st |= _close_half(sf, si, cal, cali, tick)
    return st


@nb.njit(**_CORE)
def step(sf, si, cal, cali, ist, ical, y1, y2, theta, tick):
    """input_check.step (its state ist, constants ical) then step_checked: for a host running this detector
    alone. A host running both detectors checks each sample once and calls step_checked."""
    return step_checked(sf, si, cal, cali, y1, y2, theta, tick, IC.step(ist, ical, y1, y2, theta, tick))


@nb.njit(**_CORE)
def frame(sf, si, cal, cali, pm, tm, nm, tick):
    """One frame mean (centred y1, centred theta, speed - N_SET): the classifier. Returns alarm status bits."""
    st = 0
    si[I_N_FRAMES] = csem.sat_add(si[I_N_FRAMES], 1)
    z1 = cal[K_W11] * pm + cal[K_W12] * tm
    z2 = cal[K_W21] * pm + cal[K_W22] * tm
    sf[F_Z1] = z1
    sf[F_Z2] = z2
    sf[F_NM] = nm
    zero = sf.dtype.type(0.0)
    mode = si[I_MODE]
    if mode == MODE_INIT or mode == MODE_DONE:
        return st
    if cal[K_N_GATE] > zero:
        if nm < -cal[K_N_GATE] or nm > cal[K_N_GATE_HI]:
            si[I_N_GATED] = csem.sat_add(si[I_N_GATED], 1)
            si[I_HOLD] = cali[KI_HOLD]
            return st
        if si[I_HOLD] > 0:
            si[I_HOLD] -= 1
            si[I_N_GATED] = csem.sat_add(si[I_N_GATED], 1)
            return st
    clip = cal[K_LCLIP]
    smax = cal[K_SMAX]
    e1 = z1 - sf[F_R1]
    if mode == MODE_OTHER:
        if si[I_FIRST] == FAULT_VALVE:  # l(e1; 0, db1 - dv1)
            l1 = nllr(e1, cal[K_DBV], cal[K_INV_DBV], clip)
            h = cal[K_HP]
        else:  # l(e1; 0, db1 - dp1)
            l1 = nllr(e1, cal[K_DBP], cal[K_INV_DBP], clip)
            h = cal[K_HV]
        s1 = _sat01(sf[F_S1] + l1, smax)
        sf[F_S1] = s1
        if s1 >= h:
            if si[I_FIRST] == FAULT_VALVE:
                si[I_ALARM_P] = tick
                st |= ST_ALARM_P
            else:
                si[I_ALARM_V] = tick
                st |= ST_ALARM_V
            si[I_MODE] = MODE_DONE
        elif s1 == zero:
            _track(sf, cal, z1, z2)
        return st
    # MODE_HEALTHY or MODE_ISOLATE
    s1 = _sat01(sf[F_S1] + nllr(e1, cal[K_DV1], cal[K_INV_DV1], clip), smax)  # l(e1; 0, dv1)
    sf[F_S1] = s1
    if s1 > zero:
        l2 = nllr(e1, cal[K_APB_VP], cal[K_INV_VP], clip)  # l(e1; dv1, dp1)
        sf[F_SV] = _sat01(sf[F_SV] - l2, smax)
        sf[F_SPR] = _sat01(sf[F_SPR] + l2, smax)
    else:
        sf[F_SV] = zero
        sf[F_SPR] = zero
        _track(sf, cal, z1, z2)
        si[I_MODE] = MODE_HEALTHY  # a detection not yet isolated is retracted
        return st
    if mode == MODE_HEALTHY and (s1 >= cal[K_HV] or s1 >= cal[K_HP]):
        si[I_MODE] = MODE_ISOLATE
        si[I_DETECT] = tick
    if si[I_MODE] == MODE_ISOLATE:
        sv = sf[F_SV]
        sp = sf[F_SPR]
        first = 0
        if s1 >= cal[K_HV] and sv >= cal[K_H2] and sv >= sp:
            first = FAULT_VALVE
            si[I_ALARM_V] = tick
            st |= ST_ALARM_V
            sf[F_R1] += cal[K_DV1]
            sf[F_R2] += cal[K_DV2]
        elif s1 >= cal[K_HP] and sp >= cal[K_H2] and sp > sv:
            first = FAULT_PRESS
            si[I_ALARM_P] = tick
            st |= ST_ALARM_P
            sf[F_R1] += cal[K_DP1]
            sf[F_R2] += cal[K_DP2]
        if first != 0:
            si[I_FIRST] = first
            si[I_MODE] = MODE_OTHER
            sf[F_S1] = zero
            sf[F_SV] = zero
            sf[F_SPR] = zero
    return st


@nb.njit(**_CORE)
def _init_reference(sf, si, cal, cali, pm, tm):
    """Average one half-frame's projected mean into the initial reference; enough of them end MODE_INIT."""
    n = si[I_N_INIT] + 1
    si[I_N_INIT] = n
    inv = cal[K_INV_N + n]  # the running mean's 1 / n (n <= n_init <= 2 HALF_MAX)
    sf[F_R1] += (cal[K_W11] * pm + cal[K_W12] * tm - sf[F_R1]) * inv
    sf[F_R2] += (cal[K_W21] * pm + cal[K_W22] * tm - sf[F_R2]) * inv
    if n >= cali[KI_N_INIT]:
        si[I_MODE] = MODE_HEALTHY


@nb.njit(**_CORE)
def _track(sf, cal, z1, z2):
    """Move the reference toward the current frame (run-referenced mode), by at most ALPHA * RCLIP."""
    a = cal[K_ALPHA]
    if a > sf.dtype.type(0.0):
        c = cal[K_RCLIP]
        d1 = z1 - sf[F_R1]
        d2 = z2 - sf[F_R2]
        d1 = c if d1 > c else (-c if d1 < -c else d1)
        d2 = c if d2 > c else (-c if d2 < -c else d2)
        sf[F_R1] += a * d1
        sf[F_R2] += a * d2


# ---- single-run drivers (the batch loops over runs are simbench's: eval_lda) ----


@nb.njit(**_CORE)
def run_one(cal, cali, ical, y1, y2, theta, tick0, sf, si, ist):
    """Step one run's samples through the input check and the detector (states re-initialised here)."""
    init(sf, si, cal, cali)
    IC.reset(ist)
    dt = sf.dtype.type
    for k in range(y1.shape[0]):
        step(sf, si, cal, cali, ist, ical, dt(y1[k]), dt(y2[k]), dt(theta[k]), tick0 + k)
    return 0


@nb.njit(**_CORE)
def halves_one(cal, cali, hp, ht, hn, n_per_half, tick0, sf, si):
    """The classifier over precomputed half-frame means of one run (threshold sweeps: no per-sample work):
    hp, ht, hn [H] = the halves' means of (y1 - x0p), (theta - x0t), (y2 - N_SET), each over n_per_half samples;
    half h ends at tick tick0 + (h + 1) * HALF - 1. The same _close_half / frame code as step."""
    init(sf, si, cal, cali)
    dt = sf.dtype.type
    half = si[I_HALFN]
    si[I_STARTED] = 1
    si[I_HALF_END] = tick0 + half
    cnt = dt(n_per_half)
    for h in range(hp.shape[0]):
        sf[F_SP_CUR] = dt(hp[h]) * cnt
        sf[F_ST_CUR] = dt(ht[h]) * cnt
        sf[F_SN_CUR] = dt(hn[h]) * cnt
        si[I_N_CUR] = n_per_half
        tick = tick0 + (h + 1) * half - 1
        si[I_LAST_TICK] = tick
        _close_half(sf, si, cal, cali, tick)
    return 0


# ---- telemetry: what the host records of this block ----
TELEMETRY = ("projection", "projection_2", "cusum_fault", "h_valve", "cusum_isolate_valve", "cusum_isolate_pressure",
             "h_isolate")  # fmt: skip (per frame mean; DECISIONS per sample)
DECISIONS = ("lda_valve", "lda_pressure")


@nb.njit(**_CORE)
def telemetry(out, i0, sf, cal):
    """Write len(TELEMETRY) values into out[i0:]: the last frame mean's projection (z1, z2), the stage-1 CUSUM and
    the threshold that names the valve fault, the two isolation CUSUMs and their threshold."""
    out[i0] = sf[F_Z1]
    out[i0 + 1] = sf[F_Z2]
    out[i0 + 2] = sf[F_S1]
    out[i0 + 3] = cal[K_HV]
    out[i0 + 4] = sf[F_SV]
    out[i0 + 5] = sf[F_SPR]
    out[i0 + 6] = cal[K_H2]
    return 0


@nb.njit(**_CORE)
def decisions(out, i0, si):
    """Write len(DECISIONS) values into out[i0:]: 1.0 once the valve / pressure fault has been alarmed, else 0.0."""
    out[i0] = 1.0 if si[I_ALARM_V] >= 0 else 0.0
    out[i0 + 1] = 1.0 if si[I_ALARM_P] >= 0 else 0.0
    return 0


def alarmed(si) -> tuple[bool, bool]:
    """(valve alarmed, pressure alarmed) of this run (host side)."""
    return bool(si[I_ALARM_V] >= 0), bool(si[I_ALARM_P] >= 0)


@nb.njit(**_CORE)
def learned(sf, si, cal, cali, out):
    """Copy the run's healthy reference into out[NL]: the live reference minus the shift of the fault named first
    (after a first alarm the reference follows the faulty level, so this is the drift-corrected healthy level).
    L_VALID = 1 in run-referenced mode once the reference has been used for N_LEARN frames."""
    z = sf.dtype.type(0.0)
    r1 = sf[F_R1]
    r2 = sf[F_R2]
    if si[I_FIRST] == FAULT_VALVE:
        r1 -= cal[K_DV1]
        r2 -= cal[K_DV2]
    elif si[I_FIRST] == FAULT_PRESS:
        r1 -= cal[K_DP1]
        r2 -= cal[K_DP2]
    out[L_R1] = r1
    out[L_R2] = r2
    ok = cal[K_ALPHA] > z and si[I_MODE] != MODE_INIT and si[I_N_FRAMES] >= cali[KI_N_LEARN]
    out[L_VALID] = sf.dtype.type(1.0) if ok else z
    return 0


@nb.njit(**_CORE)
def reset_learned(sf, si, cal, cali, vals):
    """init(), then, if vals[L_VALID] is set, start from the learned healthy reference instead of learning one
    from the first half-frame. A fault present from key-on is then a deviation from what this engine learned
    (without it the run's first 0.25 s would take the fault as the reference). vals is read before the reset."""
    r1 = vals[L_R1]
    r2 = vals[L_R2]
    valid = vals[L_VALID]
    init(sf, si, cal, cali)
    zm = Z_MAX  # a healthy reference is the z of accepted input (|z| <= z_max); anything else (NaN too) starts cold
    if valid > sf.dtype.type(0.5) and cal[K_ALPHA] > sf.dtype.type(0.0) and -zm <= r1 <= zm and -zm <= r2 <= zm:
        sf[F_R1] = r1
        sf[F_R2] = r2
        si[I_MODE] = MODE_HEALTHY
    return 0


def make_cal_i(half: int | None = None, min_half: int | None = None, n_init: int | None = None,
               hold: int | None = None) -> np.ndarray:
    """The integer constant array (CALIB_I, int64): the given values (a calibration file's detector block, see
    lda_cal.cal_int), else the calibration table's (section "lda"; half = hop_ms / frames.sensor_period_ms).
    Raises ConfigError naming the entries out of their declared range."""
    from idlemon.firmware.core.errors import ConfigError

    t = CAL.TABLE["lda"]
    if half is None:
        half = int(t["hop_ms"].value) // int(CAL.value("frames", "sensor_period_ms"))
    cali = np.zeros(NCI, dtype=np.int64)
    cali[KI_HALF] = half
    cali[KI_MIN_HALF] = int(t["min_half"].value) if min_half is None else min_half
    cali[KI_N_INIT] = int(t["n_init"].value) if n_init is None else n_init
    cali[KI_HOLD] = int(t["hold"].value) if hold is None else hold
    cali[KI_N_LEARN] = int(t["learn_min_frames"].value)
    bad = CALIB_I.out_of_range(cali)
    if bad:
        raise ConfigError("lda_cal", "detector integer constants out of range: " + ", ".join(bad))
    return cali


def new_state(dtype=np.float64):
    """Preallocated state arrays (float state of the arithmetic's dtype, int64 counters), not yet initialised."""
    return np.zeros(NF, dtype=dtype), np.zeros(NI, dtype=np.int64)
