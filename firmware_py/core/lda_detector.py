"""Data-driven FDI core (paper section 4): frame means, LDA projection, two-stage CUSUM classifier.

One block with ``init`` / ``step`` / ``reset`` over explicit state and a constant calibration array, jitted with
numba (``cache=True``). The host calls :func:`step` once per received sensor frame (5 ms sample) with
y1 [kPa], y2 [rpm], theta_cmd [%] and the sample's tick count; decisions come back as status bits and in the
state (alarm ticks). No allocation, I/O, clock or exception inside. Bad input (NaN, inf, out of range, a tick
that does not advance) is rejected by the shared ``input_check`` block and only counted here; skipped ticks are
counted and end the half-frames they fall in.

Frames (paper 4.1): 0.5 s frames with 0.25 s increments = two half-frames of ``HALF`` samples. The block keeps
the running sums of the current and the previous half-frame only; when a half-frame closes (its last tick,
``tick % HALF == HALF - 1``, or a later tick arrives) the frame mean is (sum_prev + sum_cur) / (n_prev + n_cur),
then the current half becomes the previous one. Half-frames are aligned on ``tick // HALF``. A frame is used only
if both halves hold at least ``MIN_HALF`` valid samples. Sums are kept of the values minus the calibration's
centre (x0), so that float32 keeps its resolution (and a fixed-point port its range).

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
  l(e; a, b) = clip((2 e - a - b) / (b - a), -LCLIP, LCLIP)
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
(|z| < 100 in any valid input range); the CUSUMs are in normalised LLR units (about one frame of evidence per
unit), unbounded while a fault lasts but only compared with H (a fixed-point port saturates them at H + LCLIP).
Works in float32 or float64: the state arrays' dtype is the arithmetic's dtype
(cal must have the same dtype; see lda_cal.cal_array).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import input_check as IC

# ---- calibration array layout (all scaled values; built by lda_cal.cal_array) ----
K_HALF = 0  # samples per half-frame (0.25 s / 5 ms = 50)
K_MIN_HALF = 1  # minimum valid samples in each half of a frame
K_X0_P = 2  # centre of the features: y1 [kPa]
K_X0_T = 3  # theta_cmd [%]
K_W11 = 4  # z1 = W11 (y1 - x0p) + W12 (theta - x0t)   [1/kPa, 1/%]
K_W12 = 5
K_W21 = 6  # z2 = W21 (y1 - x0p) + W22 (theta - x0t)
K_W22 = 7
K_ALPHA = 8  # reference adaptation gain per frame (0 = fixed reference, the paper's classifier)
K_RCLIP = 9  # largest reference innovation per frame [z units]
K_N_INIT = 10  # half-frames averaged into the initial reference (run-referenced mode)
K_RH1 = 11  # healthy class mean on z1, z2 (the fixed reference)
K_RH2 = 12
K_DV1 = 13  # class means relative to healthy on z1: valve, pressure, both
K_DP1 = 14
K_DB1 = 15
K_DV2 = 16  # ... and on z2
K_DP2 = 17
K_DB2 = 18
K_HV = 19  # stage-1 threshold for naming the valve fault (healthy vs non-healthy CUSUM)
K_H2 = 20  # stage-2 threshold (valve vs pressure)
K_HP = 21  # stage-1 threshold for naming the pressure fault
K_LCLIP = 22  # clip of the normalised per-frame LLR
K_N_SET = 23  # idle speed set point [rpm] (speed gate)
K_N_GATE = 24  # speed gate below the set point [rpm] (0 = no speed gate)
K_HOLD = 25  # frames also skipped after the last gated frame (the transient's tail)
K_N_GATE_HI = 26  # speed gate above the set point [rpm]
NCAL = 27

# ---- float state layout ----
F_SP_CUR = 0  # sum of (y1 - x0p) over the current half-frame
F_ST_CUR = 1  # sum of (theta - x0t)
F_SN_CUR = 2  # sum of (y2 - N_SET)
F_SP_PREV = 3  # the same over the previous half-frame
F_ST_PREV = 4
F_SN_PREV = 5
F_Z1 = 6  # projection of the last frame
F_Z2 = 7
F_R1 = 8  # reference on z1, z2
F_R2 = 9
F_S1 = 10  # stage-1 CUSUM (stage 3 after a first fault)
F_SV = 11  # stage-2 CUSUMs
F_SPR = 12
F_NM = 13  # last frame's mean speed - N_SET [rpm]
NF = 16

# ---- int state layout ----
I_STARTED = 0  # 1 once a first sample was accepted
I_LAST_TICK = 1  # tick of the last accepted sample
I_HALF_END = 2  # first tick after the current half-frame
I_N_CUR = 3  # valid samples in the current half
I_N_PREV = 4  # valid samples in the previous half
I_MODE = 5  # MODE_*
I_N_INIT = 6  # half-frames averaged into the initial reference so far
I_FIRST = 7  # first fault named: 0 none, FAULT_VALVE, FAULT_PRESS
I_ALARM_V = 8  # tick of the valve alarm (-1 = none)
I_ALARM_P = 9  # tick of the pressure alarm (-1 = none)
I_DETECT = 10  # tick of the last stage-1 detection (-1 = none)
I_N_FRAMES = 11  # frames emitted
I_N_REJECT = 12  # samples the input check rejected (NaN, inf, out of range, tick not advancing)
I_N_MISSED = 13  # ticks missing between accepted samples (the input check counts them by class too)
I_N_SHORT = 14  # frames dropped for too few valid samples
I_N_GATED = 15  # frames skipped by the speed gate
I_HALFN = 16  # samples per half-frame (int copy of K_HALF, set by init)
I_HOLD = 17  # frames still to skip after a transient
NI = 18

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
L_VALID = 2  # 1.0: the reference was learned (run-referenced mode, >= N_LEARN frames after the start); else 0.0
NL = 3
N_LEARN = int(CAL.value("lda", "learn_min_frames"))  # frames a reference must have been in use to be kept

# status bits returned by step
ST_FRAME = 1  # a frame mean was computed
ST_REJECT = 2  # this sample was rejected
ST_GAP = 4  # ticks were missing before this sample
ST_ALARM_V = 8  # valve alarm raised at this sample
ST_ALARM_P = 16  # pressure alarm raised at this sample
ST_SHORT = 32  # a frame was dropped (too few valid samples)


@nb.njit(**_CORE)
def init(sf, si, cal):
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
    si[I_HALFN] = np.int64(cal[K_HALF])
    if cal[K_ALPHA] > z and cal[K_N_INIT] > z:
        si[I_MODE] = MODE_INIT
    else:
        si[I_MODE] = MODE_HEALTHY
        sf[F_R1] = cal[K_RH1]
        sf[F_R2] = cal[K_RH2]
    return 0


@nb.njit(**_CORE)
def reset(sf, si, cal):
    """Forget the run (a new driving cycle): the same as init."""
    return init(sf, si, cal)


@nb.njit(**_CORE)
def nllr(e, a, b, clip):
    """Normalised equal-variance Gaussian LLR of level b against level a, clipped to [-clip, clip]."""
    v = (e + e - a - b) / (b - a)
    if v > clip:
        return clip
    if v < -clip:
        return -clip
    return v


@nb.njit(**_CORE)
def _close_half(sf, si, cal, tick):
    """Close the current half-frame: emit a frame from prev + cur if both are full enough, then rotate."""
    st = 0
    n_prev = si[I_N_PREV]
    n_cur = si[I_N_CUR]
    if n_prev > 0 or n_cur > 0:
        mh = cal[K_MIN_HALF]
        if n_prev >= mh and n_cur >= mh:
            n = sf.dtype.type(n_prev + n_cur)
            pm = (sf[F_SP_PREV] + sf[F_SP_CUR]) / n
            tm = (sf[F_ST_PREV] + sf[F_ST_CUR]) / n
            nm = (sf[F_SN_PREV] + sf[F_SN_CUR]) / n
            st |= ST_FRAME | frame(sf, si, cal, pm, tm, nm, tick)
        elif n_prev > 0:
            si[I_N_SHORT] += 1
            st |= ST_SHORT
    if si[I_MODE] == MODE_INIT and n_cur >= cal[K_MIN_HALF]:
        _init_reference(sf, si, cal, sf[F_SP_CUR] / sf.dtype.type(n_cur), sf[F_ST_CUR] / sf.dtype.type(n_cur))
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
def step_checked(sf, si, cal, y1, y2, theta, tick, in_status):
    """One sensor frame already checked by input_check (in_status its status): y1 [kPa], y2 [rpm],
    theta_cmd [%], tick (5 ms count). A rejected sample changes nothing but a counter. Returns ST_* bits."""
    if not IC.accepted(in_status):
        si[I_N_REJECT] += 1
        return ST_REJECT
    st = 0
    if si[I_STARTED] == 1:
        if tick > si[I_LAST_TICK] + 1:
            si[I_N_MISSED] += tick - si[I_LAST_TICK] - 1
            st |= ST_GAP
    else:
        si[I_STARTED] = 1
        si[I_HALF_END] = (tick // si[I_HALFN] + 1) * si[I_HALFN]
    si[I_LAST_TICK] = tick
    # half-frames that ended without their last tick (missing or rejected samples)
    while tick >= si[I_HALF_END]:
        st |= _close_half(sf, si, cal, tick)
        if tick >= si[I_HALF_END]:  # a whole half-frame (or more) is missing: restart the frame
            si[I_N_PREV] = 0
            si[I_HALF_END] = (tick // si[I_HALFN] + 1) * si[I_HALFN]
    sf[F_SP_CUR] += y1 - cal[K_X0_P]
    sf[F_ST_CUR] += theta - cal[K_X0_T]
    sf[F_SN_CUR] += y2 - cal[K_N_SET]
    si[I_N_CUR] += 1
    if tick == si[I_HALF_END] - 1:
        st |= _close_half(sf, si, cal, tick)
    return st


@nb.njit(**_CORE)
def step(sf, si, cal, ist, ical, y1, y2, theta, tick):
    """input_check.step (its state ist, constants ical) then step_checked: for a host running this detector
    alone. A host running both detectors checks each sample once and calls step_checked."""
    return step_checked(sf, si, cal, y1, y2, theta, tick, IC.step(ist, ical, y1, y2, theta, tick))


@nb.njit(**_CORE)
def frame(sf, si, cal, pm, tm, nm, tick):
    """One frame mean (centred y1, centred theta, speed - N_SET): the classifier. Returns alarm status bits."""
    st = 0
    si[I_N_FRAMES] += 1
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
            si[I_N_GATED] += 1
            si[I_HOLD] = np.int64(cal[K_HOLD])
            return st
        if si[I_HOLD] > 0:
            si[I_HOLD] -= 1
            si[I_N_GATED] += 1
            return st
    clip = cal[K_LCLIP]
    e1 = z1 - sf[F_R1]
    if mode == MODE_OTHER:
        if si[I_FIRST] == FAULT_VALVE:
            b = cal[K_DB1] - cal[K_DV1]
            h = cal[K_HP]
        else:
            b = cal[K_DB1] - cal[K_DP1]
            h = cal[K_HV]
        s1 = sf[F_S1] + nllr(e1, zero, b, clip)
        if s1 < zero:
            s1 = zero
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
    s1 = sf[F_S1] + nllr(e1, zero, cal[K_DV1], clip)
    if s1 < zero:
        s1 = zero
    sf[F_S1] = s1
    if s1 > zero:
        l2 = nllr(e1, cal[K_DV1], cal[K_DP1], clip)
        sv = sf[F_SV] - l2
        sp = sf[F_SPR] + l2
        sf[F_SV] = sv if sv > zero else zero
        sf[F_SPR] = sp if sp > zero else zero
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
def _init_reference(sf, si, cal, pm, tm):
    """Average one half-frame's projected mean into the initial reference; enough of them end MODE_INIT."""
    n = si[I_N_INIT] + 1
    si[I_N_INIT] = n
    fn = sf.dtype.type(n)
    sf[F_R1] += (cal[K_W11] * pm + cal[K_W12] * tm - sf[F_R1]) / fn
    sf[F_R2] += (cal[K_W21] * pm + cal[K_W22] * tm - sf[F_R2]) / fn
    if fn >= cal[K_N_INIT]:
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
def run_one(cal, ical, y1, y2, theta, tick0, sf, si, ist):
    """Step one run's samples through the input check and the detector (states re-initialised here)."""
    init(sf, si, cal)
    IC.reset(ist)
    dt = sf.dtype.type
    for k in range(y1.shape[0]):
        step(sf, si, cal, ist, ical, dt(y1[k]), dt(y2[k]), dt(theta[k]), tick0 + k)
    return 0


@nb.njit(**_CORE)
def halves_one(cal, hp, ht, hn, n_per_half, tick0, sf, si):
    """The classifier over precomputed half-frame means of one run (threshold sweeps: no per-sample work):
    hp, ht, hn [H] = the halves' means of (y1 - x0p), (theta - x0t), (y2 - N_SET), each over n_per_half samples;
    half h ends at tick tick0 + (h + 1) * HALF - 1. The same _close_half / frame code as step."""
    init(sf, si, cal)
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
        _close_half(sf, si, cal, tick)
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
def learned(sf, si, cal, out):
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
    ok = cal[K_ALPHA] > z and si[I_MODE] != MODE_INIT and si[I_N_FRAMES] >= N_LEARN
    out[L_VALID] = sf.dtype.type(1.0) if ok else z
    return 0


@nb.njit(**_CORE)
def reset_learned(sf, si, cal, vals):
    """init(), then, if vals[L_VALID] is set, start from the learned healthy reference instead of learning one
    from the first half-frame. A fault present from key-on is then a deviation from what this engine learned
    (without it the run's first 0.25 s would take the fault as the reference). vals is read before the reset."""
    r1 = vals[L_R1]
    r2 = vals[L_R2]
    valid = vals[L_VALID]
    init(sf, si, cal)
    if valid > sf.dtype.type(0.5) and cal[K_ALPHA] > sf.dtype.type(0.0):
        sf[F_R1] = r1
        sf[F_R2] = r2
        si[I_MODE] = MODE_HEALTHY
    return 0


def new_state(dtype=np.float64):
    """Preallocated state arrays (float state of the arithmetic's dtype, int64 counters), not yet initialised."""
    return np.zeros(NF, dtype=dtype), np.zeros(NI, dtype=np.int64)
