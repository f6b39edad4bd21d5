"""Sliding-mode observer (Drakunov & Utkin) of Pm and N from theta_cmd, N and the UIO's torque estimate.

Scaled deviation units as in uio.py. The pressure channel is the manifold model driven by the command and the
measured speed (it never uses the pressure sensor, so the pressure residual sees both a sensor bias and an
actuator bias); the speed channel uses the SMO's own pressure estimate, the torque estimate and a switching
injection on the speed error:

    pm_hat[k+1] = phi_p pm_hat[k] + g_n n[k] + g_u u[k]     (exact ZOH; or the nonlinear manifold equation,
                                                              calibration uio.manifold_model: manifold.py)
    n_hat[k]    = n_hat[k-1] + Ts (a21 pm_hat[k-1] + a22 n_hat[k-1] + e T_raw[k] + v[k-1])
    r_N[k]      = n[k] - n_hat[k],   v[k] = rho * sat(r_N[k] / phi)                     (boundary layer)

Chattering: plain rho*sign() at 5 ms would chatter by rho*Ts per sample; the boundary layer of width phi turns
the injection linear inside the layer (gain rho/phi, Ts*rho/phi << 1, so the discrete loop is smooth) while
keeping the bounded, sign-like action outside it. Since T_raw is built from the same backward speed difference,
the speed-sensor noise cancels in r_N: the error obeys r_N[k] = (1 + Ts a22 - Ts rho/phi) r_N[k-1]
+ Ts a21 (p_u - pm_hat)[k-1] inside the layer, i.e. r_N is the manifold residual seen through the crankshaft
channel, low-passed with time constant 1/(rho/phi - a22), static gain a21/(rho/phi - a22) [rpm per kPa].

State (``NS``): S_PM pm_hat for the current tick [kPa]; S_PMPREV pm_hat of the last tick; S_NH n_hat [rpm];
S_V injection [rpm/s]; S_RN r_N [rpm].
Ranges: pm_hat within +/-40 kPa, n_hat within +/-1000 rpm, r_N within +/-(rho/(rho/phi - a22) + noise),
|v| <= rho.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import manifold, uio

(C_PHI_P, C_GN, C_GU, C_TS, C_A21, C_A22, C_E_T, C_RHO, C_INV_PHI) = range(9)
C_MF = 9  # the manifold model's constants (manifold.NC)
NC = C_MF + manifold.NC

S_PM, S_PMPREV, S_NH, S_V, S_RN, S_G = range(6)  # S_G: valve-flow factor - 1 (manifold.py)
NS = 6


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
    manifold.fill(cal, C_MF, manifold_model)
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
def step_at(st, o, cal, c, n, u, t_raw):
    """One frame: n speed deviation, u command deviation, t_raw the UIO's torque over the last interval.

    Returns r_N [rpm]; pm_hat (the pressure estimate of this tick, before the update) stays in S_PMPREV."""
    rate = cal[c + C_A21] * st[o + S_PMPREV] + cal[c + C_A22] * st[o + S_NH] + cal[c + C_E_T] * t_raw + st[o + S_V]
    nh = st[o + S_NH] + cal[c + C_TS] * rate
    st[o + S_NH] = nh
    rn = n - nh
    st[o + S_RN] = rn
    st[o + S_V] = cal[c + C_RHO] * _sat(rn * cal[c + C_INV_PHI])
    pm = st[o + S_PM]
    st[o + S_PMPREV] = pm
    st[o + S_PM] = _advance(st, o, cal, c, pm, n, u)
    return rn


@nb.njit(cache=True, inline="always")
def _advance(st, o, cal, c, pm, n, u):
    if cal[c + C_MF + manifold.C_NL] == 0:
        return cal[c + C_PHI_P] * pm + cal[c + C_GN] * n + cal[c + C_GU] * u
    return manifold.advance_at(cal, c + C_MF, pm, n, u, st[o + S_G], pm - pm, pm, cal[c + C_TS])


@nb.njit(cache=True, inline="always")
def resync_at(st, o, cal, c, n, u):
    """First frame after a gap: keep the speed error (re-anchor n_hat on n), advance the pressure model once."""
    st[o + S_NH] = n - st[o + S_RN]
    pm = st[o + S_PM]
    st[o + S_PMPREV] = pm
    st[o + S_PM] = _advance(st, o, cal, c, pm, n, u)
    return st[o + S_RN]


@nb.njit(cache=True, inline="always")
def step(st, cal, n, u, t_raw):
    return step_at(st, 0, cal, 0, n, u, t_raw)


@nb.njit(cache=True, inline="always")
def resync(st, cal, n, u):
    return resync_at(st, 0, cal, 0, n, u)
