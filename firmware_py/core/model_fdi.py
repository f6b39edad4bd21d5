"""Model-based FDI core: input check -> UIO -> SMO -> residuals -> two CUSUM tests, one frame at a time.

``step(st, ist, cal, cali, y1, y2, theta_cmd, tick) -> decision bits`` is the one entry: the bus monitor host calls it
per received frame, the batch evaluation calls the same function in a jitted loop (simbench/fdi_model.py).
y1 = measured MAP [kPa], y2 = measured speed [rpm], theta_cmd = commanded IAC opening [%], tick = 5 ms frame
counter (int64). ``st`` (float32 or float64, ``NF``) holds every observer state and the residual outputs,
``ist`` (int64, ``NI``) the counters and ticks, ``cal`` (same float type as ``st``, ``NC``) the float constants
built once by ``make_cal()``, ``cali`` (int64, ``NCI``) the integer ones (frame counts) built by ``make_cal_i()``,
both from the calibration table. Nothing is allocated, raised or printed per frame.

Per accepted frame (deviations p = y1 - Pm0, n = y2 - N0, u = theta_cmd - theta0):
  1. pressure residual r_p = p - pm_hat (the SMO's manifold model, driven by theta_cmd and N only: the nonlinear
     filling-and-emptying equation with a learned flow factor, manifold.py; r_p sees the sensor bias in one
     frame and the actuator bias over ~2 s alike);
  2. jump test on its one-frame innovation r_j = r_p[k] - r_p[k-1]: a step of more than jump_gate (0.27 kPa,
     6 sigma of its noise; a 25 Nm load step makes 0.03 kPa) that the last frame's innovation did not have
     (> jump_gate2) is a sensor step of either sign: the bias estimate b_hat takes it (accommodation), and the
     UIO works on y1 - b_hat;
  3. UIO (torque estimate T_hat from theta_cmd, y1 - b_hat, N) and SMO (pm_hat, n_hat from theta_cmd, N, T_hat;
     r_N = y2 - n_hat, the manifold residual through the crankshaft channel: ~32 rpm per kPa);
  4. enable conditions of the valve test: the torque estimate off its slow mean by > en_torque or the speed off
     the set point by > en_speed suspends it (and en_hold_s after): its CUSUMs, the baseline and the flow factor
     stand still, D_SUSP is set (a suspended test is not completed);
  5. residuals r_pb = b_hat + r_j [kPa] and r_v = r_N - base [rpm] (base, the flow factor: slow means learned
     while both valve CUSUMs are at zero); two CUSUMs each, alternatives at +/- v_frac / p_frac of the fitted
     shift: D_VALVE (more air), D_VALVE_LOW (less air), D_PRESS (either sign); first alarm ticks in ``ist``.
At a cold start the first half of the warm-up estimates the flow factor from the flow balance; a transient in
the warm-up starts it again. docs/model-based.md has the reasoning and the measurements.
Bad input (see input_check): a rejected frame changes nothing but its counter; the first frame after skipped
ticks re-anchors the observers without differentiating across the gap and holds the tests for n_hold frames;
a gap longer than gap_reset ticks restarts the observers (warm-up, tests held) but keeps b_hat, base and the
CUSUM statistics. Neither can raise an alarm by itself.

Decision bits: D_VALVE, D_VALVE_LOW, D_PRESS (alarm now), D_REJECTED (this frame was rejected), D_HOLD (tests
held), D_SUSP (the valve test suspended).

Learned values across drive cycles (``learned`` / ``reset_learned``: what is kept, the key-on check):
docs/model-based.md ("Learned values").

Layouts: ``STATE`` (float), ``ISTATE`` (integers), ``CALIB`` (float type) and ``CALIB_I`` (integer calibration:
the frame counts) are declared below, each entry with unit and worst-case range over any input the input
check accepts; the blocks' own declarations are embedded. Scaling and overflow: b_hat saturates at +/-bhat_max,
the flow factor - 1 at +/-gdev_max, r_N at +/-rn_max (smo), the model pressures at the accepted MAP range
(manifold); each saturation (per estimate and frame) is counted in I_N_SAT; the counters saturate at 2**31 - 1
(docs/porting.md, "Worst-case ranges").
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem, cusum, manifold, smo, uio
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout, round_out


def _cm(name: str) -> float:
    return float(CAL.TABLE["cusum_model"][name].value)


def _embed(lay: Layout, sub: Layout, prefix: str, hi: float | None = None) -> int:
    """Declare sub's entries in lay (names prefixed); hi overrides every upper bound (a CUSUM's clamp)."""
    off = lay.size
    for e in sub.entries:
        lay.add(prefix + e.name, e.ctype, e.unit, e.lo, e.hi if hi is None else hi, e.doc)
    return off


# ---- worst-case ranges over any input the input check accepts (docs/porting.md, "Ranges") ----
BHAT_MAX = _cm("bhat_max")  # saturation of b_hat [kPa]
GDEV_MAX = _cm("gdev_max")  # saturation of the flow factor - 1
RN_MAX = smo.RN_MAX  # saturation of r_N [rpm]
_Y1_LO, _Y1_HI = manifold.P_LO + uio._v("p0"), manifold.P_HI + uio._v("p0")
_Y2_LO, _Y2_HI = manifold.N_LO + uio._v("n0"), manifold.N_HI + uio._v("n0")
RP_MAX = manifold.P_HI - manifold.P_LO  # |r_p| = |p - pm_hat|, both in the accepted MAP range
N_HALF_WARM = int(_cm("n_warm")) // 2  # frames summed into the cold-start flow-factor estimate


def _factor_sum_bounds() -> tuple[float, float, float]:
    """Bounds of the cold-start sums: (num_lo, num_hi, den_hi) over N_HALF_WARM frames (manifold.factor_*)."""
    v = CAL.TABLE["uio"]
    g = lambda k: float(v[k].value)  # noqa: E731
    pm_lo, pm_hi = _Y1_LO - BHAT_MAX, _Y1_HI + BHAT_MAX  # y1 - b_hat
    num_lo = g("c_port") * _Y2_HI * min(pm_lo, 0.0)
    num_hi = g("c_port") * _Y2_HI * pm_hi
    ths = [g("th_min"), g("th_max")]
    qmax = max(t * t + g("thr_b") * t + g("thr_c") for t in ths)
    den_hi = g("c_thr") * math.sqrt(max(qmax, 0.0)) + g("c_port") * _Y2_HI * g("p_port")
    return round_out(N_HALF_WARM * num_lo), round_out(N_HALF_WARM * num_hi), round_out(N_HALF_WARM * den_hi)


_NUM_LO, _NUM_HI, _DEN_HI = _factor_sum_bounds()
_TM = uio.T_RAW_MAX
_INF = math.inf

# ---- float state layout (declared once; offsets from the declaration) ----
STATE = Layout("model-based detector float state")
F_IN_Y1 = STATE.add("in_y1", "f", "kPa", -_INF, _INF, "the last frame's MAP as received (rejected ones too)")
F_IN_Y2 = STATE.add("in_y2", "f", "rpm", -_INF, _INF, "the last frame's speed as received")
F_IN_TH = STATE.add("in_th", "f", "%", -_INF, _INF, "the last frame's IAC command as received")
F_UIO = _embed(STATE, uio.STATE, "uio_")
F_SMO = _embed(STATE, smo.STATE, "smo_")
F_CV = _embed(STATE, cusum.STATE, "cv_", _cm("v_smax"))  # valve CUSUM
F_CP = _embed(STATE, cusum.STATE, "cp_", _cm("p_smax"))  # pressure CUSUM
F_BHAT = STATE.add("b_hat", "f", "kPa", -BHAT_MAX, BHAT_MAX,
                   "pressure-sensor bias estimate, saturated at +/-bhat_max (counted in n_sat)")
F_BASE = STATE.add("base", "f", "rpm", -RN_MAX, RN_MAX, "slow mean of r_N (restored within +/-base_max)")
F_RP = STATE.add("r_p", "f", "kPa", -RP_MAX, RP_MAX,
                 "r_p = y1 - Pm_hat (the paper's pressure residual, not accommodated)")
F_RN = STATE.add("r_n", "f", "rpm", -RN_MAX, RN_MAX, "r_N = y2 - N_hat, saturated at +/-rn_max")
F_RJ = STATE.add("r_j", "f", "kPa", -2 * RP_MAX, 2 * RP_MAX, "jump residual (0 on an accommodated jump)")
F_RPB = STATE.add("r_pb", "f", "kPa", -BHAT_MAX - 2 * RP_MAX, BHAT_MAX + 2 * RP_MAX,
                  "pressure-fault residual b_hat + r_j")
F_RV = STATE.add("r_v", "f", "rpm", -2 * RN_MAX, 2 * RN_MAX, "valve-fault residual r_N - base")
F_PMHAT = STATE.add("pm_hat", "f", "kPa", min(0.0, _Y1_LO), _Y1_HI, "Pm_hat, absolute (0 before the first frame)")
F_NHAT = STATE.add("n_hat", "f", "rpm", _Y2_LO - RN_MAX, _Y2_HI + RN_MAX, "N_hat, absolute")
F_THAT = STATE.add("t_hat", "f", "Nm", -_TM, _TM, "T_fri+dist estimate, low-passed (tau_t)")
F_RPOFF = STATE.add("rp_off", "f", "kPa", -RP_MAX - BHAT_MAX, RP_MAX + BHAT_MAX,
                    "slow mean of r_p - b_hat (the engine's own offset on the manifold residual)")
F_LBASE = STATE.add("l_base", "f", "rpm", -RN_MAX, RN_MAX, "base at the first valve alarm of this cycle")
F_LRPOFF = STATE.add("l_rp_off", "f", "kPa", -RP_MAX - BHAT_MAX, RP_MAX + BHAT_MAX,
                     "rp_off at the first valve alarm of this cycle (before it: restored = 2's reference)")
F_CVL = _embed(STATE, cusum.STATE, "cvl_", _cm("v_smax"))  # valve CUSUM, lower side (less air than commanded)
F_CPL = _embed(STATE, cusum.STATE, "cpl_", _cm("p_smax"))  # pressure CUSUM, lower side (the sensor reads low)
F_RJPREV = STATE.add("rj_prev", "f", "kPa", -2 * RP_MAX, 2 * RP_MAX, "the last frame's raw jump innovation")
F_TE = STATE.add("t_e", "f", "Nm", -_TM, _TM, "enable condition: torque estimate low-passed with tau_te")
F_TSLOW = STATE.add("t_slow", "f", "Nm", -_TM, _TM, "enable condition: its slow mean (tau_ts)")
F_GDEV = STATE.add("g_dev", "f", "-", -GDEV_MAX, GDEV_MAX,
                   "valve-flow factor - 1 of the manifold model, learned; saturated at +/-gdev_max (counted)")
F_LGDEV = STATE.add("l_g_dev", "f", "-", -GDEV_MAX, GDEV_MAX, "g_dev at the first valve alarm of this cycle")
F_SPORT = STATE.add("s_port", "f", "kPa/s", _NUM_LO, _NUM_HI,
                    "cold start: sum of the port-flow term over the first warm-up half")
F_STHR = STATE.add("s_thr", "f", "kPa/s", 0.0, _DEN_HI, "... and of the valve-flow term")
F_GREST = STATE.add("g_rest", "f", "-", -GDEV_MAX, GDEV_MAX, "the flow factor - 1 restored from an earlier cycle")
NF = STATE.size

# ---- integer state layout ----
ISTATE = Layout("model-based detector integer state")
_cnt = "; saturating at 2**31 - 1"
_NW, _NH, _NS = int(_cm("n_warm")), int(_cm("n_hold")), csem.round_half_up(_cm("en_hold_s") / uio.TS)
I_IC = _embed(ISTATE, IC.STATE, "ic_")
I_STARTED = ISTATE.add("started", "i32", "-", 0, 1, "0 until the first accepted frame initialised the observers")
I_WARM = ISTATE.add("warm", "i32", "frame", 0, _NW, "warm-up frames left (tests held, base follows r_N)")
I_HOLD = ISTATE.add("hold", "i32", "frame", 0, _NH, "hold frames left after a gap")
I_FIRST_V = ISTATE.add("first_v", "i32", "frame", -1, csem.I32_MAX, "tick of the first valve alarm (-1 = none)")
I_FIRST_P = ISTATE.add("first_p", "i32", "frame", -1, csem.I32_MAX, "tick of the first pressure alarm (-1 = none)")
I_N_ACCOM = ISTATE.add("n_accom", "i32", "event", 0, csem.I32_MAX, "pressure jumps accommodated" + _cnt)
I_N_RESYNC = ISTATE.add("n_resync", "i32", "frame", 0, csem.I32_MAX, "frames that re-anchored after a short gap" + _cnt)
I_N_RESTART = ISTATE.add("n_restart", "i32", "event", 0, csem.I32_MAX, "observer restarts after a long gap" + _cnt)
I_LEARN = ISTATE.add("learn", "i32", "frame", 0, csem.I32_MAX,
                     "frames the baseline adapted since reset (a restored valid baseline counts as n_learn)" + _cnt)
I_RESTORED = ISTATE.add("restored", "i32", "enum", 0, 2,
                        "1: a learned baseline was restored; 2: only a b_hat (key-on check against the offset)")
I_LVALID = ISTATE.add("l_valid", "i32", "-", 0, 1, "learn >= n_learn at the first valve alarm of this cycle")
I_N_KEYON = ISTATE.add("n_keyon", "i32", "event", 0, csem.I32_MAX,
                       "key-on checks that corrected a restored b_hat" + _cnt)
I_FIRST_VL = ISTATE.add("first_vl", "i32", "frame", -1, csem.I32_MAX, "tick of the first lower-side valve alarm")
I_SUSP = ISTATE.add("susp", "i32", "frame", 0, _NS, "frames the valve test stays suspended (enable conditions)")
I_N_SUSP = ISTATE.add("n_susp", "i32", "frame", 0, csem.I32_MAX, "frames the valve test was suspended" + _cnt)
I_N_TESTED = ISTATE.add("n_tested", "i32", "frame", 0, csem.I32_MAX, "frames the valve test ran" + _cnt)
I_GCAL = ISTATE.add("gcal", "i32", "frame", 0, N_HALF_WARM,
                    "cold start: warm-up frames left that add to s_port / s_thr")
I_N_SAT = ISTATE.add("n_sat", "i32", "event", 0, csem.I32_MAX,
                     "saturations: b_hat, the flow factor, or (once per frame) r_N / a model pressure at its limit"
                     + _cnt)
NI = ISTATE.size

# ---- float calibration layout (the detector's float type; the integer ones are CALIB_I) ----
CALIB = Layout("model-based detector calibration")
K_IC = _embed(CALIB, IC.CALIB, "ic_")
K_UIO = _embed(CALIB, uio.CALIB, "uio_")
K_SMO = _embed(CALIB, smo.CALIB, "smo_")
K_CV = _embed(CALIB, cusum.CALIB, "cv_")
K_CP = _embed(CALIB, cusum.CALIB, "cp_")
K_P0 = CALIB.add("p0", "f", "kPa", 0.0, 200.0, "nominal manifold pressure")
K_N0 = CALIB.add("n0", "f", "rpm", 0.0, 5000.0, "nominal speed")
K_TH0 = CALIB.add("th0", "f", "%", 0.0, 100.0, "nominal IAC opening")
K_GATE = CALIB.add("gate", "f", "kPa", 0.0, 100.0, "jump gate on the one-frame innovation (jump_gate)")
K_ALPHA_B = CALIB.add("alpha_b", "f", "-", 0.0, 1.0, "1 - exp(-Ts / tau_base), the baselines' slow mean")
K_CVL = _embed(CALIB, cusum.CALIB, "cvl_")  # lower-side valve CUSUM
K_CPL = _embed(CALIB, cusum.CALIB, "cpl_")  # lower-side pressure CUSUM
K_GATE2 = CALIB.add("gate2", "f", "kPa", 0.0, 100.0, "jump: the innovation's change from the last frame (jump_gate2)")
K_ALPHA_TE = CALIB.add("alpha_te", "f", "-", 0.0, 1.0, "1 - exp(-Ts / tau_te)")
K_ALPHA_TS = CALIB.add("alpha_ts", "f", "-", 0.0, 1.0, "1 - exp(-Ts / tau_ts)")
K_T_GATE = CALIB.add("t_gate", "f", "Nm", 0.0, 1000.0, "enable condition: torque off its slow mean (en_torque)")
K_N_GATE = CALIB.add("n_gate", "f", "rpm", 0.0, 5000.0, "enable condition: speed off the set point (en_speed)")
K_ALPHA_G = CALIB.add("alpha_g", "f", "1/kPa", 0.0, 1.0, "flow factor gradient gain (tau_gamma / p0)")
K_KEYON_GATE = CALIB.add("keyon_gate", "f", "kPa", 0.0, 100.0, "key-on check gate")
K_G_TOL = CALIB.add("g_tol", "f", "-", 0.0, 1.0, "key-on: tolerance of the flow factor against the learned one")
K_BHAT_MAX = CALIB.add("bhat_max", "f", "kPa", 0.0, 100.0, "saturation of b_hat; restore limit of b_hat, rp_off")
K_BASE_MAX = CALIB.add("base_max", "f", "rpm", 0.0, 10000.0, "restore limit of the r_N baseline")
K_GDEV_MAX = CALIB.add("gdev_max", "f", "-", 0.0, 1.0, "saturation and restore limit of the flow factor - 1")
NC = CALIB.size

# ---- integer calibration layout (int64 here, int32_t in a port): counts and lengths in frames ----
CALIB_I = Layout("model-based detector integer calibration")
KI_N_WARM = CALIB_I.add("n_warm", "i32", "frame", 2, 100000, "observer warm-up frames (n_warm)")
KI_N_HOLD = CALIB_I.add("n_hold", "i32", "frame", 0, 100000, "frames held after a short gap (n_hold)")
KI_GAP_RESET = CALIB_I.add("gap_reset", "i32", "frame", 1, 100000, "gap above which the observers restart")
KI_N_LEARN = CALIB_I.add("n_learn", "i32", "frame", 0, 10000000,
                         "healthy frames before a baseline is kept (learn_min_s)")
KI_N_SUSP = CALIB_I.add("n_susp", "i32", "frame", 0, 100000, "frames suspended after a transient (en_hold_s)")
NCI = CALIB_I.size

# ---- learned values (float type, NL entries): what survives a drive cycle (learned / reset_learned) ----
L_BASE = 0  # baseline of r_N [rpm], learned while healthy
L_RPOFF = 1  # offset of r_p - b_hat [kPa], learned with the baseline
L_BHAT = 2  # accommodated pressure-sensor bias [kPa]
L_VALID = 3  # 1.0: L_BASE / L_RPOFF were learned long enough (>= n_learn frames) while healthy; else 0.0
L_GDEV = 4  # valve-flow factor - 1 of the manifold model, learned with the baseline (0 = nominal)
NL = 5

# ---- decision bits ----
D_VALVE = 1  # the valve passes more air than commanded (upper valve test)
D_PRESS = 2  # the MAP sensor is biased (either sign)
D_REJECTED = 4
D_HOLD = 8
D_VALVE_LOW = 16  # the valve passes less air than commanded (lower valve test)
D_SUSP = 32  # the valve test is suspended by its enable conditions (not completed: neither passed nor failed)

FAULTS = ("valve", "pressure")


def cusum_params(section: dict | None = None) -> dict[str, dict[str, float]]:
    """The fitted CUSUM parameters per fault from the "cusum_model" section (or an override dict)."""
    v = CAL.TABLE["cusum_model"] if section is None else section
    out = {}
    for f, tag in (("valve", "v"), ("pressure", "p")):
        out[f] = {k: float(v[f"{tag}_{k}"].value) for k in ("mu0", "mu1", "sigma", "h", "smax", "frac")}
    return out


def make_cal(dtype=np.float64, thresholds: dict[str, float] | None = None,
             fits: dict[str, dict[str, float]] | None = None,
             manifold_model: str | None = None) -> np.ndarray:  # fmt: skip
    """Build the constant array. thresholds / fits override the table's CUSUM h / fitted normals (for tuning);
    manifold_model ("linear" / "nonlinear") the table's uio.manifold_model."""
    cal = np.empty(NC, dtype=dtype)
    cal[K_IC:K_UIO] = IC.make_cal(dtype)
    cal[K_UIO:K_SMO] = uio.make_cal(dtype, manifold_model)
    cal[K_SMO:K_CV] = smo.make_cal(dtype, manifold_model)
    cp = cusum_params()
    if fits:
        for f, d in fits.items():
            cp[f].update(d)
    if thresholds:
        for f, h in thresholds.items():
            cp[f]["h"] = float(h)
            cp[f]["smax"] = max(cp[f]["smax"], 2.0 * float(h) if math.isfinite(h) else cp[f]["smax"])
    for f, k0, kl in (("valve", K_CV, K_CVL), ("pressure", K_CP, K_CPL)):
        d = cp[f]
        h = d["h"] if math.isfinite(d["h"]) else cusum.NO_THRESHOLD
        shift = d["frac"] * (d["mu1"] - d["mu0"])  # the alternative: this share of the fitted fault's shift
        smax = max(d["smax"], h)
        cal[k0:k0 + cusum.NC] = cusum.make_cal(d["mu0"], d["mu0"] + shift, d["sigma"], h, smax, dtype)
        cal[kl:kl + cusum.NC] = cusum.make_cal(d["mu0"], d["mu0"] - shift, d["sigma"], h, smax, dtype)
    m = uio.model_coefficients()
    c = CAL.TABLE["cusum_model"]
    cal[K_P0] = m["p0"]
    cal[K_N0] = m["n0"]
    cal[K_TH0] = m["th0"]
    cal[K_GATE] = c["jump_gate"].value
    cal[K_ALPHA_B] = 1.0 - math.exp(-m["ts"] / float(c["tau_base"].value))
    cal[K_GATE2] = c["jump_gate2"].value
    cal[K_KEYON_GATE] = c["keyon_gate"].value
    cal[K_G_TOL] = c["keyon_gamma_tol"].value
    cal[K_ALPHA_TE] = 1.0 - math.exp(-m["ts"] / float(c["tau_te"].value))
    cal[K_ALPHA_TS] = 1.0 - math.exp(-m["ts"] / float(c["tau_ts"].value))
    cal[K_T_GATE] = c["en_torque"].value
    cal[K_N_GATE] = c["en_speed"].value
    # gradient gain of the flow factor: d(pm_hat)/d(factor) = p0 kPa in steady state
    cal[K_ALPHA_G] = (1.0 - math.exp(-m["ts"] / float(c["tau_gamma"].value))) / m["p0"]
    cal[K_BHAT_MAX] = c["bhat_max"].value
    cal[K_BASE_MAX] = c["base_max"].value
    cal[K_GDEV_MAX] = c["gdev_max"].value
    bad = CALIB.out_of_range(cal)
    if bad:
        raise ConfigError("cusum_model", "constants out of range: " + ", ".join(bad))
    return cal


def make_cal_i() -> np.ndarray:
    """Build the integer constant array (CALIB_I, int64) from the calibration table."""
    c = CAL.TABLE["cusum_model"]
    ts = uio.model_coefficients()["ts"]
    cali = np.zeros(NCI, dtype=np.int64)
    cali[KI_N_WARM] = c["n_warm"].value
    cali[KI_N_HOLD] = c["n_hold"].value
    cali[KI_GAP_RESET] = c["gap_reset"].value
    cali[KI_N_LEARN] = csem.round_half_up(float(c["learn_min_s"].value) / ts)
    cali[KI_N_SUSP] = csem.round_half_up(float(c["en_hold_s"].value) / ts)
    bad = CALIB_I.out_of_range(cali)
    if bad:
        raise ConfigError("cusum_model", "integer constants out of range: " + ", ".join(bad))
    return cali


def make_state(dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Fresh (st, ist) arrays; the observers start on the first accepted frame."""
    st = np.zeros(NF, dtype=dtype)
    ist = np.zeros(NI, dtype=np.int64)
    reset(st, ist)
    return st, ist


@nb.njit(cache=True)
def reset(st, ist):
    """Back to power-on: counters cleared, no bias, no baseline, observers restart on the next frame."""
    st[:] = 0
    ist[:] = 0
    IC.reset(ist[I_IC:I_IC + IC.NI])
    ist[I_FIRST_V] = -1
    ist[I_FIRST_P] = -1
    ist[I_FIRST_VL] = -1


@nb.njit(cache=True)
def learned(st, ist, cal, cali, out):
    """Copy the values worth keeping for the next drive cycle into out[NL] (see "Learned values" above).

    The baseline (L_BASE, L_RPOFF) is the one learned while healthy: the live one if no valve alarm was raised
    since the reset, else the one at the first valve alarm (the base is frozen from the fault's onset, so it
    is the pre-fault value; after the alarm the CUSUM can touch zero and let the base creep into the fault).
    L_VALID says whether that baseline adapted for at least n_learn frames (or was itself restored valid).
    L_BHAT is the live accommodated sensor bias (a fault estimate, carried so that the pressure test keeps
    failing while the sensor stays biased)."""
    if ist[I_FIRST_V] >= 0 or ist[I_FIRST_VL] >= 0:
        out[L_BASE] = st[F_LBASE]
        out[L_RPOFF] = st[F_LRPOFF]
        out[L_GDEV] = st[F_LGDEV]
        out[L_VALID] = 1.0 if ist[I_LVALID] != 0 else 0.0
    else:
        out[L_BASE] = st[F_BASE]
        out[L_RPOFF] = st[F_RPOFF]
        out[L_GDEV] = st[F_GDEV]
        out[L_VALID] = 1.0 if ist[I_LEARN] >= cali[KI_N_LEARN] else 0.0
    out[L_BHAT] = st[F_BHAT]


@nb.njit(cache=True)
def reset_learned(st, ist, cal, cali, vals):
    """reset(), then restore the learned values vals[NL] (from learned(), possibly of an earlier cycle).

    b_hat is always restored. A valid baseline is restored with I_RESTORED = 1: the warm-up then keeps it
    (instead of taking r_N as the engine's offset, which would absorb a fault present from key-on), and at
    the end of the warm-up the key-on check compares r_p - b_hat with the learned offset: if the sensor now
    reads lower than the restored bias says by more than keyon_gate (the bias went away while the engine was
    off), b_hat takes the difference, like a jump (I_N_ACCOM, I_N_KEYON). An invalid baseline starts cold; a
    nonzero b_hat then still gets the key-on check, against the offset learned so far (I_RESTORED = 2: good
    enough for the check, which needs a few 0.1 kPa, even when too short-lived to be the valve reference).
    vals may be the (st, ist) pair's own learned() copy: it is read before the reset."""
    base = vals[L_BASE]
    rpoff = vals[L_RPOFF]
    bhat = vals[L_BHAT]
    gdev = vals[L_GDEV]
    valid = vals[L_VALID] > 0.5
    reset(st, ist)
    bm, nm, gm = cal[K_BHAT_MAX], cal[K_BASE_MAX], cal[K_GDEV_MAX]  # the restore limits (calibrations)
    if -bm <= bhat <= bm:  # False for NaN
        st[F_BHAT] = bhat
    if valid and -nm <= base <= nm and -bm <= rpoff <= bm:
        st[F_BASE] = base
        st[F_RPOFF] = rpoff
        if -gm <= gdev <= gm:
            st[F_GDEV] = gdev
            st[F_GREST] = gdev
        ist[I_LEARN] = cali[KI_N_LEARN]
        ist[I_RESTORED] = 1
    elif st[F_BHAT] != 0.0:
        ist[I_RESTORED] = 2
        st[F_LRPOFF] = rpoff if -bm <= rpoff <= bm else 0.0
        if -gm <= gdev <= gm:  # the flow factor the offset was learned with
            st[F_GDEV] = gdev


@nb.njit(cache=True, inline="always")
def _alarm_bits(st, cal):
    d = 0
    if cusum.alarm_at(st, F_CV, cal, K_CV):
        d |= D_VALVE
    if cusum.alarm_at(st, F_CVL, cal, K_CVL):
        d |= D_VALVE_LOW
    if cusum.alarm_at(st, F_CP, cal, K_CP) or cusum.alarm_at(st, F_CPL, cal, K_CPL):
        d |= D_PRESS
    return d


@nb.njit(cache=True)
def step(st, ist, cal, cali, y1, y2, theta_cmd, tick):
    """Process one frame; return the decision bits (see the module doc)."""
    st[F_IN_Y1] = y1
    st[F_IN_Y2] = y2
    st[F_IN_TH] = theta_cmd
    y1 = st[F_IN_Y1]
    y2 = st[F_IN_Y2]
    th = st[F_IN_TH]
    status = IC.step_at(ist, I_IC, cal, K_IC, y1, y2, th, tick)
    if status > IC.GAP:
        return _alarm_bits(st, cal) | D_REJECTED
    p = y1 - cal[K_P0]
    n = y2 - cal[K_N0]
    u = th - cal[K_TH0]
    if ist[I_STARTED] == 0 or ist[I_IC + IC.I_GAP] > cali[KI_GAP_RESET]:  # integer compare
        return _start(st, ist, cal, cali, y1, y2, th, p, n)
    if status == IC.GAP:
        ist[I_N_RESYNC] = csem.sat_add(ist[I_N_RESYNC], 1)
        st[F_RP] = p - st[F_SMO + smo.S_PM]
        uio.resync_at(st, F_UIO, cal, K_UIO, p - st[F_BHAT], n, u)
        smo.resync_at(st, F_SMO, cal, K_SMO, n, u)
        ist[I_HOLD] = cali[KI_N_HOLD]
        return _alarm_bits(st, cal) | D_HOLD

    bhat = st[F_BHAT]
    pm = st[F_SMO + smo.S_PM]  # pressure estimate for this tick
    rp = p - pm
    rj = rp - st[F_RP]  # one-frame innovation of the pressure residual
    dj = rj - st[F_RJPREV]  # its change: ~0 on the manifold's own ramps (a valve fault), the whole step on a jump
    st[F_RJPREV] = rj
    jump = (rj > cal[K_GATE] and dj > cal[K_GATE2]) or (rj < -cal[K_GATE] and dj < -cal[K_GATE2])
    if jump:
        bhat = _sat_count(ist, bhat + rj, cal[K_BHAT_MAX])
        st[F_BHAT] = bhat
        ist[I_N_ACCOM] = csem.sat_add(ist[I_N_ACCOM], 1)
        rj = rj - rj  # the jump went into b_hat: keep it out of r_pb
    w = uio.step_at(st, F_UIO, cal, K_UIO, p - bhat, n, u)
    t_raw = st[F_UIO + uio.S_TRAW]
    rn = smo.step_at(st, F_SMO, cal, K_SMO, n, u, w)
    if _observers_saturated(st, cal):
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
    rv = rn - st[F_BASE]
    st[F_RP] = rp
    st[F_RN] = rn
    st[F_RJ] = rj
    st[F_RPB] = bhat + rj
    st[F_RV] = rv
    st[F_PMHAT] = pm + cal[K_P0]
    st[F_NHAT] = st[F_SMO + smo.S_NH] + cal[K_N0]
    st[F_THAT] = st[F_UIO + uio.S_TF]
    st[F_TE] += cal[K_ALPHA_TE] * (t_raw - st[F_TE])
    st[F_TSLOW] += cal[K_ALPHA_TS] * (st[F_TE] - st[F_TSLOW])
    # enable conditions of the valve test: no large load transient (the torque estimate off its slow mean) and
    # the speed near the set point
    dt = st[F_TE] - st[F_TSLOW]
    transient = dt > cal[K_T_GATE] or dt < -cal[K_T_GATE] or n > cal[K_N_GATE] or n < -cal[K_N_GATE]
    if ist[I_WARM] > 0:
        if transient:  # the warm-up needs a quiet engine: it starts again (and the cold flow-factor estimate)
            ist[I_WARM] = cali[KI_N_WARM]
            if ist[I_RESTORED] != 2 and ist[I_N_TESTED] == 0 and cal[K_SMO + smo.C_MF + manifold.C_NL] != 0:
                ist[I_GCAL] = cali[KI_N_WARM] // 2
                st[F_SPORT] = 0.0
                st[F_STHR] = 0.0
        ist[I_WARM] -= 1
        if ist[I_GCAL] > 0:  # cold start: the flow factor from the sums over the first half of the warm-up
            c = K_SMO + smo.C_MF
            st[F_SPORT] += manifold.factor_num_at(cal, c, p - bhat, n)
            st[F_STHR] += manifold.factor_den_at(cal, c, p - bhat, n, u)
            ist[I_GCAL] -= 1
            if ist[I_GCAL] == 0 and st[F_STHR] > 0:
                g = _factor_ratio(ist, st[F_SPORT], st[F_STHR], cal[K_GDEV_MAX])  # one division per start
                d = g - st[F_GREST]
                if ist[I_RESTORED] == 1 and (d > cal[K_G_TOL] or d < -cal[K_G_TOL]):
                    g = st[F_GREST]  # more than the engine's own drift (cold/warm): keep the learned factor, so
                    #                  that a valve fault present from key-on stays a deviation
                st[F_GDEV] = g
                warm, te, ts_ = ist[I_WARM], st[F_TE], st[F_TSLOW]
                _init_observers(st, ist, cal, cali, y1, y2, p, n)  # the rest of the warm-up on the new factor
                ist[I_WARM], st[F_TE], st[F_TSLOW] = warm, te, ts_
                return _alarm_bits(st, cal) | D_HOLD
        if ist[I_RESTORED] != 1:
            st[F_BASE] = rn
            st[F_RPOFF] = rp - bhat
            if ist[I_RESTORED] == 2 and ist[I_WARM] == 0:
                ist[I_RESTORED] = 0
                if _keyon_check(st, ist, cal, rp - bhat - st[F_LRPOFF]):
                    _init_observers(st, ist, cal, cali, y1, y2, p, n)  # again, on the corrected b_hat
        elif ist[I_WARM] == 0 and _keyon_check(st, ist, cal, rp - bhat - st[F_RPOFF]):
            _init_observers(st, ist, cal, cali, y1, y2, p, n)  # again, on the corrected b_hat
        return _alarm_bits(st, cal) | D_HOLD
    if ist[I_HOLD] > 0:
        ist[I_HOLD] -= 1
        return _alarm_bits(st, cal) | D_HOLD
    d = 0
    # suspended while transient and en_hold_s after; while suspended the valve CUSUMs and the baselines stand
    if transient:
        ist[I_SUSP] = cali[KI_N_SUSP]
    if ist[I_SUSP] > 0:
        ist[I_SUSP] -= 1
        ist[I_N_SUSP] = csem.sat_add(ist[I_N_SUSP], 1)
        d |= D_SUSP | (_alarm_bits(st, cal) & (D_VALVE | D_VALVE_LOW))
    else:
        ist[I_N_TESTED] = csem.sat_add(ist[I_N_TESTED], 1)
        had = ist[I_FIRST_V] >= 0 or ist[I_FIRST_VL] >= 0
        up = cusum.step_at(st, F_CV, cal, K_CV, rv)
        lo = cusum.step_at(st, F_CVL, cal, K_CVL, rv)
        if up:
            d |= D_VALVE
            if ist[I_FIRST_V] < 0:
                ist[I_FIRST_V] = tick
        if lo:
            d |= D_VALVE_LOW
            if ist[I_FIRST_VL] < 0:
                ist[I_FIRST_VL] = tick
        if (up or lo) and not had:  # the first valve alarm of this cycle, either side
            st[F_LBASE] = st[F_BASE]
            st[F_LRPOFF] = st[F_RPOFF]
            st[F_LGDEV] = st[F_GDEV]
            ist[I_LVALID] = 1 if ist[I_LEARN] >= cali[KI_N_LEARN] else 0
        if st[F_CV + cusum.S_S] <= np.float32(0.0) and st[F_CVL + cusum.S_S] <= np.float32(0.0):
            st[F_BASE] += cal[K_ALPHA_B] * (rn - st[F_BASE])
            st[F_RPOFF] += cal[K_ALPHA_B] * (rp - bhat - st[F_RPOFF])
            ist[I_LEARN] = csem.sat_add(ist[I_LEARN], 1)
            g = _sat_count(ist, st[F_GDEV] + cal[K_ALPHA_G] * (rp - bhat), cal[K_GDEV_MAX])  # follows the engine's
            st[F_GDEV] = g
            st[F_UIO + uio.S_G] = g
            st[F_SMO + smo.S_G] = g
    r = bhat + rj
    if cusum.step_at(st, F_CP, cal, K_CP, r) | cusum.step_at(st, F_CPL, cal, K_CPL, r):
        d |= D_PRESS
        if ist[I_FIRST_P] < 0:
            ist[I_FIRST_P] = tick
    return d


@nb.njit(cache=True, inline="always")
def _sat_count(ist, x, xmax):
    """x saturated to [-xmax, xmax]; a saturation is counted in I_N_SAT."""
    if x > xmax:
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return xmax
    if x < -xmax:
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return -xmax
    return x


@nb.njit(cache=True, inline="always")
def _factor_ratio(ist, num, den, gmax):
    """num / den - 1 saturated to [-gmax, gmax] (den > 0), compared before the division so that a port divides only
    operands whose quotient is in range (once per cold start, never per frame); a saturation is counted."""
    one = csem.fconst(1.0, den)  # in the core's float type
    if num >= (one + gmax) * den:
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return gmax + num - num
    if num <= (one - gmax) * den:
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return -gmax + num - num
    return num / den - one


@nb.njit(cache=True, inline="always")
def _observers_saturated(st, cal):
    """True when this frame's observer step ended on a saturation: r_N at +/-rn_max or a model pressure at the end
    of the accepted MAP range."""
    rmax = cal[K_SMO + smo.C_RN_MAX]
    lo = cal[K_SMO + smo.C_MF + manifold.C_P_MIN]
    hi = cal[K_SMO + smo.C_MF + manifold.C_P_MAX]
    rn = st[F_SMO + smo.S_RN]
    pm = st[F_SMO + smo.S_PM]
    pu = st[F_UIO + uio.S_Z]
    return rn >= rmax or rn <= -rmax or pm >= hi or pm <= lo or pu >= hi or pu <= lo


@nb.njit(cache=True)
def _keyon_check(st, ist, cal, dev):
    """End of a warm-up with a restored baseline: a sensor reading below the restored bias (dev < -gate) means
    the bias is gone (or smaller): b_hat takes the difference (True: the caller restarts the observers on it).
    A reading above it is left to the tests (a valve fault from key-on raises r_p by ~1.3 kPa too)."""
    if dev < -cal[K_KEYON_GATE]:
        st[F_BHAT] = _sat_count(ist, st[F_BHAT] + dev, cal[K_BHAT_MAX])
        if ist[I_RESTORED] == 1:
            st[F_GDEV] = st[F_GREST]  # estimated on the old bias: the learned factor instead
        ist[I_N_ACCOM] = csem.sat_add(ist[I_N_ACCOM], 1)
        ist[I_N_KEYON] = csem.sat_add(ist[I_N_KEYON], 1)
        return True
    return False


@nb.njit(cache=True)
def _start(st, ist, cal, cali, y1, y2, th, p, n):
    """First accepted frame, or the first after a long gap: (re)start the observers, hold the tests."""
    if ist[I_STARTED] != 0:
        ist[I_N_RESTART] = csem.sat_add(ist[I_N_RESTART], 1)
    elif ist[I_RESTORED] != 2:  # the flow factor that makes the model steady at this frame (a cold start),
        # then its mean over the first half of the warm-up (theta_cmd carries the speed noise through the PID);
        # with a restored factor, that mean within keyon_gamma_tol of it
        if ist[I_RESTORED] == 0:
            g = manifold.flow_factor_at(cal, K_SMO + smo.C_MF, p - st[F_BHAT], n, th - cal[K_TH0])
            st[F_GDEV] = _sat_count(ist, g, cal[K_GDEV_MAX])
        if cal[K_SMO + smo.C_MF + manifold.C_NL] != 0:
            ist[I_GCAL] = cali[KI_N_WARM] // 2
            st[F_SPORT] = 0.0
            st[F_STHR] = 0.0
    ist[I_STARTED] = 1
    return _init_observers(st, ist, cal, cali, y1, y2, p, n)


@nb.njit(cache=True)
def _init_observers(st, ist, cal, cali, y1, y2, p, n):
    pc = p - st[F_BHAT]
    uio.init(st[F_UIO:F_UIO + uio.NS], cal[K_UIO:K_SMO], pc, n)
    smo.init(st[F_SMO:F_SMO + smo.NS], cal[K_SMO:K_CV], pc, n)
    st[F_UIO + uio.S_G] = st[F_GDEV]
    st[F_SMO + smo.S_G] = st[F_GDEV]
    ist[I_WARM] = cali[KI_N_WARM]
    ist[I_HOLD] = 0
    ist[I_SUSP] = 0
    st[F_RJPREV] = 0.0
    cu = K_UIO  # the torque of the starting point (dn = 0), as T_raw of a steady frame
    st[F_TE] = (-cal[cu + uio.C_A21] * pc - cal[cu + uio.C_A22] * n) * cal[cu + uio.C_INV_E]
    st[F_TSLOW] = st[F_TE]
    pm = st[F_SMO + smo.S_PM]  # p - b_hat, saturated to the accepted MAP range
    st[F_RP] = p - pm  # r_p = p - pm_hat (b_hat unless pm_hat saturated)
    st[F_PMHAT] = pm + cal[K_P0]
    st[F_NHAT] = y2
    return _alarm_bits(st, cal) | D_HOLD


# ---- telemetry: what the host records of this block, in TELEMETRY order ----
TELEMETRY = ("tfd_hat_nm", "pm_hat_kpa", "n_hat_rpm", "r_p_kpa", "r_n_rpm", "r_v_rpm", "r_pb_kpa",
             "cusum_valve", "h_valve", "cusum_pressure", "h_pressure")  # fmt: skip


@nb.njit(cache=True)
def telemetry(out, i0, st, cal):
    """Write the block's len(TELEMETRY) recorded values into out[i0:]: estimates, residuals, CUSUM statistics and
    their thresholds (the units in the names)."""
    out[i0] = st[F_THAT]
    out[i0 + 1] = st[F_PMHAT]
    out[i0 + 2] = st[F_NHAT]
    out[i0 + 3] = st[F_RP]
    out[i0 + 4] = st[F_RN]
    out[i0 + 5] = st[F_RV]
    out[i0 + 6] = st[F_RPB]
    out[i0 + 7] = st[F_CV]
    out[i0 + 8] = cal[K_CV + cusum.C_H]
    out[i0 + 9] = st[F_CP]
    out[i0 + 10] = cal[K_CP + cusum.C_H]
    return 0


@nb.njit(cache=True)
def run_frames(st, ist, cal, cali, y1, y2, th, ticks, dec):
    """Plain jitted loop: one step per frame (the allocation test and the speed benchmark drive this)."""
    for k in range(y1.shape[0]):
        dec[k] = step(st, ist, cal, cali, y1[k], y2[k], th[k], ticks[k])


@nb.njit(cache=True)
def run_trace(st, ist, cal, cali, y1, y2, th, ticks, dec, out):
    """Like run_frames, also copying the float state after each frame into out[k, :NF] (plots, vectors)."""
    for k in range(y1.shape[0]):
        dec[k] = step(st, ist, cal, cali, y1[k], y2[k], th[k], ticks[k])
        for j in range(NF):
            out[k, j] = st[j]
