"""ctypes binding of the C monitor step (firmware_c/monitor.h) beside tests/cport/cbind.py: the state and
calibration structs as ctypes structures (every block as its 32-bit words), the calibration filled from a
``monitor.MonitorCore``'s arrays, and the C state laid beside the Python core's packed arrays for comparison."""

from __future__ import annotations

import ctypes as C

import numpy as np
from idlemon.firmware.core import dtc, input_check, lda_detector, live, model_fdi
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core import supervision as SV

from .cbind import u32view
from .obd_bind import dtc_words

u32, f32, f64 = C.c_uint32, C.c_float, C.c_double
DTC_WORDS = dtc.N_DTC * dtc.D_N + dtc.G_N + dtc.N_MON * dtc.M_N


class Out(C.Structure):
    _fields_ = [("kind", C.c_int32), ("verdict", C.c_int32), ("tick", C.c_int32), ("y1", f64), ("y2", f64),
                ("theta", f64), *((n, C.c_int32) for n in ("model_bits", "lda_bits", "dec_bits", "valve", "pressure",
                                                          "valve_low", "valve_suspended", "events"))]  # fmt: skip


class State(C.Structure):
    _fields_ = [("mi", u32 * M.NMI), ("mf", f64 * M.NMF), ("sup", u32 * SV.NS), ("ic", u32 * input_check.NI),
                ("m_st", f32 * model_fdi.NF), ("m_ist", u32 * model_fdi.NI), ("l_sf", f32 * lda_detector.NF),
                ("l_si", u32 * lda_detector.NI), ("dtc", u32 * DTC_WORDS), ("learned", f32 * model_fdi.NL),
                ("lda_learned", f32 * lda_detector.NL), ("learned_now", f32 * model_fdi.NL),
                ("lda_learned_now", f32 * lda_detector.NL), ("dtc_ev", u32 * dtc.N_DTC), ("lf", f32 * live.NLF),
                ("li", u32 * live.NLI), ("out", Out)]  # fmt: skip


class Cal(C.Structure):
    _fields_ = [*((n, C.c_void_p) for n in ("frames", "sup", "ic", "mfdi", "lda", "dtc")),
                *((n, C.c_int32) for n in ("sensor_id", "status_id", "src_valve", "src_pressure", "keep_learned",
                                           "report_ms", "stale_ms")),
                ("mid_tid", C.c_int32 * (2 * dtc.N_DTC)), ("warmup_rise_c", f64), ("warmup_min_c", f64),
                ("lim", f64 * (2 * dtc.N_DTC))]  # fmt: skip


class Mon:
    """The C monitor on a loaded ``cbind.Lib``: one state, the calibration of ``core`` (a float32 MonitorCore
    built with the C port's default block calibrations)."""

    def __init__(self, clib, core: M.MonitorCore):
        self.clib = clib
        d = clib.dll
        self.init, self.step = d.idm_mon_init, d.idm_mon_step
        self.tick, self.poll = d.idm_mon_tick, d.idm_mon_poll_clear
        P = C.c_void_p
        self.init.restype, self.init.argtypes = None, [P, P]
        self.step.restype, self.step.argtypes = u32, [P, P, u32, u32, C.POINTER(C.c_uint8), u32]
        self.tick.restype, self.tick.argtypes = u32, [P, P, u32]
        self.poll.restype, self.poll.argtypes = u32, [P, P]
        assert C.sizeof(State) == clib.abi_size(40) and C.sizeof(Cal) == clib.abi_size(41)
        ci, cd = core.ci, core.cd
        o, od = M.CI_MON, M.CD_MON
        self.cal = Cal(clib.frames_cal_default, clib.sup_cal_default, clib.ic_cal_default, clib.mfdi_cal_default,
                       clib.lda_cal_default, clib.dtc_cal_default,
                       *(int(ci[o + k]) for k in (M.MC_SENSOR_ID, M.MC_STATUS_ID, M.MC_SRC_VALVE, M.MC_SRC_PRESSURE,
                                                  M.MC_KEEP_LEARNED, M.MC_REPORT_MS, M.MC_STALE_MS)),
                       (C.c_int32 * (2 * dtc.N_DTC))(*(int(x) for x in ci[o + M.MC_MID0: o + M.NMCI])),
                       float(cd[od + M.MD_WARMUP_RISE]), float(cd[od + M.MD_WARMUP_MIN]),
                       (f64 * (2 * dtc.N_DTC))(*(float(x) for x in cd[od + M.MD_LIM0: od + M.NMCD])))  # fmt: skip
        self.st = State()
        self.buf = (C.c_uint8 * 8)()
        self.init(C.byref(self.st), C.byref(self.cal))

    def on_frame(self, frame_id: int, data: bytes, now_ms: int) -> int:
        n = len(data)
        C.memmove(self.buf, bytes(data[:8]).ljust(8, b"\0"), 8)
        return int(self.step(C.byref(self.st), C.byref(self.cal), frame_id & 0xFFFFFFFF, n, self.buf,
                             now_ms & 0xFFFFFFFF))  # fmt: skip

    def on_tick(self, now_ms: int) -> int:
        return int(self.tick(C.byref(self.st), C.byref(self.cal), now_ms & 0xFFFFFFFF))

    def poll_clear(self) -> int:
        return int(self.poll(C.byref(self.st), C.byref(self.cal)))


def _w(arr) -> np.ndarray:
    return np.frombuffer(bytes(arr), dtype=np.uint32)


def _f64bits(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).view(np.uint64)


def differences(c: Mon, core: M.MonitorCore) -> list[str]:
    """The blocks where the C state differs from the Python core's arrays, bit for bit (empty: identical)."""
    st, si = c.st, core.si
    pairs = {
        "mon (int)": (_w(st.mi), u32view(si[M.SI_MON:M.SI_MON + M.NMI])),
        "mon (float)": (_f64bits(np.frombuffer(bytes(st.mf), np.float64)), _f64bits(core.sd)),
        "sup": (_w(st.sup), u32view(core.sup)), "ic": (_w(st.ic), u32view(core.ic)),
        "m_st": (_w(st.m_st), u32view(core.m_st)), "m_ist": (_w(st.m_ist), u32view(core.m_ist)),
        "l_sf": (_w(st.l_sf), u32view(core.l_sf)), "l_si": (_w(st.l_si), u32view(core.l_si)),
        "dtc": (_w(st.dtc), dtc_words(core.dtc)),
        "learned": (_w(st.learned), u32view(core.learned)),
        "lda_learned": (_w(st.lda_learned), u32view(core.lda_learned)),
        "live f": (_w(st.lf), u32view(np.asarray(core.lf, dtype=np.float32))),
        "live i": (_w(st.li), u32view(core.li)),
    }  # fmt: skip
    bad = [k for k, (a, b) in pairs.items() if not np.array_equal(a, b)]
    o, out = st.out, core.out
    ints = ("kind", "verdict", "tick", "model_bits", "lda_bits", "dec_bits", "valve", "pressure", "valve_low",
            "valve_suspended", "events")  # fmt: skip
    idx = {"kind": M.O_KIND, "verdict": M.O_VERDICT, "tick": M.O_TICK, "model_bits": M.O_MODEL_BITS,
           "lda_bits": M.O_LDA_BITS, "dec_bits": M.O_DEC_BITS, "valve": M.O_VALVE, "pressure": M.O_PRESSURE,
           "valve_low": M.O_VALVE_LOW, "valve_suspended": M.O_VALVE_SUSP, "events": M.O_EVENTS}  # fmt: skip
    bad += [f"out.{k}" for k in ints if getattr(o, k) != int(out[idx[k]])]
    for k, i in (("y1", M.O_Y1), ("y2", M.O_Y2), ("theta", M.O_THETA)):
        if _f64bits(getattr(o, k)) != _f64bits(out[i]):
            bad.append(f"out.{k}")
    return bad
