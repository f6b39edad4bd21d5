"""Model-based FDI core: input check -> UIO -> SMO -> residuals -> two CUSUM tests, one frame at a time.

``step(st, ist, cal, y1, y2, theta_cmd, tick) -> decision bits`` is the one entry: the bus monitor host calls it
per received frame, the batch evaluation calls the same function in a jitted loop (simbench/fdi_model.py).
y1 = measured MAP [kPa], y2 = measured speed [rpm], theta_cmd = commanded IAC opening [%], tick = 5 ms frame
counter (int64). ``st`` (float32 or float64, ``NF``) holds every observer state and the residual outputs,
``ist`` (int64, ``NI``) the counters and ticks, ``cal`` (same float type as ``st``, ``NC``) the constants
built once by ``make_cal()`` from the calibration table. Nothing is allocated, raised or printed per frame.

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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem, cusum, manifold, smo, uio
from idlemon.firmware.core import input_check as IC

# ---- float state layout ----
F_IN_Y1, F_IN_Y2, F_IN_TH = 0, 1, 2  # the last frame's inputs as received (rejected ones too), in the float type
F_UIO = 3
F_SMO = F_UIO + uio.NS
F_CV = F_SMO + smo.NS  # valve CUSUM
F_CP = F_CV + cusum.NS  # pressure CUSUM
_O = F_CP + cusum.NS
F_BHAT = _O  # pressure-sensor bias estimate [kPa]
F_BASE = _O + 1  # slow mean of r_N [rpm]
F_RP = _O + 2  # r_p = y1 - Pm_hat (the paper's pressure residual, not accommodated) [kPa]
F_RN = _O + 3  # r_N = y2 - N_hat [rpm]
F_RJ = _O + 4  # jump residual [kPa]
F_RPB = _O + 5  # pressure-fault residual [kPa]
F_RV = _O + 6  # valve-fault residual [rpm]
F_PMHAT = _O + 7  # Pm_hat [kPa absolute]
F_NHAT = _O + 8  # N_hat [rpm absolute]
F_THAT = _O + 9  # T_fri+dist estimate, low-passed [Nm]
F_RPOFF = _O + 10  # slow mean of r_p - b_hat [kPa] (the engine's own offset on the manifold residual)
F_LBASE = _O + 11  # F_BASE at the first valve alarm of this cycle (the last healthy baseline) [rpm]
F_LRPOFF = _O + 12  # F_RPOFF at the first valve alarm of this cycle [kPa] (before it: I_RESTORED = 2's reference)
F_CVL = _O + 13  # valve CUSUM, lower side (the valve passes less air than commanded)
F_CPL = F_CVL + cusum.NS  # pressure CUSUM, lower side (the sensor reads low)
_Q = F_CPL + cusum.NS
F_RJPREV = _Q  # the last frame's raw jump innovation (before accommodation) [kPa]
F_TE = _Q + 1  # enable condition: torque estimate low-passed with tau_te [Nm]
F_TSLOW = _Q + 2  # enable condition: its slow mean (tau_ts) [Nm]
F_GDEV = _Q + 3  # valve-flow factor - 1 of the nonlinear manifold model, learned (ambient, volumetric efficiency)
F_LGDEV = _Q + 4  # F_GDEV at the first valve alarm of this cycle
F_SPORT = _Q + 5  # cold-start estimate of the flow factor: sum of the port-flow term over the first warm-up half
F_STHR = _Q + 6  # ... and of the valve-flow term [kPa/s]
F_GREST = _Q + 7  # the flow factor - 1 restored from an earlier cycle (the key-on estimate stays within tol of it)
NF = _Q + 8

# ---- int64 state layout ----
I_IC = 0  # input check counters (input_check.NI entries)
_J = IC.NI
I_STARTED = _J  # 0 until the first accepted frame initialised the observers
I_WARM = _J + 1  # warm-up frames left (tests held, base follows r_N)
I_HOLD = _J + 2  # hold frames left after a gap
I_FIRST_V = _J + 3  # tick of the first valve alarm (-1 = none)
I_FIRST_P = _J + 4  # tick of the first pressure alarm (-1 = none)
I_N_ACCOM = _J + 5  # pressure jumps accommodated
I_N_RESYNC = _J + 6  # frames that re-anchored after a short gap
I_N_RESTART = _J + 7  # observer restarts after a long gap
I_LEARN = _J + 8  # frames the baseline adapted since reset (a restored valid baseline counts as n_learn)
I_RESTORED = _J + 9  # 1: a learned baseline was restored at reset (warm-up keeps it, key-on check against it);
#                       2: only a b_hat (cold base; key-on check against the restored, not yet valid offset)
I_LVALID = _J + 10  # I_LEARN >= n_learn at the first valve alarm of this cycle (F_LBASE valid)
I_N_KEYON = _J + 11  # key-on checks that corrected a restored b_hat
I_FIRST_VL = _J + 12  # tick of the first lower-side valve alarm (less air; -1 = none)
I_SUSP = _J + 13  # frames the valve test stays suspended (enable conditions, see "Enable conditions")
I_N_SUSP = _J + 14  # frames the valve test was suspended since the reset (after the warm-up)
I_N_TESTED = _J + 15  # frames the valve test ran (enabled) since the reset
I_GCAL = _J + 16  # cold start: warm-up frames left that add to F_SPORT / F_STHR
NI = _J + 17

# ---- cal layout ----
K_IC = 0
K_UIO = K_IC + IC.NC
K_SMO = K_UIO + uio.NC
K_CV = K_SMO + smo.NC
K_CP = K_CV + cusum.NC
_K = K_CP + cusum.NC
K_P0, K_N0, K_TH0, K_GATE, K_ALPHA_B, K_N_WARM, K_N_HOLD, K_GAP_RESET, K_N_LEARN = range(_K, _K + 9)
K_CVL = _K + 9  # lower-side valve CUSUM
K_CPL = K_CVL + cusum.NC  # lower-side pressure CUSUM
_L = K_CPL + cusum.NC
K_GATE2, K_ALPHA_TE, K_ALPHA_TS, K_T_GATE, K_N_GATE, K_N_SUSP, K_ALPHA_G, K_KEYON_GATE, K_G_TOL = range(_L, _L + 9)
NC = _L + 9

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
             fits: dict[str, dict[str, float]] | None = None, manifold_model: str | None = None) -> np.ndarray:  # fmt: skip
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
        h = d["h"] if math.isfinite(d["h"]) else 1e30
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
    cal[K_N_WARM] = c["n_warm"].value
    cal[K_N_HOLD] = c["n_hold"].value
    cal[K_GAP_RESET] = c["gap_reset"].value
    cal[K_N_LEARN] = csem.round_half_up(float(c["learn_min_s"].value) / m["ts"])
    cal[K_GATE2] = c["jump_gate2"].value
    cal[K_KEYON_GATE] = c["keyon_gate"].value
    cal[K_G_TOL] = c["keyon_gamma_tol"].value
    cal[K_ALPHA_TE] = 1.0 - math.exp(-m["ts"] / float(c["tau_te"].value))
    cal[K_ALPHA_TS] = 1.0 - math.exp(-m["ts"] / float(c["tau_ts"].value))
    cal[K_T_GATE] = c["en_torque"].value
    cal[K_N_GATE] = c["en_speed"].value
    cal[K_N_SUSP] = csem.round_half_up(float(c["en_hold_s"].value) / m["ts"])
    u = CAL.TABLE["uio"]
    # gradient gain of the flow factor: d(pm_hat)/d(factor) = p0 kPa in steady state
    cal[K_ALPHA_G] = (1.0 - math.exp(-m["ts"] / float(c["tau_gamma"].value))) / m["p0"]
    return cal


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
def learned(st, ist, cal, out):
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
        out[L_VALID] = 1.0 if ist[I_LEARN] >= np.int64(cal[K_N_LEARN]) else 0.0
    out[L_BHAT] = st[F_BHAT]


@nb.njit(cache=True)
def reset_learned(st, ist, cal, vals):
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
    if -20.0 <= bhat <= 20.0:  # False for NaN
        st[F_BHAT] = bhat
    if valid and base == base and rpoff == rpoff and -145.0 <= base <= 145.0 and -20.0 <= rpoff <= 20.0:
        st[F_BASE] = base
        st[F_RPOFF] = rpoff
        if -0.5 <= gdev <= 0.5:
            st[F_GDEV] = gdev
            st[F_GREST] = gdev
        ist[I_LEARN] = np.int64(cal[K_N_LEARN])
        ist[I_RESTORED] = 1
    elif st[F_BHAT] != 0.0:
        ist[I_RESTORED] = 2
        st[F_LRPOFF] = rpoff if -20.0 <= rpoff <= 20.0 else 0.0
        if -0.5 <= gdev <= 0.5:  # the flow factor the offset was learned with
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
def step(st, ist, cal, y1, y2, theta_cmd, tick):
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
    if ist[I_STARTED] == 0 or ist[I_IC + IC.I_GAP] > cal[K_GAP_RESET]:
        return _start(st, ist, cal, y1, y2, th, p, n)
    if status == IC.GAP:
        ist[I_N_RESYNC] += 1
        st[F_RP] = p - st[F_SMO + smo.S_PM]
        uio.resync_at(st, F_UIO, cal, K_UIO, p - st[F_BHAT], n, u)
        smo.resync_at(st, F_SMO, cal, K_SMO, n, u)
        ist[I_HOLD] = np.int64(cal[K_N_HOLD])
        return _alarm_bits(st, cal) | D_HOLD

    bhat = st[F_BHAT]
    pm = st[F_SMO + smo.S_PM]  # pressure estimate for this tick
    rp = p - pm
    rj = rp - st[F_RP]  # one-frame innovation of the pressure residual
    dj = rj - st[F_RJPREV]  # its change: ~0 on the manifold's own ramps (a valve fault), the whole step on a jump
    st[F_RJPREV] = rj
    jump = (rj > cal[K_GATE] and dj > cal[K_GATE2]) or (rj < -cal[K_GATE] and dj < -cal[K_GATE2])
    if jump:
        bhat = bhat + rj
        st[F_BHAT] = bhat
        ist[I_N_ACCOM] += 1
        rj = rj - rj  # the jump went into b_hat: keep it out of r_pb
    t_raw = uio.step_at(st, F_UIO, cal, K_UIO, p - bhat, n, u)
    rn = smo.step_at(st, F_SMO, cal, K_SMO, n, u, t_raw)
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
            ist[I_WARM] = np.int64(cal[K_N_WARM])
            if ist[I_RESTORED] != 2 and ist[I_N_TESTED] == 0 and cal[K_SMO + smo.C_MF + manifold.C_NL] != 0:
                ist[I_GCAL] = np.int64(cal[K_N_WARM]) // 2
                st[F_SPORT] = 0.0
                st[F_STHR] = 0.0
        ist[I_WARM] -= 1
        if ist[I_GCAL] > 0:  # cold start: the flow factor from the sums over the first half of the warm-up
            c = K_SMO + smo.C_MF
            st[F_SPORT] += manifold.factor_num_at(cal, c, p - bhat, n)
            st[F_STHR] += manifold.factor_den_at(cal, c, p - bhat, n, u)
            ist[I_GCAL] -= 1
            if ist[I_GCAL] == 0 and st[F_STHR] > 0:
                g = st[F_SPORT] / st[F_STHR] - 1.0  # one division per start
                d = g - st[F_GREST]
                if ist[I_RESTORED] == 1 and (d > cal[K_G_TOL] or d < -cal[K_G_TOL]):
                    g = st[F_GREST]  # more than the engine's own drift (cold/warm): keep the learned factor, so
                    #                  that a valve fault present from key-on stays a deviation
                st[F_GDEV] = g
                warm, te, ts_ = ist[I_WARM], st[F_TE], st[F_TSLOW]
                _init_observers(st, ist, cal, y1, y2, p, n)  # the rest of the warm-up on the new factor
                ist[I_WARM], st[F_TE], st[F_TSLOW] = warm, te, ts_
                return _alarm_bits(st, cal) | D_HOLD
        if ist[I_RESTORED] != 1:
            st[F_BASE] = rn
            st[F_RPOFF] = rp - bhat
            if ist[I_RESTORED] == 2 and ist[I_WARM] == 0:
                ist[I_RESTORED] = 0
                if _keyon_check(st, ist, cal, rp - bhat - st[F_LRPOFF]):
                    _init_observers(st, ist, cal, y1, y2, p, n)  # again, on the corrected b_hat
        elif ist[I_WARM] == 0 and _keyon_check(st, ist, cal, rp - bhat - st[F_RPOFF]):
            _init_observers(st, ist, cal, y1, y2, p, n)  # again, on the corrected b_hat
        return _alarm_bits(st, cal) | D_HOLD
    if ist[I_HOLD] > 0:
        ist[I_HOLD] -= 1
        return _alarm_bits(st, cal) | D_HOLD
    d = 0
    # suspended while transient and en_hold_s after; while suspended the valve CUSUMs and the baselines stand
    if transient:
        ist[I_SUSP] = np.int64(cal[K_N_SUSP])
    if ist[I_SUSP] > 0:
        ist[I_SUSP] -= 1
        ist[I_N_SUSP] += 1
        d |= D_SUSP | (_alarm_bits(st, cal) & (D_VALVE | D_VALVE_LOW))
    else:
        ist[I_N_TESTED] += 1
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
            ist[I_LVALID] = 1 if ist[I_LEARN] >= np.int64(cal[K_N_LEARN]) else 0
        if st[F_CV + cusum.S_S] <= np.float32(0.0) and st[F_CVL + cusum.S_S] <= np.float32(0.0):
            st[F_BASE] += cal[K_ALPHA_B] * (rn - st[F_BASE])
            st[F_RPOFF] += cal[K_ALPHA_B] * (rp - bhat - st[F_RPOFF])
            ist[I_LEARN] += 1
            g = st[F_GDEV] + cal[K_ALPHA_G] * (rp - bhat)  # the model's flow follows the engine's, slowly
            st[F_GDEV] = g
            st[F_UIO + uio.S_G] = g
            st[F_SMO + smo.S_G] = g
    r = bhat + rj
    if cusum.step_at(st, F_CP, cal, K_CP, r) | cusum.step_at(st, F_CPL, cal, K_CPL, r):
        d |= D_PRESS
        if ist[I_FIRST_P] < 0:
            ist[I_FIRST_P] = tick
    return d


@nb.njit(cache=True)
def _keyon_check(st, ist, cal, dev):
    """End of a warm-up with a restored baseline: a sensor reading below the restored bias (dev < -gate) means
    the bias is gone (or smaller): b_hat takes the difference (True: the caller restarts the observers on it).
    A reading above it is left to the tests (a valve fault from key-on raises r_p by ~1.3 kPa too)."""
    if dev < -cal[K_KEYON_GATE]:
        st[F_BHAT] += dev
        if ist[I_RESTORED] == 1:
            st[F_GDEV] = st[F_GREST]  # estimated on the old bias: the learned factor instead
        ist[I_N_ACCOM] += 1
        ist[I_N_KEYON] += 1
        return True
    return False


@nb.njit(cache=True)
def _start(st, ist, cal, y1, y2, th, p, n):
    """First accepted frame, or the first after a long gap: (re)start the observers, hold the tests."""
    if ist[I_STARTED] != 0:
        ist[I_N_RESTART] += 1
    elif ist[I_RESTORED] != 2:  # the flow factor that makes the model steady at this frame (a cold start),
        # then its mean over the first half of the warm-up (theta_cmd carries the speed noise through the PID);
        # with a restored factor, that mean within keyon_gamma_tol of it
        if ist[I_RESTORED] == 0:
            st[F_GDEV] = manifold.flow_factor_at(cal, K_SMO + smo.C_MF, p - st[F_BHAT], n, th - cal[K_TH0])
        if cal[K_SMO + smo.C_MF + manifold.C_NL] != 0:
            ist[I_GCAL] = np.int64(cal[K_N_WARM]) // 2
            st[F_SPORT] = 0.0
            st[F_STHR] = 0.0
    ist[I_STARTED] = 1
    return _init_observers(st, ist, cal, y1, y2, p, n)


@nb.njit(cache=True)
def _init_observers(st, ist, cal, y1, y2, p, n):
    pc = p - st[F_BHAT]
    uio.init(st[F_UIO:F_UIO + uio.NS], cal[K_UIO:K_SMO], pc, n)
    smo.init(st[F_SMO:F_SMO + smo.NS], cal[K_SMO:K_CV], pc, n)
    st[F_UIO + uio.S_G] = st[F_GDEV]
    st[F_SMO + smo.S_G] = st[F_GDEV]
    ist[I_WARM] = np.int64(cal[K_N_WARM])
    ist[I_HOLD] = 0
    ist[I_SUSP] = 0
    st[F_RJPREV] = 0.0
    cu = K_UIO  # the torque of the starting point (dn = 0), as T_raw of a steady frame
    st[F_TE] = (-cal[cu + uio.C_A21] * pc - cal[cu + uio.C_A22] * n) * cal[cu + uio.C_INV_E]
    st[F_TSLOW] = st[F_TE]
    st[F_RP] = st[F_BHAT]  # r_p = p - pm_hat with pm_hat = p - b_hat
    st[F_PMHAT] = y1 - st[F_BHAT]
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
def run_frames(st, ist, cal, y1, y2, th, ticks, dec):
    """Plain jitted loop: one step per frame (the allocation test and the speed benchmark drive this)."""
    for k in range(y1.shape[0]):
        dec[k] = step(st, ist, cal, y1[k], y2[k], th[k], ticks[k])


@nb.njit(cache=True)
def run_trace(st, ist, cal, y1, y2, th, ticks, dec, out):
    """Like run_frames, also copying the float state after each frame into out[k, :NF] (plots, vectors)."""
    for k in range(y1.shape[0]):
        dec[k] = step(st, ist, cal, y1[k], y2[k], th[k], ticks[k])
        for j in range(NF):
            out[k, j] = st[j]
