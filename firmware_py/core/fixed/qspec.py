"""Q-format specification of the fixed-point model-based detector, declared once (docs/porting.md prints it).

Every quantity is an int32 holding value / LSB. The LSBs are the CAN signals' resolutions times a power of two
(so a raw signal becomes a state value by a left shift, exactly) or plain powers of two:

    P  pressure      0.01 kPa * 2**-16   (1.53e-7 kPa, int32 range +/-327.68 kPa)
    N  speed         0.25 rpm * 2**-14   (1.53e-5 rpm, +/-32768 rpm)
    U  IAC opening   0.001 % * 2**-16    (1.53e-8 %, +/-32.77 %)
    ...

Arithmetic rules (the one rounding rule, the saturation rule, the accumulators) are in docs/porting.md
("Fixed point"); ``mulr`` in model_fdi_q is the only rounding operation.

A coefficient c used as y = c x is stored as a mantissa m = round_half_up(c * LSB_x / LSB_y * 2**sh) with its own
shift sh, fixed at build time from the coefficient's declared fixed-point bound cmax (not from its value):
sh = floor(log2((2**30 - 1) / (cmax * LSB_x / LSB_y))), so |m| <= 2**30 for every |c| <= cmax; the term is
(x m + 2**(sh - 1)) >> sh in int64 (|x m| < 2**61). ``make_cal`` refuses a coefficient above its cmax.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from idlemon.firmware.core import csem
from idlemon.firmware.core import model_fdi as M
from idlemon.firmware.core.layout import Layout


@dataclass(frozen=True)
class Fmt:
    name: str
    lsb: float  # value of one LSB in the unit
    unit: str
    text: str  # the LSB as written in the tables
    doc: str

    @property
    def full_scale(self) -> float:
        return (2**31 - 1) * self.lsb


FORMATS: dict[str, Fmt] = {}


def _fmt(name, lsb, unit, text, doc):
    FORMATS[name] = Fmt(name, lsb, unit, text, doc)
    return FORMATS[name]


RAW_P = _fmt("RAW_P", 0.01, "kPa", "0.01", "MAP as on the bus (u16, 0.01 kPa)")
RAW_N = _fmt("RAW_N", 0.25, "rpm", "0.25", "engine speed as on the bus (s16, 0.25 rpm)")
RAW_U = _fmt("RAW_U", 0.001, "%", "0.001", "IAC command as on the bus (u16, 0.001 %)")
P = _fmt("P", 0.01 * 2.0**-16, "kPa", "0.01 * 2^-16", "pressures: raw << 16")
N = _fmt("N", 0.25 * 2.0**-14, "rpm", "0.25 * 2^-14", "speeds: raw << 14")
U = _fmt("U", 0.001 * 2.0**-16, "%", "0.001 * 2^-16", "IAC openings: raw << 16")
U8 = _fmt("U8", 0.001 * 2.0**-8, "%", "0.001 * 2^-8", "valve opening inside the square root (U >> 8, rounded)")
T = _fmt("T", 2.0**-16, "Nm", "2^-16", "torques (Q15.16)")
G = _fmt("G", 2.0**-30, "-", "2^-30", "flow factor - 1 (Q1.30)")
X = _fmt("X", 2.0**-30, "-", "2^-30", "the ZOH series' x and its polynomial (Q1.30)")
S = _fmt("S", 2.0**-16, "-", "2^-16", "CUSUM statistics (Q15.16)")
R = _fmt("R", 0.01 * 2.0**-12, "kPa/s", "0.01 * 2^-12", "manifold pressure rates")
SUM = _fmt("SUM", 0.01 * 2.0**-6, "kPa/s", "0.01 * 2^-6", "cold-start flow sums over 50 frames")
NP = _fmt("NP", 0.25 * 0.01 * 2.0**-3, "rpm*kPa", "0.0025 * 2^-3", "speed times pressure (port flow): (N P) >> 27")
NP_SHIFT = 27  # (N value * P value) >> 27 is in NP: 2**-14 * 2**-16 * 2**27 = 2**-3
assert abs(N.lsb * P.lsb * 2.0**NP_SHIFT - NP.lsb) < 1e-18

# ---- the state: the float core's layout (same names, same offsets), each entry in one format ----
_STATE_FMT = {
    "in_y1": RAW_P, "in_y2": RAW_N, "in_th": RAW_U,
    "uio_z": P, "uio_p_prev": P, "uio_n_prev": N, "uio_t_raw": T, "uio_t_f": T, "uio_p_u": P, "uio_g": G,
    "smo_pm": P, "smo_pm_prev": P, "smo_n_hat": N, "smo_v": N, "smo_r_n": N, "smo_g": G,
    "cv_s": S, "cp_s": S, "b_hat": P, "base": N, "r_p": P, "r_n": N, "r_j": P, "r_pb": P, "r_v": N,
    "pm_hat": P, "n_hat": N, "t_hat": T, "rp_off": P, "l_base": N, "l_rp_off": P, "cvl_s": S, "cpl_s": S,
    "rj_prev": P, "t_e": T, "t_slow": T, "g_dev": G, "l_g_dev": G, "s_port": SUM, "s_thr": SUM, "g_rest": G,
}  # fmt: skip
_RAW_RANGE = {"in_y1": (0, 65535), "in_y2": (-32768, 32767), "in_th": (0, 65535)}  # the signals' integer types


@dataclass(frozen=True)
class QEntry:
    name: str
    fmt: Fmt
    lo: float  # physical range (the float core's declaration)
    hi: float
    doc: str


def _q_lo(x: float, f: Fmt) -> int:
    return math.floor(x / f.lsb)


def _q_hi(x: float, f: Fmt) -> int:
    return math.ceil(x / f.lsb)


# Entries of the float state that the fixed-point detector does not keep: each is a copy of a kept entry or made
# from one, or written and never read by the detector (the float core keeps them for its telemetry);
# model_fdi_q.to_float derives them for comparisons.
DERIVED = {
    "in_y1": "the frame's raw MAP as received: the monitor keeps the last accepted frame's (map_raw)",
    "in_y2": "the frame's raw speed: the monitor's rpm_raw",
    "in_th": "the frame's raw IAC command: the monitor's iac_raw",
    "uio_p_u": "uio_p_prev (both take the UIO's p_u at every step)",
    "uio_g": "g_dev (the observers' copy of the flow factor: copied at every start and every update)",
    "smo_g": "g_dev",
    "r_n": "smo_r_n (r_N, the SMO's speed error)",
    "pm_hat": "smo_pm_prev + P0 (the SMO's pressure estimate of the frame, absolute)",
    "n_hat": "smo_n_hat + N0",
    "t_hat": "uio_t_f (the UIO's low-passed torque estimate)",
}

QSTATE = Layout("fixed-point model-based detector state (int32 values of the float state's entries, less the "
                "derived ones, in its order)")
QENTRIES: list[QEntry] = []
for _e in M.STATE.entries:
    if _e.name in DERIVED:
        continue
    _f = _STATE_FMT[_e.name]
    if _e.name in _RAW_RANGE:
        _lo, _hi = _RAW_RANGE[_e.name]
        QSTATE.add(_e.name, "i32", _f.unit, _lo, _hi, _e.doc + " (the raw signal)")
        QENTRIES.append(QEntry(_e.name, _f, _lo * _f.lsb, _hi * _f.lsb, _e.doc))
        continue
    QSTATE.add(_e.name, "i32", _f.unit, _q_lo(_e.lo, _f), _q_hi(_e.hi, _f), _e.doc)
    QENTRIES.append(QEntry(_e.name, _f, _e.lo, _e.hi, _e.doc))
NQ = QSTATE.size
assert QSTATE.names() == tuple(n for n in M.STATE.names() if n not in DERIVED)


# ---- coefficients: value, input and output formats, the fixed-point bound that sets the shift ----
@dataclass(frozen=True)
class Coef:
    name: str
    fin: Fmt
    fout: Fmt
    cmax: float  # |value| bound of the fixed-point build (make_cal refuses more)
    unit: str
    doc: str
    mbits: int = 30  # |mantissa| <= 2**mbits (fewer bits where x itself needs more than 32: x m < 2**63)

    @property
    def ratio(self) -> float:
        return self.fin.lsb / self.fout.lsb

    @property
    def shift(self) -> int:
        return math.floor(math.log2((2**self.mbits - 1) / (self.cmax * self.ratio)))

    def mantissa(self, value: float) -> int:
        return csem.round_half_up(value * self.ratio * 2.0**self.shift)

    def lsb(self) -> float:
        """The coefficient's resolution in its own unit."""
        return 1.0 / (self.ratio * 2.0**self.shift)


COEFS: dict[str, Coef] = {}


def _c(name, fin, fout, cmax, unit, doc):
    COEFS[name] = Coef(name, fin, fout, cmax, unit, doc)
    if COEFS[name].shift < 1:
        raise ValueError(f"coefficient {name}: shift {COEFS[name].shift} < 1")


_c("u_ts_a21", P, N, 16.0, "rpm/kPa", "UIO: Ts a21")
_c("u_ts_a22", N, N, 0.0625, "-", "UIO: Ts a22")
_c("u_inv_ts_e", N, T, 16.0, "Nm/rpm", "UIO: 1 / (Ts e)")
_c("u_alpha_t", T, T, 1.0, "-", "UIO: display low-pass")
_c("u_phi", P, P, 1.0, "-", "UIO, linear model: ZOH pole")
_c("u_gn", N, P, 0.0625, "kPa/rpm", "UIO, linear model: ZOH gain of n")
_c("u_gu", U, P, 4.0, "kPa/%", "UIO, linear model: ZOH gain of u")
_c("u_gy", P, P, 1.0, "-", "UIO, linear model: ZOH gain of y1")
_c("u_k1", P, R, 256.0, "1/s", "UIO: output injection k1")
_c("s_ts_a21", P, N, 16.0, "rpm/kPa", "SMO: Ts a21")
_c("s_ts_a22", N, N, 0.0625, "-", "SMO: Ts a22")
_c("s_vgain", N, N, 1.0, "-", "SMO: rho Ts / phi, the injection's slope inside the boundary layer")
_c("s_phi", P, P, 1.0, "-", "SMO, linear model: ZOH pole")
_c("s_gn", N, P, 0.0625, "kPa/rpm", "SMO, linear model: ZOH gain of n")
_c("s_gu", U, P, 4.0, "kPa/%", "SMO, linear model: ZOH gain of u")
_c("m_cport_ts", N, X, 2.0**-9, "1/rpm", "manifold: Ts c_port, x per rpm")
_c("m_cport", NP, R, 0.0625, "1/(rpm*s)", "manifold: c_port, port flow per rpm kPa")
_c("m_cthr", U8, R, 256.0, "kPa/(s*%)", "manifold: c_thr, valve flow per % of sqrt(q)")
_c("m_ts", R, P, 2.0**-6, "s", "manifold: Ts, rate to pressure change")
_c("m_fnum", NP, SUM, 0.0625, "1/(rpm*s)", "cold start: c_port into the sum's format")
_c("m_fden", N, SUM, 0.125, "kPa/(rpm*s)", "cold start: c_port p_port")
_c("alpha_b", N, N, 2.0**-8, "-", "slow means base, rp_off: 1 - exp(-Ts / tau_base)")
_c("alpha_te", T, T, 0.125, "-", "enable condition low-pass")
_c("alpha_ts", T, T, 2.0**-6, "-", "enable condition slow mean")
_c("alpha_g", P, G, 2.0**-12, "1/kPa", "flow factor gradient gain")
_c("te_p", P, T, 16.0, "Nm/kPa", "start: -a21 / e, the torque of a steady pressure")
_c("te_n", N, T, 2.0**-6, "Nm/rpm", "start: -a22 / e")
_c("cv_gain", N, S, 16.0, "1/rpm", "valve CUSUM gain (mu1 - mu0) / sigma^2")
_c("cvl_gain", N, S, 16.0, "1/rpm", "lower valve CUSUM gain")
_c("cp_gain", P, S, 4096.0, "1/kPa", "pressure CUSUM gain")
_c("cpl_gain", P, S, 4096.0, "1/kPa", "lower pressure CUSUM gain")

# ---- constants in a quantity's own format (int32) ----
CONSTS: dict[str, tuple[Fmt, str]] = {
    "y1_min": (RAW_P, "ic_y1_min"), "y1_max": (RAW_P, "ic_y1_max"), "y2_min": (RAW_N, "ic_y2_min"),
    "y2_max": (RAW_N, "ic_y2_max"), "th_min": (RAW_U, "ic_th_min"), "th_max": (RAW_U, "ic_th_max"),
    "p0": (P, "p0"), "n0": (N, "n0"), "th0": (U, "th0"),
    "mf_th_min": (U, "smo_mf_th_min"), "mf_th_max": (U, "smo_mf_th_max"), "mf_thr_b": (U8, "smo_mf_thr_b"),
    "mf_p_off": (P, "smo_mf_p_off"), "mf_p_port": (P, "smo_mf_p_port"),
    "mf_p_min": (P, "smo_mf_p_min"), "mf_p_max": (P, "smo_mf_p_max"),
    "rho_ts": (N, "smo_rho_ts"), "rn_max": (N, "smo_rn_max"),
    "gate": (P, "gate"), "gate2": (P, "gate2"), "t_gate": (T, "t_gate"), "n_gate": (N, "n_gate"),
    "keyon_gate": (P, "keyon_gate"), "g_tol": (G, "g_tol"), "bhat_max": (P, "bhat_max"),
    "base_max": (N, "base_max"), "gdev_max": (G, "gdev_max"),
    "cv_mid": (N, "cv_mid"), "cvl_mid": (N, "cvl_mid"), "cp_mid": (P, "cp_mid"), "cpl_mid": (P, "cpl_mid"),
    "cv_h": (S, "cv_h"), "cvl_h": (S, "cvl_h"), "cp_h": (S, "cp_h"), "cpl_h": (S, "cpl_h"),
    "cv_smax": (S, "cv_smax"), "cvl_smax": (S, "cvl_smax"), "cp_smax": (S, "cp_smax"), "cpl_smax": (S, "cpl_smax"),
}  # fmt: skip
THR_C_SHIFT = 8  # thr_c [%^2] in U8^2 LSBs is ~2.2e11: stored as its mantissa at U8^2 * 2**8 (int32), used << 8
INTS = ("mf_nl", "n_warm", "n_hold", "gap_reset", "n_learn", "n_susp")  # integer calibrations (copied)

QCALIB = Layout("fixed-point model-based detector calibration (int32)")
for _k, _cf in COEFS.items():
    QCALIB.add(_k, "i32", "-", -(2**30), 2**30, f"{_cf.doc}; mantissa, value = m * 2^-{_cf.shift} [{_cf.unit}]")
for _k, (_f, _src) in CONSTS.items():
    QCALIB.add(_k, "i32", _f.unit, csem.I32_MIN, csem.I32_MAX, f"{_src} in {_f.name} ({_f.text} {_f.unit})")
QCALIB.add("mf_thr_c", "i32", "%^2", csem.I32_MIN, csem.I32_MAX,
           f"thr_c in U8^2 * 2^{THR_C_SHIFT} LSBs (used << {THR_C_SHIFT})")  # fmt: skip
QCALIB.add("mf_x_k1", "i32", "-", 0, 2**30, "UIO: Ts k1 in X (the output injection's share of x)")
for _k in INTS:
    QCALIB.add(_k, "i32", "-", 0, csem.I32_MAX, f"integer calibration {_k} (copied)")
NQC = QCALIB.size
Q = {e.name: e.offset for e in QCALIB.entries}  # name -> offset


def _num(x: float) -> str:
    if x == 0:
        return "0"
    if float(x).is_integer() and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.4g}"


def markdown_formats() -> str:
    rows = ["| format | LSB | unit | int32 full scale | used for |", "|---|---|---|---|---|"]
    for f in FORMATS.values():
        word = "16 bits on the bus" if f.name.startswith("RAW") else f"+/-{_num(f.full_scale)}"
        rows.append(f"| {f.name} | {f.text} ({f.lsb:.3g}) | {f.unit} | {word} | {f.doc} |")
    return "\n".join(rows)


def markdown_state() -> str:
    rows = ["| offset | name | format | range (unit) | range (LSBs) | bits used | meaning |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for e, q in zip(QENTRIES, QSTATE.entries, strict=True):
        bits = 1 + math.ceil(math.log2(max(abs(q.lo), abs(q.hi), 1) + 1))
        rows.append(f"| {q.offset} | `{e.name}` | {e.fmt.name} | {_num(e.lo)} .. {_num(e.hi)} {e.fmt.unit} | "
                    f"{int(q.lo)} .. {int(q.hi)} | {bits} | {e.doc} |")  # fmt: skip
    return "\n".join(rows)


def markdown_coefficients(cal=None) -> str:
    """The coefficient table; with a float calibration array, each value and its quantisation error."""
    from idlemon.firmware.core.fixed import model_fdi_q as MQ

    cal = M.make_cal() if cal is None else cal
    rows = ["| coefficient | x -> y | bound | shift | LSB of the coefficient | value | mantissa | relative error |",
            "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    vals = MQ.coef_values(cal)
    for k, c in COEFS.items():
        v = vals[k]
        m = c.mantissa(v)
        err = abs(m * c.lsb() - v) / abs(v) if v else 0.0
        rows.append(f"| `{k}` ({c.doc}) | {c.fin.name} -> {c.fout.name} | {_num(c.cmax)} {c.unit} | {c.shift} | "
                    f"{c.lsb():.3g} | {v:.6g} | {m} | {err:.1e} |")  # fmt: skip
    return "\n".join(rows)


# =============================================================================================== data-driven detector
# The LDA detector (lda_detector) in fixed point (lda_q). Its sums are exact integers: sample minus an integer
# centre, in the raw signal's LSBs; the frame means carry 12 more bits; the projection, the reference, the LLRs
# and the three CUSUMs share one format Z (the float core's z units, Q11.20).
HS_P = _fmt("HS_P", 0.01, "kPa", "0.01", "LDA half-frame sums of y1_raw - x0p_raw (exact)")
HS_U = _fmt("HS_U", 0.001, "%", "0.001", "LDA half-frame sums of th_raw - x0t_raw (exact)")
HS_N = _fmt("HS_N", 0.25, "rpm", "0.25", "LDA half-frame sums of y2_raw - n_set_raw (exact)")
MP = _fmt("MP", 0.01 * 2.0**-12, "kPa", "0.01 * 2^-12", "LDA frame means of y1 - x0p")
MU = _fmt("MU", 0.001 * 2.0**-12, "%", "0.001 * 2^-12", "LDA frame means of theta - x0t")
MN = _fmt("MN", 0.25 * 2.0**-12, "rpm", "0.25 * 2^-12", "LDA frame means of y2 - n_set, the speed gates")
Z = _fmt("Z", 2.0**-20, "z", "2^-20", "LDA projections, reference, class shifts, LLRs, CUSUMs and thresholds (Q11.20)")
INV = _fmt("INV", 2.0**-30, "-", "2^-30", "LDA reciprocals 1 / k of the sample counts (Q1.30)")
LDA_MEAN_SHIFT = 18  # HS x INV (2^-30) >> 18 = M (2^-12)
LDA_MAN_MAX = 2**30  # every LDA coefficient's mantissa bound, as the model-based detector's

from idlemon.firmware.core import lda_detector as L  # noqa: E402  (the float detector's declarations)

_HS_FMT = {"sp_cur": HS_P, "st_cur": HS_U, "sn_cur": HS_N, "sp_prev": HS_P, "st_prev": HS_U, "sn_prev": HS_N}
_LSTATE_FMT = {**_HS_FMT, "z1": Z, "z2": Z, "r1": Z, "r2": Z, "s1": Z, "sv": Z, "sp": Z, "nm": MN,
               "spare_14": Z, "spare_15": Z}  # fmt: skip
_HS_HI = {"sp_cur": L.HALF_MAX * 9000, "st_cur": L.HALF_MAX * 15000, "sn_cur": L.HALF_MAX * 6800}


def _hs_bound(name: str) -> int:
    """|sum| bound in raw LSBs: HALF_MAX samples of the largest distance between two accepted raw values (the
    input range 10-100 kPa, 0-15 %, 300-2000 rpm: 9,000, 15,000 and 6,800 LSBs)."""
    return _HS_HI[name.replace("_prev", "_cur")]


QLSTATE = Layout("fixed-point data-driven detector state (int32 values of the float state, same offsets; the "
                 "float state's two trailing spare entries are not kept)")
QLENTRIES: list[QEntry] = []
for _e in L.STATE.entries:
    if _e.name.startswith("spare"):
        continue
    _f = _LSTATE_FMT[_e.name]
    if _e.name in _HS_FMT:
        _b = _hs_bound(_e.name)
        QLSTATE.add(_e.name, "i32", _f.unit, -_b, _b, _e.doc + " (raw LSBs, exact)")
        QLENTRIES.append(QEntry(_e.name, _f, -_b * _f.lsb, _b * _f.lsb, _e.doc))
        continue
    QLSTATE.add(_e.name, "i32", _f.unit, _q_lo(_e.lo, _f), _q_hi(_e.hi, _f), _e.doc)
    QLENTRIES.append(QEntry(_e.name, _f, _e.lo, _e.hi, _e.doc))
NQL = QLSTATE.size
assert QLSTATE.names() == L.STATE.names()[:NQL] and all(n.startswith("spare") for n in L.STATE.names()[NQL:])


@dataclass(frozen=True)
class LCoef:
    """A coefficient of the LDA detector: mantissa m, shift sh from its declared bound (as Coef)."""

    name: str
    fin: Fmt
    fout: Fmt
    cmax: float
    unit: str
    doc: str
    src: str  # the float calibration's entry

    @property
    def ratio(self) -> float:
        return self.fin.lsb / self.fout.lsb

    @property
    def shift(self) -> int:
        return math.floor(math.log2((LDA_MAN_MAX - 1) / (self.cmax * self.ratio)))

    def mantissa(self, value: float) -> int:
        return csem.round_half_up(value * self.ratio * 2.0**self.shift)

    def lsb(self) -> float:
        return 1.0 / (self.ratio * 2.0**self.shift)


LCOEFS: dict[str, LCoef] = {}


def _lc(name, fin, fout, cmax, unit, doc):
    LCOEFS[name] = LCoef(name, fin, fout, cmax, unit, doc, name)


_lc("w11", MP, Z, L.Z_MAX, "z/kPa", "projection z1: y1 weight")
_lc("w12", MU, Z, L.Z_MAX, "z/%", "projection z1: theta weight")
_lc("w21", MP, Z, L.Z_MAX, "z/kPa", "projection z2: y1 weight")
_lc("w22", MU, Z, L.Z_MAX, "z/%", "projection z2: theta weight")
_lc("alpha", Z, Z, 1.0, "1/frame", "reference adaptation gain")
_lc("inv_dv1", Z, Z, 1.0 / L.DB_MIN, "1/z", "stage 1 LLR: 1 / dv1")
_lc("inv_vp", Z, Z, 1.0 / L.DB_MIN, "1/z", "stage 2 LLR: 1 / (dp1 - dv1)")
_lc("inv_dbv", Z, Z, 1.0 / L.DB_MIN, "1/z", "after a valve fault: 1 / (db1 - dv1)")
_lc("inv_dbp", Z, Z, 1.0 / L.DB_MIN, "1/z", "after a pressure fault: 1 / (db1 - dp1)")

# constants in Z (the float calibration's entry of the same name) and in MN
LZ_CONSTS = ("rclip", "rh1", "rh2", "dv1", "dp1", "db1", "dv2", "dp2", "db2", "hv", "h2", "hp", "lclip", "s_max",
             "apb_vp", "dbv", "dbp")  # fmt: skip
LMN_CONSTS = ("n_gate", "n_gate_hi")
LINTS = ("half", "min_half", "n_init", "hold", "n_learn")

QLCALIB = Layout("fixed-point data-driven detector calibration (int32)")
for _k in LINTS:
    QLCALIB.add(_k, "i32", "-", 0, csem.I32_MAX, f"integer calibration {_k} (copied)")
QLCALIB.add("x0p_raw", "i32", "0.01 kPa", 0, 65535, "centre of y1, rounded to a raw value")
QLCALIB.add("x0t_raw", "i32", "0.001 %", 0, 65535, "centre of theta, rounded to a raw value")
QLCALIB.add("nset_raw", "i32", "0.25 rpm", -32768, 32767, "speed set point, rounded to a raw value")
QLCALIB.add("off_p", "i32", "MP", -2048, 2048, "x0p_raw * 0.01 - x0p in MP (the centre's rounding, added to the mean)")
QLCALIB.add("off_t", "i32", "MU", -2048, 2048, "x0t_raw * 0.001 - x0t in MU")
QLCALIB.add("off_n", "i32", "MN", -2048, 2048, "nset_raw * 0.25 - n_set in MN")
for _k, _cf in LCOEFS.items():
    QLCALIB.add(_k, "i32", "-", -LDA_MAN_MAX, LDA_MAN_MAX, f"{_cf.doc}; mantissa, value = m * 2^-{_cf.shift} "
                f"[{_cf.unit}]")  # fmt: skip
for _k in LZ_CONSTS:
    QLCALIB.add(_k, "i32", "z", csem.I32_MIN, csem.I32_MAX, f"{_k} in Z")
for _k in LMN_CONSTS:
    QLCALIB.add(_k, "i32", "rpm", 0, csem.I32_MAX, f"{_k} in MN")
for _k in ("y1_min", "y1_max", "y2_min", "y2_max", "th_min", "th_max"):
    QLCALIB.add(_k, "i32", "raw", -32768, 65535, f"input check: {_k} as a raw value")
QLCALIB.add("inv_n_0", "i32", "-", 0, 2**30, "1 / k in INV (k = 0 .. 2 HALF_MAX; inv_n_0 = 0): round(2^30 / k)")
for _k in range(1, 2 * L.HALF_MAX + 1):
    QLCALIB.add(f"inv_n_{_k}", "i32", "-", 0, 2**30, "")
NQLC = QLCALIB.size
QL = {e.name: e.offset for e in QLCALIB.entries}


def markdown_lda_state() -> str:
    rows = ["| offset | name | format | range (unit) | range (LSBs) | bits used | meaning |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for e, q in zip(QLENTRIES, QLSTATE.entries, strict=True):
        bits = 1 + math.ceil(math.log2(max(abs(q.lo), abs(q.hi), 1) + 1))
        rows.append(f"| {q.offset} | `{e.name}` | {e.fmt.name} | {_num(e.lo)} .. {_num(e.hi)} {e.fmt.unit} | "
                    f"{int(q.lo)} .. {int(q.hi)} | {bits} | {e.doc} |")  # fmt: skip
    return "\n".join(rows)


def markdown_lda_coefficients(cal=None) -> str:
    """The LDA coefficient table; with the float calibration array (lda_cal.cal_array), values and errors."""
    if cal is None:
        from idlemon.firmware.host import lda_cal

        cal = lda_cal.cal_array(lda_cal.load())
    rows = ["| coefficient | x -> y | bound | shift | LSB of the coefficient | value | mantissa | relative error |",
            "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for k, c in LCOEFS.items():
        v = float(cal[L.CALIB.offset(c.src)])
        m = c.mantissa(v)
        err = abs(m * c.lsb() - v) / abs(v) if v else 0.0
        rows.append(f"| `{k}` ({c.doc}) | {c.fin.name} -> {c.fout.name} | {_num(c.cmax)} {c.unit} | {c.shift} | "
                    f"{c.lsb():.3g} | {v:.6g} | {m} | {err:.1e} |")  # fmt: skip
    return "\n".join(rows)


# =============================================================================================== fault estimator
# The fault estimator (fault_estimator) in fixed point (estimator_q). Pressures, speeds, openings, torques, the
# flow factor and the CUSUM statistics in the model-based detector's formats (P, N, U, T, G, S); the key-on flow
# balance's sums in formats of their own, sized from the balance's length (make_cal checks it); the step GLR's
# consistency checks (computed only in a candidate frame) on the window taken to C = P >> 8, where the sums of
# squares fit int64. The balance's weights are the integers c_k (the float's w_k = c_k / n_gend): every sum is
# n_gend times the float's, which the ratios and the key-on check's comparisons do not see.
from idlemon.firmware.core import fault_estimator as FE  # noqa: E402  (the float estimator's declarations)

SUMW = _fmt("SUMW", 0.01 * 2.0**-5, "kPa/s", "0.01 * 2^-5", "estimator: key-on flow-balance sums (weights c_k)")
P4 = _fmt("P4", 0.01 * 2.0**-12, "kPa", "0.01 * 2^-12", "estimator: key-on balance pressure sums (P >> 4)")
RN = _fmt("RN", 2.0**-19, "1/s", "2^-19", "estimator: key-on balance sum of the port flow per kPa")
C = _fmt("C", 0.01 * 2.0**-8, "kPa", "0.01 * 2^-8", "estimator: step GLR consistency checks (P >> 8)")
C2 = _fmt("C2", (0.01 * 2.0**-8) ** 2, "kPa^2", "(0.01 * 2^-8)^2", "estimator: step GLR residual sum of squares")
E_NP_SHIFT = NP_SHIFT  # (N P) >> 27 in NP, as the model-based detector's port flow

_E_STATE_FMT = {
    "pm_hat": P, "fv_hat": U, "fp_hat": P, "gdev": G, "e": P, "e_raw": P, "rj1": P, "rj2": P, "rj3": P, "a_p": P,
    "pc_prev": P, "n_prev": N, "t_raw": T, "t_e": T, "t_slow": T, "s_num": SUMW, "s_den": SUMW, "s_p0": P4,
    "s_p1": P4, "s_n": RN, "lg": G, "rg": G, "rfv": U, "rfp": P, "s_denv": SUMW,
    "cv": S, "cvl": S, "cp": S, "cpl": S,
}  # fmt: skip
# ranges of the fixed-point state where the float's declaration is wider than its own arithmetic can reach (it is
# written for a float: +/-1000 kPa, +/-1e6 kPa/s): the bounds the estimator's clamps and the accepted input box
# give, in engineering units. p = y1 - p0 is in [10, 100] - 22.462 kPa, pm_hat in [-40, 105], so e_raw in
# +/-117.5; a one-frame step of it in +/-235; the GLR estimate |w . window| <= 50 sum |w| (sum |w| <= E_W_SUM).
E_W_SUM = 6.0  # make_cal refuses a weight vector with a larger sum |w_j| (the shipped one: 3.30)
_E_RANGE = {"e": (-50.0, 50.0), "e_raw": (-120.0, 120.0), "rj1": (-240.0, 240.0), "rj2": (-240.0, 240.0),
            "rj3": (-240.0, 240.0), "a_p": (-50.0 * E_W_SUM, 50.0 * E_W_SUM),
            "s_num": (-600000.0, 600000.0), "s_den": (-600000.0, 600000.0), "s_denv": (-600000.0, 600000.0),
            "s_p0": (-5000.0, 5000.0), "s_p1": (-5000.0, 5000.0), "s_n": (-4000.0, 4000.0)}  # fmt: skip
E_DERIVED = {"in_y1": "the frame's raw MAP as received (the monitor keeps the last accepted frame's)",
             "in_y2": "the frame's raw speed", "in_th": "the frame's raw IAC command"}  # fmt: skip

QESTATE = Layout("fixed-point fault estimator state (int32 values of the float state's entries, less the frame as "
                 "received, in its order)")
QEENTRIES: list[QEntry] = []
for _e in FE.STATE.entries:
    if _e.name in E_DERIVED:
        continue
    _f = S if _e.name in ("cv", "cvl", "cp", "cpl") else (P if _e.name.startswith("buf_") else _E_STATE_FMT[_e.name])
    if _e.name in ("cv", "cvl", "cp", "cpl"):  # the clamp [0, smax], smax in S below 2^15
        QESTATE.add(_e.name, "i32", _f.unit, 0, csem.I32_MAX, _e.doc)
        QEENTRIES.append(QEntry(_e.name, _f, 0.0, csem.I32_MAX * _f.lsb, _e.doc))
        continue
    _lo, _hi = _E_RANGE.get(_e.name, (_e.lo, _e.hi))
    _qlo, _qhi = _q_lo(_lo, _f), _q_hi(_hi, _f)
    if not csem.I32_MIN <= _qlo <= _qhi <= csem.I32_MAX:
        raise ValueError(f"estimator state {_e.name}: range {_lo} .. {_hi} does not fit int32 in {_f.name}")
    _doc = _e.doc + ("" if _e.name not in ("s_num", "s_den", "s_denv", "s_n")
                     else " (n_gend times the float's: the weights c_k)")  # fmt: skip
    QESTATE.add(_e.name, "i32", _f.unit, _qlo, _qhi, _doc)
    QEENTRIES.append(QEntry(_e.name, _f, _lo, _hi, _doc))
NQE = QESTATE.size

# the integer state: the float estimator's (same entries, same order) and one counter of its own
QEISTATE = Layout("fixed-point fault estimator integer state (the float estimator's, then n_sat)")
for _e in FE.ISTATE.entries:
    QEISTATE.add(_e.name, _e.ctype, _e.unit, _e.lo, _e.hi, _e.doc)
QEISTATE.add("n_sat", "i32", "event", 0, csem.I32_MAX,
             "fixed-point saturations where the float estimator has no clamp of its own (its declared ranges, the "
             "flow balance's ratio); 0 while the float stays inside them; saturating")  # fmt: skip
NQEI = QEISTATE.size

ECOEFS: dict[str, Coef] = {}


def _ec(name, fin, fout, cmax, unit, doc, mbits=30):
    ECOEFS[name] = Coef(name, fin, fout, cmax, unit, doc, mbits)
    if ECOEFS[name].shift < 1:
        raise ValueError(f"estimator coefficient {name}: shift {ECOEFS[name].shift} < 1")


_ec("l1", P, R, 100.0, "1/s", "observer output injection on the innovation")
_ec("l2ts", P, U, 1.0, "%/kPa", "valve-bias gain per frame, l2 Ts")
_ec("m_cport_ts", N, X, 2.0**-9, "1/rpm", "manifold: Ts c_port, x per rpm")
_ec("m_cport", NP, R, 0.0625, "1/(rpm*s)", "manifold: c_port, port flow per rpm kPa")
_ec("m_cthr", U8, R, 256.0, "kPa/(s*%)", "manifold: c_thr, valve flow per % of sqrt(q)")
_ec("m_ts", R, P, 2.0**-6, "s", "manifold: Ts, rate to pressure change")
_ec("b_num", NP, SUMW, 0.0625, "1/(rpm*s)", "key-on balance: c_port, the port-flow term")
_ec("b_den", N, SUMW, 0.125, "kPa/(rpm*s)", "key-on balance: c_port p_port, the valve-flow term's port part")
_ec("b_sn", N, RN, 0.1, "1/(rpm*s)", "key-on balance: c_port, the port flow per kPa")
_ec("b_rate", P4, SUMW, 1000.0, "1/s", "key-on balance: 1 / Ts, its ends' pressure sums to a sum of rates")
_ec("ts_a21", P, N, 16.0, "rpm/kPa", "torque estimate: Ts a21")
_ec("ts_a22", N, N, 0.0625, "-", "torque estimate: Ts a22")
_ec("inv_ts_e", N, T, 16.0, "Nm/rpm", "torque estimate: 1 / (Ts e)")
_ec("te_p", P, T, 16.0, "Nm/kPa", "start: -a21 / e, the torque of a steady pressure")
_ec("te_n", N, T, 2.0**-6, "Nm/rpm", "start: -a22 / e")
_ec("alpha_te", T, T, 0.125, "-", "enable: torque low-pass factor")
_ec("alpha_ts", T, T, 2.0**-6, "-", "enable: torque slow-mean factor")
_ec("jump_quiet", P, P, 1.0, "-", "jump test: the steps before and after, share of it")
_ec("jump_mean3", P, P, 1.0, "-", "jump test: 3 / (window length - 2) on the sum of 38 frames (2^34 LSBs)", 28)
_ec("inv_tp012", P, P, 1.0, "-", "jump test: 1 / (tp_0 + tp_1 + tp_2)")
_ec("rfv2", P, U, 1.0, "%/kPa", "valve estimate after 2 frames of a unit MAP step")
_ec("rpm2", P, P, 2.0, "-", "pressure estimate after 2 frames of a unit MAP step")
_ec("rfvw", P, U, 1.0, "%/kPa", "valve estimate after glr_post - 1 frames of a unit MAP step")
_ec("rpmw", P, P, 2.0, "-", "pressure estimate after glr_post - 1 frames of a unit MAP step")
_ec("inv_l", C, C, 1.0, "-", "step GLR check: 1 / window length")
_ec("m_stp", C, C, 1.0, "-", "step GLR check: mean of the step template over the window")
_ec("inv_q_tp", C, C, 1.0, "-", "step GLR check: 1 / energy of the step template about the window mean")
_ec("inv_pre", C, C, 1.0, "-", "step GLR check: 1 / glr_pre")
_ec("inv_post", C, C, 1.0, "-", "step GLR check: 1 / glr_post")
_ec("inv_tpm", C, C, 2.0, "-", "step GLR check: 1 / mean of the step template over glr_post frames")
_ec("glr_dmean", C, C, 10.0, "-", "step GLR check: largest share of disagreement of the means")
_ec("slope_w2", C, C, 1.0, "1/frame", "step GLR check: slope_w / 2 (on sum (2 i - (glr_post - 1)) b_i)")
_ec("tpl_drop", C, C, 1.0, "-", "step GLR check: the step template's own change over the window after the onset")
_ec("glr_slope", C, C, 10.0, "-", "step GLR check: largest change after the onset, share of the step")
_ec("alpha_g", U, U, 2.0**-10, "-", "per-frame share of fv_hat moved into the flow factor")
_ec("kgv", U, G, 10.0, "1/%", "flow factor per % of valve opening at the nominal point")
_ec("inv_kgv", G, U, 100.0, "%", "learned values: 1 / kgv, the transfer back to a valve bias")
_ec("keyon_cold", SUMW, SUMW, 0.5, "-", "key-on check: an engine's own flow factor change, cold/warm")
_ec("keyon_rel", SUMW, SUMW, 1.0, "-", "key-on check: the learned fault estimates' error, a share of each")
_ec("cv_gain", U, S, 16384.0, "1/%", "valve CUSUM gain (mu1 - mu0) / sigma^2")
_ec("cvl_gain", U, S, 16384.0, "1/%", "lower valve CUSUM gain")
_ec("cp_gain", P, S, 4096.0, "1/kPa", "MAP bias CUSUM gain")
_ec("cpl_gain", P, S, 4096.0, "1/kPa", "lower MAP bias CUSUM gain")
E_SH_W = 29  # the GLR weights: one shift for all (|w_j| <= 1, mantissas <= 2^29), summed exactly, rounded once
E_SH_TP = 29  # the MAP-step template (|tp_j| <= 2): buffer corrections and the check's sum, in P and in C
E_C_SHIFT = 8  # window -> C

# constants in a quantity's own format (the float calibration's entry)
E_CONSTS: dict[str, tuple[Fmt, str]] = {
    "y1_min": (RAW_P, "ic_y1_min"), "y1_max": (RAW_P, "ic_y1_max"), "y2_min": (RAW_N, "ic_y2_min"),
    "y2_max": (RAW_N, "ic_y2_max"), "th_min": (RAW_U, "ic_th_min"), "th_max": (RAW_U, "ic_th_max"),
    "p0": (P, "p0"), "n0": (N, "n0"), "th0": (U, "th0"),
    "mf_th_min": (U, "mf_7"), "mf_th_max": (U, "mf_8"), "mf_thr_b": (U8, "mf_5"),
    "mf_p_off": (P, "mf_10"), "mf_p_port": (P, "mf_13"),
    "jump_gate": (P, "jump_gate"), "t_gate": (T, "en_torque"), "n_gate": (N, "en_speed"),
    "fv_max": (U, "fv_max"), "fp_max": (P, "fp_max"),
    "cv_mid": (U, "cv_mid"), "cvl_mid": (U, "cvl_mid"), "cp_mid": (P, "cp_mid"), "cpl_mid": (P, "cpl_mid"),
    "cv_h": (S, "cv_h"), "cvl_h": (S, "cvl_h"), "cp_h": (S, "cp_h"), "cpl_h": (S, "cpl_h"),
    "cv_smax": (S, "cv_smax"), "cvl_smax": (S, "cvl_smax"), "cp_smax": (S, "cp_smax"), "cpl_smax": (S, "cpl_smax"),
}  # fmt: skip
E_INTS = ("n_gcal", "n_gend", "n_warm", "n_hold", "gap_reset", "n_susp", "n_learn")

QECALIB = Layout("fixed-point fault estimator calibration (int32)")
for _k, _cf in ECOEFS.items():
    QECALIB.add(_k, "i32", "-", -(2**_cf.mbits), 2**_cf.mbits,
                f"{_cf.doc}; mantissa, value = m * 2^-{_cf.shift} [{_cf.unit}]")  # fmt: skip
for _k, (_f, _src) in E_CONSTS.items():
    QECALIB.add(_k, "i32", _f.unit, csem.I32_MIN, csem.I32_MAX, f"{_src} in {_f.name} ({_f.text} {_f.unit})")
QECALIB.add("mf_thr_c", "i32", "%^2", csem.I32_MIN, csem.I32_MAX,
            f"thr_c in U8^2 * 2^{THR_C_SHIFT} LSBs (used << {THR_C_SHIFT})")  # fmt: skip
QECALIB.add("x_l1", "i32", "-", 0, 2**30, "Ts l1 in X (the output injection's share of the ZOH series' x)")
QECALIB.add("glr_thr", "i32", "kPa", 0, csem.I32_MAX, "step GLR: sqrt(glr_thr2) in P (|a_p| above it: a candidate)")
QECALIB.add("glr_fit", "i32", "kPa^2", 0, csem.I32_MAX, "step GLR: largest residual sum of squares, in C2")
for _k in E_INTS:
    QECALIB.add(_k, "i32", "-", 0, csem.I32_MAX, f"integer calibration {_k} (copied)")
for _j in range(FE.N_WIN):
    QECALIB.add(f"w_{_j}", "i32", "-", -(2**E_SH_W), 2**E_SH_W,
                f"step GLR weight of window frame {_j}, m * 2^-{E_SH_W}")  # fmt: skip
for _j in range(FE.N_POST):
    QECALIB.add(f"tp_{_j}", "i32", "-", -(2**30), 2**30,
                f"innovation {_j} frames after a unit MAP step, m * 2^-{E_SH_TP}")  # fmt: skip
NQEC = QECALIB.size
QE = {e.name: e.offset for e in QECALIB.entries}


def markdown_estimator_state() -> str:
    rows = ["| offset | name | format | range (unit) | range (LSBs) | bits used | meaning |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for e, q in zip(QEENTRIES, QESTATE.entries, strict=True):
        if e.name.startswith("buf_") and e.name != "buf_0":
            continue
        bits = 1 + math.ceil(math.log2(max(abs(q.lo), abs(q.hi), 1) + 1))
        name = "buf_0 .. buf_79" if e.name == "buf_0" else e.name
        rows.append(f"| {q.offset} | `{name}` | {e.fmt.name} | {_num(e.lo)} .. {_num(e.hi)} {e.fmt.unit} | "
                    f"{int(q.lo)} .. {int(q.hi)} | {bits} | {e.doc} |")  # fmt: skip
    return "\n".join(rows)


def markdown_estimator_coefficients(cal=None) -> str:
    from idlemon.firmware.core.fixed import estimator_q as EQ

    cal = FE.make_cal() if cal is None else cal
    rows = ["| coefficient | x -> y | bound | shift | LSB of the coefficient | value | mantissa | relative error |",
            "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    vals = EQ.coef_values(cal)
    for k, c in ECOEFS.items():
        v = vals[k]
        m = c.mantissa(v)
        err = abs(m * c.lsb() - v) / abs(v) if v else 0.0
        rows.append(f"| `{k}` ({c.doc}) | {c.fin.name} -> {c.fout.name} | {_num(c.cmax)} {c.unit} | {c.shift} | "
                    f"{c.lsb():.3g} | {v:.6g} | {m} | {err:.1e} |")  # fmt: skip
    return "\n".join(rows)
