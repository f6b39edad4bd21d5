"""The fixed-point monitor core: monitor.py's step driving the fixed-point detectors, integer arithmetic only.

The same composition as the float core (firmware_py/core/monitor.py): frame codec, supervision, both detectors,
the DTC sources, the reports, the DTC memory and its mode 06 table, the operation cycles, the learned values, the
clear poll, with the same entry points (numba-jitted, allocation-free, never raising):

    ev = step(si, ci, li, out, se, ce, frame_id, dlc, data, now_ms)   # every received frame
    ev = tick(si, ci, li, out, se, ce, now_ms)                        # periodically: silence -> U0100
    ev = poll_clear(si, ci, li, out, se, ce)                          # after an OBD request

What differs from the float core, and nothing else:

- the detectors are the bit-true integer models (model_fdi_q, lda_q) fed with the frames' raw integers
  (0.01 kPa, 0.25 rpm, 0.001 %), not with decoded floats; their states, the learned values and their scratch
  copies are int32 words in the Q formats of qspec (docs/porting.md, "Fixed point"), packed into ``si``;
- the mode 06 values of the CUSUM tests are an integer multiply-shift of the Q statistic: raw =
  (S gm + 2^(sh - 1)) >> sh with gm = round(2^sh / (h scale)) (h the fixed detector's threshold in S, scale the
  test's unit per bit), the same round-half-up rule as the float core's floor(q + 0.5); the verdict compares the
  unrounded product S gm with the raw limit << sh. The data-driven detector's latched alarm (2.00) is the same
  raw integer as in the float core. Where two candidates are combined (either: the larger, both: the smaller),
  they are compared at the one shift ``sh`` of all gains;
- nothing in the per-frame path is a float: ``out`` is int64 (monitor.OUT's offsets; y1, y2, theta hold the
  accepted frame's raw values, valid when tick >= 0), the live values are written as integers only (``li``) and
  the OBD handler's float live values are made from the raw values on request (``live_floats``, host side);
- the fault estimator (``monitor.estimator_enabled``) is its fixed-point model (estimator_q), fed with the same raw
  integers; its state, learned values and calibration are arrays of their own (``se``, ``ce``: the build without
  the estimator has none of it, and ``si`` / ``ci`` are the same words whether it runs or not). Its mode 06 values
  are multiply-shifts as the detectors' (its CUSUMs: raw = (S ge + 2^(sh - 1)) >> sh; its estimates: raw =
  (x gq + 2^(sh - 1)) >> sh with gq = round(2^sh LSB / scale), the verdict of the unrounded product), the freeze
  frames' estimate fields the same with the field's 0.01 unit, saturated to +/-32767.

The arrays:

    si  int64   integer state: the float core's SI blocks (monitor, supervision, input check, both detectors'
                integer counters, DTC memory), then the Q states of both detectors, the learned values (Q) and
                their resync scratch copies
    ci  int64   integer calibration: the float core's CI blocks (monitor, supervision, DTC memory), then both
                detectors' int32 calibrations (model_fdi_q.make_cal, lda_q.make_cal) and the mode 06 gains (MON_Q)
    se  int64   the fault estimator's Q state, integer state and learned values (SE; read while it is enabled)
    ce  int64   its int32 calibration (estimator_q.make_cal) and its mode 06 / freeze-frame gains (MON_QE)
    li  int32   the integer live values (firmware_py/core/live.py LIVE_I)
    out int64   what the last call did (monitor.OUT offsets)

``MonitorQCore`` is the host-side wrapper with the interface of monitor.MonitorCore that the host layer reads
(``out`` as float64 in engineering units, the detectors' states by name as float mirrors for the recording, the
learned values in engineering units for the host's learned-value image).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import csem, dtc, lda_detector, live, model_fdi, obd_service
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import monitor as MON
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.fixed import estimator_q, lda_q, model_fdi_q, qspec
from idlemon.firmware.core.layout import Layout
from idlemon.firmware.core.monitor import (
    _ALM,
    _C_EST,
    _C_KEEP,
    _C_LIM,
    _C_REP,
    _C_RISE,
    _C_SID,
    _C_SRCP,
    _C_SRCV,
    _C_STALE,
    _C_TID,
    _C_WMIN,
    _CLR,
    _CMAX,
    _CMIN,
    _COOLR,
    _CYC,
    _FRZ,
    _GAP,
    _HREP,
    _HSEN,
    _HSTA,
    _IACR,
    _LGEN,
    _LOST,
    _LP,
    _LREP,
    _LSEN,
    _LSTA,
    _LV,
    _LVL,
    _MAPR,
    _NOW,
    _NST,
    _NSTB,
    _NUNK,
    _OPC,
    _RPEND,
    _RPMR,
    _RUN,
    COOLANT_NONE_MAX,
    COOLANT_NONE_MIN,
    EV_ALARM,
    EV_CYCLE_END,
    EV_CYCLE_START,
    EV_DTC,
    EV_LEARNED,
    EV_RESYNC,
    EV_TIMEOUT,
    K_NONE,
    K_SENSOR,
    K_STATUS,
    K_UNKNOWN,
    O_DEC_BITS,
    O_EST_BITS,
    O_EVENTS,
    O_KIND,
    O_LDA_BITS,
    O_MODEL_BITS,
    O_PRESSURE,
    O_THETA,
    O_TICK,
    O_VALVE,
    O_VALVE_LOW,
    O_VALVE_SUSP,
    O_VERDICT,
    O_Y1,
    O_Y2,
    SRC_EITHER,
    SRC_EST,
    SRC_LDA,  # fmt: skip
    SRC_MODEL,
    V_NONE,
    Regions,
    _decide_est,
    _est_dec,
    _ff_coolant,
    _set06_raw,  # fmt: skip
    combine,
    valve_low,
)

_CORE = {"cache": True, "_nrt": False}
_INL = {"cache": True, "_nrt": False, "inline": "always"}
M, L = model_fdi, lda_detector
MQ, LQ, EQ = model_fdi_q, lda_q, estimator_q

# ---- the mode 06 gains in integers (the float core's MON_CF for the two detectors) ----
MON_Q = Layout("monitor calibration (integer): the fixed-point core's mode 06 gains")
MQ_GM_VALVE = MON_Q.add("gm_valve", "i32", "-", 0, csem.I32_MAX,
                        "mode 06: the valve CUSUM (S) to its test's raw unit, round(2^sh / (h scale))")
MQ_GM_PRESS = MON_Q.add("gm_pressure", "i32", "-", 0, csem.I32_MAX, "the pressure CUSUM's")
MQ_GM_PRESS_LOW = MON_Q.add("gm_pressure_low", "i32", "-", 0, csem.I32_MAX, "the lower pressure CUSUM's")
MQ_GM_VALVE_LOW = MON_Q.add("gm_valve_low", "i32", "-", 0, csem.I32_MAX, "the lower valve CUSUM's")
MQ_SH = MON_Q.add("sh", "i32", "-", 1, 46, "the gains' one shift: raw = (S gm + 2^(sh - 1)) >> sh")
MQ_Q_LDA_VALVE = MON_Q.add("q_lda_valve", "i32", "raw", 0, 65535,
                           "the data-driven detector's latched alarm (2.00) in the valve test's raw unit")
MQ_Q_LDA_PRESS = MON_Q.add("q_lda_pressure", "i32", "raw", 0, 65535, "... in the pressure test's raw unit")
NMQ = MON_Q.size

# ---- the fault estimator's mode 06 and freeze-frame gains (the float core's MON_CF ge_* / q_*_est, _ff_est) ----
MON_QE = Layout("monitor calibration (integer): the fixed-point fault estimator's mode 06 and freeze-frame gains")
MQE_GE_VALVE = MON_QE.add("ge_valve", "i32", "-", 0, csem.I32_MAX,
                          "source 'estimator': its valve CUSUM (S) to the valve test's raw unit, "
                          "round(2^sh / (h scale))")  # fmt: skip
MQE_GE_PRESS = MON_QE.add("ge_pressure", "i32", "-", 0, csem.I32_MAX, "... its pressure CUSUM's")
MQE_GE_PRESS_LOW = MON_QE.add("ge_pressure_low", "i32", "-", 0, csem.I32_MAX, "... its lower pressure CUSUM's")
MQE_GE_VALVE_LOW = MON_QE.add("ge_valve_low", "i32", "-", 0, csem.I32_MAX, "... its lower valve CUSUM's")
MQE_SH = MON_QE.add("sh", "i32", "-", 1, 46, "the CUSUM gains' one shift")
MQE_Q_VALVE = MON_QE.add("q_valve_est", "i32", "-", 0, csem.I32_MAX,
                         "the valve bias estimate (U) to the valve_est test's raw unit, round(2^shq U / scale)")
MQE_Q_VALVE_LOW = MON_QE.add("q_valve_low_est", "i32", "-", 0, csem.I32_MAX, "... to the valve_low_est test's")
MQE_Q_PRESS = MON_QE.add("q_pressure_est", "i32", "-", 0, csem.I32_MAX,
                         "the MAP bias estimate (P) to the pressure_est test's raw unit")
MQE_SHQ = MON_QE.add("shq", "i32", "-", 1, 62, "the magnitude gains' one shift")
MQE_FF_VALVE = MON_QE.add("ff_valve", "i32", "-", 0, csem.I32_MAX,
                          "freeze frame: the valve bias estimate (U) to 0.01 % per bit, round(2^shf U / 0.01)")
MQE_FF_PRESS = MON_QE.add("ff_pressure", "i32", "-", 0, csem.I32_MAX, "... the MAP bias (P) to 0.01 kPa per bit")
MQE_SHF = MON_QE.add("shf", "i32", "-", 1, 62, "the freeze-frame gains' one shift")
NMQE = MON_QE.size

# ---- the packed arrays: the float core's integer blocks first (same offsets), then the fixed-point ones ----
_ND, _NM = dtc.N_DTC, dtc.N_MON
NQ, NQL, NQC, NQLC = MQ.NQ, LQ.NQL, MQ.NQC, LQ.NQLC
SI = Regions("integer state of the fixed-point monitor (int64 here; int32 / uint32 entries)")
SI_MON = SI.add("mon", MON.NMI, "the monitor's own (monitor.MON_I)")
SI_SUP = SI.add("sup", SV.NS, "frame supervision (supervision.STATE)")
SI_IC = SI.add("ic", IC.NI, "the data-driven detector's input check (input_check.STATE)")
SI_MIST = SI.add("m_ist", M.NI, "model-based detector, integer part (model_fdi I_*)")
SI_LSI = SI.add("l_si", L.NI, "data-driven detector, integer part (lda_detector I_*)")
SI_DTC_D = SI.add("dtc_d", _ND * dtc.D_N, "DTC memory per entry (dtc D_*, N_DTC rows)")
SI_DTC_G = SI.add("dtc_g", dtc.G_N, "DTC memory, global (dtc G_*)")
SI_DTC_M = SI.add("dtc_m", _NM * dtc.M_N, "mode 06 results (dtc M_*, N_MON rows)")
SI_DTC_EV = SI.add("dtc_ev", _ND, "scratch: per-entry events of a cycle end")
SI_MQ = SI.add("m_q", NQ, "model-based detector's Q state (qspec.QSTATE, model_fdi_q F_* offsets)")
SI_LQ = SI.add("l_q", NQL, "data-driven detector's Q state (qspec.QLSTATE, lda_detector F_* offsets)")
SI_LRN = SI.add("learned", M.NL, "model-based learned values kept across cycles, Q (model_fdi L_*)")
SI_LLRN = SI.add("lda_learned", L.NL, "data-driven learned reference, Q (lda_detector L_*)")
SI_LRN_NOW = SI.add("learned_now", M.NL, "scratch: the learned values at a resync")
SI_LLRN_NOW = SI.add("lda_learned_now", L.NL, "scratch: the learned reference at a resync")
NSI = SI.size
assert SI_MON == MON.SI_MON == 0 and SI_DTC_EV == MON.SI_DTC_EV  # the monitor's own offsets are the float core's

CI = Regions("integer calibration of the fixed-point monitor (int64 here; int32 entries)")
CI_MON = CI.add("mon", MON.NMCI, "the monitor's own (monitor.MON_CI)")
CI_SUP = CI.add("sup_cal", SV.NC, "frame supervision (supervision.CALIB)")
CI_DTC_C = CI.add("dtc_c", _ND * dtc.C_N, "DTC memory per entry (dtc C_*)")
CI_DTC_MON = CI.add("dtc_mon", _NM * dtc.MC_N, "mode 06 tests (dtc MC_*)")
CI_MQC = CI.add("m_qc", NQC, "model-based detector's int32 calibration (model_fdi_q.make_cal)")
CI_LQC = CI.add("l_qc", NQLC, "data-driven detector's int32 calibration (lda_q.make_cal, its input check's too)")
CI_MONQ = CI.add("mon_q", NMQ, "the mode 06 gains (MON_Q)")
NCI = CI.size
assert CI_MON == MON.CI_MON == 0

# the fault estimator's arrays: apart from si / ci (a build without the estimator has none of them)
NQE, NQEI, NQEC = EQ.NQE, EQ.NQEI, EQ.NQEC
SE = Regions("fault estimator state of the fixed-point monitor (int64 here; int32 entries; used while enabled)")
SE_Q = SE.add("e_q", NQE, "the fault estimator's Q state (qspec.QESTATE, estimator_q S_* offsets)")
SE_IST = SE.add("e_ist", NQEI, "its integer state (qspec.QEISTATE: fault_estimator I_*, then n_sat)")
SE_LRN = SE.add("e_learned", FE.NL, "its learned values kept across cycles, Q (fault_estimator L_*: G, U, P, 0/1)")
NSE = SE.size
CE = Regions("fault estimator calibration of the fixed-point monitor (int64 here; int32 entries)")
CE_QC = CE.add("e_qc", NQEC, "its int32 calibration (estimator_q.make_cal)")
CE_MONQ = CE.add("mon_qe", NMQE, "its mode 06 and freeze-frame gains (MON_QE)")
NCE = CE.size

# the views tuple: the float core's indices where a block is the same (monitor.V_*), the Q blocks in the places
# of the float ones (V_MST: the model-based Q state, V_MCAL: its calibration, ...)
V_SUP, V_SUPC, V_IC, V_MST, V_MIST, V_MCAL, V_LSF, V_LSI, V_LCAL = (MON.V_SUP, MON.V_SUPC, MON.V_IC, MON.V_MST,
                                                                    MON.V_MIST, MON.V_MCAL, MON.V_LSF, MON.V_LSI,
                                                                    MON.V_LCAL)  # fmt: skip
V_D, V_G, V_M, V_EV, V_C, V_MON, V_MCF = MON.V_D, MON.V_G, MON.V_M, MON.V_EV, MON.V_C, MON.V_MON, MON.V_MCF
V_LRN, V_LLRN, V_LRN_NOW, V_LLRN_NOW = MON.V_LRN, MON.V_LLRN, MON.V_LRN_NOW, MON.V_LLRN_NOW
V_EQ, V_EIST, V_ELRN, V_EQC, V_MQE = range(21, 26)  # the estimator's (the float core's V_MCALI / V_LCALI unused)

_G_VALVE, _G_PRESS, _G_PRESS_LOW, _G_VALVE_LOW = MQ_GM_VALVE, MQ_GM_PRESS, MQ_GM_PRESS_LOW, MQ_GM_VALVE_LOW


@nb.njit(**_CORE)
def _views(si, ci, se, ce):
    """The blocks' arrays as views into the packed ones (no copy); V_ICC is unused here (the data-driven
    detector's input-check ranges are in its Q calibration), the float core's V_MCALI / V_LCALI likewise (in the Q
    calibrations): the estimator's views follow the 21 others."""
    sup_c = ci[CI_SUP:CI_SUP + SV.NC]
    return (si[SI_SUP:SI_SUP + SV.NS], sup_c,
            si[SI_IC:SI_IC + IC.NI], sup_c,
            si[SI_MQ:SI_MQ + NQ], si[SI_MIST:SI_MIST + M.NI], ci[CI_MQC:CI_MQC + NQC],
            si[SI_LQ:SI_LQ + NQL], si[SI_LSI:SI_LSI + L.NI], ci[CI_LQC:CI_LQC + NQLC],
            si[SI_DTC_D:SI_DTC_D + _ND * dtc.D_N].reshape((_ND, dtc.D_N)), si[SI_DTC_G:SI_DTC_G + dtc.G_N],
            si[SI_DTC_M:SI_DTC_M + _NM * dtc.M_N].reshape((_NM, dtc.M_N)), si[SI_DTC_EV:SI_DTC_EV + _ND],
            ci[CI_DTC_C:CI_DTC_C + _ND * dtc.C_N].reshape((_ND, dtc.C_N)),
            ci[CI_DTC_MON:CI_DTC_MON + _NM * dtc.MC_N].reshape((_NM, dtc.MC_N)), ci[CI_MONQ:CI_MONQ + NMQ],
            si[SI_LRN:SI_LRN + M.NL], si[SI_LLRN:SI_LLRN + L.NL],
            si[SI_LRN_NOW:SI_LRN_NOW + M.NL], si[SI_LLRN_NOW:SI_LLRN_NOW + L.NL],
            se[SE_Q:SE_Q + NQE], se[SE_IST:SE_IST + NQEI], se[SE_LRN:SE_LRN + FE.NL], ce[CE_QC:CE_QC + NQEC],
            ce[CE_MONQ:CE_MONQ + NMQE])  # fmt: skip


# ---- mode 06 ----
@nb.njit(**_INL)
def _num06(src, s, gm, lda_on, q_lda, sh):
    """One DTC's candidate at 2^-sh of its raw unit, combined over the detectors as its source says (as the float
    core's _qratio): the model-based CUSUM S times its gain, the data-driven latched alarm q_lda << sh or 0."""
    model = np.int64(s) * np.int64(gm)
    lda = (np.int64(q_lda) << sh) if lda_on else np.int64(0)
    if src == SRC_MODEL:
        return model
    if src == SRC_LDA:
        return lda
    if src == SRC_EITHER:
        return lda if lda > model else model
    return lda if lda < model else model


@nb.njit(**_CORE)
def _set06_num(si, ci, V, t, num, sh):
    """Test t's candidate num (2^-sh raw units, >= 0) rounded half up to its raw unit; the verdict of the
    unrounded value against the raw limits (the limits' product by 2^sh is a shift of values below 2^17)."""
    r = (num + (np.int64(1) << (sh - 1))) >> sh
    lo = ci[_C_LIM + 2 * t]
    hi = ci[_C_LIM + 2 * t + 1]
    _set06_raw(si, ci, V, t, r, num > hi * (np.int64(1) << sh), num < lo * (np.int64(1) << sh), False)


@nb.njit(**_CORE)
def _set06_signed(si, ci, V, t, num, sh):
    """Test t's signed candidate num (2^-sh raw units, |num| < 2^62) rounded half up, the verdict of the unrounded
    value against the raw limits. sh >= 32 (mode06_gains_est): |raw| < 2^30, inside the float core's +/-1e9."""
    r = (num + (np.int64(1) << (sh - 1))) >> sh
    lo = ci[_C_LIM + 2 * t]
    hi = ci[_C_LIM + 2 * t + 1]
    _set06_raw(si, ci, V, t, r, num > hi * (np.int64(1) << sh), num < lo * (np.int64(1) << sh), False)


_T_VALVE_EST, _T_VALVE_LOW_EST, _T_PRESSURE_EST = MON._T_VALVE_EST, MON._T_VALVE_LOW_EST, MON._T_PRESSURE_EST


@nb.njit(**_INL)
def _mode06(si, ci, V, idx, now):
    """The mode 06 candidates of entry idx's tests, in their raw units, just before its report (integers): the
    deciding test's (of the entry's DTC source), and with the estimator enabled its magnitude test of the entry."""
    sup, qs, l_si, g = V[V_SUP], V[V_MST], V[V_LSI], V[V_MCF]
    eq, ge = V[V_EQ], V[V_MQE]
    sh = g[MQ_SH]
    she = ge[MQE_SH]
    src_v = ci[_C_SRCV]
    lda_v = l_si[L.I_ALARM_V] >= 0
    if idx == dtc.VALVE:
        if src_v == SRC_EST:
            _set06_num(si, ci, V, idx, np.int64(eq[EQ.S_CV]) * np.int64(ge[MQE_GE_VALVE]), she)
        else:
            _set06_num(si, ci, V, idx, _num06(src_v, qs[MQ.F_CV], g[_G_VALVE], lda_v, g[MQ_Q_LDA_VALVE], sh), sh)
    elif idx == dtc.PRESSURE:  # either side of the pressure test: the larger statistic
        src_p = ci[_C_SRCP]
        if src_p == SRC_EST:
            a = np.int64(eq[EQ.S_CP]) * np.int64(ge[MQE_GE_PRESS])
            b = np.int64(eq[EQ.S_CPL]) * np.int64(ge[MQE_GE_PRESS_LOW])
            _set06_num(si, ci, V, idx, b if b > a else a, she)
        else:
            lda_p = l_si[L.I_ALARM_P] >= 0
            a = _num06(src_p, qs[MQ.F_CP], g[_G_PRESS], lda_p, g[MQ_Q_LDA_PRESS], sh)
            b = _num06(src_p, qs[MQ.F_CPL], g[_G_PRESS_LOW], lda_p, g[MQ_Q_LDA_PRESS], sh)
            _set06_num(si, ci, V, idx, b if b > a else a, sh)
    elif idx == dtc.VALVE_LOW:  # as valve_low decides: the data-driven detector cannot name P0506 alone
        src = SRC_MODEL if src_v == SRC_EITHER else src_v
        if src == SRC_LDA:
            _set06_num(si, ci, V, idx, np.int64(0), sh)
        elif src == SRC_EST:
            _set06_num(si, ci, V, idx, np.int64(eq[EQ.S_CVL]) * np.int64(ge[MQE_GE_VALVE_LOW]), she)
        else:
            _set06_num(si, ci, V, idx, _num06(src, qs[MQ.F_CVL], g[_G_VALVE_LOW], lda_v, g[MQ_Q_LDA_VALVE], sh), sh)
    else:  # the gap test counts whole ms (as the float core)
        if sup[SV.S_TIMED_OUT] != 0:
            r = csem.elapsed_ms(now, sup[SV.S_LAST_RX_MS])
        else:
            r = si[_GAP]
        lo = ci[_C_LIM + 2 * idx]
        hi = ci[_C_LIM + 2 * idx + 1]
        _set06_raw(si, ci, V, idx, r, r > hi, r < lo, False)
    if ci[_C_EST] != 0 and idx != dtc.LOST_COMM:  # the estimated magnitude against the entry's side
        shq = ge[MQE_SHQ]
        if idx == dtc.VALVE:
            _set06_signed(si, ci, V, _T_VALVE_EST, np.int64(eq[EQ.S_FV]) * np.int64(ge[MQE_Q_VALVE]), shq)
        elif idx == dtc.VALVE_LOW:
            _set06_signed(si, ci, V, _T_VALVE_LOW_EST, np.int64(eq[EQ.S_FV]) * np.int64(ge[MQE_Q_VALVE_LOW]), shq)
        else:
            _set06_signed(si, ci, V, _T_PRESSURE_EST, np.int64(eq[EQ.S_FP]) * np.int64(ge[MQE_Q_PRESS]), shq)


@nb.njit(**_INL)
def _ff_est(x, gf, sh):
    """A freeze frame's estimate field (0.01 unit per bit, -32767 .. 32767) of a Q estimate x: (x gf + 2^(sh - 1))
    >> sh, saturated (the comparisons before the shift), as the float core's floor(100 x + 0.5)."""
    num = np.int64(x) * np.int64(gf)
    lim = np.int64(32767) << sh
    if num >= lim:
        return 32767
    if num <= -lim:
        return -32767
    return (num + (np.int64(1) << (sh - 1))) >> sh


@nb.njit(**_INL)
def _report(si, ci, V, idx, failed, now):
    """One test result to the DTC memory (mode 06 first; the freeze frames from the last raw values, as the float
    core; the estimate fields from the estimator while it runs, else not available); EV_DTC when the memory
    changed."""
    g = V[V_G]
    gen = g[dtc.G_GEN]
    _mode06(si, ci, V, idx, now)
    if si[_HSEN] != 0:
        ff_map, ff_iac = si[_MAPR], (si[_IACR] + 5) // 10
        ff_rpm = si[_RPMR] if si[_RPMR] > 0 else 0
    else:
        ff_map, ff_rpm, ff_iac = 0, 0, 0
    ff_cool = _ff_coolant(si[_COOLR]) if si[_HSTA] != 0 else -40
    ff_fv, ff_fp = dtc.FF_NA, dtc.FF_NA
    if ci[_C_EST] != 0:
        ge = V[V_MQE]
        ff_fv = _ff_est(V[V_EQ][EQ.S_FV], ge[MQE_FF_VALVE], ge[MQE_SHF])
        ff_fp = _ff_est(V[V_EQ][EQ.S_FP], ge[MQE_FF_PRESS], ge[MQE_SHF])
    ev = dtc._report_raw_k(V[V_D], g, V[V_C], idx, failed, now, ff_map, ff_rpm, 0, ff_iac, ff_cool, ff_fv, ff_fp)
    if not ev & dtc.EV_BAD_INDEX:
        dtc._publish_k(V[V_M], V[V_MON], V[V_D], idx)
    return EV_DTC if g[dtc.G_GEN] != gen else 0


# ---- detectors ----
@nb.njit(**_CORE)
def _reset_estimator(ci, V):
    """A new operation cycle: the fault estimator from its learned values (its key-on check decides what stays), or
    cold without keep_learned."""
    if ci[_C_EST] != 0:
        if ci[_C_KEEP] != 0:
            EQ.reset_learned(V[V_EQ], V[V_EIST], V[V_EQC], V[V_ELRN])
        else:
            EQ.reset(V[V_EQ], V[V_EIST])


@nb.njit(**_CORE)
def _reset_detectors(ci, V, restore, learned, lda_learned):
    IC.reset(V[V_IC])
    if restore and ci[_C_KEEP] != 0:
        MQ.reset_learned(V[V_MST], V[V_MIST], V[V_MCAL], learned)
        LQ.reset_learned(V[V_LSF], V[V_LSI], V[V_LCAL], lda_learned)
    else:
        MQ.reset(V[V_MST], V[V_MIST])
        LQ.init(V[V_LSF], V[V_LSI], V[V_LCAL])


@nb.njit(**_CORE)
def _resync_detectors(ci, V):
    """Re-initialise after a gap, keeping what the detectors have learned so far."""
    MQ.learned(V[V_MST], V[V_MIST], V[V_MCAL], V[V_LRN_NOW])
    LQ.learned(V[V_LSF], V[V_LSI], V[V_LCAL], V[V_LLRN_NOW])
    _reset_detectors(ci, V, True, V[V_LRN_NOW], V[V_LLRN_NOW])


@nb.njit(**_INL)
def _poll_clear(si, ci, V):
    """A DTC clear made since the last call: forget the learned values, restart the model-based detector cold."""
    n = V[V_G][dtc.G_CLEARS]
    if n == si[_CLR]:
        return 0
    si[_CLR] = n
    if ci[_C_KEEP] == 0:
        return 0
    V[V_LRN][:] = 0
    V[V_LLRN][:] = 0
    V[V_ELRN][:] = 0  # (the estimator keeps running: a clear does not change the engine)
    si[_LGEN] = csem.sat_add(si[_LGEN], 1)
    MQ.reset(V[V_MST], V[V_MIST])
    return EV_LEARNED


@nb.njit(**_INL)
def _report_lost(si, ci, V, now):
    f = bool(False)  # noqa: UP018 (U0100 failing through _reports' one compile: no literal, no other signature)
    return _reports(si, ci, V, f, f, f, f, f, f, now, not f)


@nb.njit(**_INL)
def _owed_lost(si, ci, V):
    """U0100's failing report owed by the sensor frame that ended a silence (monitor._owed_lost)."""
    si[_LOST] = 1
    return _report_lost(si, ci, V, si[_LSEN])


@nb.njit(**_INL)
def _on_time(si, ci, V, now, report):
    """Silence: U0100 fails, the detectors freeze; ``report``: the failing report made here (monitor._on_time)."""
    ev = 0
    if si[_LOST] == 2:
        ev = _owed_lost(si, ci, V)
    si[_NOW] = now
    if SV.step_time(V[V_SUP], V[V_SUPC], now):
        if si[_FRZ] == 0:
            si[_FRZ] = 1
            ev |= EV_TIMEOUT
        if report:
            ev |= _report_lost(si, ci, V, now)
            si[_LOST] = 1
    return ev


@nb.njit(**_INL)
def _lda_dec(l_si):
    dec = 0
    if l_si[L.I_ALARM_V] >= 0:
        dec |= MON.DEC_LDA_VALVE
    if l_si[L.I_ALARM_P] >= 0:
        dec |= MON.DEC_LDA_PRESSURE
    return dec


@nb.njit(**_INL)
def _sensor(si, ci, out, V, dlc, data, now):
    """One EngineSensors frame: supervision, both fixed-point detectors (and the estimator while it is enabled) on
    the accepted raw sample, the DTC sources, the reports (as monitor._sensor)."""
    owed = si[_LOST] == 2  # this frame makes U0100's report owed by an earlier frame: no other report
    ev = _on_time(si, ci, V, now, False) | _poll_clear(si, ci, V)
    out[O_KIND] = K_SENSOR
    sup = V[V_SUP]
    # the stream is timed out at this frame (it ends the silence if accepted): no report on this frame either
    silent = sup[SV.S_IGNITION] != 0 and sup[SV.S_LAST_COUNTER] >= 0 and sup[SV.S_TIMED_OUT] != 0
    e2e = F.e2e_check_k(ci[_C_SID], dlc, data)
    counter, flags, m_raw, s_raw, i_raw = 0, 0, 0, 0, 0
    if e2e != F.E2E_WRONG_DLC:
        counter, flags, m_raw, s_raw, i_raw = F.sensors_raw_k(data)
    if silent:  # U0100 failing: owed by a frame the supervision may accept (E2E good, no range flag), else made now
        if e2e == F.E2E_OK and flags == 0:
            si[_LOST] = 3 if owed else 2  # 3: it would end a second silence, the first one's owed report made
        else:
            ev |= _report_lost(si, ci, V, now)
            si[_LOST] = 1
    silent = silent or owed
    had_prev = sup[SV.S_LAST_COUNTER] >= 0
    prev_rx = sup[SV.S_LAST_RX_MS]
    v = SV.step_frame(sup, V[V_SUPC], now, e2e, counter, flags)
    out[O_VERDICT] = v
    if v >= SV.V_REJ_DLC:
        if si[_LOST] >= 2:  # a repeated counter: the silence goes on, U0100's failing report on this frame
            ev |= _report_lost(si, ci, V, now)
            si[_LOST] = 1
        out[O_DEC_BITS] = _lda_dec(V[V_LSI])
        return ev
    si[_GAP] = csem.elapsed_ms(now, prev_rx) if had_prev else 0
    si[_LSEN] = now
    si[_HSEN] = 1
    if v == SV.V_RESYNC or si[_FRZ] != 0:
        _resync_detectors(ci, V)
        si[_FRZ] = 0
        ev |= EV_RESYNC
        silent = True  # no report on a frame that resynchronises the detectors: the wanted ones wait a frame
    tk = sup[SV.S_TICK]
    out[O_TICK] = tk
    out[O_Y1] = m_raw
    out[O_Y2] = s_raw
    out[O_THETA] = i_raw
    si[_MAPR] = m_raw
    si[_RPMR] = s_raw
    si[_IACR] = i_raw
    if si[_LOST] == 3:  # it ends a second silence, the first one's report made: its sample to no detector (monitor)
        si[_LOST] = 2
    else:
        l_si = V[V_LSI]
        mb = MQ.step(V[V_MST], V[V_MIST], V[V_MCAL], m_raw, s_raw, i_raw, tk)
        lb = LQ.step(V[V_LSF], l_si, V[V_LCAL], V[V_IC], m_raw, s_raw, i_raw, tk)
        out[O_MODEL_BITS] = mb
        out[O_LDA_BITS] = lb
        if lb & (L.ST_ALARM_V | L.ST_ALARM_P):
            si[_ALM] = csem.sat_add(si[_ALM], 1)
            ev |= EV_ALARM
        lda_v = l_si[L.I_ALARM_V] >= 0
        lda_p = l_si[L.I_ALARM_P] >= 0
        src_v = ci[_C_SRCV]
        dec = _lda_dec(l_si)
        if mb & M.D_VALVE:
            dec |= MON.DEC_MODEL_VALVE
        if mb & M.D_PRESS:
            dec |= MON.DEC_MODEL_PRESSURE
        if mb & M.D_VALVE_LOW:
            dec |= MON.DEC_MODEL_VALVE_LOW
        if ci[_C_EST] != 0:  # the fault estimator: one call, and its decisions where it is a source
            eb = EQ.step(V[V_EQ], V[V_EIST], V[V_EQC], m_raw, s_raw, i_raw, tk)
            out[O_EST_BITS] = eb
            dec |= _est_dec(eb)
            valve, v_low, press, held, suspended = _decide_est(ci, mb, eb, lda_v, lda_p)
        else:
            valve = combine(src_v, (mb & M.D_VALVE) != 0, lda_v)
            v_low = valve_low(src_v, (mb & M.D_VALVE_LOW) != 0, lda_v)
            press = combine(ci[_C_SRCP], (mb & M.D_PRESS) != 0, lda_p)
            held = (mb & (M.D_HOLD | M.D_REJECTED)) != 0
            suspended = (mb & M.D_SUSP) != 0 and src_v != SRC_LDA
        out[O_DEC_BITS] = dec
        out[O_VALVE] = 1 if valve else 0
        out[O_PRESSURE] = 1 if press else 0
        out[O_VALVE_LOW] = 1 if v_low else 0
        out[O_VALVE_SUSP] = 1 if suspended else 0
        due = si[_HREP] == 0 or csem.elapsed_ms(now, si[_LREP]) >= ci[_C_REP]
        changed = valve != (si[_LV] != 0) or press != (si[_LP] != 0) or v_low != (si[_LVL] != 0)
        if not silent and (due or si[_LOST] != 0 or si[_RPEND] != 0 or (changed and not held)):
            if ((lb & L.ST_FRAME) != 0 or l_si[L.I_N_CUR] == 0) and (si[_RPEND] & MON._R_WAIT) == 0:  # (monitor)
                si[_RPEND] |= MON._R_WAIT
            else:
                ev |= _reports(si, ci, V, due, held, suspended, valve, v_low, press, now, bool(False))  # noqa: UP018
    return ev


@nb.njit(**_CORE)
def _reports(si, ci, V, due, held, suspended, valve, v_low, press, now, lost):
    """At most one test result of this frame to the DTC memory (monitor._reports' queue, order and conditions)."""
    if lost:  # U0100's failing report
        idx, failed = dtc.LOST_COMM, lost
    else:
        idx, failed = MON._next_report(si, due, held, suspended, valve, v_low, press, now)
    return _report(si, ci, V, idx, failed, now) if idx >= 0 else 0


@nb.njit(**_CORE)
def _end_cycle(si, ci, V):
    g = V[V_G]
    gen = g[dtc.G_GEN]
    warm_up = si[_CMAX] - si[_CMIN] >= ci[_C_RISE] and si[_CMAX] >= ci[_C_WMIN]
    if g[dtc.G_IN_CYCLE] != 0:
        dtc._cycle_end_k(V[V_D], g, V[V_C], warm_up, V[V_EV])
    si[_CYC] = 0
    ev = EV_CYCLE_END | (EV_DTC if g[dtc.G_GEN] != gen else 0)
    if ci[_C_KEEP] != 0:
        MQ.learned(V[V_MST], V[V_MIST], V[V_MCAL], V[V_LRN])
        LQ.learned(V[V_LSF], V[V_LSI], V[V_LCAL], V[V_LLRN])
        if ci[_C_EST] != 0:
            EQ.learned(V[V_EQ], V[V_EIST], V[V_EQC], V[V_ELRN])
        si[_LGEN] = csem.sat_add(si[_LGEN], 1)
        ev |= EV_LEARNED
    return ev


@nb.njit(**_CORE)
def _start_cycle(si, ci, V, cycle_id):
    g = V[V_G]
    gen = g[dtc.G_GEN]
    dtc.cycle_start_k(V[V_D], g, V[V_C], cycle_id, V[V_EV])
    si[_CYC] = 1
    si[_CMIN] = COOLANT_NONE_MIN
    si[_CMAX] = COOLANT_NONE_MAX
    _reset_detectors(ci, V, True, V[V_LRN], V[V_LLRN])
    _reset_estimator(ci, V)
    si[_FRZ] = 0
    return EV_CYCLE_START | (EV_DTC if g[dtc.G_GEN] != gen else 0)


@nb.njit(**_CORE)
def _status(si, ci, out, V, dlc, data, now):
    """One EngineStatus frame (as monitor._status)."""
    out[O_KIND] = K_STATUS
    si[_NST] = csem.sat_add(si[_NST], 1)
    if F.e2e_check_k(ci[_C_TID], dlc, data) != F.E2E_OK:
        si[_NSTB] = csem.sat_add(si[_NSTB], 1)
        return 0
    _counter, flags, cyc, c_raw, _t_raw = F.status_raw_k(data)
    ignition = (flags & 1) != 0
    ev = _owed_lost(si, ci, V) if si[_LOST] == 2 else 0  # owed by the frame that ended a silence: in its cycle
    ev |= _poll_clear(si, ci, V)
    si[_NOW] = now
    si[_LSTA] = now
    si[_HSTA] = 1
    si[_COOLR] = c_raw
    si[_RUN] = 1 if flags & 2 else 0
    if ignition:
        if si[_CYC] != 0 and 0 <= si[_OPC] and si[_OPC] != cyc:
            ev |= _end_cycle(si, ci, V)
        if si[_CYC] == 0:
            ev |= _start_cycle(si, ci, V, cyc)
    elif si[_CYC] != 0:
        ev |= _end_cycle(si, ci, V)
    si[_OPC] = cyc
    if si[_CYC] != 0:
        if c_raw < si[_CMIN]:
            si[_CMIN] = c_raw
        if c_raw > si[_CMAX]:
            si[_CMAX] = c_raw
    SV.set_ignition(V[V_SUP], ignition, now)
    return ev


@nb.njit(**_INL)
def _write_live(si, ci, V, li):
    """The integer live values, as monitor._write_live writes them; the float ones are made on request
    (``live_floats``)."""
    now = si[_NOW]
    sup = V[V_SUP]
    m_ist = V[V_MIST]
    status_stale = si[_HSTA] == 0 or csem.elapsed_ms(now, si[_LSTA]) > ci[_C_STALE]
    li[live.I_ENGINE_RUNNING] = 0 if status_stale else si[_RUN]
    li[live.I_HAVE_SUPERVISION] = 1
    li[live.I_HAVE_ENABLE] = 1
    li[live.I_FRAMES_RX] = csem.sat_i32(sup[SV.S_N_RX])
    n_rej = sup[SV.S_N_DLC] + sup[SV.S_N_CRC] + sup[SV.S_N_REPEATED] + sup[SV.S_N_RANGE]
    li[live.I_FRAMES_REJECTED] = csem.sat_i32(n_rej)
    li[live.I_FRAME_GAPS] = csem.sat_i32(sup[SV.S_N_TIMEOUTS] + sup[SV.S_N_RESYNC] + sup[SV.S_N_LATE])
    li[live.I_ALARMS] = si[_ALM]
    li[live.I_SUP0] = sup[SV.S_N_RX]
    li[live.I_SUP0 + 1] = sup[SV.S_N_USED]
    li[live.I_SUP0 + 2] = sup[SV.S_N_DLC]
    li[live.I_SUP0 + 3] = sup[SV.S_N_CRC]
    li[live.I_SUP0 + 4] = sup[SV.S_N_REPEATED]
    li[live.I_SUP0 + 5] = sup[SV.S_N_RANGE]
    li[live.I_SUP0 + 6] = sup[SV.S_N_LOST]
    li[live.I_SUP0 + 7] = sup[SV.S_N_LATE]
    li[live.I_SUP0 + 8] = sup[SV.S_N_TIMEOUTS]
    li[live.I_SUP0 + 9] = sup[SV.S_N_RESYNC]
    li[live.I_VALVE_TESTED] = csem.sat_i32(m_ist[M.I_N_TESTED])
    li[live.I_VALVE_SUSPENDED] = csem.sat_i32(m_ist[M.I_N_SUSP])


@nb.njit(**_INL)
def _clear_out(out, kind):
    out[O_KIND] = kind
    out[O_VERDICT] = V_NONE
    out[O_TICK] = -1
    out[O_Y1] = 0
    out[O_Y2] = 0
    out[O_THETA] = 0
    out[O_MODEL_BITS] = 0
    out[O_LDA_BITS] = 0
    out[O_DEC_BITS] = 0
    out[O_VALVE] = 0
    out[O_PRESSURE] = 0
    out[O_VALVE_LOW] = 0
    out[O_VALVE_SUSP] = 0
    out[O_EVENTS] = 0
    out[O_EST_BITS] = 0


@nb.njit(**_INL)
def step_v(si, ci, li, out, V, frame_id, dlc, data, now_ms):
    now = csem.u32(now_ms)
    _clear_out(out, K_UNKNOWN)
    if frame_id == ci[_C_SID]:
        ev = _sensor(si, ci, out, V, dlc, data, now)
    elif frame_id == ci[_C_TID]:
        ev = _status(si, ci, out, V, dlc, data, now)
    else:
        si[_NUNK] = csem.sat_add(si[_NUNK], 1)
        ev = 0
    out[O_EVENTS] = ev
    _write_live(si, ci, V, li)
    return ev


@nb.njit(**_INL)
def tick_v(si, ci, li, out, V, now_ms):
    now = csem.u32(now_ms)
    _clear_out(out, K_NONE)
    ev = _on_time(si, ci, V, now, True)
    out[O_EVENTS] = ev
    _write_live(si, ci, V, li)
    return ev


@nb.njit(**_CORE)
def step(si, ci, li, out, se, ce, frame_id, dlc, data, now_ms):
    """One received frame; returns its EV_* bits (also in out[O_EVENTS])."""
    return step_v(si, ci, li, out, _views(si, ci, se, ce), frame_id, dlc, data, now_ms)


@nb.njit(**_CORE)
def tick(si, ci, li, out, se, ce, now_ms):
    """Notice silence at ``now_ms`` (U0100, the detectors frozen). Returns EV_* bits."""
    return tick_v(si, ci, li, out, _views(si, ci, se, ce), now_ms)


@nb.njit(**_CORE)
def poll_clear(si, ci, li, out, se, ce):
    """Notice a DTC clear made by the OBD handler since the last call: EV_LEARNED when the learned values went."""
    V = _views(si, ci, se, ce)
    ev = _poll_clear(si, ci, V)
    _write_live(si, ci, V, li)
    return ev


@nb.njit(**_CORE)
def run_frames(si, ci, li, out, se, ce, ids, dlcs, data, now_ms, events):
    """The whole monitor over a recorded frame stream (as monitor.run_frames; a negative id is a tick)."""
    V = _views(si, ci, se, ce)
    for k in range(ids.shape[0]):
        if ids[k] < 0:
            events[k] = tick_v(si, ci, li, out, V, now_ms[k])
        else:
            events[k] = step_v(si, ci, li, out, V, ids[k], dlcs[k], data[k], now_ms[k])
    return 0


# ---- host side: the float live values of the OBD handler, made on request from the raw values ----
@nb.njit(**_CORE)
def live_floats(si, ci, lf):
    """The OBD handler's float live values (live.LIVE_F) from the state's raw values, as the float core writes
    them: the decoded values (IEEE double products of the DBC factors), NaN once their source is stale. Host side
    (called before a request is answered), not part of the per-frame path."""
    now = si[_NOW]
    stale = ci[_C_STALE]
    sensors_stale = si[_HSEN] == 0 or csem.elapsed_ms(now, si[_LSEN]) > stale or si[_FRZ] != 0
    status_stale = si[_HSTA] == 0 or csem.elapsed_ms(now, si[_LSTA]) > stale
    if sensors_stale:
        lf[live.L_MAP_KPA] = np.nan
        lf[live.L_RPM] = np.nan
        lf[live.L_IAC_PCT] = np.nan
    else:
        lf[live.L_MAP_KPA] = si[_MAPR] * MON._MAP_F
        lf[live.L_RPM] = si[_RPMR] * MON._SPEED_F
        lf[live.L_IAC_PCT] = si[_IACR] * MON._IAC_F
    if status_stale:
        lf[live.L_COOLANT_C] = np.nan
        lf[live.L_SPEED_KPH] = np.nan
    else:
        lf[live.L_COOLANT_C] = si[_COOLR] * MON._COOL_F
        lf[live.L_SPEED_KPH] = 0.0


@nb.njit(**_CORE)
def out_floats(qout, out):
    """monitor.OUT in float64 (the host's form) from the fixed core's int64 ``out``: y1, y2, theta decoded (NaN
    when no sample was accepted)."""
    for i in range(qout.shape[0]):
        out[i] = qout[i]
    if qout[O_TICK] >= 0:
        out[O_Y1] = qout[O_Y1] * MON._MAP_F
        out[O_Y2] = qout[O_Y2] * MON._SPEED_F
        out[O_THETA] = qout[O_THETA] * MON._IAC_F
    else:
        out[O_Y1] = np.nan
        out[O_Y2] = np.nan
        out[O_THETA] = np.nan


def float_model_state(m_q: np.ndarray, m_qc: np.ndarray, si_mon: np.ndarray) -> np.ndarray:
    """The model-based detector's Q state in the float core's layout and units (model_fdi_q.to_float), the frame
    as received from the monitor's raw values of the last accepted frame (``si_mon``: the MON_I words)."""
    f = MQ.to_float(m_q, m_qc)
    f[M.F_IN_Y1] = int(si_mon[MON.MI_MAP_RAW]) * F.MAP.factor
    f[M.F_IN_Y2] = int(si_mon[MON.MI_RPM_RAW]) * F.SPEED.factor
    f[M.F_IN_TH] = int(si_mon[MON.MI_IAC_RAW]) * F.IAC.factor
    return f


@nb.njit(**_CORE)
def _to_units(q, lsb, f):
    for i in range(q.shape[0]):
        f[i] = q[i] * lsb[i]


def mode06_gains(m_qc: np.ndarray, scales: list[float]) -> np.ndarray:
    """MON_Q from the fixed model-based calibration (its CUSUM thresholds h in S) and the mode 06 tests' scales
    (dtc.MONITOR_TESTS order): gm = round(2^sh / (h_S scale)), one shift sh for all four, the largest that keeps
    every gm below 2^31 (and S gm below 2^62)."""
    g = np.zeros(NMQ, dtype=np.int64)
    hs = ((MQ_GM_VALVE, MQ.C_CV_H, dtc.VALVE), (MQ_GM_PRESS, MQ.C_CP_H, dtc.PRESSURE),
          (MQ_GM_PRESS_LOW, MQ.C_CPL_H, dtc.PRESSURE), (MQ_GM_VALVE_LOW, MQ.C_CVL_H, dtc.VALVE_LOW))  # fmt: skip
    vals = []
    for _, kh, entry in hs:
        h = int(m_qc[kh])
        if h <= 0:
            raise ConfigError("fixed mode 06", f"CUSUM threshold {h} (S) must be positive")
        vals.append(1.0 / (h * float(scales[entry])))
    sh = 46
    while sh > 1 and max(csem.round_half_up(v * 2.0**sh) for v in vals) >= 2**31:
        sh -= 1
    for (k, _, _), v in zip(hs, vals, strict=True):
        g[k] = csem.round_half_up(v * 2.0**sh)
    g[MQ_SH] = sh
    g[MQ_Q_LDA_VALVE] = csem.round_half_up(2.0 / float(scales[dtc.VALVE]))
    g[MQ_Q_LDA_PRESS] = csem.round_half_up(2.0 / float(scales[dtc.PRESSURE]))
    return g


def _gains(vals: list[float], sh_min: int, what: str) -> tuple[list[int], int]:
    """round(v 2^sh) of every v with one shift sh, the largest <= 46 that keeps them below 2^31 (so that x g < 2^62
    for an int32 x, and a raw limit or 32767 shifted by sh < 2^63)."""
    sh = 46
    while sh > sh_min and max(csem.round_half_up(v * 2.0**sh) for v in vals) >= 2**31:
        sh -= 1
    if max(csem.round_half_up(v * 2.0**sh) for v in vals) >= 2**31:
        raise ConfigError("fixed mode 06", f"{what}: gains too large for a shift of {sh_min} or more")
    return [csem.round_half_up(v * 2.0**sh) for v in vals], sh


def mode06_gains_est(e_qc: np.ndarray, scales: list[float]) -> np.ndarray:
    """MON_QE from the fixed estimator's calibration (its CUSUM thresholds h in S) and the mode 06 tests' scales
    (dtc.MONITOR_TESTS order): its CUSUM gains round(2^sh / (h_S scale)), its magnitude gains round(2^shq LSB /
    scale) (U: the valve bias, P: the MAP bias) and the freeze-frame gains round(2^shf LSB / 0.01)."""
    g = np.zeros(NMQE, dtype=np.int64)
    hs = ((MQE_GE_VALVE, EQ.C_CV_H, dtc.VALVE), (MQE_GE_PRESS, EQ.C_CP_H, dtc.PRESSURE),
          (MQE_GE_PRESS_LOW, EQ.C_CPL_H, dtc.PRESSURE), (MQE_GE_VALVE_LOW, EQ.C_CVL_H, dtc.VALVE_LOW))  # fmt: skip
    vals = []
    for _, kh, entry in hs:
        h = int(e_qc[kh])
        if h <= 0:
            raise ConfigError("fixed mode 06", f"estimator CUSUM threshold {h} (S) must be positive")
        vals.append(1.0 / (h * float(scales[entry])))
    gv, g[MQE_SH] = _gains(vals, 1, "estimator CUSUMs")
    for (k, _, _), v in zip(hs, gv, strict=True):
        g[k] = v
    u, p = qspec.U.lsb, qspec.P.lsb
    qs = ((MQE_Q_VALVE, u / scales[_T_VALVE_EST]), (MQE_Q_VALVE_LOW, u / scales[_T_VALVE_LOW_EST]),
          (MQE_Q_PRESS, p / scales[_T_PRESSURE_EST]))  # fmt: skip
    gq, g[MQE_SHQ] = _gains([abs(v) for _, v in qs], 32, "estimator magnitudes")
    for (k, _), v in zip(qs, gq, strict=True):
        g[k] = v
    (g[MQE_FF_VALVE], g[MQE_FF_PRESS]), g[MQE_SHF] = _gains([u / 0.01, p / 0.01], 32, "freeze-frame estimates")
    return g


# the LSBs of the estimator's learned values (fault_estimator L_*: G, U, P, 0 / 1)
E_LEARNED_LSB = np.array([qspec.G.lsb, qspec.U.lsb, qspec.P.lsb, 1.0])
assert (FE.L_G, FE.L_FV, FE.L_FP, FE.L_VALID) == (0, 1, 2, 3)


def e_learned_to_q(values) -> np.ndarray:
    """The host's estimator learned values (engineering units, fault_estimator L_*) in their Q formats (round half
    up; NaN or beyond int32: 0, nothing learned; L_VALID 0 / 1)."""
    v = np.asarray(values, dtype=np.float64)
    q = np.zeros(FE.NL, dtype=np.int64)
    for i in range(FE.NL):
        x = float(v[i])
        if math.isfinite(x) and abs(x / E_LEARNED_LSB[i]) < 2**31 - 1:
            q[i] = csem.round_half_up(x / E_LEARNED_LSB[i])
    q[FE.L_VALID] = 1 if float(v[FE.L_VALID]) > 0.5 else 0  # as fault_estimator.reset_learned reads it
    return q


# the LSBs of the learned values (model_fdi L_* in the state formats of base, rp_off, b_hat, -, g_dev)
def _state_lsb(off: int) -> float:
    return float(qspec.QENTRIES[off].fmt.lsb)


LEARNED_LSB = np.zeros(M.NL)
LEARNED_LSB[M.L_BASE], LEARNED_LSB[M.L_RPOFF] = _state_lsb(MQ.F_BASE), _state_lsb(MQ.F_RPOFF)
LEARNED_LSB[M.L_BHAT], LEARNED_LSB[M.L_GDEV] = _state_lsb(MQ.F_BHAT), _state_lsb(MQ.F_GDEV)
LEARNED_LSB[M.L_VALID] = 1.0


def learned_to_q(values) -> np.ndarray:
    """The host's learned values (engineering units, model_fdi L_*) in their Q formats (round half up, saturated to
    int32; NaN: 0)."""
    v = np.asarray(values, dtype=np.float64)
    q = np.zeros(M.NL, dtype=np.int64)
    for i in range(M.NL):  # saturated to int32 (a value beyond it is outside the restore limits either way)
        x = float(v[i])
        q[i] = min(max(csem.round_half_up(x / LEARNED_LSB[i]), csem.I32_MIN), csem.I32_MAX) if math.isfinite(
            x) and abs(x / LEARNED_LSB[i]) < 2**40 else (csem.I32_MAX if x > 0 else csem.I32_MIN) if x == x else 0
    q[M.L_VALID] = 1 if float(v[M.L_VALID]) != 0.0 else 0
    return q


class MonitorQCore:
    """The fixed-point monitor's arrays and thin calls into its jitted step, with the host-facing interface of
    monitor.MonitorCore (``out`` float64 in engineering units, the blocks by name, ``dtc``, ``learned``, the live
    values). Raises ConfigError at construction for a calibration the fixed-point core cannot run."""

    dtype = np.int64

    def __init__(self, lda_cal: np.ndarray | None = None, dtc_state: dtc.DtcState | None = None,
                 learned: np.ndarray | None = None, lda_cal_i: np.ndarray | None = None):  # fmt: skip
        """``lda_cal``, ``lda_cal_i``: the data-driven detector's float and integer constants (lda_cal.cal_array /
        cal_int of the calibration file; None: the shipped file's), converted once to the int32 calibration.
        ``dtc_state``: the DTC memory from the NVM image; ``learned``: model_fdi.NL learned values (engineering
        units, the host's learned-value image), converted to their Q formats. The fault estimator runs as the
        calibration says (``monitor.estimator_enabled``; ``estimator_enabled`` switches it); its learned values:
        ``load_estimator_learned``."""
        if lda_cal is None:
            from idlemon.firmware.host import lda_cal as LC

            lda_cal = LC.cal_array(LC.load())
        ref = MON.MonitorCore(np.asarray(lda_cal, np.float64), dtype=np.float64, dtc_state=dtc_state,
                              lda_cal_i=lda_cal_i)  # the integer calibration of the monitor level, and checks
        self._ref = ref
        self.si = np.zeros(NSI, dtype=np.int64)
        self.ci = np.zeros(NCI, dtype=np.int64)
        self.li = np.zeros(live.NLI, dtype=np.int32)
        self.lf = live.make(np.float64)[0]
        self.qout = np.zeros(MON.NOUT, dtype=np.int64)
        self.out = np.zeros(MON.NOUT, dtype=np.float64)
        self.view = MON.OutView(self.out)
        self.se = np.zeros(NSE, dtype=np.int64)
        self.ce = np.zeros(NCE, dtype=np.int64)
        self.args = (self.si, self.ci, self.li, self.qout, self.se, self.ce)
        self._buf = np.zeros(8, dtype=np.uint8)
        self._mv = memoryview(self._buf)
        self.m_qc = CI.view(self.ci, "m_qc")
        self.l_qc = CI.view(self.ci, "l_qc")
        self.e_qc = CE.view(self.ce, "e_qc")
        self.recalibrate()
        self.dtc_cal = ref.dtc_cal
        self.sup_cal = CI.view(self.ci, "sup_cal")
        # the float calibrations and estimator arrays the host's recording reads (its telemetry of the float
        # mirrors below); not used by the step
        self.m_cal, self.l_cal, self.m_cali, self.l_cali = ref.m_cal, ref.l_cal, ref.m_cali, ref.l_cali
        self.e_cal = ref.e_cal
        self.e_st = np.zeros(FE.NF, dtype=np.float64)  # float mirror of the estimator's Q state (sync_floats)
        self.e_q = SE.view(self.se, "e_q")
        self.e_ist = SE.view(self.se, "e_ist")
        self.e_learned_q = SE.view(self.se, "e_learned")
        # the blocks by name
        self.sup = SI.view(self.si, "sup")
        self.ic = SI.view(self.si, "ic")
        self.m_ist = SI.view(self.si, "m_ist")
        self.l_si = SI.view(self.si, "l_si")
        self.m_q = SI.view(self.si, "m_q")
        self.l_q = SI.view(self.si, "l_q")
        self.learned_q = SI.view(self.si, "learned")
        self.lda_learned_q = SI.view(self.si, "lda_learned")
        # float mirrors of the Q states in engineering units (the recording's telemetry): ``sync_floats``
        self.m_st = np.zeros(M.NF, dtype=np.float64)
        self.l_sf = np.zeros(L.NF, dtype=np.float64)
        self._l_lsb = np.array([e.fmt.lsb for e in qspec.QLENTRIES], dtype=np.float64)
        # state
        self._dtc = dtc.DtcState(self.dtc_cal)
        self._dtc.d = SI.view(self.si, "dtc_d").reshape(dtc.N_DTC, dtc.D_N)
        self._dtc.g = SI.view(self.si, "dtc_g")
        self._dtc.m = SI.view(self.si, "dtc_m").reshape(dtc.N_MON, dtc.M_N)
        self.dtc = ref.dtc
        self.si[:MON.NMI] = ref.si[:MON.NMI]  # the monitor's own initial values (op_cycle -1, coolant extremes)
        self.sup[:] = ref.sup
        if learned is not None:
            self.learned_q[:] = learned_to_q(learned)
        IC.reset(self.ic)
        MQ.reset(self.m_q, self.m_ist)
        LQ.init(self.l_q, self.l_si, self.l_qc)
        EQ.reset(self.e_q, self.e_ist)
        self.qout[:] = 0
        self.qout[O_VERDICT] = V_NONE
        self.qout[O_TICK] = -1
        out_floats(self.qout, self.out)
        poll_clear(*self.args)

    def recalibrate(self) -> None:
        """The integer calibration ``ci`` from the float core's calibration arrays (``self._ref``: the table's,
        or as a caller changed them): the monitor's own, supervision's and the DTC memory's integers copied, both
        detectors' converted to their int32 formats (model_fdi_q.make_cal, lda_q.make_cal), the mode 06 gains of
        the fixed thresholds. Host side (ConfigError for a calibration the formats cannot hold)."""
        ref = self._ref
        self.ci[:MON.NMCI] = ref.ci[:MON.NMCI]
        CI.view(self.ci, "sup_cal")[:] = ref.sup_cal
        CI.view(self.ci, "dtc_c")[:] = MON.CI.view(ref.ci, "dtc_c")
        CI.view(self.ci, "dtc_mon")[:] = MON.CI.view(ref.ci, "dtc_mon")
        self.m_qc[:] = MQ.make_cal(np.asarray(ref.m_cal, np.float64))
        self.l_qc[:] = LQ.make_cal(np.asarray(ref.l_cal, np.float64), np.asarray(ref.ic_cal, np.float64), ref.l_cali)
        scales = [float(ref.dtc_cal.mon_scale[int(ref.ci[MON._C_ROW + t])]) for t in range(len(dtc.MONITOR_TESTS))]
        CI.view(self.ci, "mon_q")[:] = mode06_gains(self.m_qc, scales)
        self.e_qc[:] = EQ.make_cal(np.asarray(ref.e_cal, np.float64), ref.e_cali)
        CE.view(self.ce, "mon_qe")[:] = mode06_gains_est(self.e_qc, scales)

    def warm_copy(self) -> MonitorQCore:
        """A throwaway core of the same configuration (the host's warm-up)."""
        c = MonitorQCore(self._ref.l_cal, lda_cal_i=self._ref.l_cali)
        c.estimator_enabled = self.estimator_enabled
        return c

    @property
    def estimator_enabled(self) -> bool:
        """The fault estimator runs (monitor.estimator_enabled; set it before the first frame)."""
        return bool(self.ci[_C_EST])

    @estimator_enabled.setter
    def estimator_enabled(self, on: bool) -> None:
        self._ref.ci[_C_EST] = int(bool(on))  # recalibrate copies the monitor's own words from the reference
        self.ci[_C_EST] = int(bool(on))

    # ---- the DTC memory: views into si ----
    @property
    def dtc(self) -> dtc.DtcState:
        return self._dtc

    @dtc.setter
    def dtc(self, state: dtc.DtcState) -> None:
        if state is self._dtc:
            return
        self._dtc.d[:] = state.d
        self._dtc.g[:] = state.g
        self._dtc.m[:] = state.m

    # ---- calls ----
    def step(self, frame_id: int, data, now_ms: int) -> int:
        """One received frame (any length); EV_* bits; what it did is in ``self.out`` (float64)."""
        n = len(data)
        if n == 8:
            self._mv[:] = data
        elif n < 8:
            self._mv[:n] = data
        else:
            self._mv[:] = data[:8]
        ev = step(*self.args, frame_id, n, self._buf, now_ms)
        out_floats(self.qout, self.out)
        return ev

    def status_check(self, data) -> int:
        n = len(data)
        if n == 8:
            self._mv[:] = data
            return F.status_check_k(F.STATUS_ID, 8, self._buf)
        return F.E2E_WRONG_DLC

    def on_sensor(self, now_ms: int, data: bytes) -> MON.FrameOut:
        self.step(F.SENSOR_ID, data, now_ms)
        return MON.FrameOut(self.out)

    def on_status(self, now_ms: int, data: bytes) -> int:
        return self.step(F.STATUS_ID, data, now_ms)

    def on_time(self, now_ms: int) -> int:
        ev = tick(*self.args, now_ms)
        out_floats(self.qout, self.out)
        return ev

    def poll_clear(self) -> int:
        return poll_clear(*self.args)

    def sync_floats(self) -> None:
        """The float mirrors ``m_st`` / ``l_sf`` (and ``e_st`` while the estimator runs) from the Q states (host
        side, for the recording)."""
        self.m_st[:] = float_model_state(self.m_q, self.m_qc, self.si)
        _to_units(self.l_q, self._l_lsb, self.l_sf)
        if self.estimator_enabled:
            self.e_st[:] = np.nan_to_num(EQ.to_float(self.e_q, self.e_qc))

    def load_estimator_learned(self, values: np.ndarray) -> None:
        """The estimator's learned values from the host's image (engineering units), before the first frame."""
        self.e_learned_q[:] = e_learned_to_q(values)

    @property
    def e_learned(self) -> np.ndarray:
        """The estimator's learned values in engineering units (fault_estimator L_*; the host's image)."""
        return self.e_learned_q * E_LEARNED_LSB

    def load_learned(self, values: np.ndarray) -> None:
        """The model-based learned values from the host's image (engineering units), before the first frame."""
        self.learned_q[:] = learned_to_q(values)

    @property
    def learned(self) -> np.ndarray:
        """The model-based learned values in engineering units (model_fdi L_*; the host's learned-value image)."""
        return self.learned_q * LEARNED_LSB

    # ---- state by name ----
    src_valve = MON._int_prop(_C_SRCV, "SRC_* of P0507 / P0506", arr="ci")
    src_pressure = MON._int_prop(_C_SRCP, "SRC_* of P0106", arr="ci")
    keep_learned = MON._int_prop(_C_KEEP, "learned values carry over cycles", True, arr="ci")
    report_ms = MON._int_prop(_C_REP, "report interval, ms", arr="ci")
    stale_ms = MON._int_prop(_C_STALE, "live values' age limit, ms", arr="ci")
    cycle_open = MON._int_prop(_CYC, "an operation cycle is open", True)
    op_cycle = MON._int_prop(_OPC, "operation cycle counter of the last good status frame (-1 = none)")
    frozen = MON._int_prop(_FRZ, "detectors frozen (the stream timed out)", True)
    alarms = MON._int_prop(_ALM, "detector alarms raised")
    n_status = MON._int_prop(_NST, "status frames received")
    n_status_bad = MON._int_prop(_NSTB, "status frames ignored (length, CRC)")
    n_unknown = MON._int_prop(_NUNK, "frames of other IDs handed to the step")
    last_now_ms = MON._int_prop(_NOW, "the clock at the last call that moved it (32-bit)")
    learned_gen = MON._int_prop(_LGEN, "learned values captured or forgotten")
    mode06_saturated = MON._int_prop(MON._M6S, "mode 06 results clipped")
    mode06_refused = MON._int_prop(MON._M6R, "mode 06 results refused")

    # ---- live values ----
    def live_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The live arrays (float64, int32) the OBD handler reads: the float ones made now from the raw values."""
        live_floats(self.si, self.ci, self.lf)
        return self.lf, self.li

    def live_values(self) -> obd_service.Live:
        lf, li = self.live_arrays()
        return MON.live_from_arrays(lf, li)
