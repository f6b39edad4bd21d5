"""Unknown-input observer (Hui & Zak form) for the idle model: estimates T_fri+dist from theta_cmd, Pm and N.

Model (the paper's linearisation in scaled deviation units; p = Pm - Pm0 [kPa], n = N - N0 [rpm],
u = theta_cmd - theta0 [%], T = T_fri+dist [Nm]):

    p' = a11 p + a12 n + b11 u            (manifold; a11 [1/s], a12 [kPa/(rpm s)], b11 [kPa/(% s)])
    n' = a21 p + a22 n + e T              (crankshaft; a21 [rpm/(s kPa)], a22 [1/s], e = -30/(J pi) [rpm/(s Nm)])
    y = (p, n) + (f_p, 0)                 (C = I in these units)

With H = E (CE)^+ = diag(0, 1) and T_ = I - H C = diag(1, 0), the UIO z' = F z + T_ B u + K y, x_hat = z + H y
decouples T exactly: the speed estimate is the measurement, and the pressure estimate is the manifold model
with output injection k1 on the measured pressure, F11 = a11 - k1 (the manifold model is the paper's
linearisation or the nonlinear equation, calibration uio.manifold_model: firmware_py/core/manifold.py). The unknown input is then reconstructed as
T_hat = (CE)^+ (y' - C A x_hat - C B u), i.e. from the speed derivative:

    T_raw[k] = ((n[k] - n[k-1]) / Ts - a21 p_u[k-1] - a22 n[k-1]) / e       (backward difference, Euler)

which is the torque over the interval [k-1, k] (noisy: ~9 Nm rms at 4 rpm speed noise); T_f is T_raw through a
first-order low-pass (tau_T) for display. The pressure channel is discretised exactly (zero-order hold):

    z[k+1] = phi z[k] + g_n n[k] + g_u u[k] + g_y y1c[k],  phi = exp((a11 - k1) Ts)

Note (docs/model-based.md): a pressure-sensor bias enters T_hat through p_u (by a21/|e| = 3.47 Nm per kPa, 6.2 Nm
for the 1.797 kPa fault). The composition (model_fdi) removes it by feeding the accommodated pressure y1c.

State (``NS``, float): S_Z p_u prediction for the next tick [kPa]; S_PPREV p_u at the last tick [kPa];
S_NPREV n at the last tick [rpm]; S_TRAW, S_TF [Nm]; S_PU p_u output of the last tick [kPa].
Ranges (fixed-point sizing): p, p_u within +/-40 kPa, n within +/-1000 rpm, T_raw within +/-200 Nm (noise peaks
included), T_f within +/-60 Nm. Nothing here saturates; the input check bounds the inputs.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import manifold

# cal layout (all derived at make_cal, never per frame); C_MF: the manifold model's constants (manifold.NC)
(C_PHI, C_GN, C_GU, C_GY, C_A21, C_A22, C_INV_E, C_INV_TS, C_ALPHA_T, C_K1, C_TS) = range(11)
C_MF = 11
NC = C_MF + manifold.NC

# state layout
S_Z, S_PPREV, S_NPREV, S_TRAW, S_TF, S_PU, S_G = range(7)  # S_G: valve-flow factor - 1 (manifold.py)
NS = 7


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
    cal[C_INV_TS] = 1.0 / ts
    cal[C_ALPHA_T] = 1.0 - math.exp(-ts / tau_t)
    cal[C_K1] = k1
    cal[C_TS] = ts
    manifold.fill(cal, C_MF, manifold_model)
    return cal


@nb.njit(cache=True)
def init(st, cal, p, n):
    """Start at a measured point (p, n), no torque estimate yet."""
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

    Returns T_raw [Nm]; T_f and the pressure estimate p_u are in the state."""
    dn = (n - st[o + S_NPREV]) * cal[c + C_INV_TS]
    t_raw = (dn - cal[c + C_A21] * st[o + S_PPREV] - cal[c + C_A22] * st[o + S_NPREV]) * cal[c + C_INV_E]
    st[o + S_TRAW] = t_raw
    st[o + S_TF] += cal[c + C_ALPHA_T] * (t_raw - st[o + S_TF])
    pu = st[o + S_Z]
    st[o + S_PU] = pu
    st[o + S_PPREV] = pu
    st[o + S_NPREV] = n
    st[o + S_Z] = _advance(st, o, cal, c, pu, n, u, p)
    return t_raw


@nb.njit(cache=True, inline="always")
def _advance(st, o, cal, c, pu, n, u, p):
    if cal[c + C_MF + manifold.C_NL] == 0:
        return cal[c + C_PHI] * pu + cal[c + C_GN] * n + cal[c + C_GU] * u + cal[c + C_GY] * p
    return manifold.advance_at(cal, c + C_MF, pu, n, u, st[o + S_G], cal[c + C_K1], p, cal[c + C_TS])


@nb.njit(cache=True, inline="always")
def resync_at(st, o, cal, c, p, n, u):
    """First frame after a gap: no derivative across the gap; keep the torque estimate, re-anchor n."""
    pu = st[o + S_Z]
    st[o + S_PU] = pu
    st[o + S_PPREV] = pu
    st[o + S_NPREV] = n
    st[o + S_Z] = _advance(st, o, cal, c, pu, n, u, p)
    return st[o + S_TRAW]


@nb.njit(cache=True, inline="always")
def step(st, cal, p, n, u):
    return step_at(st, 0, cal, 0, p, n, u)


@nb.njit(cache=True, inline="always")
def resync(st, cal, p, n, u):
    return resync_at(st, 0, cal, 0, p, n, u)
