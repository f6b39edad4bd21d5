"""Bit-true fixed-point model of the model-based detector (model_fdi): integer arithmetic only.

The same blocks in the same order as the float core (input check -> UIO -> SMO -> residuals -> four CUSUMs; the
warm-up, the cold-start flow factor, the key-on check, the enable conditions, the slow means), on int32 values in
the formats of qspec (docs/porting.md, "Fixed point"), from the raw CAN signals: y1 in 0.01 kPa, y2 in 0.25 rpm,
theta_cmd in 0.001 %.

``step(qs, ist, qc, y1_raw, y2_raw, th_raw, tick) -> decision bits`` (model_fdi's bits). ``qs`` (int64 array,
``NQ`` entries, every value in int32 and in its declared range) has the float state's entries in their order
less those that are copies of others or written and never read (qspec.DERIVED; offsets ``F_*``, ``S_*`` here,
``to_float`` gives the float core's layout), ``ist`` is model_fdi's integer state (same layout, model_fdi.I_*),
``qc`` (int64, ``NQC``) the int32 calibration built once by ``make_cal`` from the float calibration array. No
float operation, no allocation, no division per frame (one integer division per cold start, positive operands).

Arithmetic: products of two int32 in int64, every product brought to its result's format by ``mulr`` (x m + 2**(s
- 1)) >> s, the one rounding rule (round half up, as csem.round_half_up); sums in int64; every stored value
saturated to its declared range (``sat``), which changes nothing where the float core's bound holds and is the
float core's own saturation where it has one (b_hat, the flow factor, r_N, the model pressures, the CUSUMs).
The input check cannot see NaN (integers): n_nonfinite stays 0.

``learned`` / ``reset_learned``: the float core's values kept across drive cycles (model_fdi.L_*), as integers in
their state formats (L_VALID 0 / 1). Not in this model (yet): the telemetry.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import csem, cusum, manifold, smo, uio
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import model_fdi as M
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.fixed import qspec as QS

NQ = QS.NQ
NQC = QS.NQC
_Q = QS.Q


def _sh(name):
    return QS.COEFS[name].shift


# compile-time shifts (from the declared bounds, never from the values)
SH_U_TS_A21, SH_U_TS_A22, SH_U_INV_TS_E, SH_U_ALPHA_T = (_sh(k) for k in ("u_ts_a21", "u_ts_a22", "u_inv_ts_e",
                                                                          "u_alpha_t"))  # fmt: skip
SH_U_PHI, SH_U_GN, SH_U_GU, SH_U_GY, SH_U_K1 = (_sh(k) for k in ("u_phi", "u_gn", "u_gu", "u_gy", "u_k1"))
SH_S_TS_A21, SH_S_TS_A22, SH_S_VGAIN = (_sh(k) for k in ("s_ts_a21", "s_ts_a22", "s_vgain"))
SH_S_PHI, SH_S_GN, SH_S_GU = (_sh(k) for k in ("s_phi", "s_gn", "s_gu"))
SH_M_CPORT_TS, SH_M_CPORT, SH_M_CTHR, SH_M_TS = (_sh(k) for k in ("m_cport_ts", "m_cport", "m_cthr", "m_ts"))
SH_M_FNUM, SH_M_FDEN = _sh("m_fnum"), _sh("m_fden")
SH_ALPHA_B, SH_ALPHA_TE, SH_ALPHA_TS, SH_ALPHA_G = (_sh(k) for k in ("alpha_b", "alpha_te", "alpha_ts", "alpha_g"))
SH_TE_P, SH_TE_N = _sh("te_p"), _sh("te_n")
SH_CV, SH_CVL, SH_CP, SH_CPL = (_sh(k) for k in ("cv_gain", "cvl_gain", "cp_gain", "cpl_gain"))
NP_SHIFT = QS.NP_SHIFT
THR_C_SHIFT = QS.THR_C_SHIFT
ONE_X = 1 << 30  # 1.0 in X and G
SIXTH_X = csem.round_half_up(2.0**30 / 6.0)  # 1/6 in X
HALF_X = 1 << 29
SUM_SHIFT = 6  # R -> SUM: 0.01 * 2^-12 -> 0.01 * 2^-6

# offsets of the calibration (compile-time constants)
C_U_TS_A21, C_U_TS_A22, C_U_INV_TS_E, C_U_ALPHA_T = (_Q[k] for k in ("u_ts_a21", "u_ts_a22", "u_inv_ts_e",
                                                                     "u_alpha_t"))  # fmt: skip
C_U_PHI, C_U_GN, C_U_GU, C_U_GY, C_U_K1 = (_Q[k] for k in ("u_phi", "u_gn", "u_gu", "u_gy", "u_k1"))
C_S_TS_A21, C_S_TS_A22, C_S_VGAIN = (_Q[k] for k in ("s_ts_a21", "s_ts_a22", "s_vgain"))
C_S_PHI, C_S_GN, C_S_GU = (_Q[k] for k in ("s_phi", "s_gn", "s_gu"))
C_M_CPORT_TS, C_M_CPORT, C_M_CTHR, C_M_TS = (_Q[k] for k in ("m_cport_ts", "m_cport", "m_cthr", "m_ts"))
C_M_FNUM, C_M_FDEN = _Q["m_fnum"], _Q["m_fden"]
C_ALPHA_B, C_ALPHA_TE, C_ALPHA_TS, C_ALPHA_G = (_Q[k] for k in ("alpha_b", "alpha_te", "alpha_ts", "alpha_g"))
C_TE_P, C_TE_N = _Q["te_p"], _Q["te_n"]
C_CV_GAIN, C_CVL_GAIN, C_CP_GAIN, C_CPL_GAIN = (_Q[k] for k in ("cv_gain", "cvl_gain", "cp_gain", "cpl_gain"))
C_Y1_MIN, C_Y1_MAX, C_Y2_MIN, C_Y2_MAX, C_TH_MIN, C_TH_MAX = (_Q[k] for k in ("y1_min", "y1_max", "y2_min",
                                                                         "y2_max", "th_min", "th_max"))  # fmt: skip
C_P0, C_N0, C_TH0 = _Q["p0"], _Q["n0"], _Q["th0"]
C_MF_THMIN, C_MF_THMAX, C_MF_THB, C_MF_THC = _Q["mf_th_min"], _Q["mf_th_max"], _Q["mf_thr_b"], _Q["mf_thr_c"]
C_MF_POFF, C_MF_PPORT, C_MF_PMIN, C_MF_PMAX = _Q["mf_p_off"], _Q["mf_p_port"], _Q["mf_p_min"], _Q["mf_p_max"]
C_MF_XK1, C_MF_NL = _Q["mf_x_k1"], _Q["mf_nl"]
C_RHO_TS, C_RN_MAX = _Q["rho_ts"], _Q["rn_max"]
C_GATE, C_GATE2, C_T_GATE, C_N_GATE = _Q["gate"], _Q["gate2"], _Q["t_gate"], _Q["n_gate"]
C_KEYON_GATE, C_G_TOL, C_BHAT_MAX, C_BASE_MAX, C_GDEV_MAX = (_Q[k] for k in ("keyon_gate", "g_tol", "bhat_max",
                                                                             "base_max", "gdev_max"))  # fmt: skip
C_CV_MID, C_CVL_MID, C_CP_MID, C_CPL_MID = _Q["cv_mid"], _Q["cvl_mid"], _Q["cp_mid"], _Q["cpl_mid"]
C_CV_H, C_CVL_H, C_CP_H, C_CPL_H = _Q["cv_h"], _Q["cvl_h"], _Q["cp_h"], _Q["cpl_h"]
C_CV_SMAX, C_CVL_SMAX, C_CP_SMAX, C_CPL_SMAX = _Q["cv_smax"], _Q["cvl_smax"], _Q["cp_smax"], _Q["cpl_smax"]
C_N_WARM, C_N_HOLD, C_GAP_RESET, C_N_LEARN, C_N_SUSP = (_Q[k] for k in ("n_warm", "n_hold", "gap_reset",
                                                                        "n_learn", "n_susp"))  # fmt: skip

# state offsets: qspec.QSTATE's (the float state's entries, less those it derives: qspec.DERIVED)
_O = QS.QSTATE.offset
S_UZ, S_UPPREV, S_UNPREV, S_UTRAW, S_UTF = (_O(k) for k in ("uio_z", "uio_p_prev", "uio_n_prev", "uio_t_raw",
                                                             "uio_t_f"))  # fmt: skip
S_SPM, S_SPMPREV, S_SNH, S_SV, S_SRN = (_O(k) for k in ("smo_pm", "smo_pm_prev", "smo_n_hat", "smo_v", "smo_r_n"))
F_CV, F_CP, F_CVL, F_CPL = _O("cv_s"), _O("cp_s"), _O("cvl_s"), _O("cpl_s")  # the CUSUM statistics
F_BHAT, F_BASE, F_RP, F_RJ, F_RPB, F_RV = _O("b_hat"), _O("base"), _O("r_p"), _O("r_j"), _O("r_pb"), _O("r_v")
F_RPOFF, F_LBASE, F_LRPOFF, F_RJPREV = _O("rp_off"), _O("l_base"), _O("l_rp_off"), _O("rj_prev")
F_TE, F_TSLOW, F_GDEV, F_LGDEV = _O("t_e"), _O("t_slow"), _O("g_dev"), _O("l_g_dev")
F_SPORT, F_STHR, F_GREST = _O("s_port"), _O("s_thr"), _O("g_rest")

# declared ranges of the state (LSBs), compile-time constants of the saturations
def _bounds(name):
    e = QS.QSTATE.entries[QS.QSTATE.offset(name)]
    return int(e.lo), int(e.hi)


T_LO, T_HI = _bounds("uio_t_raw")
N_LO, N_HI = _bounds("smo_n_hat")
RP_LO, RP_HI = _bounds("r_p")
RJ_LO, RJ_HI = _bounds("r_j")
RPB_LO, RPB_HI = _bounds("r_pb")
RV_LO, RV_HI = _bounds("r_v")
RPOFF_LO, RPOFF_HI = _bounds("rp_off")
BASE_LO, BASE_HI = _bounds("base")
SP_LO, SP_HI = _bounds("s_port")
ST_LO, ST_HI = _bounds("s_thr")
I32_MAX = csem.I32_MAX
R_BOUND = (1 << 31) - 1  # rates saturate at the int32 range (their worst case is 2841 kPa/s: 1.16e9 LSBs)


def coef_values(cal: np.ndarray) -> dict[str, float]:
    """The float value of every qspec coefficient from the float core's calibration array."""
    u, s, mf = M.K_UIO, M.K_SMO, M.K_SMO + smo.C_MF
    ts = float(cal[s + smo.C_TS])
    return {
        "u_ts_a21": cal[u + uio.C_TS_A21], "u_ts_a22": cal[u + uio.C_TS_A22], "u_inv_ts_e": cal[u + uio.C_INV_TSE],
        "u_alpha_t": cal[u + uio.C_ALPHA_T], "u_phi": cal[u + uio.C_PHI], "u_gn": cal[u + uio.C_GN],
        "u_gu": cal[u + uio.C_GU], "u_gy": cal[u + uio.C_GY], "u_k1": cal[u + uio.C_K1],
        "s_ts_a21": cal[s + smo.C_TS_A21], "s_ts_a22": cal[s + smo.C_TS_A22],
        "s_vgain": cal[s + smo.C_RHO_TS] * cal[s + smo.C_INV_PHI], "s_phi": cal[s + smo.C_PHI_P],
        "s_gn": cal[s + smo.C_GN], "s_gu": cal[s + smo.C_GU],
        "m_cport_ts": ts * cal[mf + manifold.C_CPORT], "m_cport": cal[mf + manifold.C_CPORT],
        "m_cthr": cal[mf + manifold.C_CTHR], "m_ts": ts, "m_fnum": cal[mf + manifold.C_CPORT],
        "m_fden": cal[mf + manifold.C_CPORT] * cal[mf + manifold.C_PPORT],
        "alpha_b": cal[M.K_ALPHA_B], "alpha_te": cal[M.K_ALPHA_TE], "alpha_ts": cal[M.K_ALPHA_TS],
        "alpha_g": cal[M.K_ALPHA_G],
        "te_p": -cal[u + uio.C_A21] * cal[u + uio.C_INV_E], "te_n": -cal[u + uio.C_A22] * cal[u + uio.C_INV_E],
        "cv_gain": cal[M.K_CV + cusum.C_GAIN], "cvl_gain": cal[M.K_CVL + cusum.C_GAIN],
        "cp_gain": cal[M.K_CP + cusum.C_GAIN], "cpl_gain": cal[M.K_CPL + cusum.C_GAIN],
    }  # fmt: skip


def _const_value(cal: np.ndarray, src: str) -> float:
    return float(cal[M.CALIB.offset(src)])


def make_cal(cal: np.ndarray | None = None) -> np.ndarray:
    """The int32 calibration (int64 array) from the float core's calibration array (model_fdi.make_cal()).

    Raises ConfigError naming the entry when a coefficient exceeds its fixed-point bound or a constant does not
    fit int32 (an infinite CUSUM threshold becomes 2**31 - 1: never reached, the statistic saturates lower)."""
    cal = M.make_cal() if cal is None else np.asarray(cal, dtype=np.float64)
    qc = np.zeros(NQC, dtype=np.int64)
    bad = []
    for k, v in coef_values(cal).items():
        c = QS.COEFS[k]
        v = float(v)
        if not abs(v) <= c.cmax:
            bad.append(f"{k}={v!r} above its fixed-point bound {c.cmax}")
            continue
        qc[_Q[k]] = c.mantissa(v)
    for k, (f, src) in QS.CONSTS.items():
        v = _const_value(cal, src)
        q = csem.round_half_up(v / f.lsb) if math.isfinite(v) and abs(v / f.lsb) < 2**31 else None
        if q is None or not csem.I32_MIN <= q <= csem.I32_MAX:
            if k.endswith("_h") or k.endswith("_smax"):
                q = csem.I32_MAX
            else:
                bad.append(f"{k}={v!r} does not fit int32 in {f.name}")
                continue
        qc[_Q[k]] = q
    mf = M.K_SMO + smo.C_MF
    thr_c = float(cal[mf + manifold.C_THC]) / (QS.U8.lsb**2 * 2.0**THR_C_SHIFT)
    qc[C_MF_THC] = csem.round_half_up(thr_c)
    qc[C_MF_XK1] = csem.round_half_up(float(cal[M.K_UIO + uio.C_TS] * cal[M.K_UIO + uio.C_K1]) * 2.0**30)
    qc[C_MF_NL] = int(cal[mf + manifold.C_NL])
    cali = M.make_cal_i()  # the integer calibrations, as they are
    for k, src in (("n_warm", M.KI_N_WARM), ("n_hold", M.KI_N_HOLD), ("gap_reset", M.KI_GAP_RESET),
                   ("n_learn", M.KI_N_LEARN), ("n_susp", M.KI_N_SUSP)):  # fmt: skip
        qc[_Q[k]] = int(cali[src])
    for k in ("th_min", "th_max", "thr_b", "thr_c", "c_thr", "c_port", "p_port", "p_off", "nl", "p_min", "p_max"):
        a, b = cal[M.K_UIO + uio.C_MF + manifold.CALIB.offset(k)], cal[mf + manifold.CALIB.offset(k)]
        if a != b:
            bad.append(f"manifold {k}: the UIO's {a!r} and the SMO's {b!r} differ (one copy in fixed point)")
    bad += [b for b in QS.QCALIB.out_of_range(qc)]
    if bad:
        raise ConfigError("fixed", "calibration does not fit the fixed-point formats: " + ", ".join(bad))
    return qc


def make_state() -> tuple[np.ndarray, np.ndarray]:
    qs = np.zeros(NQ, dtype=np.int64)
    ist = np.zeros(M.NI, dtype=np.int64)
    reset(qs, ist)
    return qs, ist


_TO_FLOAT_AT = np.array([M.STATE.offset(e.name) for e in QS.QENTRIES])  # each kept entry's float-state offset
_TO_FLOAT_LSB = np.array([e.fmt.lsb for e in QS.QENTRIES])


def to_float(qs: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """The state in engineering units in the float core's layout (float64; host side, for comparisons and plots):
    the kept entries converted, the derived ones (qspec.DERIVED) made from them; the frame as received (in_y1,
    in_y2, in_th) is not kept here: NaN."""
    f = np.full(M.NF, np.nan)
    f[_TO_FLOAT_AT] = qs * _TO_FLOAT_LSB
    lsb = {e.name: e.fmt.lsb for e in QS.QENTRIES}
    f[M.F_UIO + uio.S_PU] = f[M.F_UIO + uio.S_PPREV]
    f[M.F_UIO + uio.S_G] = f[M.F_SMO + smo.S_G] = f[M.F_GDEV]
    f[M.F_RN] = f[M.F_SMO + smo.S_RN]
    f[M.F_PMHAT] = (qs[S_SPMPREV] + qc[C_P0]) * lsb["smo_pm_prev"]
    f[M.F_NHAT] = (qs[S_SNH] + qc[C_N0]) * lsb["smo_n_hat"]
    f[M.F_THAT] = f[M.F_UIO + uio.S_TF]
    return f


# ---------------------------------------------------------------- arithmetic helpers (integers only)
@nb.njit(cache=True, inline="always")
def mulr(x, m, sh):
    """x m 2**-sh rounded half up (the one rounding rule); x, m int32 values, product in int64."""
    return (np.int64(x) * np.int64(m) + (np.int64(1) << (sh - 1))) >> sh


@nb.njit(cache=True, inline="always")
def rshr(x, sh):
    """x 2**-sh rounded half up."""
    return (np.int64(x) + (np.int64(1) << (sh - 1))) >> sh


@nb.njit(cache=True, inline="always")
def sat(x, lo, hi):
    if x > hi:
        return np.int64(hi)
    if x < lo:
        return np.int64(lo)
    return np.int64(x)


@nb.njit(cache=True, inline="always")
def isqrt_r(q):
    """round(sqrt(q)) for 0 <= q < 2**62, bit by bit (32 iterations): the nearest integer, ties cannot occur."""
    r = np.int64(0)
    bit = np.int64(1) << 60
    while bit > q:
        bit >>= 2
    x = np.int64(q)
    while bit != 0:
        if x >= r + bit:
            x -= r + bit
            r = (r >> 1) + bit
        else:
            r >>= 1
        bit >>= 2
    if x > r:  # q - r^2 > r  <=>  q > (r + 1/2)^2 - 1/4
        r += 1
    return r


@nb.njit(cache=True)
def reset(qs, ist):
    qs[:] = 0
    ist[:] = 0
    IC.reset(ist[M.I_IC:M.I_IC + IC.NI])
    ist[M.I_FIRST_V] = -1
    ist[M.I_FIRST_P] = -1
    ist[M.I_FIRST_VL] = -1


# ---------------------------------------------------------------- manifold model
@nb.njit(cache=True, inline="always")
def _valve_flow(qc, u):
    """c_thr sqrt(th^2 + thr_b th + thr_c) [R], th = u + th0 clamped to the valve's range."""
    th = u + qc[C_TH0]
    if th < qc[C_MF_THMIN]:
        th = qc[C_MF_THMIN]
    elif th > qc[C_MF_THMAX]:
        th = qc[C_MF_THMAX]
    t8 = rshr(th, 8)
    q = t8 * t8 + qc[C_MF_THB] * t8 + (qc[C_MF_THC] << THR_C_SHIFT)
    if q < 0:
        q = np.int64(0)
    return mulr(isqrt_r(q), qc[C_M_CTHR], SH_M_CTHR)


@nb.njit(cache=True, inline="always")
def _advance_nl(qc, p, n, vf, g, ink, y):
    """Nonlinear manifold model one frame ahead [P], with the UIO's output injection when ink (k1 (y - p)); vf is
    the frame's valve flow (_valve_flow of its u: computed once per frame for both observers)."""
    nabs = n + qc[C_N0]
    pp = p + qc[C_MF_POFF] - mulr(g, qc[C_MF_PPORT], 30)
    port = mulr(mulr(nabs, pp, NP_SHIFT), qc[C_M_CPORT], SH_M_CPORT)
    d = vf + mulr(g, vf, 30) - port
    x = mulr(nabs, qc[C_M_CPORT_TS], SH_M_CPORT_TS)
    if ink:
        d += mulr(y - p, qc[C_U_K1], SH_U_K1)
        x += qc[C_MF_XK1]
    d = sat(d, -R_BOUND, R_BOUND)
    poly = ONE_X - mulr(x, HALF_X - mulr(x, SIXTH_X, 30), 30)
    return p + mulr(mulr(poly, d, 30), qc[C_M_TS], SH_M_TS)


@nb.njit(cache=True, inline="always")
def _clamp_p(qc, p):
    return sat(p, qc[C_MF_PMIN], qc[C_MF_PMAX])


@nb.njit(cache=True, inline="always")
def _uio_advance(qs, qc, pu, n, u, p, vf):
    if qc[C_MF_NL] == 0:
        z = (mulr(pu, qc[C_U_PHI], SH_U_PHI) + mulr(n, qc[C_U_GN], SH_U_GN) + mulr(u, qc[C_U_GU], SH_U_GU)
             + mulr(p, qc[C_U_GY], SH_U_GY))  # fmt: skip
    else:
        z = _advance_nl(qc, pu, n, vf, qs[F_GDEV], True, p)
    return _clamp_p(qc, z)


@nb.njit(cache=True, inline="always")
def _smo_advance(qs, qc, pm, n, u, vf):
    if qc[C_MF_NL] == 0:
        z = mulr(pm, qc[C_S_PHI], SH_S_PHI) + mulr(n, qc[C_S_GN], SH_S_GN) + mulr(u, qc[C_S_GU], SH_S_GU)
    else:
        z = _advance_nl(qc, pm, n, vf, qs[F_GDEV], False, pm)
    return _clamp_p(qc, z)


# ---------------------------------------------------------------- UIO and SMO
@nb.njit(cache=True, inline="always")
def _uio_init(qs, qc, p, n):
    p = _clamp_p(qc, p)
    qs[S_UZ] = p
    qs[S_UPPREV] = p
    qs[S_UNPREV] = n
    qs[S_UTRAW] = 0
    qs[S_UTF] = 0


@nb.njit(cache=True, inline="always")
def _uio_step(qs, qc, p, n, u, vf):
    w = (n - qs[S_UNPREV]) - mulr(qs[S_UPPREV], qc[C_U_TS_A21], SH_U_TS_A21) \
        - mulr(qs[S_UNPREV], qc[C_U_TS_A22], SH_U_TS_A22)
    t_raw = sat(mulr(w, qc[C_U_INV_TS_E], SH_U_INV_TS_E), T_LO, T_HI)
    qs[S_UTRAW] = t_raw
    qs[S_UTF] = sat(qs[S_UTF] + mulr(t_raw - qs[S_UTF], qc[C_U_ALPHA_T], SH_U_ALPHA_T), T_LO, T_HI)
    pu = qs[S_UZ]
    qs[S_UPPREV] = pu
    qs[S_UNPREV] = n
    qs[S_UZ] = _uio_advance(qs, qc, pu, n, u, p, vf)
    return w


@nb.njit(cache=True, inline="always")
def _uio_resync(qs, qc, p, n, u, vf):
    pu = qs[S_UZ]
    qs[S_UPPREV] = pu
    qs[S_UNPREV] = n
    qs[S_UZ] = _uio_advance(qs, qc, pu, n, u, p, vf)


@nb.njit(cache=True, inline="always")
def _smo_init(qs, qc, p, n):
    p = _clamp_p(qc, p)
    qs[S_SPM] = p
    qs[S_SPMPREV] = p
    qs[S_SNH] = n
    qs[S_SV] = 0
    qs[S_SRN] = 0


@nb.njit(cache=True, inline="always")
def _smo_step(qs, qc, n, u, w, vf):
    nh = qs[S_SNH] + mulr(qs[S_SPMPREV], qc[C_S_TS_A21], SH_S_TS_A21) \
        + mulr(qs[S_SNH], qc[C_S_TS_A22], SH_S_TS_A22) + w + qs[S_SV]
    rn = n - nh
    rmax = qc[C_RN_MAX]
    if rn > rmax:
        rn = rmax
        nh = n - rmax
    elif rn < -rmax:
        rn = -rmax
        nh = n + rmax
    qs[S_SNH] = nh
    qs[S_SRN] = rn
    qs[S_SV] = sat(mulr(rn, qc[C_S_VGAIN], SH_S_VGAIN), -qc[C_RHO_TS], qc[C_RHO_TS])
    pm = qs[S_SPM]
    qs[S_SPMPREV] = pm
    qs[S_SPM] = _smo_advance(qs, qc, pm, n, u, vf)
    return rn


@nb.njit(cache=True, inline="always")
def _smo_resync(qs, qc, n, u, vf):
    qs[S_SNH] = n - qs[S_SRN]
    pm = qs[S_SPM]
    qs[S_SPMPREV] = pm
    qs[S_SPM] = _smo_advance(qs, qc, pm, n, u, vf)


# ---------------------------------------------------------------- CUSUM
@nb.njit(cache=True, inline="always")
def _cusum(qs, o, qc, kg, sh, kmid, kh, ksmax, r):
    s = qs[o] + mulr(r - qc[kmid], qc[kg], sh)
    if s < 0:
        s = np.int64(0)
    if s > qc[ksmax]:
        s = qc[ksmax]
    qs[o] = s
    return s >= qc[kh]


@nb.njit(cache=True, inline="always")
def _alarm_bits(qs, qc):
    d = 0
    if qs[F_CV] >= qc[C_CV_H]:
        d |= M.D_VALVE
    if qs[F_CVL] >= qc[C_CVL_H]:
        d |= M.D_VALVE_LOW
    if qs[F_CP] >= qc[C_CP_H] or qs[F_CPL] >= qc[C_CPL_H]:
        d |= M.D_PRESS
    return d


@nb.njit(cache=True, inline="always")
def _sat_count(ist, x, xmax):
    if x > xmax:
        ist[M.I_N_SAT] = csem.sat_add(ist[M.I_N_SAT], 1)
        return np.int64(xmax)
    if x < -xmax:
        ist[M.I_N_SAT] = csem.sat_add(ist[M.I_N_SAT], 1)
        return np.int64(-xmax)
    return np.int64(x)


# ---------------------------------------------------------------- cold start: the flow factor
@nb.njit(cache=True, inline="always")
def _factor_num(qc, p, n):
    """c_port N (p + p_off + p_port) [SUM]."""
    nabs = n + qc[C_N0]
    return mulr(mulr(nabs, p + qc[C_MF_POFF] + qc[C_MF_PPORT], NP_SHIFT), qc[C_M_FNUM], SH_M_FNUM)


@nb.njit(cache=True, inline="always")
def _factor_den(qc, n, vf):
    """valve flow (vf, R) + c_port N p_port [SUM]."""
    return rshr(vf, SUM_SHIFT) + mulr(n + qc[C_N0], qc[C_M_FDEN], SH_M_FDEN)


@nb.njit(cache=True, inline="always")
def _factor_ratio(ist, num, den, gmax):
    """num / den - 1 in G, saturated to +/-gmax (den > 0): compared before the one division, whose operands are
    then positive (num > (1 - gmax) den > 0); the quotient rounded half up."""
    if (np.int64(num) << 30) >= (ONE_X + gmax) * np.int64(den):
        ist[M.I_N_SAT] = csem.sat_add(ist[M.I_N_SAT], 1)
        return np.int64(gmax)
    if (np.int64(num) << 30) <= (ONE_X - gmax) * np.int64(den):
        ist[M.I_N_SAT] = csem.sat_add(ist[M.I_N_SAT], 1)
        return np.int64(-gmax)
    return ((np.int64(num) << 31) + den) // (2 * np.int64(den)) - ONE_X


# ---------------------------------------------------------------- the step
@nb.njit(cache=True)
def step(qs, ist, qc, y1, y2, th, tick):
    """Process one frame of raw signals (0.01 kPa, 0.25 rpm, 0.001 %); return model_fdi's decision bits."""
    status = _input_check(ist, qc, y1, y2, th, tick)
    if status > IC.GAP:
        return _alarm_bits(qs, qc) | M.D_REJECTED
    p = (np.int64(y1) << 16) - qc[C_P0]
    n = (np.int64(y2) << 14) - qc[C_N0]
    u = (np.int64(th) << 16) - qc[C_TH0]
    if ist[M.I_STARTED] == 0 or ist[M.I_IC + IC.I_GAP] > qc[C_GAP_RESET]:
        return _start(qs, ist, qc, p, n, u)
    if status == IC.GAP:
        ist[M.I_N_RESYNC] = csem.sat_add(ist[M.I_N_RESYNC], 1)
        qs[F_RP] = sat(p - qs[S_SPM], RP_LO, RP_HI)
        vf = _valve_flow(qc, u) if qc[C_MF_NL] != 0 else np.int64(0)
        _uio_resync(qs, qc, p - qs[F_BHAT], n, u, vf)
        _smo_resync(qs, qc, n, u, vf)
        ist[M.I_HOLD] = qc[C_N_HOLD]
        return _alarm_bits(qs, qc) | M.D_HOLD

    bhat = qs[F_BHAT]
    pm = qs[S_SPM]
    rp = sat(p - pm, RP_LO, RP_HI)
    rj = sat(rp - qs[F_RP], RJ_LO, RJ_HI)
    dj = rj - qs[F_RJPREV]
    qs[F_RJPREV] = rj
    gate, gate2 = qc[C_GATE], qc[C_GATE2]
    if (rj > gate and dj > gate2) or (rj < -gate and dj < -gate2):
        bhat = _sat_count(ist, bhat + rj, qc[C_BHAT_MAX])
        qs[F_BHAT] = bhat
        ist[M.I_N_ACCOM] = csem.sat_add(ist[M.I_N_ACCOM], 1)
        rj = np.int64(0)
    vf = _valve_flow(qc, u) if qc[C_MF_NL] != 0 else np.int64(0)  # once per frame, for both observers
    w = _uio_step(qs, qc, p - bhat, n, u, vf)
    t_raw = qs[S_UTRAW]
    rn = _smo_step(qs, qc, n, u, w, vf)
    pmin, pmax, rmax = qc[C_MF_PMIN], qc[C_MF_PMAX], qc[C_RN_MAX]
    if (rn >= rmax or rn <= -rmax or qs[S_SPM] >= pmax or qs[S_SPM] <= pmin or qs[S_UZ] >= pmax
            or qs[S_UZ] <= pmin):  # fmt: skip
        ist[M.I_N_SAT] = csem.sat_add(ist[M.I_N_SAT], 1)
    rv = sat(rn - qs[F_BASE], RV_LO, RV_HI)
    qs[F_RP] = rp
    qs[F_RJ] = rj
    qs[F_RPB] = sat(bhat + rj, RPB_LO, RPB_HI)
    qs[F_RV] = rv
    qs[F_TE] = sat(qs[F_TE] + mulr(t_raw - qs[F_TE], qc[C_ALPHA_TE], SH_ALPHA_TE), T_LO, T_HI)
    qs[F_TSLOW] = sat(qs[F_TSLOW] + mulr(qs[F_TE] - qs[F_TSLOW], qc[C_ALPHA_TS], SH_ALPHA_TS), T_LO, T_HI)
    dt = qs[F_TE] - qs[F_TSLOW]
    tg, ng = qc[C_T_GATE], qc[C_N_GATE]
    transient = dt > tg or dt < -tg or n > ng or n < -ng
    if ist[M.I_WARM] > 0:
        if transient:
            ist[M.I_WARM] = qc[C_N_WARM]
            if ist[M.I_RESTORED] != 2 and ist[M.I_N_TESTED] == 0 and qc[C_MF_NL] != 0:
                ist[M.I_GCAL] = qc[C_N_WARM] // 2
                qs[F_SPORT] = 0
                qs[F_STHR] = 0
        ist[M.I_WARM] -= 1
        if ist[M.I_GCAL] > 0:
            qs[F_SPORT] = sat(qs[F_SPORT] + _factor_num(qc, p - bhat, n), SP_LO, SP_HI)
            qs[F_STHR] = sat(qs[F_STHR] + _factor_den(qc, n, vf), ST_LO, ST_HI)
            ist[M.I_GCAL] -= 1
            if ist[M.I_GCAL] == 0 and qs[F_STHR] > 0:
                g = _factor_ratio(ist, qs[F_SPORT], qs[F_STHR], qc[C_GDEV_MAX])
                d = g - qs[F_GREST]
                if ist[M.I_RESTORED] == 1 and (d > qc[C_G_TOL] or d < -qc[C_G_TOL]):
                    g = qs[F_GREST]
                qs[F_GDEV] = g
                warm, te, ts_ = ist[M.I_WARM], qs[F_TE], qs[F_TSLOW]
                _init_observers(qs, ist, qc, p, n)
                ist[M.I_WARM], qs[F_TE], qs[F_TSLOW] = warm, te, ts_
                return _alarm_bits(qs, qc) | M.D_HOLD
        if ist[M.I_RESTORED] != 1:
            qs[F_BASE] = sat(rn, BASE_LO, BASE_HI)
            qs[F_RPOFF] = sat(rp - bhat, RPOFF_LO, RPOFF_HI)
            if ist[M.I_RESTORED] == 2 and ist[M.I_WARM] == 0:
                ist[M.I_RESTORED] = 0
                if _keyon_check(qs, ist, qc, rp - bhat - qs[F_LRPOFF]):
                    _init_observers(qs, ist, qc, p, n)
        elif ist[M.I_WARM] == 0 and _keyon_check(qs, ist, qc, rp - bhat - qs[F_RPOFF]):
            _init_observers(qs, ist, qc, p, n)
        return _alarm_bits(qs, qc) | M.D_HOLD
    if ist[M.I_HOLD] > 0:
        ist[M.I_HOLD] -= 1
        return _alarm_bits(qs, qc) | M.D_HOLD
    d = 0
    if transient:
        ist[M.I_SUSP] = qc[C_N_SUSP]
    if ist[M.I_SUSP] > 0:
        ist[M.I_SUSP] -= 1
        ist[M.I_N_SUSP] = csem.sat_add(ist[M.I_N_SUSP], 1)
        d |= M.D_SUSP | (_alarm_bits(qs, qc) & (M.D_VALVE | M.D_VALVE_LOW))
    else:
        ist[M.I_N_TESTED] = csem.sat_add(ist[M.I_N_TESTED], 1)
        had = ist[M.I_FIRST_V] >= 0 or ist[M.I_FIRST_VL] >= 0
        up = _cusum(qs, F_CV, qc, C_CV_GAIN, SH_CV, C_CV_MID, C_CV_H, C_CV_SMAX, rv)
        lo = _cusum(qs, F_CVL, qc, C_CVL_GAIN, SH_CVL, C_CVL_MID, C_CVL_H, C_CVL_SMAX, rv)
        if up:
            d |= M.D_VALVE
            if ist[M.I_FIRST_V] < 0:
                ist[M.I_FIRST_V] = tick
        if lo:
            d |= M.D_VALVE_LOW
            if ist[M.I_FIRST_VL] < 0:
                ist[M.I_FIRST_VL] = tick
        if (up or lo) and not had:
            qs[F_LBASE] = qs[F_BASE]
            qs[F_LRPOFF] = qs[F_RPOFF]
            qs[F_LGDEV] = qs[F_GDEV]
            ist[M.I_LVALID] = 1 if ist[M.I_LEARN] >= qc[C_N_LEARN] else 0
        if qs[F_CV] <= 0 and qs[F_CVL] <= 0:
            qs[F_BASE] = sat(qs[F_BASE] + mulr(rn - qs[F_BASE], qc[C_ALPHA_B], SH_ALPHA_B), BASE_LO, BASE_HI)
            qs[F_RPOFF] = sat(qs[F_RPOFF] + mulr(rp - bhat - qs[F_RPOFF], qc[C_ALPHA_B], SH_ALPHA_B),
                                RPOFF_LO, RPOFF_HI)  # fmt: skip
            ist[M.I_LEARN] = csem.sat_add(ist[M.I_LEARN], 1)
            g = _sat_count(ist, qs[F_GDEV] + mulr(rp - bhat, qc[C_ALPHA_G], SH_ALPHA_G), qc[C_GDEV_MAX])
            qs[F_GDEV] = g
    r = sat(bhat + rj, RPB_LO, RPB_HI)
    a = _cusum(qs, F_CP, qc, C_CP_GAIN, SH_CP, C_CP_MID, C_CP_H, C_CP_SMAX, r)
    b = _cusum(qs, F_CPL, qc, C_CPL_GAIN, SH_CPL, C_CPL_MID, C_CPL_H, C_CPL_SMAX, r)
    if a or b:
        d |= M.D_PRESS
        if ist[M.I_FIRST_P] < 0:
            ist[M.I_FIRST_P] = tick
    return d


@nb.njit(cache=True, inline="always")
def _input_check(ist, qc, y1, y2, th, tick):
    o = M.I_IC
    if not (qc[C_Y1_MIN] <= y1 <= qc[C_Y1_MAX] and qc[C_Y2_MIN] <= y2 <= qc[C_Y2_MAX]
            and qc[C_TH_MIN] <= th <= qc[C_TH_MAX]):  # fmt: skip
        ist[o + IC.I_N_RANGE] = csem.sat_add(ist[o + IC.I_N_RANGE], 1)
        return IC.REJ_RANGE
    last = ist[o + IC.I_LAST_TICK]
    if tick <= last:
        ist[o + IC.I_N_TICK] = csem.sat_add(ist[o + IC.I_N_TICK], 1)
        return IC.REJ_TICK
    gap = 1 if last < 0 else tick - last
    ist[o + IC.I_LAST_TICK] = tick
    ist[o + IC.I_GAP] = gap
    ist[o + IC.I_N_OK] = csem.sat_add(ist[o + IC.I_N_OK], 1)
    if gap > 1:
        ist[o + IC.I_N_SKIPPED] = csem.sat_add(ist[o + IC.I_N_SKIPPED], gap - 1)
        ist[o + IC.I_N_GAPS] = csem.sat_add(ist[o + IC.I_N_GAPS], 1)
        return IC.GAP
    return IC.OK


@nb.njit(cache=True)
def _keyon_check(qs, ist, qc, dev):
    if dev < -qc[C_KEYON_GATE]:
        qs[F_BHAT] = _sat_count(ist, qs[F_BHAT] + dev, qc[C_BHAT_MAX])
        if ist[M.I_RESTORED] == 1:
            qs[F_GDEV] = qs[F_GREST]
        ist[M.I_N_ACCOM] = csem.sat_add(ist[M.I_N_ACCOM], 1)
        ist[M.I_N_KEYON] = csem.sat_add(ist[M.I_N_KEYON], 1)
        return True
    return False


@nb.njit(cache=True)
def _start(qs, ist, qc, p, n, u):
    if ist[M.I_STARTED] != 0:
        ist[M.I_N_RESTART] = csem.sat_add(ist[M.I_N_RESTART], 1)
    elif ist[M.I_RESTORED] != 2:
        if ist[M.I_RESTORED] == 0:
            g = np.int64(0)
            if qc[C_MF_NL] != 0:
                den = _factor_den(qc, n, _valve_flow(qc, u))
                if den > 0:
                    g = _factor_ratio(ist, _factor_num(qc, p - qs[F_BHAT], n), den, qc[C_GDEV_MAX])
            qs[F_GDEV] = g
        if qc[C_MF_NL] != 0:
            ist[M.I_GCAL] = qc[C_N_WARM] // 2
            qs[F_SPORT] = 0
            qs[F_STHR] = 0
    ist[M.I_STARTED] = 1
    return _init_observers(qs, ist, qc, p, n)


@nb.njit(cache=True)
def _init_observers(qs, ist, qc, p, n):
    pc = p - qs[F_BHAT]
    _uio_init(qs, qc, pc, n)
    _smo_init(qs, qc, pc, n)
    ist[M.I_WARM] = qc[C_N_WARM]
    ist[M.I_HOLD] = 0
    ist[M.I_SUSP] = 0
    qs[F_RJPREV] = 0
    te = sat(mulr(pc, qc[C_TE_P], SH_TE_P) + mulr(n, qc[C_TE_N], SH_TE_N), T_LO, T_HI)
    qs[F_TE] = te
    qs[F_TSLOW] = te
    pm = qs[S_SPM]
    qs[F_RP] = sat(p - pm, RP_LO, RP_HI)
    return _alarm_bits(qs, qc) | M.D_HOLD


@nb.njit(cache=True)
def learned(qs, ist, qc, out):
    """The values worth keeping for the next drive cycle into out[model_fdi.NL] (int64): base [N], rp_off [P],
    b_hat [P], valid (0 / 1), g_dev [G]; the same choice as model_fdi.learned."""
    if ist[M.I_FIRST_V] >= 0 or ist[M.I_FIRST_VL] >= 0:
        out[M.L_BASE] = qs[F_LBASE]
        out[M.L_RPOFF] = qs[F_LRPOFF]
        out[M.L_GDEV] = qs[F_LGDEV]
        out[M.L_VALID] = 1 if ist[M.I_LVALID] != 0 else 0
    else:
        out[M.L_BASE] = qs[F_BASE]
        out[M.L_RPOFF] = qs[F_RPOFF]
        out[M.L_GDEV] = qs[F_GDEV]
        out[M.L_VALID] = 1 if ist[M.I_LEARN] >= qc[C_N_LEARN] else 0
    out[M.L_BHAT] = qs[F_BHAT]


@nb.njit(cache=True)
def reset_learned(qs, ist, qc, vals):
    """reset(), then restore vals[model_fdi.NL] (from learned()) within the restore limits, as model_fdi does."""
    base = vals[M.L_BASE]
    rpoff = vals[M.L_RPOFF]
    bhat = vals[M.L_BHAT]
    gdev = vals[M.L_GDEV]
    valid = vals[M.L_VALID] != 0
    reset(qs, ist)
    bm, nm, gm = qc[C_BHAT_MAX], qc[C_BASE_MAX], qc[C_GDEV_MAX]
    if -bm <= bhat <= bm:
        qs[F_BHAT] = bhat
    if valid and -nm <= base <= nm and -bm <= rpoff <= bm:
        qs[F_BASE] = base
        qs[F_RPOFF] = rpoff
        if -gm <= gdev <= gm:
            qs[F_GDEV] = gdev
            qs[F_GREST] = gdev
        ist[M.I_LEARN] = qc[C_N_LEARN]
        ist[M.I_RESTORED] = 1
    elif qs[F_BHAT] != 0:
        ist[M.I_RESTORED] = 2
        qs[F_LRPOFF] = rpoff if -bm <= rpoff <= bm else 0
        if -gm <= gdev <= gm:
            qs[F_GDEV] = gdev


@nb.njit(cache=True)
def run_frames(qs, ist, qc, y1, y2, th, ticks, dec):
    """Plain jitted loop: one step per frame (raw integer inputs)."""
    for k in range(y1.shape[0]):
        dec[k] = step(qs, ist, qc, y1[k], y2[k], th[k], ticks[k])


def raw_inputs(y1: np.ndarray, y2: np.ndarray, th: np.ndarray):
    """Host side: engineering values -> the bus's raw integers (round half up, saturated to the signals' DBC
    ranges, as frames.to_raw), int64 arrays."""
    from idlemon.firmware.core import frames

    def conv(v, sc):
        r = np.floor(np.asarray(v, dtype=np.float64) / sc.factor + 0.5)
        return np.clip(np.nan_to_num(r, nan=sc.raw_min), sc.raw_min, sc.raw_max).astype(np.int64)

    return conv(y1, frames.MAP), conv(y2, frames.SPEED), conv(th, frames.IAC)
