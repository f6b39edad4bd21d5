"""Sliding-mode observer (Drakunov & Utkin) of Pm and N from theta_cmd, N and the UIO's torque estimate.

Scaled deviation units as in uio.py. The pressure channel is the manifold model driven by the command and the
measured speed (it never uses the pressure sensor, so the pressure residual sees both a sensor bias and an
actuator bias); the speed channel uses the SMO's own pressure estimate, the UIO's unexplained speed change
w = e Ts T_raw [rpm per frame] and a switching injection on the speed error, all as changes over one frame (no
rate is formed and multiplied back by Ts):

    pm_hat[k+1] = phi_p pm_hat[k] + g_n n[k] + g_u u[k]     (exact ZOH; or the nonlinear manifold equation,
                                                              calibration uio.manifold_model: manifold.py)
                                                              saturated to the accepted MAP range
    n_hat[k]    = n_hat[k-1] + Ts a21 pm_hat[k-1] + Ts a22 n_hat[k-1] + w[k] + v[k-1]
    r_N[k]      = sat(n[k] - n_hat[k], rn_max)   (n_hat = n - r_N when it saturates)
    v[k]        = rho Ts sat(r_N[k] / phi)        [rpm per frame]                      (boundary layer)

Chattering: plain rho*sign() at 5 ms would chatter by rho*Ts per sample; the boundary layer of width phi turns
the injection linear inside the layer (gain rho/phi, Ts*rho/phi << 1, so the discrete loop is smooth) while
keeping the bounded, sign-like action outside it. Since w is built from the same speed difference, the speed-sensor
noise cancels in r_N: the error obeys r_N[k] = (1 + Ts a22 - Ts rho/phi) r_N[k-1] + Ts a21 (p_u - pm_hat)[k-1]
inside the layer, i.e. r_N is the manifold residual seen through the crankshaft channel, low-passed with time
constant 1/(rho/phi - a22), static gain a21/(rho/phi - a22) [rpm per kPa].

Scaling and overflow: outside the layer the error grows until the speed pole balances it, r_N ~ (a21 |p_u -
pm_hat| - rho) / |a22|: a speed held at 2,000 rpm or a command held at 15 % drive that to 20,000-70,000 rpm,
which the valve test does not need (its CUSUM reaches its clamp from about 120 rpm): r_N saturates at +/-rn_max
(model_fdi counts the frames). pm_hat is saturated to the accepted MAP range (manifold.clamp_at).
Layouts ``STATE`` and ``CALIB`` are declared below (units, worst-case ranges; docs/porting.md).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import manifold, uio
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout

RN_MAX = float(CAL.TABLE["smo"]["rn_max"].value)
RHO = float(CAL.TABLE["smo"]["rho"].value)

CALIB = Layout("SMO calibration")
C_PHI_P = CALIB.add("phi_p", "f", "-", 0.0, 1.0, "exp(a11 Ts), the linear pressure model's ZOH pole")
C_GN = CALIB.add("g_n", "f", "kPa/rpm", -1.0, 1.0, "ZOH gain of n into pm_hat")
C_GU = CALIB.add("g_u", "f", "kPa/%", -10.0, 10.0, "ZOH gain of u into pm_hat")
C_TS = CALIB.add("ts", "f", "s", 0.0001, 0.1, "frame period")
C_A21 = CALIB.add("a21", "f", "rpm/(s*kPa)", 0.0, 10000.0, "pressure -> speed rate")
C_A22 = CALIB.add("a22", "f", "1/s", -100.0, 0.0, "speed pole")
C_E_T = CALIB.add("e_t", "f", "rpm/(s*Nm)", -10000.0, 0.0, "torque -> speed rate (static_gain; not per frame)")
C_RHO = CALIB.add("rho", "f", "rpm/s", 0.0, 100000.0, "switching gain")
C_INV_PHI = CALIB.add("inv_phi", "f", "1/rpm", 0.0, 1.0, "1 / boundary-layer width")
C_TS_A21 = CALIB.add("ts_a21", "f", "rpm/kPa", 0.0, 100.0, "Ts a21")
C_TS_A22 = CALIB.add("ts_a22", "f", "-", -1.0, 0.0, "Ts a22")
C_RHO_TS = CALIB.add("rho_ts", "f", "rpm", 0.0, 1000.0, "rho Ts: the injection's largest change of n_hat per frame")
C_RN_MAX = CALIB.add("rn_max", "f", "rpm", 1.0, 10000.0, "saturation of r_N (smo.rn_max)")
C_MF = CALIB.size  # the manifold model's constants (manifold.CALIB) follow
for _e in manifold.CALIB.entries:
    CALIB.add("mf_" + _e.name, _e.ctype, _e.unit, _e.lo, _e.hi, _e.doc)
NC = CALIB.size

STATE = Layout("SMO state")
S_PM = STATE.add("pm", "f", "kPa", manifold.P_LO, manifold.P_HI,
                 "pm_hat for the current frame (saturated to the accepted MAP range)")
S_PMPREV = STATE.add("pm_prev", "f", "kPa", manifold.P_LO, manifold.P_HI, "pm_hat of the last frame")
S_NH = STATE.add("n_hat", "f", "rpm", manifold.N_LO - RN_MAX, manifold.N_HI + RN_MAX, "n_hat = n - r_N")
S_V = STATE.add("v", "f", "rpm", -RHO * uio.TS, RHO * uio.TS, "injection over one frame, rho Ts sat(r_N / phi)")
S_RN = STATE.add("r_n", "f", "rpm", -RN_MAX, RN_MAX, "speed error n - n_hat, saturated at +/-rn_max")
S_G = STATE.add("g", "f", "-", -uio.GDEV_MAX, uio.GDEV_MAX, "valve-flow factor - 1 (manifold.py)")
NS = STATE.size


def make_cal(dtype=np.float64, manifold_model: str | None = None) -> np.ndarray:
    """Constants; manifold_model "linear" / "nonlinear" overrides the table's uio.manifold_model."""
    m = uio.model_coefficients()
    v = CAL.TABLE["smo"]
    ts = m["ts"]
    phi_p = math.exp(m["a11"] * ts)
    g = (phi_p - 1.0) / m["a11"]
    cal = np.empty(NC, dtype=dtype)
    cal[C_PHI_P] = phi_p
    cal[C_GN] = g * m["a12"]
    cal[C_GU] = g * m["b11"]
    cal[C_TS] = ts
    cal[C_A21] = m["a21"]
    cal[C_A22] = m["a22"]
    cal[C_E_T] = m["e_t"]
    cal[C_RHO] = float(v["rho"].value)
    cal[C_INV_PHI] = 1.0 / float(v["phi"].value)
    cal[C_TS_A21] = ts * m["a21"]
    cal[C_TS_A22] = ts * m["a22"]
    cal[C_RHO_TS] = ts * float(v["rho"].value)
    cal[C_RN_MAX] = float(v["rn_max"].value)
    manifold.fill(cal, C_MF, manifold_model)
    bad = CALIB.out_of_range(cal)
    if bad:
        raise ConfigError("smo", "constants out of range: " + ", ".join(bad))
    return cal


def static_gain() -> float:
    """Steady r_N per kPa of measured-pressure offset against the manifold model, inside the boundary layer,
    rpm/kPa: a21 / (rho/phi - a22) per kPa of p_u - pm_hat, times the UIO's share k1 / (k1 - a11) of y1 in p_u."""
    m = uio.model_coefficients()
    v = CAL.TABLE["smo"]
    k1 = float(CAL.TABLE["uio"]["k1"].value)
    return m["a21"] / (float(v["rho"].value) / float(v["phi"].value) - m["a22"]) * k1 / (k1 - m["a11"])


@nb.njit(cache=True)
def init(st, cal, p, n):
    """Start at a measured point (p saturated to the accepted MAP range), no speed error."""
    p = manifold.clamp_at(cal, C_MF, p)
    st[S_PM] = p
    st[S_PMPREV] = p
    st[S_NH] = n
    st[S_V] = p - p
    st[S_RN] = p - p
    st[S_G] = p - p


@nb.njit(cache=True)
def reset(st, cal, p, n):
    init(st, cal, p, n)


@nb.njit(cache=True, inline="always")
def _sat(x):
    if x > np.float32(1.0):
        return x - x + np.float32(1.0)
    if x < np.float32(-1.0):
        return x - x - np.float32(1.0)
    return x


@nb.njit(cache=True, inline="always")
def step_at(st, o, cal, c, n, u, w):
    """One frame: n speed deviation, u command deviation, w the UIO's unexplained speed change over the frame [rpm].

    Returns r_N [rpm]; pm_hat (the pressure estimate of this tick, before the update) stays in S_PMPREV."""
    nh = st[o + S_NH] + cal[c + C_TS_A21] * st[o + S_PMPREV] + cal[c + C_TS_A22] * st[o + S_NH] + w + st[o + S_V]
    rn = n - nh
    rmax = cal[c + C_RN_MAX]
    if rn > rmax:
        rn = rmax
        nh = n - rmax
    elif rn < -rmax:
        rn = -rmax
        nh = n + rmax
    st[o + S_NH] = nh
    st[o + S_RN] = rn
    st[o + S_V] = cal[c + C_RHO_TS] * _sat(rn * cal[c + C_INV_PHI])
    pm = st[o + S_PM]
    st[o + S_PMPREV] = pm
    st[o + S_PM] = _advance(st, o, cal, c, pm, n, u)
    return rn


@nb.njit(cache=True, inline="always")
def _advance(st, o, cal, c, pm, n, u):
    if cal[c + C_MF + manifold.C_NL] == 0:
        p = cal[c + C_PHI_P] * pm + cal[c + C_GN] * n + cal[c + C_GU] * u
    else:
        p = manifold.advance_at(cal, c + C_MF, pm, n, u, st[o + S_G], pm - pm, pm, cal[c + C_TS])
    return manifold.clamp_at(cal, c + C_MF, p)


@nb.njit(cache=True, inline="always")
def resync_at(st, o, cal, c, n, u):
    """First frame after a gap: keep the speed error (re-anchor n_hat on n), advance the pressure model once."""
    st[o + S_NH] = n - st[o + S_RN]
    pm = st[o + S_PM]
    st[o + S_PMPREV] = pm
    st[o + S_PM] = _advance(st, o, cal, c, pm, n, u)
    return st[o + S_RN]


@nb.njit(cache=True, inline="always")
def step(st, cal, n, u, w):
    return step_at(st, 0, cal, 0, n, u, w)


@nb.njit(cache=True, inline="always")
def resync(st, cal, n, u):
    return resync_at(st, 0, cal, 0, n, u)
