"""Bit-true fixed-point model of the data-driven (LDA) detector (lda_detector): integer arithmetic only.

The float detector's structure, state layout (same names and offsets, lda_detector.F_*; its integer state
lda_detector.I_* unchanged) and decisions, on int32 values in the formats of qspec ("data-driven detector";
docs/porting.md, "Fixed point"), from the raw CAN signals (y1 0.01 kPa, y2 0.25 rpm, theta_cmd 0.001 %):

- half-frame sums are exact: sum of (raw - centre_raw), the centres rounded once to raw values (their rounding
  remainders are constants added to the means, off_p / off_t / off_n);
- a frame mean is (sum_prev + sum_cur) * inv_n[n] >> 18 (inv_n = round(2^30 / n), a table: no division), in
  M = raw * 2^-12;
- z = w1 mp + w2 mt (each product rounded to Z = 2^-20 z), e = z - r, the normalised LLR
  v = ((2 e - (a + b)) * inv) rounded, clipped to +/-lclip, the CUSUMs saturated to [0, s_max], all in Z;
- the reference r += alpha clip(z - r, +/-rclip) and the initial reference's running mean r += (z - r) inv_n[n].

``step(qf, si, qc, ist, y1, y2, th, tick) -> ST_* bits`` (lda_detector's) runs the integer input check (the
float core's range and tick checks on the raw values) then ``step_checked``. ``qf`` (int64, ``NQL``) is the state
in qspec.QLSTATE, ``si`` lda_detector's integer state, ``ist`` input_check's, ``qc`` (int64, ``NQLC``) the int32
calibration that ``make_cal`` builds once from the float calibration array (lda_cal.cal_array). One rounding rule
(x m + 2^(s-1)) >> s as in model_fdi_q; products in int64; no float operation, no allocation, no division per
sample (one non-negative division by the half-frame length when a run starts or a half-frame is missing whole,
as in the float core).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import csem
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as L
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.fixed import qspec as QS
from idlemon.firmware.core.fixed.model_fdi_q import mulr, rshr

NQL = QS.NQL
NQLC = QS.NQLC
_Q = QS.QL
MEAN_SHIFT = QS.LDA_MEAN_SHIFT

K_HALF, K_MIN_HALF, K_N_INIT, K_HOLD, K_N_LEARN = (_Q[k] for k in QS.LINTS)
K_X0P, K_X0T, K_NSET, K_OFFP, K_OFFT, K_OFFN = (_Q[k] for k in ("x0p_raw", "x0t_raw", "nset_raw", "off_p", "off_t",
                                                                "off_n"))  # fmt: skip
K_W11, K_W12, K_W21, K_W22, K_ALPHA = (_Q[k] for k in ("w11", "w12", "w21", "w22", "alpha"))
K_INV_DV1, K_INV_VP, K_INV_DBV, K_INV_DBP = (_Q[k] for k in ("inv_dv1", "inv_vp", "inv_dbv", "inv_dbp"))
K_RCLIP, K_RH1, K_RH2, K_DV1, K_DP1, K_DB1, K_DV2, K_DP2, K_DB2 = (_Q[k] for k in ("rclip", "rh1", "rh2", "dv1",
                                                                                   "dp1", "db1", "dv2", "dp2",
                                                                                   "db2"))  # fmt: skip
K_HV, K_H2, K_HP, K_LCLIP, K_SMAX, K_APB_VP, K_DBV, K_DBP = (_Q[k] for k in ("hv", "h2", "hp", "lclip", "s_max",
                                                                             "apb_vp", "dbv", "dbp"))  # fmt: skip
K_N_GATE, K_N_GATE_HI = _Q["n_gate"], _Q["n_gate_hi"]
K_Y1_MIN = _Q["y1_min"]  # y1_min, y1_max, y2_min, y2_max, th_min, th_max: consecutive
K_INV_N = _Q["inv_n_0"]
SH_W11, SH_W12, SH_W21, SH_W22, SH_ALPHA = (QS.LCOEFS[k].shift for k in ("w11", "w12", "w21", "w22", "alpha"))
SH_INV = QS.LCOEFS["inv_dv1"].shift
assert all(QS.LCOEFS[k].shift == SH_INV for k in ("inv_vp", "inv_dbv", "inv_dbp"))

F_SP_CUR, F_ST_CUR, F_SN_CUR = L.F_SP_CUR, L.F_ST_CUR, L.F_SN_CUR
F_SP_PREV, F_ST_PREV, F_SN_PREV = L.F_SP_PREV, L.F_ST_PREV, L.F_SN_PREV
F_Z1, F_Z2, F_R1, F_R2, F_S1, F_SV, F_SPR, F_NM = L.F_Z1, L.F_Z2, L.F_R1, L.F_R2, L.F_S1, L.F_SV, L.F_SPR, L.F_NM


def _bounds(name):
    e = QS.QLSTATE.entries[QS.QLSTATE.offset(name)]
    return int(e.lo), int(e.hi)


Z_LO, Z_HI = _bounds("z1")
R_LO, R_HI = _bounds("r1")
NM_LO, NM_HI = _bounds("nm")


_CORE = {"cache": True, "_nrt": False}  # no allocation: compiled without reference counting (as lda_detector)


def _round_raw(v: float, lsb: float) -> int:
    return csem.round_half_up(v / lsb)


def make_cal(cal: np.ndarray | None = None, ical: np.ndarray | None = None,
             cali: np.ndarray | None = None) -> np.ndarray:
    """The int32 calibration (int64 array) from the float detector's calibration array (lda_cal.cal_array,
    float64), its integer one (lda_cal.cal_int; default lda_detector.make_cal_i(), the shipped file's) and the
    input check's (input_check.make_cal). Raises ConfigError naming the entries that do not fit their fixed-point
    formats."""
    if cal is None:
        from idlemon.firmware.host import lda_cal

        cal = lda_cal.cal_array(lda_cal.load())
    cal = np.asarray(cal, dtype=np.float64)
    ical = IC.make_cal(np.float64) if ical is None else np.asarray(ical, dtype=np.float64)
    qc = np.zeros(NQLC, dtype=np.int64)
    bad = []
    cali = L.make_cal_i() if cali is None else np.asarray(cali, dtype=np.int64)
    for k in QS.LINTS:  # the integer calibrations, as they are
        qc[_Q[k]] = int(cali[L.CALIB_I.offset(k)])
    for k, src, fmt, off in (("x0p_raw", "x0_p", QS.RAW_P, "off_p"), ("x0t_raw", "x0_t", QS.RAW_U, "off_t"),
                             ("nset_raw", "n_set", QS.RAW_N, "off_n")):  # fmt: skip
        v = float(cal[L.CALIB.offset(src)])
        r = _round_raw(v, fmt.lsb)
        qc[_Q[k]] = r
        qc[_Q[off]] = csem.round_half_up((r * fmt.lsb - v) / fmt.lsb * 2.0**12)
    for k, c in QS.LCOEFS.items():
        v = float(cal[L.CALIB.offset(c.src)])
        if not abs(v) <= c.cmax:
            bad.append(f"{k}={v!r} above its fixed-point bound {c.cmax}")
            continue
        qc[_Q[k]] = c.mantissa(v)
    for k in QS.LZ_CONSTS:
        v = float(cal[L.CALIB.offset(k)])
        q = csem.round_half_up(v / QS.Z.lsb) if math.isfinite(v) and abs(v / QS.Z.lsb) < 2**31 else None
        if q is None or not csem.I32_MIN <= q <= csem.I32_MAX:
            bad.append(f"{k}={v!r} does not fit int32 in Z")
            continue
        qc[_Q[k]] = q
    for k in QS.LMN_CONSTS:
        qc[_Q[k]] = csem.round_half_up(float(cal[L.CALIB.offset(k)]) / QS.MN.lsb)
    for i, (k, fmt) in enumerate((("y1_min", QS.RAW_P), ("y1_max", QS.RAW_P), ("y2_min", QS.RAW_N),
                                  ("y2_max", QS.RAW_N), ("th_min", QS.RAW_U), ("th_max", QS.RAW_U))):  # fmt: skip
        qc[_Q[k]] = _round_raw(float(ical[i]), fmt.lsb)
    qc[K_INV_N] = 0
    for k in range(1, 2 * L.HALF_MAX + 1):
        qc[K_INV_N + k] = csem.round_half_up(2.0**30 / k)
    bad += list(QS.QLCALIB.out_of_range(qc))
    if bad:
        raise ConfigError("fixed", "LDA calibration does not fit the fixed-point formats: " + ", ".join(bad))
    return qc


def new_state():
    """Preallocated state arrays (int64: qf, si, ist), not yet initialised."""
    return np.zeros(NQL, dtype=np.int64), np.zeros(L.NI, dtype=np.int64), np.zeros(IC.NI, dtype=np.int64)


def to_float(qf: np.ndarray) -> np.ndarray:
    """The state in the float detector's units (float64; host side, for comparisons)."""
    return np.array([qf[i] * e.fmt.lsb for i, e in enumerate(QS.QLENTRIES)])


# ---------------------------------------------------------------- arithmetic helpers (integers only)
@nb.njit(**_CORE, inline="always")
def _sat(x, lo, hi):
    if x > hi:
        return np.int64(hi)
    if x < lo:
        return np.int64(lo)
    return np.int64(x)


@nb.njit(**_CORE, inline="always")
def _mean(s, inv, off):
    """A half-frame (pair) sum times 1 / n, in M (raw * 2^-12), plus the centre's rounding remainder."""
    return rshr(np.int64(s) * inv, MEAN_SHIFT) + off


@nb.njit(**_CORE, inline="always")
def _z(qc, kw1, sh1, kw2, sh2, mp, mt):
    return _sat(mulr(mp, qc[kw1], sh1) + mulr(mt, qc[kw2], sh2), Z_LO, Z_HI)


@nb.njit(**_CORE, inline="always")
def nllr(e, apb, inv, clip):
    """Normalised LLR (2 e - (a + b)) / (b - a) in Z, clipped to [-clip, clip]: (2 e - apb) inv rounded."""
    v = mulr(e + e - apb, inv, SH_INV)
    if v > clip:
        return np.int64(clip)
    if v < -clip:
        return np.int64(-clip)
    return v


@nb.njit(**_CORE, inline="always")
def _sat01(x, smax):
    if x < 0:
        return np.int64(0)
    if x > smax:
        return np.int64(smax)
    return np.int64(x)


# ---------------------------------------------------------------- the block
@nb.njit(**_CORE)
def init(qf, si, qc):
    """Set every state field (as lda_detector.init). Returns 0."""
    for i in range(qf.shape[0]):
        qf[i] = 0
    for i in range(si.shape[0]):
        si[i] = 0
    si[L.I_LAST_TICK] = -1
    si[L.I_ALARM_V] = -1
    si[L.I_ALARM_P] = -1
    si[L.I_DETECT] = -1
    si[L.I_HALFN] = qc[K_HALF]
    if qc[K_ALPHA] > 0 and qc[K_N_INIT] > 0:
        si[L.I_MODE] = L.MODE_INIT
    else:
        si[L.I_MODE] = L.MODE_HEALTHY
        qf[F_R1] = qc[K_RH1]
        qf[F_R2] = qc[K_RH2]
    return 0


@nb.njit(**_CORE)
def reset(qf, si, qc):
    return init(qf, si, qc)


@nb.njit(**_CORE, inline="always")
def input_check(ist, qc, y1, y2, th, tick):
    """input_check.step on the raw values (ranges in raw LSBs; integers cannot be NaN): an IC status."""
    if not (qc[K_Y1_MIN] <= y1 <= qc[K_Y1_MIN + 1] and qc[K_Y1_MIN + 2] <= y2 <= qc[K_Y1_MIN + 3]
            and qc[K_Y1_MIN + 4] <= th <= qc[K_Y1_MIN + 5]):  # fmt: skip
        ist[IC.I_N_RANGE] = csem.sat_add(ist[IC.I_N_RANGE], 1)
        return IC.REJ_RANGE
    last = ist[IC.I_LAST_TICK]
    if tick < 0 or tick <= last:
        ist[IC.I_N_TICK] = csem.sat_add(ist[IC.I_N_TICK], 1)
        return IC.REJ_TICK
    gap = 1 if last < 0 else tick - last
    ist[IC.I_LAST_TICK] = tick
    ist[IC.I_GAP] = gap
    ist[IC.I_N_OK] = csem.sat_add(ist[IC.I_N_OK], 1)
    if gap > 1:
        ist[IC.I_N_SKIPPED] = csem.sat_add(ist[IC.I_N_SKIPPED], gap - 1)
        ist[IC.I_N_GAPS] = csem.sat_add(ist[IC.I_N_GAPS], 1)
        return IC.GAP
    return IC.OK


@nb.njit(**_CORE)
def _close_half(qf, si, qc, tick):
    st = 0
    n_prev = si[L.I_N_PREV]
    n_cur = si[L.I_N_CUR]
    if n_prev > 0 or n_cur > 0:
        mh = qc[K_MIN_HALF]
        if n_prev >= mh and n_cur >= mh:
            inv = qc[K_INV_N + n_prev + n_cur]
            pm = _mean(qf[F_SP_PREV] + qf[F_SP_CUR], inv, qc[K_OFFP])
            tm = _mean(qf[F_ST_PREV] + qf[F_ST_CUR], inv, qc[K_OFFT])
            nm = _sat(_mean(qf[F_SN_PREV] + qf[F_SN_CUR], inv, qc[K_OFFN]), NM_LO, NM_HI)
            st |= L.ST_FRAME | frame(qf, si, qc, pm, tm, nm, tick)
        elif n_prev > 0:
            si[L.I_N_SHORT] = csem.sat_add(si[L.I_N_SHORT], 1)
            st |= L.ST_SHORT
    if si[L.I_MODE] == L.MODE_INIT and n_cur >= qc[K_MIN_HALF]:
        inv = qc[K_INV_N + n_cur]
        _init_reference(qf, si, qc, _mean(qf[F_SP_CUR], inv, qc[K_OFFP]), _mean(qf[F_ST_CUR], inv, qc[K_OFFT]))
    qf[F_SP_PREV] = qf[F_SP_CUR]
    qf[F_ST_PREV] = qf[F_ST_CUR]
    qf[F_SN_PREV] = qf[F_SN_CUR]
    si[L.I_N_PREV] = n_cur
    qf[F_SP_CUR] = 0
    qf[F_ST_CUR] = 0
    qf[F_SN_CUR] = 0
    si[L.I_N_CUR] = 0
    si[L.I_HALF_END] += si[L.I_HALFN]
    return st


@nb.njit(**_CORE)
def step_checked(qf, si, qc, y1, y2, th, tick, in_status):
    """One raw sensor frame already checked (in_status: its input-check status). Returns ST_* bits."""
    if not IC.accepted(in_status):
        si[L.I_N_REJECT] = csem.sat_add(si[L.I_N_REJECT], 1)
        return L.ST_REJECT
    st = 0
    if si[L.I_STARTED] == 1:
        if tick - si[L.I_LAST_TICK] > 1:
            si[L.I_N_MISSED] = csem.sat_add(si[L.I_N_MISSED], tick - si[L.I_LAST_TICK] - 1)
            st |= L.ST_GAP
    else:
        si[L.I_STARTED] = 1
        si[L.I_HALF_END] = (tick // si[L.I_HALFN] + 1) * si[L.I_HALFN]
    si[L.I_LAST_TICK] = tick
    while tick >= si[L.I_HALF_END]:
        st |= _close_half(qf, si, qc, tick)
        if tick >= si[L.I_HALF_END]:
            si[L.I_N_PREV] = 0
            si[L.I_HALF_END] = (tick // si[L.I_HALFN] + 1) * si[L.I_HALFN]
    qf[F_SP_CUR] += y1 - qc[K_X0P]
    qf[F_ST_CUR] += th - qc[K_X0T]
    qf[F_SN_CUR] += y2 - qc[K_NSET]
    si[L.I_N_CUR] += 1
    if tick == si[L.I_HALF_END] - 1:
        st |= _close_half(qf, si, qc, tick)
    return st


@nb.njit(**_CORE)
def step(qf, si, qc, ist, y1, y2, th, tick):
    """The raw input check then step_checked (a host running this detector alone)."""
    return step_checked(qf, si, qc, y1, y2, th, tick, input_check(ist, qc, y1, y2, th, tick))


@nb.njit(**_CORE)
def frame(qf, si, qc, pm, tm, nm, tick):
    """One frame mean (MP, MU, MN): the classifier, as lda_detector.frame. Returns alarm status bits."""
    st = 0
    si[L.I_N_FRAMES] = csem.sat_add(si[L.I_N_FRAMES], 1)
    z1 = _z(qc, K_W11, SH_W11, K_W12, SH_W12, pm, tm)
    z2 = _z(qc, K_W21, SH_W21, K_W22, SH_W22, pm, tm)
    qf[F_Z1] = z1
    qf[F_Z2] = z2
    qf[F_NM] = nm
    mode = si[L.I_MODE]
    if mode == L.MODE_INIT or mode == L.MODE_DONE:
        return st
    if qc[K_N_GATE] > 0:
        if nm < -qc[K_N_GATE] or nm > qc[K_N_GATE_HI]:
            si[L.I_N_GATED] = csem.sat_add(si[L.I_N_GATED], 1)
            si[L.I_HOLD] = qc[K_HOLD]
            return st
        if si[L.I_HOLD] > 0:
            si[L.I_HOLD] -= 1
            si[L.I_N_GATED] = csem.sat_add(si[L.I_N_GATED], 1)
            return st
    clip = qc[K_LCLIP]
    smax = qc[K_SMAX]
    e1 = z1 - qf[F_R1]
    if mode == L.MODE_OTHER:
        if si[L.I_FIRST] == L.FAULT_VALVE:
            l1 = nllr(e1, qc[K_DBV], qc[K_INV_DBV], clip)
            h = qc[K_HP]
        else:
            l1 = nllr(e1, qc[K_DBP], qc[K_INV_DBP], clip)
            h = qc[K_HV]
        s1 = _sat01(qf[F_S1] + l1, smax)
        qf[F_S1] = s1
        if s1 >= h:
            if si[L.I_FIRST] == L.FAULT_VALVE:
                si[L.I_ALARM_P] = tick
                st |= L.ST_ALARM_P
            else:
                si[L.I_ALARM_V] = tick
                st |= L.ST_ALARM_V
            si[L.I_MODE] = L.MODE_DONE
        elif s1 == 0:
            _track(qf, qc, z1, z2)
        return st
    s1 = _sat01(qf[F_S1] + nllr(e1, qc[K_DV1], qc[K_INV_DV1], clip), smax)
    qf[F_S1] = s1
    if s1 > 0:
        l2 = nllr(e1, qc[K_APB_VP], qc[K_INV_VP], clip)
        qf[F_SV] = _sat01(qf[F_SV] - l2, smax)
        qf[F_SPR] = _sat01(qf[F_SPR] + l2, smax)
    else:
        qf[F_SV] = 0
        qf[F_SPR] = 0
        _track(qf, qc, z1, z2)
        si[L.I_MODE] = L.MODE_HEALTHY
        return st
    if mode == L.MODE_HEALTHY and (s1 >= qc[K_HV] or s1 >= qc[K_HP]):
        si[L.I_MODE] = L.MODE_ISOLATE
        si[L.I_DETECT] = tick
    if si[L.I_MODE] == L.MODE_ISOLATE:
        sv = qf[F_SV]
        sp = qf[F_SPR]
        first = 0
        if s1 >= qc[K_HV] and sv >= qc[K_H2] and sv >= sp:
            first = L.FAULT_VALVE
            si[L.I_ALARM_V] = tick
            st |= L.ST_ALARM_V
            qf[F_R1] = _sat(qf[F_R1] + qc[K_DV1], R_LO, R_HI)
            qf[F_R2] = _sat(qf[F_R2] + qc[K_DV2], R_LO, R_HI)
        elif s1 >= qc[K_HP] and sp >= qc[K_H2] and sp > sv:
            first = L.FAULT_PRESS
            si[L.I_ALARM_P] = tick
            st |= L.ST_ALARM_P
            qf[F_R1] = _sat(qf[F_R1] + qc[K_DP1], R_LO, R_HI)
            qf[F_R2] = _sat(qf[F_R2] + qc[K_DP2], R_LO, R_HI)
        if first != 0:
            si[L.I_FIRST] = first
            si[L.I_MODE] = L.MODE_OTHER
            qf[F_S1] = 0
            qf[F_SV] = 0
            qf[F_SPR] = 0
    return st


@nb.njit(**_CORE)
def _init_reference(qf, si, qc, pm, tm):
    n = si[L.I_N_INIT] + 1
    si[L.I_N_INIT] = n
    inv = qc[K_INV_N + n]
    z1 = _z(qc, K_W11, SH_W11, K_W12, SH_W12, pm, tm)
    z2 = _z(qc, K_W21, SH_W21, K_W22, SH_W22, pm, tm)
    qf[F_R1] = _sat(qf[F_R1] + mulr(z1 - qf[F_R1], inv, 30), R_LO, R_HI)
    qf[F_R2] = _sat(qf[F_R2] + mulr(z2 - qf[F_R2], inv, 30), R_LO, R_HI)
    if n >= qc[K_N_INIT]:
        si[L.I_MODE] = L.MODE_HEALTHY


@nb.njit(**_CORE, inline="always")
def _track(qf, qc, z1, z2):
    a = qc[K_ALPHA]
    if a > 0:
        c = qc[K_RCLIP]
        d1 = _sat(z1 - qf[F_R1], -c, c)
        d2 = _sat(z2 - qf[F_R2], -c, c)
        qf[F_R1] = _sat(qf[F_R1] + mulr(d1, a, SH_ALPHA), R_LO, R_HI)
        qf[F_R2] = _sat(qf[F_R2] + mulr(d2, a, SH_ALPHA), R_LO, R_HI)


@nb.njit(**_CORE)
def learned(qf, si, qc, out):
    """out[lda_detector.NL] (int64): the healthy reference r1, r2 in Z (the first fault's shift taken out), valid
    (0 / 1), as lda_detector.learned."""
    r1 = qf[F_R1]
    r2 = qf[F_R2]
    if si[L.I_FIRST] == L.FAULT_VALVE:
        r1 -= qc[K_DV1]
        r2 -= qc[K_DV2]
    elif si[L.I_FIRST] == L.FAULT_PRESS:
        r1 -= qc[K_DP1]
        r2 -= qc[K_DP2]
    out[L.L_R1] = r1
    out[L.L_R2] = r2
    ok = qc[K_ALPHA] > 0 and si[L.I_MODE] != L.MODE_INIT and si[L.I_N_FRAMES] >= qc[K_N_LEARN]
    out[L.L_VALID] = 1 if ok else 0
    return 0


@nb.njit(**_CORE)
def reset_learned(qf, si, qc, vals):
    """init(), then start from a learned reference (vals from learned) if it is valid and within +/-z_max."""
    r1 = vals[L.L_R1]
    r2 = vals[L.L_R2]
    valid = vals[L.L_VALID] != 0
    init(qf, si, qc)
    if valid and qc[K_ALPHA] > 0 and Z_LO <= r1 <= Z_HI and Z_LO <= r2 <= Z_HI:
        qf[F_R1] = r1
        qf[F_R2] = r2
        si[L.I_MODE] = L.MODE_HEALTHY
    return 0


@nb.njit(**_CORE)
def run_one(qc, y1, y2, th, tick0, qf, si, ist):
    """One run of raw samples from tick0 through the input check and the detector (states re-initialised)."""
    init(qf, si, qc)
    IC.reset(ist)
    for k in range(y1.shape[0]):
        step(qf, si, qc, ist, y1[k], y2[k], th[k], tick0 + k)
    return 0


@nb.njit(**_CORE)
def run_frames(qf, si, qc, ist, y1, y2, th, ticks, st):
    """Plain loop: one step per raw sample (st[k] its status bits), the state carried on."""
    for k in range(y1.shape[0]):
        st[k] = step(qf, si, qc, ist, y1[k], y2[k], th[k], ticks[k])


@nb.njit(cache=True, parallel=True)
def run_batch(qc, y1, y2, th, tick0, alarms):
    """run_one over runs of [n, K] raw arrays: alarms[n, 3] = valve, pressure, last detection ticks (-1 none)."""
    for r in nb.prange(y1.shape[0]):
        qf = np.zeros(NQL, dtype=np.int64)
        si = np.zeros(L.NI, dtype=np.int64)
        ist = np.zeros(IC.NI, dtype=np.int64)
        run_one(qc, y1[r], y2[r], th[r], tick0, qf, si, ist)
        alarms[r, 0] = si[L.I_ALARM_V]
        alarms[r, 1] = si[L.I_ALARM_P]
        alarms[r, 2] = si[L.I_DETECT]
