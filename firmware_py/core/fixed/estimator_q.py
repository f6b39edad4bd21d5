"""Bit-true fixed-point model of the fault estimator (fault_estimator): integer arithmetic only.

The same steps in the same order as the float estimator (input check -> jump test -> step GLR -> valve bias and
the observer one frame ahead -> torque estimate and enable conditions -> key-on flow balance and its key-on check
-> the four CUSUMs on the estimates), on int32 values in the formats of qspec (its "fault estimator" section,
docs/estimator.md "Fixed point"), from the raw CAN signals: y1 in 0.01 kPa, y2 in 0.25 rpm, theta_cmd in 0.001 %.

``step(qs, ist, qc, y1_raw, y2_raw, th_raw, tick) -> decision bits`` (fault_estimator's bits). ``qs`` (int64
array, ``NQE`` entries, every value in int32 and in its declared range) has the float state's entries in their
order less the frame as received (qspec.E_DERIVED; ``to_float`` gives the float estimator's layout); ``ist`` is
the float estimator's integer state (same entries, fault_estimator.I_*) and one more counter, ``I_N_SAT``; ``qc``
(int64, ``NQEC``) the int32 calibration built once by ``make_cal`` from the float calibration array. No float
operation, no allocation, per frame; one integer division per key-on (the flow factor, positive operands).

Arithmetic as the model-based detector's fixed-point model (model_fdi_q): products of int32 values in int64,
brought to the result's format by ``mulr`` (x m + 2**(s - 1)) >> s, the one rounding rule; sums in int64; every
stored value saturated to its declared range. Where the float estimator has a clamp (the innovation +/-50 kPa,
the estimates +/-fv_max / fp_max, the flow factor +/-0.5, the torque +/-300 Nm, the statistics [0, smax]) the
fixed-point one is the same clamp; where it has none and the fixed-point model saturates (a declared range, the
key-on balance's ratio) the event is counted in ``I_N_SAT``. The GLR's weighted sum is exact (int64) and rounded
once; its consistency checks (only in a candidate frame) run on the window taken to C = P >> 8.

``learned`` / ``reset_learned``: fault_estimator's learned values (L_*), as integers: L_G in G, L_FV in U, L_FP
in P, L_VALID 0 / 1.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import csem, manifold
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.fixed import qspec as QS
from idlemon.firmware.core.fixed.model_fdi_q import isqrt_r, mulr, rshr, sat

NQE = QS.NQE
NQEI = QS.NQEI
NQEC = QS.NQEC
N_WIN = FE.N_WIN
N_PRE = FE.N_PRE
N_POST = FE.N_POST
I_N_SAT = QS.QEISTATE.offset("n_sat")
_Q = QS.QE


def _sh(name):
    return QS.ECOEFS[name].shift


# compile-time shifts (from the declared bounds, never from the values) and calibration offsets
SH_L1, SH_L2TS = _sh("l1"), _sh("l2ts")
SH_M_CPORT_TS, SH_M_CPORT, SH_M_CTHR, SH_M_TS = (_sh(k) for k in ("m_cport_ts", "m_cport", "m_cthr", "m_ts"))
SH_B_NUM, SH_B_DEN, SH_B_SN, SH_B_RATE = (_sh(k) for k in ("b_num", "b_den", "b_sn", "b_rate"))
SH_TS_A21, SH_TS_A22, SH_INV_TS_E, SH_TE_P, SH_TE_N = (_sh(k) for k in ("ts_a21", "ts_a22", "inv_ts_e", "te_p",
                                                                        "te_n"))  # fmt: skip
SH_ALPHA_TE, SH_ALPHA_TS = _sh("alpha_te"), _sh("alpha_ts")
SH_QUIET, SH_MEAN3, SH_TP012 = _sh("jump_quiet"), _sh("jump_mean3"), _sh("inv_tp012")
SH_RFV2, SH_RPM2, SH_RFVW, SH_RPMW = (_sh(k) for k in ("rfv2", "rpm2", "rfvw", "rpmw"))
SH_INV_L, SH_MSTP, SH_INV_QTP, SH_INV_PRE, SH_INV_POST, SH_INV_TPM = (
    _sh(k) for k in ("inv_l", "m_stp", "inv_q_tp", "inv_pre", "inv_post", "inv_tpm"))  # fmt: skip
SH_DMEAN, SH_SLOPE_W2, SH_TPD, SH_GSLOPE = (_sh(k) for k in ("glr_dmean", "slope_w2", "tpl_drop", "glr_slope"))
SH_ALPHA_G, SH_KGV, SH_INV_KGV = _sh("alpha_g"), _sh("kgv"), _sh("inv_kgv")
SH_COLD, SH_REL = _sh("keyon_cold"), _sh("keyon_rel")
SH_CV, SH_CVL, SH_CP, SH_CPL = (_sh(k) for k in ("cv_gain", "cvl_gain", "cp_gain", "cpl_gain"))
SH_W, SH_TP, C_SHIFT = QS.E_SH_W, QS.E_SH_TP, QS.E_C_SHIFT
NP_SHIFT = QS.E_NP_SHIFT
THR_C_SHIFT = QS.THR_C_SHIFT
ONE_X = 1 << 30  # 1.0 in X and G
SIXTH_X = csem.round_half_up(2.0**30 / 6.0)
HALF_X = 1 << 29
VF_SHIFT = 7  # R (0.01 * 2^-12 kPa/s) -> SUMW (0.01 * 2^-5)
P4_SHIFT = 4  # P -> P4
RN_SHIFT = 30  # P x RN (0.01 * 2^-16 * 2^-19) -> SUMW (0.01 * 2^-5)
R_BOUND = (1 << 31) - 1

C_L1, C_L2TS, C_XL1 = _Q["l1"], _Q["l2ts"], _Q["x_l1"]
C_M_CPORT_TS, C_M_CPORT, C_M_CTHR, C_M_TS = (_Q[k] for k in ("m_cport_ts", "m_cport", "m_cthr", "m_ts"))
C_B_NUM, C_B_DEN, C_B_SN, C_B_RATE = (_Q[k] for k in ("b_num", "b_den", "b_sn", "b_rate"))
C_TS_A21, C_TS_A22, C_INV_TS_E, C_TE_P, C_TE_N = (_Q[k] for k in ("ts_a21", "ts_a22", "inv_ts_e", "te_p", "te_n"))
C_ALPHA_TE, C_ALPHA_TS = _Q["alpha_te"], _Q["alpha_ts"]
C_QUIET, C_MEAN3, C_TP012 = _Q["jump_quiet"], _Q["jump_mean3"], _Q["inv_tp012"]
C_RFV2, C_RPM2, C_RFVW, C_RPMW = (_Q[k] for k in ("rfv2", "rpm2", "rfvw", "rpmw"))
C_INV_L, C_MSTP, C_INV_QTP, C_INV_PRE, C_INV_POST, C_INV_TPM = (
    _Q[k] for k in ("inv_l", "m_stp", "inv_q_tp", "inv_pre", "inv_post", "inv_tpm"))  # fmt: skip
C_DMEAN, C_SLOPE_W2, C_TPD, C_GSLOPE = (_Q[k] for k in ("glr_dmean", "slope_w2", "tpl_drop", "glr_slope"))
C_ALPHA_G, C_KGV, C_INV_KGV = _Q["alpha_g"], _Q["kgv"], _Q["inv_kgv"]
C_COLD, C_REL = _Q["keyon_cold"], _Q["keyon_rel"]
C_CV_GAIN, C_CVL_GAIN, C_CP_GAIN, C_CPL_GAIN = (_Q[k] for k in ("cv_gain", "cvl_gain", "cp_gain", "cpl_gain"))
C_Y1_MIN, C_Y1_MAX, C_Y2_MIN, C_Y2_MAX, C_TH_MIN, C_TH_MAX = (_Q[k] for k in ("y1_min", "y1_max", "y2_min",
                                                                         "y2_max", "th_min", "th_max"))  # fmt: skip
C_P0, C_N0, C_TH0 = _Q["p0"], _Q["n0"], _Q["th0"]
C_MF_THMIN, C_MF_THMAX, C_MF_THB, C_MF_THC = _Q["mf_th_min"], _Q["mf_th_max"], _Q["mf_thr_b"], _Q["mf_thr_c"]
C_MF_POFF, C_MF_PPORT = _Q["mf_p_off"], _Q["mf_p_port"]
C_GATE, C_T_GATE, C_N_GATE, C_FV_MAX, C_FP_MAX = (_Q[k] for k in ("jump_gate", "t_gate", "n_gate", "fv_max",
                                                                  "fp_max"))  # fmt: skip
C_GLR_THR, C_GLR_FIT = _Q["glr_thr"], _Q["glr_fit"]
C_CV_MID, C_CVL_MID, C_CP_MID, C_CPL_MID = _Q["cv_mid"], _Q["cvl_mid"], _Q["cp_mid"], _Q["cpl_mid"]
C_CV_H, C_CVL_H, C_CP_H, C_CPL_H = _Q["cv_h"], _Q["cvl_h"], _Q["cp_h"], _Q["cpl_h"]
C_CV_SMAX, C_CVL_SMAX, C_CP_SMAX, C_CPL_SMAX = _Q["cv_smax"], _Q["cvl_smax"], _Q["cp_smax"], _Q["cpl_smax"]
C_N_GCAL, C_N_GEND, C_N_WARM, C_N_HOLD, C_GAP_RESET, C_N_SUSP, C_N_LEARN = (_Q[k] for k in QS.E_INTS)
C_W = _Q["w_0"]
C_TP = _Q["tp_0"]

# state offsets (qspec.QESTATE: the float state's entries less the frame as received)
_O = QS.QESTATE.offset
S_PM, S_FV, S_FP, S_G, S_E, S_ER = (_O(k) for k in ("pm_hat", "fv_hat", "fp_hat", "gdev", "e", "e_raw"))
S_RJ1, S_RJ2, S_RJ3, S_AP, S_PCP, S_NP = (_O(k) for k in ("rj1", "rj2", "rj3", "a_p", "pc_prev", "n_prev"))
S_TRAW, S_TE, S_TSLOW = _O("t_raw"), _O("t_e"), _O("t_slow")
S_SNUM, S_SDEN, S_SP0, S_SP1, S_SN = (_O(k) for k in ("s_num", "s_den", "s_p0", "s_p1", "s_n"))
S_LG, S_RG, S_RFV, S_RFP, S_SDENV = (_O(k) for k in ("lg", "rg", "rfv", "rfp", "s_denv"))
S_CV, S_CVL, S_CP, S_CPL = _O("cv"), _O("cvl"), _O("cp"), _O("cpl")
S_BUF = _O("buf_0")


def _bounds(name):
    e = QS.QESTATE.entries[QS.QESTATE.offset(name)]
    return int(e.lo), int(e.hi)


PM_LO, PM_HI = _bounds("pm_hat")
FV_LO, FV_HI = _bounds("fv_hat")
ER_LO, ER_HI = _bounds("e_raw")
RJ_LO, RJ_HI = _bounds("rj1")
AP_LO, AP_HI = _bounds("a_p")
PCP_LO, PCP_HI = _bounds("pc_prev")
T_LO, T_HI = _bounds("t_raw")
SUM_LO, SUM_HI = _bounds("s_num")
SP_LO, SP_HI = _bounds("s_p0")
SN_LO, SN_HI = _bounds("s_n")
E_LIM = _bounds("e")[1]  # 50 kPa in P: the float's clamp of the innovation and of the window
G_LIM = 1 << 29  # 0.5 in G: the float's clamp of the flow factor
_q = lambda x, f: csem.round_half_up(x / f.lsb)  # noqa: E731
PM_CL_LO, PM_CL_HI = _q(-40.0, QS.P), _q(105.0, QS.P)  # the float's clamp of pm_hat (= its declared range)
T_CL = _q(300.0, QS.T)
PCP_CL = _q(150.0, QS.P)
E_CL = _q(50.0, QS.P)
assert (PM_CL_LO, PM_CL_HI) == (PM_LO, PM_HI) and T_CL == T_HI and PCP_CL == PCP_HI and E_CL == E_LIM


def coef_values(cal: np.ndarray) -> dict[str, float]:
    """The float value of every estimator coefficient (qspec.ECOEFS) from the float calibration array."""
    mf = FE.K_MF
    c = lambda k: float(cal[FE.CALIB.offset(k)])  # noqa: E731
    ts = c("ts")
    cport = float(cal[mf + manifold.C_CPORT])
    return {
        "l1": c("l1"), "l2ts": c("l2ts"), "m_cport_ts": ts * cport, "m_cport": cport,
        "m_cthr": float(cal[mf + manifold.C_CTHR]), "m_ts": ts, "b_num": cport,
        "b_den": cport * float(cal[mf + manifold.C_PPORT]), "b_sn": cport, "b_rate": c("inv_ts"),
        "ts_a21": ts * c("a21"), "ts_a22": ts * c("a22"), "inv_ts_e": c("inv_e") / ts,
        "te_p": -c("a21") * c("inv_e"), "te_n": -c("a22") * c("inv_e"),
        "alpha_te": c("alpha_te"), "alpha_ts": c("alpha_ts"), "jump_quiet": c("jump_quiet"),
        "jump_mean3": 3.0 * c("inv_l2"), "inv_tp012": c("inv_tp012"), "rfv2": c("rfv2"), "rpm2": c("rpm2"),
        "rfvw": c("rfvw"), "rpmw": c("rpmw"), "inv_l": c("inv_l"), "m_stp": c("m_stp"), "inv_q_tp": c("inv_q_tp"),
        "inv_pre": c("inv_pre"), "inv_post": c("inv_post"), "inv_tpm": c("inv_tpm"), "glr_dmean": c("glr_dmean"),
        "slope_w2": 0.5 * c("slope_w"), "tpl_drop": c("tpl_drop"), "glr_slope": c("glr_slope"),
        "alpha_g": c("alpha_g"), "kgv": c("kgv"), "inv_kgv": 1.0 / c("kgv"), "keyon_cold": c("keyon_cold"),
        "keyon_rel": c("keyon_rel"),
        "cv_gain": c("cv_gain"), "cvl_gain": c("cvl_gain"), "cp_gain": c("cp_gain"), "cpl_gain": c("cpl_gain"),
    }  # fmt: skip


def _balance_bound(n_gcal: int, n_gend: int) -> tuple[int, int]:
    """(sum of the balance's weights c_k, largest c_k)."""
    s = 0
    for k in range(n_gcal):
        s += max(0, min(k + 1, n_gend, n_gcal - k - 1))
    return s, n_gend


def make_cal(cal: np.ndarray | None = None, cali: np.ndarray | None = None) -> np.ndarray:
    """The int32 calibration (int64 array) from the float estimator's calibration arrays (fault_estimator.make_cal()
    in float64, make_cal_i()). Raises ConfigError naming the entry when a coefficient exceeds its fixed-point bound,
    a constant does not fit int32 or the key-on balance's sums could leave their formats (an infinite CUSUM
    threshold becomes 2**31 - 1: never reached, the statistic saturates at or below it)."""
    cal = FE.make_cal() if cal is None else np.asarray(cal, dtype=np.float64)
    cali = FE.make_cal_i() if cali is None else np.asarray(cali)
    qc = np.zeros(NQEC, dtype=np.int64)
    bad = []
    for k, v in coef_values(cal).items():
        c = QS.ECOEFS[k]
        v = float(v)
        if not abs(v) <= c.cmax:
            bad.append(f"{k}={v!r} above its fixed-point bound {c.cmax}")
            continue
        qc[_Q[k]] = c.mantissa(v)
    for k, (f, src) in QS.E_CONSTS.items():
        v = float(cal[FE.CALIB.offset(src)])
        q = csem.round_half_up(v / f.lsb) if math.isfinite(v) and abs(v / f.lsb) < 2**31 else None
        if q is None or not csem.I32_MIN <= q <= csem.I32_MAX:
            if k.endswith("_h") or k.endswith("_smax"):
                q = csem.I32_MAX
            else:
                bad.append(f"{k}={v!r} does not fit int32 in {f.name}")
                continue
        qc[_Q[k]] = q
    mf = FE.K_MF
    if int(cal[mf + manifold.C_NL]) != 1:
        bad.append("the estimator's manifold model must be the nonlinear one")
    qc[C_MF_THC] = csem.round_half_up(float(cal[mf + manifold.C_THC]) / (QS.U8.lsb**2 * 2.0**THR_C_SHIFT))
    qc[C_XL1] = csem.round_half_up(float(cal[FE.K_TS] * cal[FE.K_L1]) * 2.0**30)
    qc[C_GLR_THR] = csem.round_half_up(math.sqrt(float(cal[FE.K_GLR_THR2])) / QS.P.lsb)
    qc[C_GLR_FIT] = csem.round_half_up(float(cal[FE.K_FIT]) / QS.C2.lsb)
    for k, src in zip(QS.E_INTS, (FE.KI_N_GCAL, FE.KI_N_GEND, FE.KI_N_WARM, FE.KI_N_HOLD, FE.KI_GAP_RESET,
                                  FE.KI_N_SUSP, FE.KI_N_LEARN), strict=True):  # fmt: skip
        qc[_Q[k]] = int(cali[src])
    w = cal[FE.K_W:FE.K_W + N_WIN]
    if not (np.abs(w) <= 1.0).all() or float(np.abs(w).sum()) > QS.E_W_SUM:
        bad.append(f"GLR weights: |w_j| <= 1 and sum |w_j| <= {QS.E_W_SUM} (got {np.abs(w).max():.3g}, "
                   f"{np.abs(w).sum():.3g})")  # fmt: skip
    else:
        for j in range(N_WIN):
            qc[C_W + j] = csem.round_half_up(float(w[j]) * 2.0**SH_W)
    tp = cal[FE.K_TP:FE.K_TP + N_POST]
    if not (np.abs(tp) <= 2.0).all():
        bad.append("MAP-step template: |tp_j| <= 2")
    else:
        for j in range(N_POST):
            qc[C_TP + j] = csem.round_half_up(float(tp[j]) * 2.0**SH_TP)
    # the key-on balance: its sums within their declared formats over the accepted input box
    wsum, wmax = _balance_bound(int(cali[FE.KI_N_GCAL]), int(cali[FE.KI_N_GEND]))
    cport, pport, poff = (float(cal[mf + i]) for i in (manifold.C_CPORT, manifold.C_PPORT, manifold.C_POFF))
    thm, thb, thc = (float(cal[mf + i]) for i in (manifold.C_THMAX, manifold.C_THB, manifold.C_THC))
    nmax, pmax = float(cal[FE.CALIB.offset("ic_y2_max")]), float(cal[FE.CALIB.offset("ic_y1_max")])
    dp = pmax - float(cal[FE.CALIB.offset("ic_y1_min")]) + 2.0 * float(cal[FE.K_FP_MAX])
    flow = max(cport * nmax * (pmax - float(cal[FE.K_P0]) + poff + pport + float(cal[FE.K_FP_MAX])),
               float(cal[mf + manifold.C_CTHR]) * math.sqrt(thm * thm + abs(thb) * thm + abs(thc))
               + cport * nmax * pport)  # fmt: skip
    n_gend = int(cali[FE.KI_N_GEND])
    if wsum * flow + n_gend * dp * float(cal[FE.K_INV_TS]) > QS.SUMW.lsb * SUM_HI * 0.99:
        bad.append(f"key-on balance: n_gcal, n_gend give sums beyond SUMW's declared range ({wsum} x {flow:.4g} kPa/s)")
    if n_gend * (pmax + 50.0) > QS.P4.lsb * SP_HI or wsum * cport * nmax > QS.RN.lsb * SN_HI:
        bad.append("key-on balance: n_gend / n_gcal too large for the pressure sums' or the port-flow sum's format")
    bad += [b for b in QS.QECALIB.out_of_range(qc)]
    if bad:
        raise ConfigError("fixed estimator", "calibration does not fit the fixed-point formats: " + ", ".join(bad))
    return qc


def make_state() -> tuple[np.ndarray, np.ndarray]:
    qs = np.zeros(NQE, dtype=np.int64)
    ist = np.zeros(NQEI, dtype=np.int64)
    reset(qs, ist)
    return qs, ist


_TO_FLOAT_AT = np.array([FE.STATE.offset(e.name) for e in QS.QEENTRIES])
_TO_FLOAT_LSB = np.array([e.fmt.lsb for e in QS.QEENTRIES])
_BAL = np.array([FE.STATE.offset(k) for k in ("s_num", "s_den", "s_n", "s_denv")])  # the weighted sums


def to_float(qs: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """The state in engineering units in the float estimator's layout (float64; host side, for comparisons and
    plots); the balance's weighted sums divided by n_gend (the float's weights); the frame as received: NaN."""
    f = np.full(FE.NF, np.nan)
    f[_TO_FLOAT_AT] = qs * _TO_FLOAT_LSB
    f[_BAL] /= float(qc[C_N_GEND])
    return f


def estimates_float(qs: np.ndarray) -> tuple[float, float, float]:
    """(valve bias [%], MAP bias [kPa], torque [Nm]) of the state (host side)."""
    return float(qs[S_FV] * QS.U.lsb), float(qs[S_FP] * QS.P.lsb), float(qs[S_TE] * QS.T.lsb)


# ---------------------------------------------------------------- helpers (integers only)
@nb.njit(cache=True, inline="always")
def _sat_c(ist, x, lo, hi):
    """x saturated to [lo, hi], counted in I_N_SAT when it was outside (the float has no clamp there)."""
    if x > hi:
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return np.int64(hi)
    if x < lo:
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return np.int64(lo)
    return np.int64(x)


@nb.njit(cache=True, inline="always")
def _iabs(x):
    return -x if x < 0 else x


@nb.njit(cache=True)
def reset(qs, ist):
    """Power-on: no estimate, counters cleared; the observer starts on the next accepted frame."""
    qs[:] = 0
    ist[:] = 0
    IC.reset(ist[FE.I_IC:FE.I_IC + IC.NI])
    ist[FE.I_FIRST_V] = -1
    ist[FE.I_FIRST_VL] = -1
    ist[FE.I_FIRST_P] = -1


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
def _advance(qs, qc, n, u, pc):
    """pm_hat one frame ahead [P]: the nonlinear manifold equation at the opening u + fv_hat with the learned flow
    factor and the output injection l1 (pc - pm_hat) (manifold.advance_at)."""
    p = qs[S_PM]
    g = qs[S_G]
    vf = _valve_flow(qc, u + qs[S_FV])
    nabs = n + qc[C_N0]
    pp = p + qc[C_MF_POFF] - mulr(g, qc[C_MF_PPORT], 30)
    port = mulr(mulr(nabs, pp, NP_SHIFT), qc[C_M_CPORT], SH_M_CPORT)
    d = vf + mulr(g, vf, 30) - port + mulr(pc - p, qc[C_L1], SH_L1)
    x = mulr(nabs, qc[C_M_CPORT_TS], SH_M_CPORT_TS) + qc[C_XL1]
    d = sat(d, -R_BOUND, R_BOUND)
    poly = ONE_X - mulr(x, HALF_X - mulr(x, SIXTH_X, 30), 30)
    return p + mulr(mulr(poly, d, 30), qc[C_M_TS], SH_M_TS)


@nb.njit(cache=True, inline="always")
def _factor_num(qc, pc, n):
    """c_port N (pc + p_off + p_port) [SUMW] (manifold.factor_num_at)."""
    return mulr(mulr(n + qc[C_N0], pc + qc[C_MF_POFF] + qc[C_MF_PPORT], NP_SHIFT), qc[C_B_NUM], SH_B_NUM)


@nb.njit(cache=True, inline="always")
def _factor_den(qc, n, u):
    """valve flow + c_port N p_port [SUMW] (manifold.factor_den_at)."""
    return rshr(_valve_flow(qc, u), VF_SHIFT) + mulr(n + qc[C_N0], qc[C_B_DEN], SH_B_DEN)


@nb.njit(cache=True, inline="always")
def _ratio(ist, num, den):
    """num / den - 1 in G saturated to +/-0.5 (den > 0), the float's clamp, counted: compared before the one
    division, whose operands are then positive; the quotient rounded half up."""
    if (np.int64(num) << 30) >= (ONE_X + G_LIM) * np.int64(den):
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return np.int64(G_LIM)
    if (np.int64(num) << 30) <= (ONE_X - G_LIM) * np.int64(den):
        ist[I_N_SAT] = csem.sat_add(ist[I_N_SAT], 1)
        return np.int64(-G_LIM)
    return ((np.int64(num) << 31) + den) // (2 * np.int64(den)) - ONE_X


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
def _bits(qs, qc):
    d = 0
    if qs[S_CV] >= qc[C_CV_H]:
        d |= FE.D_VALVE
    if qs[S_CVL] >= qc[C_CVL_H]:
        d |= FE.D_VALVE_LOW
    if qs[S_CP] >= qc[C_CP_H] or qs[S_CPL] >= qc[C_CPL_H]:
        d |= FE.D_PRESS
    return d


@nb.njit(cache=True, inline="always")
def _input_check(ist, qc, y1, y2, th, tick):
    o = FE.I_IC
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


@nb.njit(cache=True, inline="always")
def _inc(ist, i):
    ist[i] = csem.sat_add(ist[i], 1)


@nb.njit(cache=True, inline="always")
def _clear_balance(qs):
    qs[S_SNUM] = 0
    qs[S_SDEN] = 0
    qs[S_SP0] = 0
    qs[S_SP1] = 0
    qs[S_SN] = 0
    qs[S_SDENV] = 0


@nb.njit(cache=True, inline="always")
def _buf_set(qs, k, b):
    qs[S_BUF + k] = b
    qs[S_BUF + N_WIN + k] = b


@nb.njit(cache=True, inline="always")
def _rebase(qs, dlt):
    """The observer's prediction moves by dlt at the balance's close: the kept innovations with it (fault_estimator)."""
    for j in range(N_WIN):
        _buf_set(qs, j, sat(qs[S_BUF + j] - dlt, -E_LIM, E_LIM))


# ---------------------------------------------------------------- the step
@nb.njit(cache=True)
def step(qs, ist, qc, y1, y2, th, tick):
    """Process one frame of raw signals (0.01 kPa, 0.25 rpm, 0.001 %); return fault_estimator's decision bits."""
    status = _input_check(ist, qc, y1, y2, th, tick)
    if status > IC.GAP:
        return _bits(qs, qc) | FE.D_REJECTED
    p = (np.int64(y1) << 16) - qc[C_P0]
    n = (np.int64(y2) << 14) - qc[C_N0]
    u = (np.int64(th) << 16) - qc[C_TH0]
    if ist[FE.I_STARTED] == 0 or ist[FE.I_IC + IC.I_GAP] > qc[C_GAP_RESET]:
        return _start(qs, ist, qc, p, n, u)
    if status == IC.GAP:  # re-anchor: no difference across the gap; the GLR window refills
        qs[S_NP] = n
        qs[S_PCP] = sat(p - qs[S_FP], PCP_LO, PCP_HI)
        qs[S_ER] = _sat_c(ist, p - qs[S_PM], ER_LO, ER_HI)
        qs[S_RJ1] = 0
        qs[S_RJ2] = 0
        qs[S_RJ3] = 0
        qs[S_PM] = _sat_c(ist, _advance(qs, qc, n, u, p - qs[S_FP]), PM_LO, PM_HI)
        ist[FE.I_HOLD] = qc[C_N_HOLD]
        ist[FE.I_GHOLD] = N_WIN
        return _bits(qs, qc) | FE.D_HOLD

    # ---- innovation and the jump test (decided two frames after the step) ----
    pm = qs[S_PM]
    er = _sat_c(ist, p - pm, ER_LO, ER_HI)
    rj = _sat_c(ist, er - qs[S_ER], RJ_LO, RJ_HI)
    qs[S_ER] = er
    r1 = qs[S_RJ1]
    r2 = qs[S_RJ2]
    r3 = qs[S_RJ3]
    qs[S_RJ3] = r2
    qs[S_RJ2] = r1
    qs[S_RJ1] = rj
    a2 = _iabs(r2)
    qq = _iabs(r3) + _iabs(r1) + _iabs(rj)
    jump = a2 > qc[C_GATE] and qq < mulr(a2, qc[C_QUIET], SH_QUIET)
    idx = ist[FE.I_IDX]
    if jump:
        l1 = idx - 1 if idx > 0 else N_WIN - 1  # the last frame
        l2 = l1 - 1 if l1 > 0 else N_WIN - 1  # the step's frame
        base = np.int64(0)
        for j in range(N_WIN):
            if j != l1 and j != l2:
                base += qs[S_BUF + j]
        e_sum = qs[S_BUF + l2] + qs[S_BUF + l1] + er - qs[S_FP]
        a = mulr(e_sum - mulr(base, qc[C_MEAN3], SH_MEAN3), qc[C_TP012], SH_TP012)
        qs[S_FP] = sat(qs[S_FP] + a, -qc[C_FP_MAX], qc[C_FP_MAX])
        qs[S_FV] = _sat_c(ist, qs[S_FV] - mulr(a, qc[C_RFV2], SH_RFV2), FV_LO, FV_HI)
        pm = _sat_c(ist, pm - mulr(a, qc[C_RPM2], SH_RPM2), PM_LO, PM_HI)
        qs[S_PM] = pm
        _buf_set(qs, l2, sat(qs[S_BUF + l2] - mulr(a, qc[C_TP], SH_TP), -E_LIM, E_LIM))
        _buf_set(qs, l1, sat(qs[S_BUF + l1] - mulr(a, qc[C_TP + 1], SH_TP), -E_LIM, E_LIM))
        qs[S_RJ1] = 0
        qs[S_RJ2] = 0
        qs[S_RJ3] = 0
        _inc(ist, FE.I_N_JUMP)
        # the flow balance so far had the bias in it: start it again (also in a key-on's warm-up: fault_estimator)
        if ist[FE.I_GCAL] > 0 or (ist[FE.I_WARM] > 0 and ist[FE.I_N_RESTART] == 0):
            ist[FE.I_GCAL] = qc[C_N_GCAL]
            ist[FE.I_WARM] = qc[C_N_WARM]
            _clear_balance(qs)
    e = sat(p - qs[S_FP] - pm, -E_LIM, E_LIM)
    qs[S_E] = e

    # ---- step GLR over the window (oldest frame at idx) ----
    _buf_set(qs, idx, e)
    idx = idx + 1 if idx + 1 < N_WIN else 0
    ist[FE.I_IDX] = idx
    o = S_BUF + idx
    acc = np.int64(0)  # exact: |sum w_j b_j| < 2^62 by the declared bounds
    for j in range(N_WIN):
        acc += qc[C_W + j] * qs[o + j]
    ap = _sat_c(ist, rshr(acc, SH_W), AP_LO, AP_HI)
    qs[S_AP] = ap
    aap = _iabs(ap)
    consistent = False
    if aap > qc[C_GLR_THR]:  # a candidate: does a step explain the window? (rare: computed only then)
        s_pre = np.int64(0)
        s_post = np.int64(0)
        s_slope = np.int64(0)
        s_tp = np.int64(0)
        s2 = np.int64(0)
        for j in range(N_WIN):
            b = rshr(qs[o + j], C_SHIFT)
            s2 += b * b
            if j < N_PRE:
                s_pre += b
            else:
                s_post += b
                s_slope += (2 * (j - N_PRE) - (N_POST - 1)) * b
                s_tp += qc[C_TP + j - N_PRE] * b
        s1 = s_pre + s_post
        c = rshr(s_tp, SH_TP) - mulr(s1, qc[C_MSTP], SH_MSTP)
        rss = s2 - s1 * mulr(s1, qc[C_INV_L], SH_INV_L) - c * mulr(c, qc[C_INV_QTP], SH_INV_QTP)
        apc = rshr(ap, C_SHIFT)
        aapc = _iabs(apc)
        dm = mulr(mulr(s_post, qc[C_INV_POST], SH_INV_POST) - mulr(s_pre, qc[C_INV_PRE], SH_INV_PRE),
                  qc[C_INV_TPM], SH_INV_TPM) - apc  # fmt: skip
        tol = mulr(aapc, qc[C_DMEAN], SH_DMEAN)
        drift = mulr(s_slope, qc[C_SLOPE_W2], SH_SLOPE_W2) - mulr(apc, qc[C_TPD], SH_TPD)
        tol_s = mulr(aapc, qc[C_GSLOPE], SH_GSLOPE)
        consistent = rss < qc[C_GLR_FIT] and -tol < dm < tol and -tol_s < drift < tol_s
    if ist[FE.I_GHOLD] > 0:
        ist[FE.I_GHOLD] -= 1
    elif aap > qc[C_GLR_THR] and consistent:
        qs[S_FP] = sat(qs[S_FP] + ap, -qc[C_FP_MAX], qc[C_FP_MAX])
        qs[S_FV] = _sat_c(ist, qs[S_FV] - mulr(ap, qc[C_RFVW], SH_RFVW), FV_LO, FV_HI)
        qs[S_PM] = _sat_c(ist, qs[S_PM] - mulr(ap, qc[C_RPMW], SH_RPMW), PM_LO, PM_HI)
        for i in range(N_POST):  # the window as if the step had been taken at its onset
            k = idx + N_PRE + i
            if k >= N_WIN:
                k -= N_WIN
            _buf_set(qs, k, sat(qs[S_BUF + k] - mulr(ap, qc[C_TP + i], SH_TP), -E_LIM, E_LIM))
        e = sat(p - qs[S_FP] - qs[S_PM], -E_LIM, E_LIM)
        qs[S_E] = e
        _inc(ist, FE.I_N_GLR)

    # ---- the valve bias, the pressure model one frame ahead ----
    qs[S_FV] = sat(qs[S_FV] + mulr(e, qc[C_L2TS], SH_L2TS), -qc[C_FV_MAX], qc[C_FV_MAX])
    pc = p - qs[S_FP]
    qs[S_PM] = sat(_advance(qs, qc, n, u, pc), PM_LO, PM_HI)

    # ---- torque estimate and the enable conditions ----
    w = (n - qs[S_NP]) - mulr(qs[S_PCP], qc[C_TS_A21], SH_TS_A21) - mulr(qs[S_NP], qc[C_TS_A22], SH_TS_A22)
    t_raw = sat(mulr(w, qc[C_INV_TS_E], SH_INV_TS_E), T_LO, T_HI)
    qs[S_TRAW] = t_raw
    qs[S_NP] = n
    qs[S_PCP] = sat(pc, PCP_LO, PCP_HI)
    qs[S_TE] = _sat_c(ist, qs[S_TE] + mulr(t_raw - qs[S_TE], qc[C_ALPHA_TE], SH_ALPHA_TE), T_LO, T_HI)
    qs[S_TSLOW] = _sat_c(ist, qs[S_TSLOW] + mulr(qs[S_TE] - qs[S_TSLOW], qc[C_ALPHA_TS], SH_ALPHA_TS), T_LO, T_HI)
    dt = qs[S_TE] - qs[S_TSLOW]
    tg, ng = qc[C_T_GATE], qc[C_N_GATE]
    transient = dt > tg or dt < -tg or n > ng or n < -ng

    # ---- warm-up: the key-on flow balance, then the observer settles ----
    if transient and ist[FE.I_GCAL] == 0 and ist[FE.I_N_TESTED] == 0 and ist[FE.I_N_RESTART] == 0:
        ist[FE.I_GCAL] = qc[C_N_GCAL]
        ist[FE.I_WARM] = qc[C_N_WARM]
        _clear_balance(qs)
    if ist[FE.I_WARM] > 0:
        if transient:
            ist[FE.I_SUSP] = qc[C_N_SUSP]
        if ist[FE.I_SUSP] > 0:
            ist[FE.I_SUSP] -= 1
            if ist[FE.I_GCAL] > 0:
                ist[FE.I_GCAL] = qc[C_N_GCAL]
                ist[FE.I_WARM] = qc[C_N_WARM]
                _clear_balance(qs)
        ist[FE.I_WARM] -= 1
        if ist[FE.I_GCAL] > 0:
            # the weights c_k (the float's w_k = c_k / n_gend): every sum n_gend times the float's
            k = qc[C_N_GCAL] - ist[FE.I_GCAL]
            c = min(k + 1, qc[C_N_GEND], ist[FE.I_GCAL] - 1)
            if k < qc[C_N_GEND]:
                qs[S_SP0] = _sat_c(ist, qs[S_SP0] + rshr(pc, P4_SHIFT), SP_LO, SP_HI)
            if ist[FE.I_GCAL] <= qc[C_N_GEND]:
                qs[S_SP1] = _sat_c(ist, qs[S_SP1] + rshr(pc, P4_SHIFT), SP_LO, SP_HI)
            qs[S_SNUM] = _sat_c(ist, qs[S_SNUM] + c * _factor_num(qc, pc, n), SUM_LO, SUM_HI)
            qs[S_SDEN] = _sat_c(ist, qs[S_SDEN] + c * _factor_den(qc, n, u), SUM_LO, SUM_HI)
            if ist[FE.I_RESTORED] != 0:
                qs[S_SDENV] = _sat_c(ist, qs[S_SDENV] + c * _factor_den(qc, n, u + qs[S_RFV]), SUM_LO, SUM_HI)
            qs[S_SN] = _sat_c(ist, qs[S_SN] + c * mulr(n + qc[C_N0], qc[C_B_SN], SH_B_SN), SN_LO, SN_HI)
            ist[FE.I_GCAL] -= 1
            if ist[FE.I_GCAL] == 0 and qs[S_SDEN] > 0:
                qs[S_SNUM] = _sat_c(ist, qs[S_SNUM] + mulr(qs[S_SP1] - qs[S_SP0], qc[C_B_RATE], SH_B_RATE),
                                    SUM_LO, SUM_HI)  # fmt: skip
                if ist[FE.I_RESTORED] == 1:
                    _keyon_check(qs, ist, qc)
                if ist[FE.I_RESTORED] == 2 and qs[S_RFV] != 0 and qs[S_SDENV] > 0:
                    qs[S_G] = _ratio(ist, qs[S_SNUM], qs[S_SDENV])
                    qs[S_FV] = qs[S_RFV]
                else:
                    qs[S_G] = _ratio(ist, qs[S_SNUM], qs[S_SDEN])
                    qs[S_FV] = 0
                pc = sat(p - qs[S_FP], PM_LO, PM_HI)
                _rebase(qs, pc - qs[S_PM])
                qs[S_PM] = pc
                qs[S_ER] = qs[S_FP]
                ist[FE.I_GHOLD] = N_WIN
        return _bits(qs, qc) | FE.D_HOLD
    if ist[FE.I_HOLD] > 0:
        ist[FE.I_HOLD] -= 1
        return _bits(qs, qc) | FE.D_HOLD
    if ist[FE.I_RESTORED] == 3:
        return FE.D_HOLD

    # ---- decisions on the estimates ----
    d = 0
    fv = qs[S_FV]
    if transient:
        ist[FE.I_SUSP] = qc[C_N_SUSP]
    if ist[FE.I_SUSP] > 0:
        ist[FE.I_SUSP] -= 1
        _inc(ist, FE.I_N_SUSP)
        d |= FE.D_SUSP | (_bits(qs, qc) & (FE.D_VALVE | FE.D_VALVE_LOW))
    else:
        _inc(ist, FE.I_N_TESTED)
        if ist[FE.I_N_TESTED] >= qc[C_N_LEARN]:
            ist[FE.I_LVALID] = 1
        if _cusum(qs, S_CV, qc, C_CV_GAIN, SH_CV, C_CV_MID, C_CV_H, C_CV_SMAX, fv):
            d |= FE.D_VALVE
            if ist[FE.I_FIRST_V] < 0:
                _capture(qs, ist)
                ist[FE.I_FIRST_V] = tick
        if _cusum(qs, S_CVL, qc, C_CVL_GAIN, SH_CVL, C_CVL_MID, C_CVL_H, C_CVL_SMAX, fv):
            d |= FE.D_VALVE_LOW
            if ist[FE.I_FIRST_VL] < 0:
                _capture(qs, ist)
                ist[FE.I_FIRST_VL] = tick
        if qs[S_CV] <= 0 and qs[S_CVL] <= 0:
            dg = mulr(fv, qc[C_ALPHA_G], SH_ALPHA_G)
            qs[S_FV] = fv - dg
            qs[S_G] = sat(qs[S_G] + mulr(dg, qc[C_KGV], SH_KGV), -G_LIM, G_LIM)
    fp = qs[S_FP]
    a = _cusum(qs, S_CP, qc, C_CP_GAIN, SH_CP, C_CP_MID, C_CP_H, C_CP_SMAX, fp)
    b = _cusum(qs, S_CPL, qc, C_CPL_GAIN, SH_CPL, C_CPL_MID, C_CPL_H, C_CPL_SMAX, fp)
    if a or b:
        d |= FE.D_PRESS
        if ist[FE.I_FIRST_P] < 0:
            ist[FE.I_FIRST_P] = tick
    return d


@nb.njit(cache=True, inline="always")
def _capture(qs, ist):
    if ist[FE.I_FIRST_V] < 0 and ist[FE.I_FIRST_VL] < 0:
        qs[S_LG] = qs[S_G]
        ist[FE.I_LGV] = ist[FE.I_LVALID]


@nb.njit(cache=True, inline="always")
def _hyp_dist(r, mv, mp, hv, hp, cold, relm):
    """fault_estimator._hyp_dist in SUMW (int64): the distance of r to the hypothesis' range, 0 inside."""
    lo = np.int64(0)
    half = cold
    if hv == 1:
        lo = mv
        half = half + mulr(_iabs(mv), relm, SH_REL)
    if hp == 0:
        lo = lo - mp
        half = half + mulr(_iabs(mp), relm, SH_REL)
    d = np.int64(0)
    if r < lo - half:
        d = lo - half - r
    elif r > lo + half:
        d = r - lo - half
    return d


@nb.njit(cache=True)
def _keyon_check(qs, ist, qc):
    """fault_estimator._keyon_check on the integer sums (n_gend times the float's: the same comparisons)."""
    sden = qs[S_SDEN]
    g1den = sden + mulr(qs[S_RG], sden, 30)
    r = qs[S_SNUM] - g1den
    dv = qs[S_SDENV] - sden
    mv = dv + mulr(qs[S_RG], dv, 30)
    mp = rshr(qs[S_FP] * qs[S_SN], RN_SHIFT)
    cold = mulr(sden, qc[C_COLD], SH_COLD)
    relm = qc[C_REL]
    hp0 = 1 if qs[S_FP] == 0 else 0
    best = _hyp_dist(r, mv, mp, 0, 1, cold, relm)
    for hv in range(2):
        for hp in range(hp0, 2):
            d = _hyp_dist(r, mv, mp, hv, hp, cold, relm)
            if d < best:
                best = d
    bv = 1
    bp = 1
    for hv in range(2):
        for hp in range(hp0, 2):
            d = _hyp_dist(r, mv, mp, hv, hp, cold, relm)
            if d <= best:
                if hv == 0:
                    bv = 0
                if hp == 0:
                    bp = 0
    qs[S_RFP] = qs[S_FP]
    if _hyp_dist(r, mv, mp, bv, bp, cold, relm) > best:
        bp = 0
        ist[FE.I_RESTORED] = 3
    else:
        ist[FE.I_RESTORED] = 2
        if bv == 1:
            _inc(ist, FE.I_N_KEYON_V)
        else:
            qs[S_RFV] = 0
        if bp == 0:
            _inc(ist, FE.I_N_KEYON_P)
    if bp == 0:
        qs[S_SNUM] = _sat_c(ist, qs[S_SNUM] + mp, SUM_LO, SUM_HI)
        qs[S_FP] = 0


@nb.njit(cache=True)
def _start(qs, ist, qc, p, n, u):
    """The first accepted frame (a key-on) or the first after a long gap (a restart: the estimates kept)."""
    if ist[FE.I_STARTED] != 0:
        _inc(ist, FE.I_N_RESTART)
    else:
        den = _factor_den(qc, n, u)
        qs[S_G] = _ratio(ist, _factor_num(qc, p, n), den) if den > 0 else np.int64(0)
        ist[FE.I_GCAL] = qc[C_N_GCAL]
        _clear_balance(qs)
    ist[FE.I_STARTED] = 1
    pc = p - qs[S_FP]
    qs[S_PM] = sat(pc, PM_LO, PM_HI)
    qs[S_ER] = _sat_c(ist, p - qs[S_PM], ER_LO, ER_HI)
    qs[S_RJ1] = 0
    qs[S_RJ2] = 0
    qs[S_RJ3] = 0
    qs[S_NP] = n
    qs[S_PCP] = sat(pc, PCP_LO, PCP_HI)
    te = _sat_c(ist, mulr(qs[S_PCP], qc[C_TE_P], SH_TE_P) + mulr(n, qc[C_TE_N], SH_TE_N), T_LO, T_HI)
    qs[S_TE] = te
    qs[S_TSLOW] = te
    for j in range(2 * N_WIN):
        qs[S_BUF + j] = 0
    ist[FE.I_WARM] = qc[C_N_WARM]
    ist[FE.I_HOLD] = 0
    ist[FE.I_SUSP] = 0
    ist[FE.I_GHOLD] = N_WIN
    return _bits(qs, qc) | FE.D_HOLD


@nb.njit(cache=True)
def learned(qs, ist, qc, out):
    """fault_estimator.learned in integers: out[L_G] (G), out[L_FV] (U), out[L_FP] (P), out[L_VALID] (0 / 1)."""
    va = ist[FE.I_FIRST_V] >= 0 or ist[FE.I_FIRST_VL] >= 0
    if ist[FE.I_RESTORED] == 3:
        out[FE.L_G] = qs[S_RG]
        out[FE.L_FV] = qs[S_RFV]
        out[FE.L_FP] = qs[S_RFP]
        out[FE.L_VALID] = 1
        return
    out[FE.L_G] = qs[S_LG] if va else qs[S_G]
    if va:
        out[FE.L_FV] = sat(qs[S_FV] + mulr(qs[S_G] - qs[S_LG], qc[C_INV_KGV], SH_INV_KGV), -qc[C_FV_MAX],
                           qc[C_FV_MAX])  # fmt: skip
    else:
        out[FE.L_FV] = 0
    out[FE.L_FP] = qs[S_FP] if ist[FE.I_FIRST_P] >= 0 else 0
    v = ist[FE.I_LGV] if va else ist[FE.I_LVALID]
    out[FE.L_VALID] = 1 if v != 0 else 0


@nb.njit(cache=True)
def reset_learned(qs, ist, qc, vals):
    """reset(), then restore vals[NL] (from learned()) when valid, as fault_estimator.reset_learned."""
    g = vals[FE.L_G]
    fv = vals[FE.L_FV]
    fp = vals[FE.L_FP]
    ok = vals[FE.L_VALID] != 0
    reset(qs, ist)
    if ok:
        qs[S_RG] = sat(g, -G_LIM, G_LIM)
        qs[S_RFV] = sat(fv, -qc[C_FV_MAX], qc[C_FV_MAX])
        qs[S_FP] = sat(fp, -qc[C_FP_MAX], qc[C_FP_MAX])
        ist[FE.I_RESTORED] = 1
        ist[FE.I_LVALID] = 1


@nb.njit(cache=True)
def estimates(qs, out):
    """The reported magnitudes as integers: out[0] valve bias (U), out[1] MAP bias (P), out[2] torque (T)."""
    out[0] = qs[S_FV]
    out[1] = qs[S_FP]
    out[2] = qs[S_TE]


@nb.njit(cache=True)
def run_frames(qs, ist, qc, y1, y2, th, ticks, dec):
    """Plain jitted loop: one step per frame (raw integer inputs)."""
    for k in range(y1.shape[0]):
        dec[k] = step(qs, ist, qc, y1[k], y2[k], th[k], ticks[k])


@nb.njit(cache=True)
def run_trace(qs, ist, qc, y1, y2, th, ticks, dec, out):
    """Like run_frames, also copying the whole state after each frame into out[k, :NQE] and the integer state
    into out[k, NQE:]."""
    for k in range(y1.shape[0]):
        dec[k] = step(qs, ist, qc, y1[k], y2[k], th[k], ticks[k])
        out[k, :NQE] = qs
        out[k, NQE:] = ist
