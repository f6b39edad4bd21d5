"""Fault estimator: the valve bias [% opening] and the MAP sensor bias [kPa] estimated frame by frame, with decisions.

``step(st, ist, cal, cali, y1, y2, theta_cmd, tick) -> decision bits`` is the one entry (the same bits as model_fdi:
D_VALVE, D_VALVE_LOW, D_PRESS, D_REJECTED, D_HOLD, D_SUSP). y1 = measured MAP [kPa], y2 = measured speed [rpm],
theta_cmd = commanded IAC opening [%], tick = 5 ms frame counter. ``st`` (float32 or float64, ``STATE``), ``ist``
(int64, ``ISTATE``), ``cal`` (the float type, ``CALIB``): flat arrays declared entry by entry below (name, type,
unit, worst-case range with the saturation that enforces it). Derived constants (observer gains, the GLR's weight
vector and templates) are computed once by ``make_cal``; a frame does multiplies, adds, one square root (the valve
flow) and no division, allocation or exception.

With the load torque unknown, (theta_cmd, MAP, speed) carry one analytical redundancy, the manifold equation
(manifold.py): it does not contain the torque, so a load never enters the estimates except through model error.
Both faults enter that one equation, so they cannot be told apart by structure; they are by their dynamics:

  x = (pm, fv): manifold pressure and valve bias, y = pm + fp. The observer runs the nonlinear manifold equation
  with the opening theta_cmd + fv_hat, the learned flow factor and an output injection l1 on the innovation
  e = y1 - fp_hat - pm_hat; the valve bias is a slowly varying state, fv_hat += l2 Ts e. (l1, l2) put the
  linearised loop's double pole at -omega.
  A MAP bias appears in e in one frame in full; a valve bias cannot (it acts through the manifold, tau ~ 0.13 s).
  1. jump test: a one-frame step of e above jump_gate with quiet frames around it (the one-frame steps before
     it and the two after add up to less than jump_quiet of it: a valve ramp moves them too) -> fp_hat takes it
     (decided two frames after it);
  2. step GLR for the smaller steps: over a window of glr_pre + glr_post frames, the least-squares estimate of a
     MAP step at the window's onset with a constant, a slope and the valve-onset template as nuisances:
     A_p = sum w[j] e[j] with a weight vector fixed at make_cal; |A_p| > glr_z standard deviations and a fit
     that leaves no more than noise (a misaligned valve onset leaves its ramp) -> fp_hat += A_p (the window and
     the observer states corrected by the step's response);
  3. what is left of a lasting innovation is taken by fv_hat: the valve bias.
  While healthy and enabled, fv_hat is transferred slowly (tau_g) into the flow factor (an engine's own slow
  drift); the transfer stops while a valve CUSUM statistic is above zero, so a fault stays in fv_hat.
Decisions: two CUSUMs on fv_hat (more air D_VALVE / less air D_VALVE_LOW, alternatives +/- v_alt) and two on
fp_hat (D_PRESS, alternatives +/- p_alt). The valve tests are suspended during load transients (the torque
estimate off its slow mean, or the speed off the set point). The estimates themselves are the reported
magnitudes (``estimates``). docs/estimator.md has the design, the arithmetic and the measurements.

Bad input: rejected frames change nothing but their counter (input_check); after skipped ticks the observer
re-anchors the speed and holds the tests for n_hold frames and the GLR for a full window; a gap above gap_reset
restarts the observer (warm-up) and keeps the estimates and the CUSUM statistics.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import cusum, manifold, uio
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core.csem import fconst
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout

_E = CAL.TABLE["estimator"]
N_PRE = int(_E["glr_pre"].value)
N_POST = int(_E["glr_post"].value)
N_WIN = N_PRE + N_POST
if N_WIN % 4 or N_PRE < 2 or N_POST < 2:
    raise ValueError(f"estimator.glr_pre + glr_post must be a multiple of 4 (the GLR sums four ways), got {N_WIN}")
_KPA = 1000.0  # a bound no kPa quantity of this block reaches

# ---- calibration (float) ----
CALIB = Layout("fault estimator calibration")
# the input check's constants first (input_check.CALIB, offsets 0 .. input_check.NC - 1)
for _e in IC.CALIB.entries:
    CALIB.add("ic_" + _e.name, _e.ctype, _e.unit, _e.lo, _e.hi, "input check: " + _e.doc)
K_MF = CALIB.size  # the manifold model's constants (manifold.NC, manifold.fill)
for _i in range(manifold.NC):
    CALIB.add(f"mf_{_i}", "f", "-", -1e4, 1e4, "manifold model constant (manifold.py, C_* order)")
K_P0 = CALIB.add("p0", "f", "kPa", 0.0, 100.0, "nominal manifold pressure")
K_N0 = CALIB.add("n0", "f", "rpm", 0.0, 2000.0, "set-point speed")
K_TH0 = CALIB.add("th0", "f", "%", 0.0, 15.0, "nominal IAC opening")
K_TS = CALIB.add("ts", "f", "s", 0.001, 0.1, "frame period")
K_L1 = CALIB.add("l1", "f", "1/s", 0.0, 100.0, "observer output injection on the innovation")
K_L2TS = CALIB.add("l2ts", "f", "%/kPa", 0.0, 1.0, "valve-bias gain per frame, l2 Ts")
K_A21 = CALIB.add("a21", "f", "rpm/(s*kPa)", 0.0, 1e4, "torque estimate: pressure -> speed rate")
K_A22 = CALIB.add("a22", "f", "1/s", -10.0, 0.0, "torque estimate: speed pole")
K_INV_E = CALIB.add("inv_e", "f", "Nm*s/rpm", -1.0, 0.0, "torque estimate: 1 / e")
K_INV_TS = CALIB.add("inv_ts", "f", "1/s", 10.0, 1000.0, "1 / Ts")
K_BAL_RATE = CALIB.add("bal_rate", "f", "1/s", 0.0, 1000.0,
                       "key-on flow balance: 1 / (n_gend Ts), its ends' pressure sums to a sum of rates")
K_INV_GEND = CALIB.add("inv_gend", "f", "-", 0.0, 1.0, "key-on flow balance: 1 / n_gend")
K_GATE = CALIB.add("jump_gate", "f", "kPa", 0.0, 10.0, "jump test: one-frame step")
K_AFTER = CALIB.add("jump_quiet", "f", "-", 0.0, 1.0, "jump test: the steps before and after, share of it")
K_GLR_THR2 = CALIB.add("glr_thr2", "f", "kPa^2", 0.0, 100.0, "step GLR: (glr_z * sd of the step estimate)^2")
K_FIT = CALIB.add("glr_fit", "f", "kPa^2", 0.0, 100.0, "step GLR: largest residual sum of squares of the fit")
K_INV_L = CALIB.add("inv_l", "f", "-", 0.0, 1.0, "1 / window length")
K_INV_L2 = CALIB.add("inv_l2", "f", "-", 0.0, 1.0, "1 / (window length - 2)")
K_INV_TP012 = CALIB.add("inv_tp012", "f", "-", 0.0, 1.0, "1 / (tp_0 + tp_1 + tp_2): jump size from three innovations")
K_INV_QTP = CALIB.add("inv_q_tp", "f", "-", 0.0, 1000.0, "1 / energy of the step template about the window mean")
K_MSTP = CALIB.add("m_stp", "f", "-", 0.0, 1.0, "mean of the step template over the whole window")
K_INV_PRE = CALIB.add("inv_pre", "f", "-", 0.0, 1.0, "1 / glr_pre")
K_INV_POST = CALIB.add("inv_post", "f", "-", 0.0, 1.0, "1 / glr_post")
K_INV_TPM = CALIB.add("inv_tpm", "f", "-", 0.0, 2.0, "1 / mean of the step template over glr_post frames")
K_DMEAN = CALIB.add("glr_dmean", "f", "-", 0.0, 10.0, "step GLR: largest share of disagreement of the means")
K_CPOST = CALIB.add("c_post", "f", "frames", 0.0, 1000.0, "(glr_post - 1) / 2: centre of the window after the onset")
K_SLOPE_W = CALIB.add("slope_w", "f", "1/frame", 0.0, 1.0,
                      "(glr_post - 1) / sum (i - c_post)^2: least-squares change over the window after the onset")
K_TPD = CALIB.add("tpl_drop", "f", "-", -1.0, 1.0, "tp_last - tp_0: the step template's own change over it")
K_GLR_SLOPE = CALIB.add("glr_slope", "f", "-", 0.0, 10.0, "step GLR: largest change after the onset, share of the step")
K_RFV2 = CALIB.add("rfv2", "f", "%/kPa", -1.0, 1.0, "valve estimate after 2 frames of a unit MAP step")
K_RPM2 = CALIB.add("rpm2", "f", "-", -1.0, 2.0, "pressure estimate after 2 frames of a unit MAP step")
K_RFVW = CALIB.add("rfvw", "f", "%/kPa", -1.0, 1.0, "valve estimate after glr_post - 1 frames of a unit MAP step")
K_RPMW = CALIB.add("rpmw", "f", "-", -1.0, 2.0, "pressure estimate after glr_post - 1 frames of a unit MAP step")
K_ALPHA_G = CALIB.add("alpha_g", "f", "-", 0.0, 1.0, "per-frame share of fv_hat moved into the flow factor")
K_KGV = CALIB.add("kgv", "f", "1/%", 0.0, 10.0, "flow factor per % of valve opening at the nominal point")
K_ALPHA_TE = CALIB.add("alpha_te", "f", "-", 0.0, 1.0, "enable: torque low-pass factor")
K_ALPHA_TS = CALIB.add("alpha_ts", "f", "-", 0.0, 1.0, "enable: torque slow-mean factor")
K_T_GATE = CALIB.add("en_torque", "f", "Nm", 0.0, 100.0, "enable: torque off its slow mean")
K_N_GATE = CALIB.add("en_speed", "f", "rpm", 0.0, 1000.0, "enable: speed off the set point")
K_FV_MAX = CALIB.add("fv_max", "f", "%", 0.0, 15.0, "valve bias estimate saturation")
K_FP_MAX = CALIB.add("fp_max", "f", "kPa", 0.0, 100.0, "MAP bias estimate saturation")
K_COLD = CALIB.add("keyon_cold", "f", "-", 0.0, 0.5, "key-on check: an engine's own flow factor change, cold/warm")
K_REL = CALIB.add("keyon_rel", "f", "-", 0.0, 1.0, "key-on check: the learned fault estimates' error, a share of each")
K_CV = CALIB.size  # four CUSUMs (cusum.CALIB each): valve up, valve low, pressure up, pressure low
for _t in ("cv", "cvl", "cp", "cpl"):
    for _e in cusum.CALIB.entries:
        CALIB.add(f"{_t}_{_e.name}", _e.ctype, _e.unit, _e.lo, _e.hi, f"CUSUM {_t}: {_e.doc} (cusum.py)")
K_CVL = K_CV + cusum.NC
K_CP = K_CVL + cusum.NC
K_CPL = K_CP + cusum.NC
K_W = CALIB.size  # the step GLR's weight vector, oldest frame first
for _j in range(N_WIN):
    CALIB.add(f"w_{_j}", "f", "-", -10.0, 10.0, f"step GLR weight of window frame {_j}")
K_TP = CALIB.size  # the innovation's response to a unit MAP step, frames 0 .. glr_post - 1 from the onset
for _j in range(N_POST):
    CALIB.add(f"tp_{_j}", "f", "-", -2.0, 2.0, f"innovation {_j} frames after a unit MAP step")
NC = CALIB.size

# ---- integer calibration layout (int64 here, int32_t in a port): frame counts ----
CALIB_I = Layout("fault estimator integer calibration")
KI_N_GCAL = CALIB_I.add("n_gcal", "i32", "frame", 2, 10000, "key-on flow-balance frames")
KI_N_GEND = CALIB_I.add("n_gend", "i32", "frame", 1, 5000, "key-on flow balance: frames averaged at each end")
KI_N_WARM = CALIB_I.add("n_warm", "i32", "frame", 1, 10000, "warm-up frames")
KI_N_HOLD = CALIB_I.add("n_hold", "i32", "frame", 0, 10000, "hold after a short gap")
KI_GAP_RESET = CALIB_I.add("gap_reset", "i32", "frame", 1, 1000000, "gap that restarts the observer")
KI_N_SUSP = CALIB_I.add("n_susp", "i32", "frame", 0, 100000, "enable: hold after a transient")
KI_N_LEARN = CALIB_I.add("n_learn", "i32", "frame", 0, 10000000, "learned values: frames tested while healthy")
NCI = CALIB_I.size

# ---- float state ----
STATE = Layout("fault estimator state")
for _e in ("y1", "y2", "th"):
    STATE.add("in_" + _e, "f", "-", -math.inf, math.inf,
              "the last frame's input as received, in the float type (rejected ones too: NaN possible)")
F_PM = STATE.add("pm_hat", "f", "kPa", -40.0, 105.0,
                 "manifold pressure estimate (deviation) for this tick; clamped (accepted MAP - bias range)")
F_FV = STATE.add("fv_hat", "f", "%", -15.0, 15.0, "valve bias estimate; clamped to +/-fv_max")
F_FP = STATE.add("fp_hat", "f", "kPa", -100.0, 100.0, "MAP bias estimate; clamped to +/-fp_max")
F_G = STATE.add("gdev", "f", "-", -0.5, 0.5, "flow factor - 1 of the manifold model; clamped")
F_E = STATE.add("e", "f", "kPa", -_KPA, _KPA, "innovation y1 - fp_hat - pm_hat of this frame; clamped to +/-50")
F_ER = STATE.add("e_raw", "f", "kPa", -_KPA, _KPA, "y1 - pm_hat (before the MAP bias) of the last frame")
F_RJ1 = STATE.add("rj1", "f", "kPa", -_KPA, _KPA, "one-frame step of e_raw, last frame")
F_RJ2 = STATE.add("rj2", "f", "kPa", -_KPA, _KPA, "... the frame before")
F_RJ3 = STATE.add("rj3", "f", "kPa", -_KPA, _KPA, "... and the one before that")
F_AP = STATE.add("a_p", "f", "kPa", -_KPA, _KPA, "step GLR: this frame's MAP step estimate")
F_PCP = STATE.add("pc_prev", "f", "kPa", -150.0, 150.0, "last frame's corrected pressure (y1 - fp_hat, deviation)")
F_NP = STATE.add("n_prev", "f", "rpm", -2000.0, 2000.0, "last frame's speed deviation")
F_TRAW = STATE.add("t_raw", "f", "Nm", -300.0, 300.0, "torque estimate over the last frame; clamped")
F_TE = STATE.add("t_e", "f", "Nm", -300.0, 300.0, "enable: torque estimate low-passed (tau_te)")
F_TSLOW = STATE.add("t_slow", "f", "Nm", -300.0, 300.0, "enable: its slow mean (tau_ts)")
F_SNUM = STATE.add("s_num", "f", "kPa/s", -1e6, 1e6, "key-on flow balance: sum of the port-flow term")
F_SDEN = STATE.add("s_den", "f", "kPa/s", -1e6, 1e6, "key-on flow balance: sum of the valve-flow term")
F_SP0 = STATE.add("s_p0", "f", "kPa", -1e6, 1e6, "key-on flow balance: pressure summed over its first n_gend frames")
F_SP1 = STATE.add("s_p1", "f", "kPa", -1e6, 1e6, "key-on flow balance: pressure summed over its last n_gend frames")
F_SN = STATE.add("s_n", "f", "kPa/(s*kPa)", -1e6, 1e6, "key-on flow balance: sum of the port-flow term per kPa")
F_LG = STATE.add("lg", "f", "-", -0.5, 0.5, "learned values: the flow factor - 1 at the first valve alarm")
F_RG = STATE.add("rg", "f", "-", -0.5, 0.5, "learned values: the restored flow factor - 1 (key-on check)")
F_RFV = STATE.add("rfv", "f", "%", -15.0, 15.0,
                  "learned values: the restored valve bias (0 once the key-on check found the valve repaired)")
F_RFP = STATE.add("rfp", "f", "kPa", -100.0, 100.0,
                  "learned values: the restored MAP bias (kept for an undecided check)")
F_SDENV = STATE.add("s_denv", "f", "kPa/s", -1e6, 1e6,
                    "key-on flow balance: sum of the valve-flow term at the restored opening theta_cmd + rfv")
F_CV = STATE.size
for _t in ("cv", "cvl", "cp", "cpl"):
    STATE.add(_t, "f", "-", 0.0, 1e9, f"CUSUM statistic {_t}; clamped to [0, smax]")
F_CVL = F_CV + 1
F_CP = F_CV + 2
F_CPL = F_CV + 3
F_BUF = STATE.size  # each frame written twice, at i and i + N_WIN: the window is contiguous from the oldest
for _j in range(2 * N_WIN):
    STATE.add(f"buf_{_j}", "f", "kPa", -50.0, 50.0, "step GLR: innovation ring buffer, mirrored (clamped to +/-50)")
NF = STATE.size

# ---- integer state ----
ISTATE = Layout("fault estimator integer state")
I_IC = 0
for _e in IC.STATE.entries:
    ISTATE.add("ic_" + _e.name, _e.ctype, _e.unit, _e.lo, _e.hi, "input check: " + _e.doc)
I_STARTED = ISTATE.add("started", "i32", "-", 0, 1, "1 once the first accepted frame started the observer")
I_WARM = ISTATE.add("warm", "i32", "frame", 0, 10000, "warm-up frames left (tests held)")
I_GCAL = ISTATE.add("gcal", "i32", "frame", 0, 10000, "key-on flow-balance frames left")
I_HOLD = ISTATE.add("hold", "i32", "frame", 0, 10000, "frames the tests stay held after a gap")
I_GHOLD = ISTATE.add("ghold", "i32", "frame", 0, 10000, "frames the step GLR stays held (window refilling)")
I_IDX = ISTATE.add("idx", "i32", "-", 0, N_WIN - 1, "ring buffer: position of the oldest frame")
I_SUSP = ISTATE.add("susp", "i32", "frame", 0, 1e5, "frames the valve test stays suspended")
I_FIRST_V = ISTATE.add("first_v", "i32", "tick", -1, 2**31 - 1, "tick of the first D_VALVE (-1 = none)")
I_FIRST_VL = ISTATE.add("first_vl", "i32", "tick", -1, 2**31 - 1, "tick of the first D_VALVE_LOW (-1 = none)")
I_FIRST_P = ISTATE.add("first_p", "i32", "tick", -1, 2**31 - 1, "tick of the first D_PRESS (-1 = none)")
I_N_JUMP = ISTATE.add("n_jump", "i32", "-", 0, 2**31 - 1, "MAP steps taken by the jump test; saturating")
I_N_GLR = ISTATE.add("n_glr", "i32", "-", 0, 2**31 - 1, "MAP steps taken by the step GLR; saturating")
I_N_RESTART = ISTATE.add("n_restart", "i32", "-", 0, 2**31 - 1, "observer restarts after a long gap; saturating")
I_N_SUSP = ISTATE.add("n_susp", "i32", "frame", 0, 2**31 - 1, "frames the valve test was suspended; saturating")
I_N_TESTED = ISTATE.add("n_tested", "i32", "frame", 0, 2**31 - 1, "frames the valve test ran; saturating")
I_RESTORED = ISTATE.add("restored", "i32", "-", 0, 3,
                        "learned values: 1 restored, 2 key-on check done, 3 check undecided (tests held), 0 none")
I_LVALID = ISTATE.add("lvalid", "i32", "-", 0, 1, "learned values: the flow factor is worth keeping")
I_LGV = ISTATE.add("lgv", "i32", "-", 0, 1, "learned values: I_LVALID at the first valve alarm")
I_N_KEYON_V = ISTATE.add("n_keyon_v", "i32", "-", 0, 2**31 - 1, "key-on checks that kept the valve bias")
I_N_KEYON_P = ISTATE.add("n_keyon_p", "i32", "-", 0, 2**31 - 1, "key-on checks that found the MAP bias gone")
NI = ISTATE.size

# ---- decision bits (as model_fdi) ----
D_VALVE = 1
D_PRESS = 2
D_REJECTED = 4
D_HOLD = 8
D_VALVE_LOW = 16
D_SUSP = 32

FAULTS = ("valve", "pressure")

# ---- learned values (kept across operation cycles: learned / reset_learned) ----
L_G = 0  # flow factor - 1 learned while healthy (the live one, or the one at the first valve alarm)
L_FV = 1  # valve bias estimate [%] of a cycle with a valve alarm, else 0
L_FP = 2  # MAP bias estimate [kPa] of a cycle with a pressure alarm, else 0
L_VALID = 3  # 1.0: L_G was tested for n_learn frames while healthy (or restored valid); else 0.0
NL = 4


def linear_point() -> dict[str, float]:
    """The nonlinear manifold model's local linear part at the nominal point: pole a [1/s] and valve gain b
    [kPa/(% s)], and the flow factor per % of opening (kgv)."""
    v = CAL.TABLE["uio"]
    g = lambda k: float(v[k].value)  # noqa: E731
    th = g("th0")
    q = th * th + g("thr_b") * th + g("thr_c")
    return {"a": -g("c_port") * g("n0"), "b": g("c_thr") * (2.0 * th + g("thr_b")) / (2.0 * math.sqrt(q)),
            "kgv": (2.0 * th + g("thr_b")) / (2.0 * q), "ts": g("ts")}  # fmt: skip


def gains(omega: float | None = None) -> tuple[float, float]:
    """(l1 [1/s], l2 [%/(kPa s)]) placing the linearised loop's double pole at -omega (l1 >= 0)."""
    lp = linear_point()
    w = float(_E["omega"].value) if omega is None else float(omega)
    return max(0.0, 2.0 * w + lp["a"]), w * w / lp["b"]


def _loop(l1: float, l2: float, n: int, valve: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linearised discrete loop in step()'s order: innovation e[i] and states (pm_hat, fv_hat) after frame i
    for a unit MAP step (valve=False) or a unit valve step (valve=True) at frame 0."""
    lp = linear_point()
    a, b, ts = lp["a"], lp["b"], lp["ts"]
    cp = _zoh(ts * (-a + l1))
    c0 = _zoh(ts * -a)
    pm = fv = x = 0.0  # observer states, true pressure
    e = np.zeros(n)
    rpm = np.zeros(n + 1)
    rfv = np.zeros(n + 1)
    for i in range(n):
        y = x + (0.0 if valve else 1.0)
        e[i] = y - pm
        fv += l2 * ts * e[i]
        pm += ts * cp * (a * pm + b * fv + l1 * e[i])
        if valve:
            x += ts * c0 * (a * x + b)
        rpm[i + 1], rfv[i + 1] = pm, fv
    return e, rpm, rfv


def _zoh(x: float) -> float:
    return 1.0 - x * (0.5 - x / 6.0)


def glr_design(l1: float, l2: float) -> dict:
    """The step GLR's weight vector w (A_p = w . window, oldest frame first), its MAP-step template tp, the
    variance factor ||w||^2 (var A_p = sigma_e^2 ||w||^2 for a white innovation) and the loop's state responses.

    Regressors over the window: the MAP step's innovation response from frame N_PRE, the valve step's response
    from the same frame, a constant and a slope. (Shifted valve templates would make the step unidentifiable:
    two valve onsets of opposite sign one frame apart look like a step. A single valve onset misaligned with
    the window is kept out by the guard on the valve estimate's movement instead.)"""
    tp, rpm, rfv = _loop(l1, l2, N_POST, valve=False)
    tv, _, _ = _loop(l1, l2, N_POST, valve=True)
    j = np.arange(N_WIN)
    step = np.zeros(N_WIN)
    step[N_PRE:] = tp
    valve = np.zeros(N_WIN)
    valve[N_PRE:] = tv
    x = np.column_stack([step, valve, np.ones(N_WIN), (j - 0.5 * (N_WIN - 1)) / N_WIN])
    w = np.linalg.pinv(x)[0]
    return {"w": w, "tp": tp, "var_factor": float(w @ w), "rpm": rpm, "rfv": rfv}


def make_cal(dtype=np.float64, thresholds: dict[str, float] | None = None, fits: dict | None = None,
             omega: float | None = None) -> np.ndarray:  # fmt: skip
    """The constant array. thresholds (fault -> h) and fits (fault -> {alt, sigma}) override the table's."""
    cal = np.zeros(NC, dtype=dtype)
    cal[0:IC.NC] = IC.make_cal(dtype)
    manifold.fill(cal, K_MF, "nonlinear")
    m = uio.model_coefficients()
    ts = m["ts"]
    l1, l2 = gains(omega)
    cal[K_P0], cal[K_N0], cal[K_TH0], cal[K_TS] = m["p0"], m["n0"], m["th0"], ts
    cal[K_L1] = l1
    cal[K_L2TS] = l2 * ts
    cal[K_A21], cal[K_A22], cal[K_INV_E], cal[K_INV_TS] = m["a21"], m["a22"], 1.0 / m["e_t"], 1.0 / ts
    n_gend = _gend()
    cal[K_BAL_RATE] = 1.0 / (n_gend * ts)
    cal[K_INV_GEND] = 1.0 / n_gend
    g = lambda k: float(_E[k].value)  # noqa: E731
    cal[K_GATE], cal[K_AFTER] = g("jump_gate"), g("jump_quiet")
    d = glr_design(l1, l2)
    cal[K_GLR_THR2] = (g("glr_z") * g("sigma_e")) ** 2 * d["var_factor"]
    cal[K_FIT] = (1.0 + g("glr_fit")) * (N_WIN - 2) * g("sigma_e") ** 2
    cal[K_INV_L] = 1.0 / N_WIN
    cal[K_INV_PRE] = 1.0 / N_PRE
    cal[K_INV_POST] = 1.0 / N_POST
    cal[K_INV_TPM] = 1.0 / float(d["tp"].mean())
    cal[K_DMEAN] = g("glr_dmean")
    ii = np.arange(N_POST) - 0.5 * (N_POST - 1)
    cal[K_CPOST] = 0.5 * (N_POST - 1)
    cal[K_SLOPE_W] = (N_POST - 1) / float((ii * ii).sum())
    cal[K_TPD] = d["tp"][-1] - d["tp"][0]
    cal[K_GLR_SLOPE] = g("glr_slope")
    cal[K_INV_L2] = 1.0 / (N_WIN - 2)
    cal[K_INV_TP012] = 1.0 / (d["tp"][0] + d["tp"][1] + d["tp"][2])
    stp = np.zeros(N_WIN)
    stp[N_PRE:] = d["tp"]
    cal[K_INV_QTP] = 1.0 / float(((stp - stp.mean()) ** 2).sum())
    cal[K_MSTP] = float(stp.mean())
    cal[K_RFV2], cal[K_RPM2] = d["rfv"][2], d["rpm"][2]
    cal[K_RFVW], cal[K_RPMW] = d["rfv"][N_POST - 1], d["rpm"][N_POST - 1]
    cal[K_W:K_W + N_WIN] = d["w"]
    cal[K_TP:K_TP + N_POST] = d["tp"]
    cal[K_ALPHA_G] = 1.0 - math.exp(-ts / g("tau_g"))
    cal[K_KGV] = linear_point()["kgv"]
    cal[K_ALPHA_TE] = 1.0 - math.exp(-ts / g("tau_te"))
    cal[K_ALPHA_TS] = 1.0 - math.exp(-ts / g("tau_ts"))
    cal[K_T_GATE], cal[K_N_GATE] = g("en_torque"), g("en_speed")
    cal[K_FV_MAX], cal[K_FP_MAX] = g("fv_max"), g("fp_max")
    cal[K_COLD] = g("keyon_cold")
    cal[K_REL] = g("keyon_rel")
    p = test_params()
    for f, d_ in (fits or {}).items():
        p[f].update(d_)
    for f, h in (thresholds or {}).items():
        p[f]["h"] = float(h)
        if "smax" not in (fits or {}).get(f, {}):
            p[f]["smax"] = 2.0 * float(h) if math.isfinite(h) else 1e9
    for f, k_up, k_lo in (("valve", K_CV, K_CVL), ("pressure", K_CP, K_CPL)):
        q = p[f]
        h = q["h"] if math.isfinite(q["h"]) else cusum.NO_THRESHOLD
        smax = max(q["smax"], h)
        cal[k_up:k_up + cusum.NC] = cusum.make_cal(0.0, q["alt"], q["sigma"], h, smax, dtype)
        cal[k_lo:k_lo + cusum.NC] = cusum.make_cal(0.0, -q["alt"], q["sigma"], h, smax, dtype)
    return cal


def _gend() -> int:
    """n_gend, checked against n_gcal: each end at most half of the balance."""
    n_gcal, n_gend = int(_E["n_gcal"].value), int(_E["n_gend"].value)
    if not 1 <= n_gend <= n_gcal // 2:
        raise ConfigError("estimator.n_gend", f"must be 1 .. n_gcal / 2 = {n_gcal // 2}, got {n_gend}")
    return n_gend


def make_cal_i() -> np.ndarray:
    """Build the integer constant array (CALIB_I, int64) from the calibration table."""
    g = lambda k: float(_E[k].value)  # noqa: E731
    ts = uio.model_coefficients()["ts"]
    cali = np.zeros(NCI, dtype=np.int64)
    cali[KI_N_GCAL], cali[KI_N_WARM], cali[KI_N_HOLD], cali[KI_GAP_RESET] = (
        int(g("n_gcal")), int(g("n_warm")), int(g("n_hold")), int(g("gap_reset")))  # fmt: skip
    cali[KI_N_GEND] = _gend()
    cali[KI_N_SUSP] = math.floor(g("en_hold_s") / ts + 0.5)
    cali[KI_N_LEARN] = math.floor(g("learn_min_s") / ts + 0.5)
    bad = CALIB_I.out_of_range(cali)
    if bad:
        raise ConfigError("estimator", "integer constants out of range: " + ", ".join(bad))
    return cali


def test_params() -> dict[str, dict[str, float]]:
    """The CUSUM parameters per fault from the table: alt, sigma, h, smax (= 2 h)."""
    out = {}
    for f, t in (("valve", "v"), ("pressure", "p")):
        h = float(_E[f"{t}_h"].value)
        out[f] = {"alt": float(_E[f"{t}_alt"].value), "sigma": float(_E[f"{t}_sigma"].value), "h": h,
                  "smax": 2.0 * h}  # fmt: skip
    return out


def make_state(dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    st = np.zeros(NF, dtype=dtype)
    ist = np.zeros(NI, dtype=np.int64)
    reset(st, ist)
    return st, ist


@nb.njit(cache=True)
def reset(st, ist):
    """Power-on: no estimate, counters cleared; the observer starts on the next accepted frame."""
    st[:] = 0
    ist[:] = 0
    IC.reset(ist[I_IC:I_IC + IC.NI])
    ist[I_FIRST_V] = -1
    ist[I_FIRST_VL] = -1
    ist[I_FIRST_P] = -1


@nb.njit(cache=True, inline="always")
def _clamp(x, lim):
    """x limited to [-lim, lim]; a literal lim is taken in x's float type (float32 stays float32)."""
    lm = fconst(lim, x)
    if x > lm:
        return lm
    if x < -lm:
        return -lm
    return x


@nb.njit(cache=True, inline="always")
def _clamp2(x, lo, hi):
    """x limited to [lo, hi] (literals), in x's float type."""
    if x > fconst(hi, x):
        return fconst(hi, x)
    if x < fconst(lo, x):
        return fconst(lo, x)
    return x


@nb.njit(cache=True, inline="always")
def _bits(st, cal):
    d = 0
    if cusum.alarm_at(st, F_CV, cal, K_CV):
        d |= D_VALVE
    if cusum.alarm_at(st, F_CVL, cal, K_CVL):
        d |= D_VALVE_LOW
    if cusum.alarm_at(st, F_CP, cal, K_CP) or cusum.alarm_at(st, F_CPL, cal, K_CPL):
        d |= D_PRESS
    return d


@nb.njit(cache=True, inline="always")
def _sat_inc(ist, i):
    if ist[i] < 2147483647:
        ist[i] += 1


@nb.njit(cache=True)
def step(st, ist, cal, cali, y1, y2, theta_cmd, tick):
    """Process one frame; return the decision bits (module doc)."""
    st[0] = y1
    st[1] = y2
    st[2] = theta_cmd
    y1 = st[0]
    y2 = st[1]
    th = st[2]
    status = IC.step_at(ist, I_IC, cal, 0, y1, y2, th, tick)
    if status > IC.GAP:
        return _bits(st, cal) | D_REJECTED
    p = y1 - cal[K_P0]
    n = y2 - cal[K_N0]
    u = th - cal[K_TH0]
    if ist[I_STARTED] == 0 or ist[I_IC + IC.I_GAP] > cali[KI_GAP_RESET]:  # integer compare
        return _start(st, ist, cal, cali, p, n, u)
    if status == IC.GAP:  # re-anchor: no difference across the gap; the GLR window refills
        st[F_NP] = n
        st[F_PCP] = p - st[F_FP]
        st[F_ER] = p - st[F_PM]
        st[F_RJ1] = p - p
        st[F_RJ2] = p - p
        st[F_RJ3] = p - p
        st[F_PM] = _advance(st, cal, n, u, p - st[F_FP])
        ist[I_HOLD] = cali[KI_N_HOLD]
        ist[I_GHOLD] = N_WIN
        return _bits(st, cal) | D_HOLD

    # ---- innovation and the jump test (decided two frames after the step: it must stand alone) ----
    pm = st[F_PM]
    er = p - pm
    rj = er - st[F_ER]
    st[F_ER] = er
    r1 = st[F_RJ1]
    r2 = st[F_RJ2]
    r3 = st[F_RJ3]
    st[F_RJ3] = r2
    st[F_RJ2] = r1
    st[F_RJ1] = rj
    # the candidate is two frames old (r2): large, with quiet frames before it and after it (a valve ramp, even
    # with noise that makes a staircase of it, moves the frames around its steps too)
    z = fconst(0.0, er)  # 0 in the core's float type
    a2 = r2 if r2 > z else -r2
    q = (r3 if r3 > z else -r3) + (r1 if r1 > z else -r1) + (rj if rj > z else -rj)
    jump = a2 > cal[K_GATE] and q < cal[K_AFTER] * a2
    idx = ist[I_IDX]
    if jump:
        # its size: its own and the two later innovations against the mean of the window's older ones (not the
        # one-frame difference, which carries the noise of two frames)
        l1 = idx - 1 if idx > 0 else N_WIN - 1  # the last frame
        l2 = l1 - 1 if l1 > 0 else N_WIN - 1  # the step's frame
        base = er - er
        for j in range(N_WIN):
            if j != l1 and j != l2:
                base += st[F_BUF + j]
        e_sum = st[F_BUF + l2] + st[F_BUF + l1] + er - st[F_FP]
        a = (e_sum - fconst(3.0, base) * base * cal[K_INV_L2]) * cal[K_INV_TP012]
        st[F_FP] = _clamp(st[F_FP] + a, cal[K_FP_MAX])
        st[F_FV] -= a * cal[K_RFV2]  # the two frames the observer saw of it
        pm = pm - a * cal[K_RPM2]
        st[F_PM] = pm
        for ll, tpi in ((l2, 0), (l1, 1)):
            b = _clamp(st[F_BUF + ll] - a * cal[K_TP + tpi], 50.0)
            st[F_BUF + ll] = b
            st[F_BUF + N_WIN + ll] = b
        st[F_RJ1] = p - p
        st[F_RJ2] = p - p
        st[F_RJ3] = p - p
        _sat_inc(ist, I_N_JUMP)
        # the flow balance so far had the bias in it: start it again; also in a key-on's warm-up after the balance,
        # where the step can be one of its last two frames (decided two frames late, after its close)
        if ist[I_GCAL] > 0 or (ist[I_WARM] > 0 and ist[I_N_RESTART] == 0):
            ist[I_GCAL] = cali[KI_N_GCAL]
            ist[I_WARM] = cali[KI_N_WARM]
            _clear_balance(st, p)
    e = _clamp(p - st[F_FP] - pm, 50.0)
    st[F_E] = e

    # ---- step GLR over the window (oldest frame at idx) ----
    st[F_BUF + idx] = e
    st[F_BUF + N_WIN + idx] = e
    idx = idx + 1 if idx + 1 < N_WIN else 0
    ist[I_IDX] = idx
    o = F_BUF + idx  # the window, oldest frame first: st[o .. o + N_WIN)
    a0 = e - e  # four partial sums: a short dependency chain
    a1 = e - e
    a2 = e - e
    a3 = e - e
    for j in range(0, N_WIN, 4):
        a0 += cal[K_W + j] * st[o + j]
        a1 += cal[K_W + j + 1] * st[o + j + 1]
        a2 += cal[K_W + j + 2] * st[o + j + 2]
        a3 += cal[K_W + j + 3] * st[o + j + 3]
    ap = (a0 + a1) + (a2 + a3)
    st[F_AP] = ap
    consistent = False
    if ap * ap > cal[K_GLR_THR2]:  # a candidate: does a step explain the window? (rare: computed only then)
        s_pre = e - e
        s_post = e - e
        s_slope = e - e
        s_tp = e - e
        s2 = e - e
        for j in range(N_WIN):
            b = st[o + j]
            s2 += b * b
            if j < N_PRE:
                s_pre += b
            else:
                s_post += b
                s_slope += (fconst(j - N_PRE, b) - cal[K_CPOST]) * b
                s_tp += cal[K_TP + j - N_PRE] * b
        s1 = s_pre + s_post
        c = s_tp - s1 * cal[K_MSTP]  # the least-squares fit of a mean and the step alone: what it leaves
        rss = s2 - s1 * s1 * cal[K_INV_L] - c * c * cal[K_INV_QTP]
        # the step must also be what moved the window's mean: a valve onset late in the window leaks into ap
        # with the sign opposite to the ramp it leaves
        dmean = (s_post * cal[K_INV_POST] - s_pre * cal[K_INV_PRE]) * cal[K_INV_TPM] - ap
        tol = cal[K_DMEAN] * ap if ap > z else -cal[K_DMEAN] * ap
        # and the window after the onset must be flat as a step's (a valve onset's ramp is not)
        drift = s_slope * cal[K_SLOPE_W] - ap * cal[K_TPD]
        tol_s = cal[K_GLR_SLOPE] * ap if ap > z else -cal[K_GLR_SLOPE] * ap
        consistent = rss < cal[K_FIT] and -tol < dmean < tol and -tol_s < drift < tol_s
    if ist[I_GHOLD] > 0:
        ist[I_GHOLD] -= 1
    elif ap * ap > cal[K_GLR_THR2] and consistent:
        st[F_FP] = _clamp(st[F_FP] + ap, cal[K_FP_MAX])
        st[F_FV] -= ap * cal[K_RFVW]
        st[F_PM] -= ap * cal[K_RPMW]
        for i in range(N_POST):  # the window as if the step had been taken at its onset
            k = idx + N_PRE + i
            if k >= N_WIN:
                k -= N_WIN
            b = _clamp(st[F_BUF + k] - ap * cal[K_TP + i], 50.0)
            st[F_BUF + k] = b
            st[F_BUF + N_WIN + k] = b
        e = _clamp(p - st[F_FP] - st[F_PM], 50.0)
        st[F_E] = e
        _sat_inc(ist, I_N_GLR)

    # ---- the valve bias, the pressure model one frame ahead ----
    st[F_FV] = _clamp(st[F_FV] + cal[K_L2TS] * e, cal[K_FV_MAX])
    pc = p - st[F_FP]
    st[F_PM] = _clamp2(_advance(st, cal, n, u, pc), -40.0, 105.0)

    # ---- torque estimate (crankshaft equation on the corrected pressure) and the enable conditions ----
    dn = (n - st[F_NP]) * cal[K_INV_TS]
    t_raw = _clamp((dn - cal[K_A21] * st[F_PCP] - cal[K_A22] * st[F_NP]) * cal[K_INV_E], 300.0)
    st[F_TRAW] = t_raw
    st[F_NP] = n
    st[F_PCP] = _clamp(pc, 150.0)
    st[F_TE] += cal[K_ALPHA_TE] * (t_raw - st[F_TE])
    st[F_TSLOW] += cal[K_ALPHA_TS] * (st[F_TE] - st[F_TSLOW])
    dt = st[F_TE] - st[F_TSLOW]
    transient = dt > cal[K_T_GATE] or dt < -cal[K_T_GATE] or n > cal[K_N_GATE] or n < -cal[K_N_GATE]

    # ---- warm-up: the key-on flow balance, then the observer settles ----
    if transient and ist[I_GCAL] == 0 and ist[I_N_TESTED] == 0 and ist[I_N_RESTART] == 0:
        # a transient that began inside the key-on flow balance and showed after it: take the balance again
        ist[I_GCAL] = cali[KI_N_GCAL]
        ist[I_WARM] = cali[KI_N_WARM]
        _clear_balance(st, p)
    if ist[I_WARM] > 0:
        if transient:
            ist[I_SUSP] = cali[KI_N_SUSP]
        if ist[I_SUSP] > 0:
            ist[I_SUSP] -= 1
            if ist[I_GCAL] > 0:  # the flow balance needs a quiet engine (en_hold_s after a transient): again
                ist[I_GCAL] = cali[KI_N_GCAL]
                ist[I_WARM] = cali[KI_N_WARM]
                _clear_balance(st, p)
        ist[I_WARM] -= 1
        if ist[I_GCAL] > 0:
            # the manifold equation summed over the balance's frames k = 0 .. n_gcal - 1 with the weights w_k that
            # make the sum of the rates the change of the mean pressure from its first n_gend frames to its last
            # n_gend frames: sum w_k ((1 + g) den_k - num_k) = (s_p1 - s_p0) / (n_gend Ts), no steady engine needed
            k = cali[KI_N_GCAL] - ist[I_GCAL]
            c = min(k + 1, cali[KI_N_GEND], ist[I_GCAL] - 1)
            w = fconst(c, z) * cal[K_INV_GEND]
            if k < cali[KI_N_GEND]:
                st[F_SP0] += pc
            if ist[I_GCAL] <= cali[KI_N_GEND]:
                st[F_SP1] += pc
            st[F_SNUM] += w * manifold.factor_num_at(cal, K_MF, pc, n)
            st[F_SDEN] += w * manifold.factor_den_at(cal, K_MF, pc, n, u)
            if ist[I_RESTORED] != 0:  # learned values: the valve flow also at the restored opening
                st[F_SDENV] += w * manifold.factor_den_at(cal, K_MF, pc, n, u + st[F_RFV])
            st[F_SN] += w * (cal[K_MF + manifold.C_CPORT] * (n + cal[K_MF + manifold.C_N0]))
            ist[I_GCAL] -= 1
            if ist[I_GCAL] == 0 and st[F_SDEN] > z:
                st[F_SNUM] += (st[F_SP1] - st[F_SP0]) * cal[K_BAL_RATE]
                if ist[I_RESTORED] == 1:
                    _keyon_check(st, ist, cal)
                # one division per key-on; a valve bias kept from the last cycle is the restored estimate's, the
                # factor the balance at the opening it adds
                if ist[I_RESTORED] == 2 and st[F_RFV] != z:
                    st[F_G] = _clamp(st[F_SNUM] / st[F_SDENV] - fconst(1.0, z), 0.5)
                    st[F_FV] = st[F_RFV]
                else:
                    st[F_G] = _clamp(st[F_SNUM] / st[F_SDEN] - fconst(1.0, z), 0.5)
                    st[F_FV] = z
                pc = p - st[F_FP]
                pm_new = _clamp2(pc, -40.0, 105.0)  # the observer again from here, on the new factor
                _rebase(st, pm_new - st[F_PM])
                st[F_PM] = pm_new
                st[F_ER] = st[F_FP]
                ist[I_GHOLD] = N_WIN
        return _bits(st, cal) | D_HOLD
    if ist[I_HOLD] > 0:
        ist[I_HOLD] -= 1
        return _bits(st, cal) | D_HOLD
    if ist[I_RESTORED] == 3:  # the key-on check could not tell which fault is still there: no test this cycle
        return D_HOLD

    # ---- decisions on the estimates ----
    d = 0
    fv = st[F_FV]
    if transient:
        ist[I_SUSP] = cali[KI_N_SUSP]
    if ist[I_SUSP] > 0:
        ist[I_SUSP] -= 1
        _sat_inc(ist, I_N_SUSP)
        d |= D_SUSP | (_bits(st, cal) & (D_VALVE | D_VALVE_LOW))
    else:
        _sat_inc(ist, I_N_TESTED)
        if ist[I_N_TESTED] >= cali[KI_N_LEARN]:
            ist[I_LVALID] = 1
        if cusum.step_at(st, F_CV, cal, K_CV, fv):
            d |= D_VALVE
            if ist[I_FIRST_V] < 0:
                _capture(st, ist)
                ist[I_FIRST_V] = tick
        if cusum.step_at(st, F_CVL, cal, K_CVL, fv):
            d |= D_VALVE_LOW
            if ist[I_FIRST_VL] < 0:
                _capture(st, ist)
                ist[I_FIRST_VL] = tick
        if st[F_CV] <= z and st[F_CVL] <= z:
            dg = cal[K_ALPHA_G] * fv  # healthy: the engine's own slow drift goes into the flow factor
            st[F_FV] = fv - dg
            st[F_G] = _clamp(st[F_G] + cal[K_KGV] * dg, 0.5)
    fp = st[F_FP]
    if cusum.step_at(st, F_CP, cal, K_CP, fp) | cusum.step_at(st, F_CPL, cal, K_CPL, fp):
        d |= D_PRESS
        if ist[I_FIRST_P] < 0:
            ist[I_FIRST_P] = tick
    return d


@nb.njit(cache=True, inline="always")
def _clear_balance(st, p):
    """The key-on flow balance's sums to zero (a key-on, or the balance again after a transient or a MAP step)."""
    st[F_SNUM] = p - p
    st[F_SDEN] = p - p
    st[F_SP0] = p - p
    st[F_SP1] = p - p
    st[F_SN] = p - p
    st[F_SDENV] = p - p


@nb.njit(cache=True, inline="always")
def _rebase(st, dlt):
    """The observer's prediction moves by dlt (the balance's close starts it again on the reading): the innovations
    kept for the jump test move with it, so that the next frames' compare with them. Its one-frame steps are kept: a
    step in the balance's last two frames is decided after the close, and restarts the balance."""
    for j in range(N_WIN):
        b = _clamp(st[F_BUF + j] - dlt, 50.0)
        st[F_BUF + j] = b
        st[F_BUF + N_WIN + j] = b


@nb.njit(cache=True, inline="always")
def _capture(st, ist):
    """The first valve alarm of the cycle: the flow factor as learned so far (the transfer stopped at the onset)."""
    if ist[I_FIRST_V] < 0 and ist[I_FIRST_VL] < 0:
        st[F_LG] = st[F_G]
        ist[I_LGV] = ist[I_LVALID]


@nb.njit(cache=True, inline="always")
def _hyp_dist(r, mv, mp, hv, hp, cold, rel):
    """The distance of r to the range of the key-on hypothesis (hv valve bias kept, hp MAP bias kept): its
    prediction (mv if the valve bias is kept, - mp if the MAP bias went away) +/- the engine's own change (cold) and
    the error of the learned estimates it uses (rel x each); 0 inside it."""
    z = r - r
    lo = z
    half = cold
    if hv == 1:
        lo = mv
        half = half + rel * abs(mv)
    if hp == 0:
        lo = lo - mp
        half = half + rel * abs(mp)
    d = z
    if r < lo - half:
        d = lo - half - r
    elif r > lo + half:
        d = r - lo - half
    return d


@nb.njit(cache=True)
def _keyon_check(st, ist, cal):
    """The key-on check of restored learned values, at the end of the flow balance (docs/estimator.md, "Learned
    values"): r = sum w (num - (1 + g_learned) den), the balance's flow against the learned factor [kPa/s], against
    what each hypothesis predicts: the valve bias kept adds (1 + g_learned) sum w (den(theta + f_v) - den(theta));
    a restored MAP bias that went away (the sensor replaced) subtracts f_p s_n (the port flow of the pressure the
    bias took off); the engine's own factor may differ from the learned one by up to keyon_cold either way (cold or
    warm, now or when it was learned). Of the nearest hypotheses only what all keep is kept, when that is one of
    them; when it is not (a valve bias kept with the sensor replaced reads like the MAP bias kept with the valve
    repaired), the check is undecided: nothing is restored, the tests hold for the cycle and the learned values
    stay for the next key-on."""
    z = st[F_SDEN] - st[F_SDEN]
    g1 = fconst(1.0, z) + st[F_RG]
    r = st[F_SNUM] - g1 * st[F_SDEN]
    mv = g1 * (st[F_SDENV] - st[F_SDEN])
    mp = st[F_FP] * st[F_SN]
    cold = cal[K_COLD] * st[F_SDEN]
    rel = cal[K_REL]
    hp0 = 1 if st[F_FP] == z else 0  # hp 1: the MAP bias kept (only a nonzero one can go away)
    best = _hyp_dist(r, mv, mp, 0, 1, cold, rel)  # (valve gone, MAP kept): a hypothesis in every check
    for hv in range(2):
        for hp in range(hp0, 2):
            d = _hyp_dist(r, mv, mp, hv, hp, cold, rel)
            if d < best:
                best = d
    bv = 1
    bp = 1
    for hv in range(2):
        for hp in range(hp0, 2):
            d = _hyp_dist(r, mv, mp, hv, hp, cold, rel)
            if d <= best:  # one of the nearest: keep only what it keeps too
                if hv == 0:
                    bv = 0
                if hp == 0:
                    bp = 0
    st[F_RFP] = st[F_FP]
    if _hyp_dist(r, mv, mp, bv, bp, cold, rel) > best:
        bp = 0  # undecided: the observer starts as without learned values (rfv, rfp keep them)
        ist[I_RESTORED] = 3
    else:
        ist[I_RESTORED] = 2
        if bv == 1:
            _sat_inc(ist, I_N_KEYON_V)
        else:
            st[F_RFV] = z
        if bp == 0:
            _sat_inc(ist, I_N_KEYON_P)
    if bp == 0:  # the sensor taken as reading true: the balance without the bias it took off
        st[F_SNUM] += mp
        st[F_FP] = z


@nb.njit(cache=True)
def learned(st, ist, cal, out):
    """Copy the values worth keeping for the next operation cycle into out[NL] (L_* above): the flow factor as
    learned while healthy (the one at the first valve alarm once there was one), the valve bias estimate of a
    cycle with a valve alarm, the MAP bias estimate of a cycle with a pressure alarm, and whether the factor is
    valid (tested n_learn frames while healthy, or restored valid); after an undecided key-on check, the values
    it was given."""
    va = ist[I_FIRST_V] >= 0 or ist[I_FIRST_VL] >= 0
    z = st[F_G] - st[F_G]
    if ist[I_RESTORED] == 3:  # an undecided key-on check: the values it had, for the next key-on
        out[L_G] = st[F_RG]
        out[L_FV] = st[F_RFV]
        out[L_FP] = st[F_RFP]
        out[L_VALID] = fconst(1.0, z)
        return
    out[L_G] = st[F_LG] if va else st[F_G]
    # the valve bias: its estimate and what the transfer moved into the factor since the alarm (it runs again while
    # the valve CUSUMs are at zero): the sum stays the estimate the factor of the alarm goes with
    out[L_FV] = _clamp(st[F_FV] + (st[F_G] - st[F_LG]) / cal[K_KGV], cal[K_FV_MAX]) if va else z
    out[L_FP] = st[F_FP] if ist[I_FIRST_P] >= 0 else z
    v = ist[I_LGV] if va else ist[I_LVALID]
    out[L_VALID] = fconst(1.0, z) if v != 0 else z


@nb.njit(cache=True)
def reset_learned(st, ist, cal, vals):
    """reset(), then restore learned values vals[NL] (from learned(), possibly of an earlier cycle) when valid:
    the MAP bias estimate from the first frame (its test fails again while the sensor stays biased), the flow
    factor and the valve bias for the key-on check at the end of the flow balance, which decides whether each
    fault is still there (docs/estimator.md, "Learned values"). vals may be this state's own learned() copy."""
    g = vals[L_G]
    fv = vals[L_FV]
    fp = vals[L_FP]
    ok = vals[L_VALID] > fconst(0.5, g)
    reset(st, ist)
    if ok:
        st[F_RG] = _clamp(g, 0.5)
        st[F_RFV] = _clamp(fv, cal[K_FV_MAX])
        st[F_FP] = _clamp(fp, cal[K_FP_MAX])
        ist[I_RESTORED] = 1
        ist[I_LVALID] = 1


@nb.njit(cache=True, inline="always")
def _advance(st, cal, n, u, pc):
    """pm_hat one frame ahead: the manifold equation at the opening theta_cmd + fv_hat, injection l1 on pc."""
    return manifold.advance_at(cal, K_MF, st[F_PM], n, u + st[F_FV], st[F_G], cal[K_L1], pc, cal[K_TS])


@nb.njit(cache=True)
def _start(st, ist, cal, cali, p, n, u):
    """The first accepted frame (a key-on: the flow factor from this frame, then from the flow balance), or the
    first after a long gap (a restart: the estimates and the learned factor are kept)."""
    if ist[I_STARTED] != 0:
        _sat_inc(ist, I_N_RESTART)
    else:
        st[F_G] = _clamp(manifold.flow_factor_at(cal, K_MF, p, n, u), 0.5)
        ist[I_GCAL] = cali[KI_N_GCAL]
        _clear_balance(st, p)
    ist[I_STARTED] = 1
    pc = p - st[F_FP]
    st[F_PM] = _clamp2(pc, -40.0, 105.0)
    st[F_ER] = p - st[F_PM]
    st[F_RJ1] = p - p
    st[F_RJ2] = p - p
    st[F_RJ3] = p - p
    st[F_NP] = n
    st[F_PCP] = pc
    cu = cal[K_A21] * pc + cal[K_A22] * n  # the torque of a steady frame here
    st[F_TE] = -cu * cal[K_INV_E]
    st[F_TSLOW] = st[F_TE]
    for j in range(2 * N_WIN):
        st[F_BUF + j] = p - p
    ist[I_WARM] = cali[KI_N_WARM]
    ist[I_HOLD] = 0
    ist[I_SUSP] = 0
    ist[I_GHOLD] = N_WIN
    return _bits(st, cal) | D_HOLD


@nb.njit(cache=True)
def estimates(st, out):
    """The reported magnitudes: out[0] valve bias [% opening, + = more air], out[1] MAP bias [kPa, + = reads
    high], out[2] load/friction torque estimate [Nm, low-passed]."""
    out[0] = st[F_FV]
    out[1] = st[F_FP]
    out[2] = st[F_TE]


TELEMETRY = ("fv_hat_pct", "fp_hat_kpa", "t_hat_nm", "innovation_kpa", "glr_step_kpa", "cusum_valve", "h_valve",
             "cusum_pressure", "h_pressure")  # fmt: skip


@nb.njit(cache=True)
def telemetry(out, i0, st, cal):
    """Write the block's len(TELEMETRY) recorded values into out[i0:] (units in the names)."""
    out[i0] = st[F_FV]
    out[i0 + 1] = st[F_FP]
    out[i0 + 2] = st[F_TE]
    out[i0 + 3] = st[F_E]
    out[i0 + 4] = st[F_AP]
    out[i0 + 5] = max(st[F_CV], st[F_CVL])
    out[i0 + 6] = cal[K_CV + cusum.C_H]
    out[i0 + 7] = max(st[F_CP], st[F_CPL])
    out[i0 + 8] = cal[K_CP + cusum.C_H]
    return 0


@nb.njit(cache=True)
def run_frames(st, ist, cal, cali, y1, y2, th, ticks, dec):
    """Plain jitted loop, one step per frame (allocation test, speed benchmark)."""
    for k in range(y1.shape[0]):
        dec[k] = step(st, ist, cal, cali, y1[k], y2[k], th[k], ticks[k])


@nb.njit(cache=True)
def run_trace(st, ist, cal, cali, y1, y2, th, ticks, dec, out):
    """Like run_frames, also copying (fv_hat, fp_hat, t_e, e, a_p, cv, cvl, cp, cpl) after each frame."""
    for k in range(y1.shape[0]):
        dec[k] = step(st, ist, cal, cali, y1[k], y2[k], th[k], ticks[k])
        out[k, 0] = st[F_FV]
        out[k, 1] = st[F_FP]
        out[k, 2] = st[F_TE]
        out[k, 3] = st[F_E]
        out[k, 4] = st[F_AP]
        out[k, 5] = st[F_CV]
        out[k, 6] = st[F_CVL]
        out[k, 7] = st[F_CP]
        out[k, 8] = st[F_CPL]
