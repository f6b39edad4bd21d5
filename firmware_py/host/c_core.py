"""The C port of the monitor step (firmware_c/monitor.h) from Python, through ctypes: the state and calibration
structs as ctypes structures (every block as its 32-bit words), the calibration filled from a float32
``monitor.MonitorCore``'s arrays, the whole-stream loop entry point of the host library, and the C state laid
beside the Python core's packed arrays for a bit-for-bit comparison.

The host library is built from source (``make cport``, into firmware_c/build/host/); nothing prebuilt ships, so
``load`` raises ``CLibraryMissing`` naming that command when it is absent. ``IDM_C_LIB`` names another build."""

from __future__ import annotations

import ctypes as C
import os
from pathlib import Path

import numpy as np
from idlemon.firmware.core import dtc, input_check, lda_detector, live, model_fdi
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core import supervision as SV

ROOT = Path(__file__).resolve().parents[2]
LIB = Path(os.environ.get("IDM_C_LIB", ROOT / "firmware_c" / "build" / "host" / "libidm.so"))

u32, f32 = C.c_uint32, C.c_float
# the C DTC memory (dtc.h): the entries' and the globals' 32-bit words, then per mode 06 test its raw values in
# 16 bits and its flags in 8 (value, min, max, valid, c_value, c_min, c_max, c_valid, c_fail, one byte of padding)
_MON_C = np.dtype([("value", "<u2"), ("min", "<u2"), ("max", "<u2"), ("valid", "u1"), ("pad0", "u1"),
                   ("c_value", "<u2"), ("c_min", "<u2"), ("c_max", "<u2"), ("c_valid", "u1"), ("c_fail", "u1")])
DTC_WORDS = dtc.N_DTC * dtc.D_N + dtc.G_N + dtc.N_MON * _MON_C.itemsize // 4
# the C monitor's own integers (idm_mon_i_t, monitor.h): monitor.MON_I's entries grouped by width, each as wide as
# its declared range needs (C's natural alignment: the struct's size is a multiple of 4)
_MI_WIDTH = (("<u4", ("last_sensor_ms", "last_status_ms", "last_now_ms", "last_report_ms", "clears_seen")),
             ("<i4", ("op_cycle", "alarms", "n_status", "n_status_bad", "n_unknown", "gap_ms", "learned_gen",
                      "mode06_saturated", "mode06_refused")),
             ("<u2", ("map_raw",)), ("<i2", ("rpm_raw",)), ("<u2", ("iac_raw",)),
             ("<i2", ("coolant_raw", "coolant_min_raw", "coolant_max_raw")),
             ("u1", ("cycle_open", "frozen", "have_sensor", "have_status", "have_report", "last_valve", "last_press",
                     "last_valve_low", "lost_failing", "engine_running", "report_pending")))  # fmt: skip
MI_C = np.dtype([(n, t) for t, names in _MI_WIDTH for n in names], align=True)
if sorted(MI_C.names) != sorted(M.MON_I.names()):  # every entry once: a new MON_I entry needs its C width here
    raise ImportError("c_core.MI_C does not hold monitor.MON_I's entries")
# idm_{name}_cal_default (_i: idm_{name}_cali_default, the integer calibrations), in idm_mon_cal_t order
DEFAULT_CALS = ("frames", "sup", "ic", "mfdi", "lda", "dtc", "fe", "mfdi_i", "lda_i", "fe_i")


class CLibraryMissing(RuntimeError):
    """The C port's host library is not built (or not loadable)."""


def load(path: Path | None = None) -> C.CDLL:
    p = Path(path) if path is not None else LIB
    if not p.is_file():
        raise CLibraryMissing(f"the C port's host library {p} is not built: run `make cport` (needs gcc and make)")
    try:
        return C.CDLL(str(p))
    except OSError as e:
        raise CLibraryMissing(f"the C port's host library {p} does not load ({e}): rebuild it with `make cport`") from e


class Out(C.Structure):
    """idm_mon_out_t: the last call's small integers (its tick and sample: ``sample``)."""

    _fields_ = [("kind", C.c_int8), ("verdict", C.c_int8),
                *((n, C.c_uint8) for n in ("model_bits", "lda_bits", "dec_bits", "valve", "pressure", "valve_low",
                                           "valve_suspended", "events", "est_bits"))]  # fmt: skip


class State(C.Structure):
    _fields_ = [("mi", C.c_uint8 * MI_C.itemsize), ("sup", u32 * SV.NS), ("ic", u32 * input_check.NI),
                ("m_st", f32 * model_fdi.NF), ("m_ist", u32 * model_fdi.NI), ("l_sf", f32 * lda_detector.NF),
                ("l_si", u32 * lda_detector.NI), ("dtc", u32 * DTC_WORDS), ("learned", f32 * model_fdi.NL),
                ("lda_learned", f32 * lda_detector.NL), ("out", Out), ("est", C.c_void_p)]  # fmt: skip


class Est(C.Structure):
    """The fault estimator's state (idm_fe_t), the caller's: attached to a monitor when it is enabled."""

    _fields_ = [("st", f32 * FE.NF), ("ist", u32 * FE.NI), ("learned", f32 * FE.NL)]


class Live(C.Structure):
    """The live values the OBD handler reads (idm_live_f_t, idm_live_i_t), as ``idm_mon_live`` computes them."""

    _fields_ = [("lf", f32 * live.NLF), ("li", u32 * live.NLI)]


def mi_of(st: State) -> np.void:
    """The C monitor's own integers as one record of ``MI_C`` (a view of the struct: fields by MON_I name)."""
    return np.frombuffer(st.mi, dtype=MI_C)[0]


def mi_bytes(si_mon: np.ndarray) -> bytes:
    """The Python monitor's MON_I entries as the C struct's bytes (``MI_C``; the u32 entries as their low 32
    bits)."""
    rec = np.zeros(1, dtype=MI_C)
    for e in M.MON_I.entries:
        v = int(si_mon[e.offset])
        rec[e.name] = v & 0xFFFFFFFF if MI_C[e.name] == np.dtype("<u4") else v
    return rec.tobytes()


def sample(dll: C.CDLL, st: State) -> tuple[int, float, float, float]:
    """The last call's tick and sample as the C monitor derives them (``idm_mon_sample``; -1 and NaN when the call
    handed the detectors no sample)."""
    fn = dll.idm_mon_sample
    fn.restype, fn.argtypes = None, [C.c_void_p] * 5
    t, y = C.c_int32(), (f32 * 3)()
    fn(C.byref(st), C.byref(t), C.byref(y, 0), C.byref(y, 4), C.byref(y, 8))
    return int(t.value), float(y[0]), float(y[1]), float(y[2])


def live_of(dll: C.CDLL, st: State, cal: Cal) -> Live:
    """The C monitor's live values as of its last call (``idm_mon_live``)."""
    fn = dll.idm_mon_live
    fn.restype, fn.argtypes = None, [C.c_void_p] * 4
    lv = Live()
    fn(C.byref(st), C.byref(cal), C.addressof(lv) + Live.lf.offset, C.addressof(lv) + Live.li.offset)
    return lv


_OWN_I = (M.MC_SENSOR_ID, M.MC_STATUS_ID, M.MC_SRC_VALVE, M.MC_SRC_PRESSURE, M.MC_KEEP_LEARNED, M.MC_REPORT_MS,
          M.MC_STALE_MS, M.MC_EST)  # fmt: skip


class Cal(C.Structure):
    _fields_ = [*((n, C.c_void_p) for n in DEFAULT_CALS),
                *((n, C.c_int32) for n in ("sensor_id", "status_id", "src_valve", "src_pressure", "keep_learned",
                                           "report_ms", "stale_ms", "estimator")),
                ("mid_tid", C.c_int32 * (2 * dtc.N_MON)), ("warmup_rise_raw", C.c_int32),
                ("warmup_min_raw", C.c_int32), ("lim", C.c_int32 * (2 * dtc.N_MON)), ("row", C.c_int32 * dtc.N_MON),
                *((n, f32) for n in M.MON_CF.names())]  # fmt: skip


def own_cal(core: M.MonitorCore) -> tuple[list[int], list[float]]:
    """The monitor's own calibration in the C struct's member order: its integers (IDs, sources, intervals, the
    estimator's switch, mode 06 MID/TID, the warm-up rule, the mode 06 limits and rows) and its floats (the mode 06
    gains)."""
    ci, cf, o = core.ci, core.cf, M.CI_MON
    ints = [int(ci[o + k]) for k in _OWN_I] + [int(x) for x in ci[o + M.MC_MID0:o + M.MC_WARMUP_RISE]]
    ints += [int(ci[o + M.MC_WARMUP_RISE]), int(ci[o + M.MC_WARMUP_MIN])]
    ints += [int(x) for x in ci[o + M.MC_LIM0:o + M.NMCI]]  # the limits, then the rows
    return ints, [float(x) for x in cf[M.CF_MON:M.CF_MON + M.NMCF]]


def own_cal_bytes(core: M.MonitorCore) -> bytes:
    """``own_cal`` as little-endian int32 and float32 words (the target vector runner's record)."""
    ints, flts = own_cal(core)
    return np.array(ints, "<i4").tobytes() + np.array(flts, "<f4").tobytes()


def make_cal(dll: C.CDLL, core: M.MonitorCore) -> Cal:
    """The C monitor's calibration: the library's default block calibrations and ``core``'s own values."""
    # the input check's default calibration is the model-based one's first member, ic (firmware_c/cal_default.h)
    syms = (f"idm_{n[:-2]}_cali_default" if n.endswith("_i") else f"idm_{'mfdi' if n == 'ic' else n}_cal_default"
            for n in DEFAULT_CALS)  # fmt: skip
    blocks = (C.cast(C.addressof(C.c_uint8.in_dll(dll, s)), C.c_void_p) for s in syms)
    ints, flts = own_cal(core)
    n = len(_OWN_I)
    nd = 2 * dtc.N_MON
    mid_tid, rest = ints[n:n + nd], ints[n + nd:]
    return Cal(*blocks, *ints[:n], (C.c_int32 * nd)(*mid_tid), rest[0], rest[1],
               (C.c_int32 * nd)(*rest[2:2 + nd]), (C.c_int32 * dtc.N_MON)(*rest[2 + nd:]), *flts)  # fmt: skip


def check_abi(dll: C.CDLL) -> None:
    """The ctypes layouts must be the library's (its idm_abi_size of the monitor state and calibration)."""
    fn = dll.idm_abi_size
    fn.restype, fn.argtypes = u32, [C.c_int32]
    if C.sizeof(State) != fn(40) or C.sizeof(Cal) != fn(41):
        raise CLibraryMissing("the C port's host library does not match these layouts: rebuild it with `make cport`")


class CMonitor:
    """One C monitor (its state and calibration) on a loaded library, calibrated like ``core``."""

    def __init__(self, dll: C.CDLL, core: M.MonitorCore):
        check_abi(dll)
        self.dll, P = dll, C.c_void_p
        self._init, self._run = dll.idm_mon_init, dll.idm_mon_run_frames
        self._init.restype, self._init.argtypes = C.c_int32, [P, P]
        self._run.restype, self._run.argtypes = None, [P, P, P, P, P, P, P, u32]
        self.cal = make_cal(dll, core)
        self.st = State()
        self._init(C.byref(self.st), C.byref(self.cal))
        self.est = attach_estimator(dll, self.st, core)

    def run_frames(self, ids: np.ndarray, dlcs: np.ndarray, data: np.ndarray, now_ms: np.ndarray,
                   events: np.ndarray) -> None:
        """monitor.run_frames in C: int64 ids/dlcs/now_ms, uint8 data[n, 8], uint32 events[n] (C-contiguous)."""
        arrs = (np.ascontiguousarray(ids, np.int64), np.ascontiguousarray(dlcs, np.int64),
                np.ascontiguousarray(data, np.uint8), np.ascontiguousarray(now_ms, np.int64))  # fmt: skip
        if events.dtype != np.uint32 or not events.flags.c_contiguous or events.size != arrs[0].size:
            raise ValueError("events must be a C-contiguous uint32 array of the stream's length")
        if arrs[2].shape != (arrs[0].size, 8) or not all(a.size == arrs[0].size for a in (arrs[1], arrs[3])):
            raise ValueError("the stream's arrays must have one entry per call (data: 8 bytes each)")
        self._run(C.byref(self.st), C.byref(self.cal), *(a.ctypes.data for a in arrs), events.ctypes.data,
                  arrs[0].size)  # fmt: skip


def dtc_words(d: np.ndarray, g: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The Python DTC memory (dtc.DtcState's d, g, m) as the C struct's bytes, viewed as 32-bit words."""
    mon = np.zeros(dtc.N_MON, dtype=_MON_C)
    for f, k in (("value", dtc.M_VALUE), ("min", dtc.M_MIN), ("max", dtc.M_MAX), ("valid", dtc.M_VALID),
                 ("c_value", dtc.M_C_VALUE), ("c_min", dtc.M_C_MIN), ("c_max", dtc.M_C_MAX),
                 ("c_valid", dtc.M_C_VALID), ("c_fail", dtc.M_C_FAIL)):  # fmt: skip
        mon[f] = np.asarray(m)[:, k]
    head = u32view(np.concatenate([np.asarray(d).ravel(), np.asarray(g)]))
    return np.concatenate([head, mon.view(np.uint32)])


def attach_estimator(dll: C.CDLL, st: State, core: M.MonitorCore, always: bool = False) -> Est | None:
    """An estimator state for the C monitor, attached when ``core`` has the estimator enabled or ``always`` (else
    None: the C monitor then has none, as a target without it). Attached while the calibration has it off, the C
    monitor leaves it as reset (so does the Python core): a replay whose calibration switches it on later."""
    if not core.estimator_enabled and not always:
        return None
    fn = dll.idm_mon_attach_estimator
    fn.restype, fn.argtypes = None, [C.c_void_p, C.c_void_p]
    est = Est()
    fn(C.byref(st), C.byref(est))
    return est


def u32view(arr: np.ndarray) -> np.ndarray:
    """The Python int64 (or float32) state as the 32-bit words a C struct holds."""
    if arr.dtype == np.float32:
        return arr.view(np.uint32).copy()
    return (np.asarray(arr, dtype=np.int64) & 0xFFFFFFFF).astype(np.uint32)


def _w(arr) -> np.ndarray:
    return np.frombuffer(bytes(arr), dtype=np.uint32)


def differences(st: State, core: M.MonitorCore, dll: C.CDLL | None = None, cal: Cal | None = None,
                est: Est | None = None) -> list[str]:
    """The blocks where the C state differs from the Python core's arrays, bit for bit (empty: identical); with
    ``dll`` and ``cal`` the live values too (the C monitor computes them on request: ``live_of``), the fault
    estimator's state too when ``est`` (the C monitor's attached one) is given."""
    si, mem = core.si, core.dtc
    pairs = {
        "mon (int)": (np.frombuffer(bytes(st.mi), np.uint8),
                      np.frombuffer(mi_bytes(si[M.SI_MON:M.SI_MON + M.NMI]), np.uint8)),
        "sup": (_w(st.sup), u32view(core.sup)), "ic": (_w(st.ic), u32view(core.ic)),
        "m_st": (_w(st.m_st), u32view(core.m_st)), "m_ist": (_w(st.m_ist), u32view(core.m_ist)),
        "l_sf": (_w(st.l_sf), u32view(core.l_sf)), "l_si": (_w(st.l_si), u32view(core.l_si)),
        "dtc": (_w(st.dtc), dtc_words(mem.d, mem.g, mem.m)),
        "learned": (_w(st.learned), u32view(core.learned)),
        "lda_learned": (_w(st.lda_learned), u32view(core.lda_learned)),
    }  # fmt: skip
    if dll is not None and cal is not None:
        lv = live_of(dll, st, cal)
        pairs["live f"] = (_w(lv.lf), u32view(np.asarray(core.lf, dtype=np.float32)))
        pairs["live i"] = (_w(lv.li), u32view(core.li))
    if est is not None:
        pairs["e_st"] = (_w(est.st), u32view(core.e_st))
        pairs["e_ist"] = (_w(est.ist), u32view(core.e_ist))
        pairs["e_learned"] = (_w(est.learned), u32view(core.e_learned))
    bad = [k for k, (a, b) in pairs.items() if not np.array_equal(a, b)]
    o, out = st.out, core.out
    idx = {"kind": M.O_KIND, "verdict": M.O_VERDICT, "model_bits": M.O_MODEL_BITS,
           "lda_bits": M.O_LDA_BITS, "dec_bits": M.O_DEC_BITS, "valve": M.O_VALVE, "pressure": M.O_PRESSURE,
           "valve_low": M.O_VALVE_LOW, "valve_suspended": M.O_VALVE_SUSP, "events": M.O_EVENTS,
           "est_bits": M.O_EST_BITS}  # fmt: skip
    bad += [f"out.{k}" for k, i in idx.items() if getattr(o, k) != int(out[i])]
    if dll is not None:  # the tick and the sample, as idm_mon_sample derives them
        tick, *ys = sample(dll, st)
        bad += ["out.tick"] if tick != int(out[M.O_TICK]) else []
        bad += [f"out.{k}" for k, i, y in zip(("y1", "y2", "theta"), (M.O_Y1, M.O_Y2, M.O_THETA), ys, strict=True)
                if np.float32(y).view(np.uint32) != np.float32(out[i]).view(np.uint32)]  # fmt: skip
    return bad
