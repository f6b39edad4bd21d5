"""Unknown-input observer (Hui & Zak form) for the idle model: estimates T_fri+dist from theta_cmd, Pm and N.

Model (the paper's linearisation in scaled deviation units; p = Pm - Pm0 [kPa], n = N - N0 [rpm],
u = theta_cmd - theta0 [%], T = T_fri+dist [Nm]):

    p' = a11 p + a12 n + b11 u            (manifold; a11 [1/s], a12 [kPa/(rpm s)], b11 [kPa/(% s)])
    n' = a21 p + a22 n + e T              (crankshaft; a21 [rpm/(s kPa)], a22 [1/s], e = -30/(J pi) [rpm/(s Nm)])
    y = (p, n) + (f_p, 0)                 (C = I in these units)

With H = E (CE)^+ = diag(0, 1) and T_ = I - H C = diag(1, 0), the UIO z' = F z + T_ B u + K y, x_hat = z + H y
decouples T exactly: the speed estimate is the measurement, and the pressure estimate is the manifold model
with output injection k1 on the measured pressure, F11 = a11 - k1 (the manifold model is the paper's
linearisation or the nonlinear equation, calibration uio.manifold_model: firmware_py/core/manifold.py). The unknown
input is then reconstructed as T_hat = (CE)^+ (y' - C A x_hat - C B u), i.e. from the speed change over one
frame (backward difference, Euler), written without a rate intermediate:

    w[k]     = (n[k] - n[k-1]) - Ts a21 p_u[k-1] - Ts a22 n[k-1]     [rpm per frame]
    T_raw[k] = w[k] / (Ts e)                                          (a precomputed reciprocal)

w is the speed change over the interval [k-1, k] that the model does not explain, the unknown input's share
e Ts T; it is what the SMO takes (so the speed path never forms (n[k] - n[k-1]) / Ts and multiplies it back by
Ts). T_raw is the torque over the interval (noisy: ~9 Nm rms at 4 rpm speed noise); T_f is T_raw through a
first-order low-pass (tau_T) for display. The pressure channel is discretised exactly (zero-order hold):

    z[k+1] = phi z[k] + g_n n[k] + g_u u[k] + g_y y1c[k],  phi = exp((a11 - k1) Ts)

then saturated to the accepted MAP range (manifold.clamp_at).
Note (docs/model-based.md): a pressure-sensor bias enters T_hat through p_u (by a21/|e| = 3.47 Nm per kPa, 6.2 Nm
for the 1.797 kPa fault). The composition (model_fdi) removes it by feeding the accommodated pressure y1c.

Layouts: ``STATE`` (float, ``NS``) and ``CALIB`` (float, ``NC``, the manifold model's constants at ``C_MF``),
declared below with units and worst-case ranges over any input the input check accepts (docs/porting.md).
Scaling and overflow: p_u is saturated to the accepted MAP range; |w| <= the accepted speed span plus the model
terms, so T_raw stays within +/-T_RAW_MAX (about 3,100 Nm at a speed alternating between its limits every frame;
a few Nm in healthy idle, 200 Nm with noise peaks and load steps); nothing else needs a saturation.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import manifold
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout, round_out


def _v(name: str) -> float:
    return float(CAL.TABLE["uio"][name].value)


TS = _v("ts")
E_T = _v("e_t")
_PM = max(-manifold.P_LO, manifold.P_HI)  # largest |p_u| (saturated to the accepted MAP range)
_NM = max(-manifold.N_LO, manifold.N_HI)
# largest |w|: the accepted speed span in one frame plus the model's share; T_raw = w / (Ts e)
W_MAX = (manifold.N_HI - manifold.N_LO) + TS * abs(_v("a21")) * _PM + TS * abs(_v("a22")) * _NM
W_MAX = round_out(W_MAX)
T_RAW_MAX = round_out(W_MAX / (TS * abs(E_T)))
GDEV_MAX = float(CAL.TABLE["cusum_model"]["gdev_max"].value)

# cal layout (all derived at make_cal, never per frame; declared once, offsets from the declaration)
CALIB = Layout("UIO calibration")
C_PHI = CALIB.add("phi", "f", "-", 0.0, 1.0, "exp((a11 - k1) Ts), the pressure channel's ZOH pole")
C_GN = CALIB.add("g_n", "f", "kPa/rpm", -1.0, 1.0, "ZOH gain of n into p_u")
C_GU = CALIB.add("g_u", "f", "kPa/%", -10.0, 10.0, "ZOH gain of u into p_u")
C_GY = CALIB.add("g_y", "f", "-", 0.0, 1.0, "ZOH gain of the measured pressure (output injection k1)")
C_A21 = CALIB.add("a21", "f", "rpm/(s*kPa)", 0.0, 10000.0, "pressure -> speed rate (the key-on torque)")
C_A22 = CALIB.add("a22", "f", "1/s", -100.0, 0.0, "speed pole")
C_INV_E = CALIB.add("inv_e", "f", "Nm*s/rpm", -1.0, 0.0, "1 / e (the key-on torque)")
C_TS_A21 = CALIB.add("ts_a21", "f", "rpm/kPa", 0.0, 100.0, "Ts a21: the pressure's speed change over one frame")
C_TS_A22 = CALIB.add("ts_a22", "f", "-", -1.0, 0.0, "Ts a22: the speed pole's change over one frame")
C_INV_TSE = CALIB.add("inv_ts_e", "f", "Nm/rpm", -100.0, 0.0, "1 / (Ts e): T_raw from w")
C_ALPHA_T = CALIB.add("alpha_t", "f", "-", 0.0, 1.0, "1 - exp(-Ts / tau_t), the display low-pass of T_raw")
C_K1 = CALIB.add("k1", "f", "1/s", 0.0, 1000.0, "output injection on the measured pressure")
C_TS = CALIB.add("ts", "f", "s", 0.0001, 0.1, "frame period")
C_MF = CALIB.size  # the manifold model's constants (manifold.CALIB) follow
for _e in manifold.CALIB.entries:
    CALIB.add("mf_" + _e.name, _e.ctype, _e.unit, _e.lo, _e.hi, _e.doc)
NC = CALIB.size

# state layout
STATE = Layout("UIO state")
S_Z = STATE.add("z", "f", "kPa", manifold.P_LO, manifold.P_HI,
                "p_u prediction for the next frame (saturated to the accepted MAP range)")
S_PPREV = STATE.add("p_prev", "f", "kPa", manifold.P_LO, manifold.P_HI, "p_u of the last frame")
S_NPREV = STATE.add("n_prev", "f", "rpm", manifold.N_LO, manifold.N_HI, "n of the last frame")
S_TRAW = STATE.add("t_raw", "f", "Nm", -T_RAW_MAX, T_RAW_MAX,
                   "T_fri+dist over the last frame, w / (Ts e); the bound is a speed alternating between its limits")
S_TF = STATE.add("t_f", "f", "Nm", -T_RAW_MAX, T_RAW_MAX, "T_raw low-passed (tau_t)")
S_PU = STATE.add("p_u", "f", "kPa", manifold.P_LO, manifold.P_HI, "p_u output of the last frame")
S_G = STATE.add("g", "f", "-", -GDEV_MAX, GDEV_MAX, "valve-flow factor - 1 (manifold.py; model_fdi saturates it)")
NS = STATE.size


def model_coefficients() -> dict[str, float]:
    """The scaled model coefficients of the "uio" section (shared with the SMO)."""
    v = CAL.TABLE["uio"]
    names = ("a11", "a12", "b11", "a21", "a22", "e_t", "p0", "n0", "th0", "ts")
    return {k: float(v[k].value) for k in names}


def make_cal(dtype=np.float64, manifold_model: str | None = None) -> np.ndarray:
    """Constants; manifold_model "linear" / "nonlinear" overrides the table's uio.manifold_model."""
    m = model_coefficients()
    v = CAL.TABLE["uio"]
    k1 = float(v["k1"].value)
    tau_t = float(v["tau_t"].value)
    ts = m["ts"]
    f = m["a11"] - k1
    phi = math.exp(f * ts)
    g = (phi - 1.0) / f
    cal = np.empty(NC, dtype=dtype)
    cal[C_PHI] = phi
    cal[C_GN] = g * m["a12"]
    cal[C_GU] = g * m["b11"]
    cal[C_GY] = g * k1
    cal[C_A21] = m["a21"]
    cal[C_A22] = m["a22"]
    cal[C_INV_E] = 1.0 / m["e_t"]
    cal[C_TS_A21] = ts * m["a21"]
    cal[C_TS_A22] = ts * m["a22"]
    cal[C_INV_TSE] = 1.0 / (ts * m["e_t"])
    cal[C_ALPHA_T] = 1.0 - math.exp(-ts / tau_t)
    cal[C_K1] = k1
    cal[C_TS] = ts
    manifold.fill(cal, C_MF, manifold_model)
    bad = CALIB.out_of_range(cal)
    if bad:
        raise ConfigError("uio", "constants out of range: " + ", ".join(bad))
    return cal


@nb.njit(cache=True)
def init(st, cal, p, n):
    """Start at a measured point (p, n), no torque estimate yet (p saturated to the accepted MAP range)."""
    p = manifold.clamp_at(cal, C_MF, p)
    st[S_Z] = p
    st[S_PPREV] = p
    st[S_NPREV] = n
    st[S_TRAW] = p - p  # zero of the state's type
    st[S_TF] = p - p
    st[S_PU] = p
    st[S_G] = p - p


@nb.njit(cache=True)
def reset(st, cal, p, n):
    init(st, cal, p, n)


@nb.njit(cache=True, inline="always")
def step_at(st, o, cal, c, p, n, u):
    """One frame: p = accommodated measured pressure deviation, n speed deviation, u command deviation.

    Returns w [rpm], the speed change over the frame the model does not explain (e Ts T_raw, the SMO's input);
    T_raw, T_f and the pressure estimate p_u are in the state."""
    w = (n - st[o + S_NPREV]) - cal[c + C_TS_A21] * st[o + S_PPREV] - cal[c + C_TS_A22] * st[o + S_NPREV]
    t_raw = w * cal[c + C_INV_TSE]
    st[o + S_TRAW] = t_raw
    st[o + S_TF] += cal[c + C_ALPHA_T] * (t_raw - st[o + S_TF])
    pu = st[o + S_Z]
    st[o + S_PU] = pu
    st[o + S_PPREV] = pu
    st[o + S_NPREV] = n
    st[o + S_Z] = _advance(st, o, cal, c, pu, n, u, p)
    return w


@nb.njit(cache=True, inline="always")
def _advance(st, o, cal, c, pu, n, u, p):
    if cal[c + C_MF + manifold.C_NL] == 0:
        z = cal[c + C_PHI] * pu + cal[c + C_GN] * n + cal[c + C_GU] * u + cal[c + C_GY] * p
    else:
        z = manifold.advance_at(cal, c + C_MF, pu, n, u, st[o + S_G], cal[c + C_K1], p, cal[c + C_TS])
    return manifold.clamp_at(cal, c + C_MF, z)


@nb.njit(cache=True, inline="always")
def resync_at(st, o, cal, c, p, n, u):
    """First frame after a gap: no derivative across the gap; keep the torque estimate, re-anchor n. Returns 0
    (no speed change is explained across the gap)."""
    pu = st[o + S_Z]
    st[o + S_PU] = pu
    st[o + S_PPREV] = pu
    st[o + S_NPREV] = n
    st[o + S_Z] = _advance(st, o, cal, c, pu, n, u, p)
    return p - p


@nb.njit(cache=True, inline="always")
def step(st, cal, p, n, u):
    return step_at(st, 0, cal, 0, p, n, u)


@nb.njit(cache=True, inline="always")
def resync(st, cal, p, n, u):
    return resync_at(st, 0, cal, 0, p, n, u)
