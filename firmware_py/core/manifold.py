"""Manifold-pressure model shared by the UIO and the SMO: the paper's linearisation or the nonlinear equation.

Scaled deviation units as in uio.py (p = Pm - p0 [kPa], n = N - n0 [rpm], u = theta_cmd - th0 [%]). The rate
dp/dt [kPa/s] of the manifold pressure driven by the valve opening and the engine speed, in one of two forms
(calibration "uio" manifold_model):

0, the paper's linearisation (isothermal, at the nominal point):
    dp/dt = a11 p + a12 n + b11 u
1, the filling-and-emptying equations e2..e6 combined (adiabatic manifold, choked valve flow, speed-density
   port flow). With Pm = m R Tm / Vm and the temperature equation e5, d(Pm)/dt = kappa R / Vm (T0 mdot_thr -
   Tm mdot_port), and Tm mdot_port = Vd N (a4 Pm - a5) / (120 R): the manifold temperature cancels, so
    dPm/dt = c_thr sqrt(th^2 + thr_b th + thr_c) - c_port N (Pm - p_port)      (th clamped to [th_min, th_max])
   with the valve's flow polynomial (a1 th^2 + a2 th + a3 = a1 (th^2 + thr_b th + thr_c)). Linearised at the
   nominal point this is the paper's model times kappa = 1.4 (a11 = -7.77 /s instead of -5.55 /s): the paper's
   model is the isothermal one, right in steady state and too slow in transients; and it leaves out the
   product N Pm, which at a 15 Nm load step (speed -210 rpm while Pm rises 7 kPa) is a third of the port flow
   change. Both errors show in the residuals at large load steps (docs/model-based.md, "Enable conditions").
   Volumetric efficiency is taken as nominal (1.0); an engine's own offset is what the residual baselines learn.

The step functions use ``rate_at(cal, c, p, n, u)`` and ``advance_at(cal, c, p, n, u, k, y, ts)`` with the
constants at ``cal[c:c + NC]`` (filled by ``fill``). The nonlinear model is linear in p for a held (n, u), with
pole -(c_port N + k) (k: an output injection k (y - p), 0 for none); one 5 ms step is its zero-order hold to
third order, p += ts (1 - x/2 + x^2/6) dp/dt with x = ts (c_port N + k) <= 0.2 up to 2000 rpm and k = 20 /s
(error x^3/24 < 4e-4 of the step), multiplies and adds only. The linear model keeps its exact ZOH (uio, smo).
Ranges (worst case over the accepted input box, P_LO..P_HI, N_LO..N_HI, U_LO..U_HI below): the observers' model
pressures are saturated to the accepted MAP range (``clamp_at``: without it the pressure model driven by a held 15 %
command at 300 rpm settles above 300 kPa), th is clamped to the valve's range, the flow factor g to +/-gdev_max
(model_fdi), so the rate stays within +/-RATE_MAX kPa/s.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core.csem import fconst
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout


def _u(name: str) -> float:
    return float(CAL.TABLE["uio"][name].value)


# ---- the accepted input box (input check, "uio" in_*) in deviation units: what every worst-case range below and
# in uio / smo / model_fdi is derived from
P_LO, P_HI = _u("in_y1_min") - _u("p0"), _u("in_y1_max") - _u("p0")  # p = y1 - p0 [kPa]
N_LO, N_HI = _u("in_y2_min") - _u("n0"), _u("in_y2_max") - _u("n0")  # n = y2 - n0 [rpm]
U_LO, U_HI = _u("in_th_min") - _u("th0"), _u("in_th_max") - _u("th0")  # u = theta_cmd - th0 [%]

# ---- cal layout (declared once; offsets from the declaration). Written by fill() into a block's array at c.
CALIB = Layout("manifold model calibration")
C_NL = CALIB.add("nl", "i32", "enum", 0, 1,
                 "manifold model: 1 nonlinear, 0 the paper's linear one (uio.manifold_model)")
C_A11 = CALIB.add("a11", "f", "1/s", -100.0, 0.0, "linear model: manifold pole (uio.a11)")
C_A12 = CALIB.add("a12", "f", "kPa/(rpm*s)", -10.0, 0.0, "linear model: speed -> pressure rate (uio.a12)")
C_B11 = CALIB.add("b11", "f", "kPa/(%*s)", 0.0, 1000.0, "linear model: IAC opening -> pressure rate (uio.b11)")
C_CTHR = CALIB.add("c_thr", "f", "kPa/s", 0.0, 1000.0, "valve flow per sqrt(th^2 + thr_b th + thr_c) (uio.c_thr)")
C_THB = CALIB.add("thr_b", "f", "%", -100.0, 100.0, "valve flow polynomial a2 / a1 (uio.thr_b)")
C_THC = CALIB.add("thr_c", "f", "%^2", -1000.0, 1000.0, "valve flow polynomial a3 / a1 (uio.thr_c)")
C_THMIN = CALIB.add("th_min", "f", "%", 0.0, 100.0, "valve opening clamp, low (uio.th_min)")
C_THMAX = CALIB.add("th_max", "f", "%", 0.0, 100.0, "valve opening clamp, high (uio.th_max)")
C_CPORT = CALIB.add("c_port", "f", "1/(rpm*s)", 0.0, 0.1, "port flow coefficient (uio.c_port)")
C_POFF = CALIB.add("p_off", "f", "kPa", -100.0, 200.0, "p0 - p_port: p + p_off = Pm - p_port")
C_N0 = CALIB.add("n0", "f", "rpm", 0.0, 5000.0, "nominal speed (uio.n0)")
C_TH0 = CALIB.add("th0", "f", "%", 0.0, 100.0, "nominal IAC opening (uio.th0)")
C_PPORT = CALIB.add("p_port", "f", "kPa", 0.0, 50.0, "port flow pressure offset (uio.p_port)")
C_P_MIN = CALIB.add("p_min", "f", "kPa", -200.0, 0.0,
                    "saturation of the model pressures, low: in_y1_min - p0 (the accepted MAP range, deviation)")
C_P_MAX = CALIB.add("p_max", "f", "kPa", 0.0, 200.0,
                    "saturation of the model pressures, high: in_y1_max - p0")
NC = CALIB.size

MODELS = {"linear": 0, "nonlinear": 1}


def model_kind(kind: str | None = None) -> int:
    """0 linear / 1 nonlinear: the table's manifold_model, or the name given."""
    if kind is None:
        v = int(CAL.TABLE["uio"]["manifold_model"].value)
        if v not in (0, 1):
            raise ValueError(f"uio.manifold_model must be 0 or 1, got {v}")
        return v
    if kind not in MODELS:
        raise ValueError(f"manifold model must be one of {sorted(MODELS)}, got {kind!r}")
    return MODELS[kind]


def fill(cal: np.ndarray, c: int, kind: str | None = None) -> None:
    """Write the NC manifold constants at cal[c:c + NC]."""
    v = CAL.TABLE["uio"]
    g = lambda k: float(v[k].value)  # noqa: E731
    cal[c + C_NL] = model_kind(kind)
    cal[c + C_A11] = g("a11")
    cal[c + C_A12] = g("a12")
    cal[c + C_B11] = g("b11")
    cal[c + C_CTHR] = g("c_thr")
    cal[c + C_THB] = g("thr_b")
    cal[c + C_THC] = g("thr_c")
    cal[c + C_THMIN] = g("th_min")
    cal[c + C_THMAX] = g("th_max")
    cal[c + C_CPORT] = g("c_port")
    cal[c + C_POFF] = g("p0") - g("p_port")  # p + p0 - p_port = p + C_POFF
    cal[c + C_N0] = g("n0")
    cal[c + C_TH0] = g("th0")
    cal[c + C_PPORT] = g("p_port")
    cal[c + C_P_MIN] = P_LO
    cal[c + C_P_MAX] = P_HI
    bad = CALIB.out_of_range(cal[c:c + NC])
    if bad:
        raise ConfigError("uio", "manifold model constants out of range: " + ", ".join(bad))


@nb.njit(cache=True, inline="always")
def flow_factor_at(cal, c, p, n, u):
    """The valve-flow factor minus 1 that makes the nonlinear model steady at (p, n, u): port flow / valve flow
    - 1 (one division; called at a cold start, not per frame). 0 for the linear model or a closed valve."""
    if cal[c + C_NL] == 0:
        return p - p
    den = factor_den_at(cal, c, p, n, u)
    if den <= 0:
        return p - p
    return factor_num_at(cal, c, p, n) / den - fconst(1.0, den)


@nb.njit(cache=True, inline="always")
def factor_num_at(cal, c, p, n):
    """Steady state (1 + g) (thr + c_port N p_port) = c_port N Pm: the right side [kPa/s] (nonlinear model)."""
    return cal[c + C_CPORT] * (n + cal[c + C_N0]) * (p + cal[c + C_POFF] + cal[c + C_PPORT])


@nb.njit(cache=True, inline="always")
def factor_den_at(cal, c, p, n, u):
    """... and the factor's coefficient thr + c_port N p_port [kPa/s] (thr: the valve flow term at g = 0, computed
    directly, not as the rate plus the port flow). Over the accepted box it is at least the closed valve's leak,
    c_thr sqrt(q(th_min)) + c_port in_y2_min p_port (29 kPa/s), so the cold start's division is well conditioned."""
    return valve_flow_at(cal, c, u) + cal[c + C_CPORT] * (n + cal[c + C_N0]) * cal[c + C_PPORT]


@nb.njit(cache=True, inline="always")
def valve_flow_at(cal, c, u):
    """The valve flow term c_thr sqrt(th^2 + thr_b th + thr_c) [kPa/s] at g = 0, th = u + th0 clamped to the valve."""
    th = u + cal[c + C_TH0]
    if th < cal[c + C_THMIN]:
        th = cal[c + C_THMIN]
    elif th > cal[c + C_THMAX]:
        th = cal[c + C_THMAX]
    q = th * th + cal[c + C_THB] * th + cal[c + C_THC]
    if q < 0:  # not in the valve's range (th_min keeps it positive); a guard for a bad calibration
        q = q - q
    return cal[c + C_CTHR] * math.sqrt(q)


def nominal_rate() -> float:
    """The nonlinear model's dp/dt at the nominal point (p, n, u) = 0, kPa/s (close to 0 by construction)."""
    v = CAL.TABLE["uio"]
    g = lambda k: float(v[k].value)  # noqa: E731
    th = g("th0")
    flow = g("c_thr") * math.sqrt(th * th + g("thr_b") * th + g("thr_c"))
    return flow - g("c_port") * g("n0") * (g("p0") - g("p_port"))


@nb.njit(cache=True, inline="always")
def rate_at(cal, c, p, n, u, g):
    """dp/dt [kPa/s] at the deviations (p, n, u); g = the learned flow factor minus 1 (nonlinear model): it scales
    the valve flow and the port flow's residual-gas offset p_port alike (both go with the ambient pressure)."""
    if cal[c + C_NL] == 0:
        return cal[c + C_A11] * p + cal[c + C_A12] * n + cal[c + C_B11] * u
    return (fconst(1.0, g) + g) * valve_flow_at(cal, c, u) - cal[c + C_CPORT] * (n + cal[c + C_N0]) * (
        p + cal[c + C_POFF] - g * cal[c + C_PPORT])


@nb.njit(cache=True, inline="always")
def advance_at(cal, c, p, n, u, g, k, y, ts):
    """Nonlinear model only: p one frame ahead with the output injection k (y - p) [k in 1/s, y in kPa]."""
    d = rate_at(cal, c, p, n, u, g) + k * (y - p)
    x = ts * (cal[c + C_CPORT] * (n + cal[c + C_N0]) + k)
    one, half, sixth = fconst(1.0, x), fconst(0.5, x), fconst(1.0 / 6.0, x)  # in the core's float type
    return p + ts * (one - x * (half - x * sixth)) * d


@nb.njit(cache=True, inline="always")
def clamp_at(cal, c, p):
    """p saturated to the accepted MAP range [p_min, p_max] (deviation kPa): a model pressure beyond what the sensor
    can report is no better an estimate than the range's end, and the saturation bounds every residual."""
    if p > cal[c + C_P_MAX]:
        return cal[c + C_P_MAX]
    if p < cal[c + C_P_MIN]:
        return cal[c + C_P_MIN]
    return p


def rate_max(gdev_max: float) -> float:
    """Largest |dp/dt| [kPa/s] of either model over the accepted box, p within [P_LO, P_HI], |g| <= gdev_max."""
    v = CAL.TABLE["uio"]
    g = lambda k: float(v[k].value)  # noqa: E731
    lin = abs(g("a11")) * max(-P_LO, P_HI) + abs(g("a12")) * max(-N_LO, N_HI) + abs(g("b11")) * max(-U_LO, U_HI)
    ths = [g("th_min"), g("th_max"), min(g("th_max"), max(g("th_min"), -g("thr_b") / 2))]
    qmax = max(t * t + g("thr_b") * t + g("thr_c") for t in ths)
    nmax = g("n0") + N_HI
    pm_hi = P_HI + g("p0") - g("p_port") + gdev_max * g("p_port")
    pm_lo = P_LO + g("p0") - g("p_port") - gdev_max * g("p_port")
    nl = (1 + gdev_max) * g("c_thr") * math.sqrt(max(qmax, 0.0)) + g("c_port") * nmax * max(abs(pm_hi), abs(pm_lo))
    return max(lin, nl)
