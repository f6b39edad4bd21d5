"""The C fixed-point monitor (firmware_c/fixed/monitor_q.h, integer only) behind the host layer.

``CQMonitorCore`` offers the interface of ``monitor_q.MonitorQCore`` that ``MonitorEcu`` and the tests use
(``step``, ``on_time``, ``poll_clear``, ``out`` in the ``monitor.O_*`` layout as float64, the blocks' states by
name, ``dtc``, ``learned``, ``live_arrays``) over one C state (``idq_mon_t``, a byte buffer laid out as the
library says: ``idq_mon_layout``). The frames, ticks and clears go to the C code, and so do the DTC memory's NVM
image (``dtc_image``, ``load_dtc_image``: the float port's image code, compiled integer-only). The fixed-point
build has no OBD handler of its own (the float port's formats live values in float): ``obd_request`` answers with
the Python handler on the C memory's image, and a request that changes the memory (a clear) writes it back.

The calibration is the Python fixed-point core's (``MonitorQCore``: the table and the LDA calibration file the
host gives), handed to the C code as its int32 arrays; the frame codec's, supervision's and the DTC memory's
come from the library (generated from the same table, firmware_c/fixed/qcal_default.c).

The host library is the build with the fault estimator (IDQ_WITH_ESTIMATOR): its state (``idq_mon_est_t``, the
words of monitor_q.SE) is an int32 array here, attached to the C monitor; it runs while ``estimator_enabled``."""

from __future__ import annotations

import ctypes as C

import numpy as np
from idlemon.firmware.core import dtc, live, obd_service, uds_service
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core.fixed import monitor_q as Q
from idlemon.firmware.host.c_fixed import FixedLib

P = C.c_void_p
_I = C.c_int32
_U = C.c_uint32
_FIELDS = ("mi", "sup", "ic", "m_q", "m_ist", "l_q", "l_si", "dtc", "learned", "lda_learned", "out")
# the C output struct: int32 tick; int8 kind, verdict; uint8 bits ... (monitor.O_*); the accepted sample's raw
# values are the monitor's own (mi map_raw, rpm_raw, iac_raw)
_OUT_U8 = ((M.O_MODEL_BITS, 2), (M.O_LDA_BITS, 3), (M.O_DEC_BITS, 4), (M.O_VALVE, 5), (M.O_PRESSURE, 6),
           (M.O_VALVE_LOW, 7), (M.O_VALVE_SUSP, 8), (M.O_EVENTS, 9), (M.O_EST_BITS, 10))  # fmt: skip
_OUT_SIZE = 16
_PROTOS = {
    "idq_mon_layout": (None, [P]),
    "idq_mon_init": (None, [P, P]),
    "idq_mon_step": (_U, [P, P, _U, _U, P, _U]),
    "idq_mon_tick": (_U, [P, P, _U]),
    "idq_mon_poll_clear": (_U, [P, P]),
    "idq_mon_live": (None, [P, P, P, P, P]),
    "idq_mon_run_frames": (None, [P, P, P, P, P, P, P, _I]),
    "idm_dtc_to_image": (None, [P, P, P]),
    "idm_dtc_from_image": (_I, [P, P, _U, P]),
    "idq_mon_load_cleared": (None, [P, P, P, _U]),
    "idq_mon_attach_estimator": (None, [P, P]),
}


class CQDtcSnapshot(dtc.DtcState):
    """The C DTC memory at one moment, as the Python memory object, with the C image it was decoded from."""

    __slots__ = ("image",)


class _Cal(C.Structure):
    _fields_ = [(n, P) for n in ("frames", "sup", "dtc", "mqc", "lqc", "mon", "eqc", "emon")]


class CQMonitorCore:
    """One C fixed-point monitor with MonitorQCore's host-facing interface."""

    dtype = np.int64

    def __init__(self, lda_cal_array: np.ndarray | None = None, lda_cal_i: np.ndarray | None = None,
                 dll: FixedLib | None = None):  # fmt: skip
        """``lda_cal_array``, ``lda_cal_i``: the data-driven detector's constants (None: the shipped file's).
        Raises ``c_core.CLibraryMissing`` naming `make cport` when the library is not built, ConfigError as
        MonitorQCore for a calibration the fixed-point core cannot run."""
        self.dll = lib = dll if dll is not None else FixedLib()
        for name, (res, args) in _PROTOS.items():
            fn = getattr(lib.dll, name)
            fn.restype, fn.argtypes = res, args
        self._fn = {name: getattr(lib.dll, name) for name in _PROTOS}
        self._ref = ref = Q.MonitorQCore(lda_cal_array, lda_cal_i=lda_cal_i)
        self.dtc_cal, self.sup_cal = ref.dtc_cal, ref.sup_cal
        self.m_cal, self.l_cal, self.e_st, self.e_cal = ref.m_cal, ref.l_cal, ref.e_st, ref.e_cal
        lay = np.zeros(13, dtype=np.int32)
        self._fn["idq_mon_layout"](lay.ctypes.data)
        self._size = int(lay[0])
        self._off = dict(zip(_FIELDS, (int(x) for x in lay[1:12]), strict=True))
        self._dtc_size = int(lay[12])
        self._st = np.zeros((self._size + 7) // 8, dtype=np.int64)  # 8-byte aligned
        self._raw = self._st.view(np.uint8)
        self._pst = self._st.ctypes.data
        # the calibration: the Python fixed-point core's int32 arrays, the library's codec / supervision / DTC
        ci = ref.ci
        self._mqc = np.ascontiguousarray(ref.m_qc, dtype=np.int32)
        self._lqc = np.ascontiguousarray(ref.l_qc, dtype=np.int32)
        self._mon = np.ascontiguousarray(np.concatenate([ci[Q.CI_MON:Q.CI_MON + M.NMCI],
                                                         ci[Q.CI_MONQ:Q.CI_MONQ + Q.NMQ]]), dtype=np.int32)
        self._eqc = np.ascontiguousarray(ref.e_qc, dtype=np.int32)
        self._emon = np.ascontiguousarray(Q.CE.view(ref.ce, "mon_qe"), dtype=np.int32)
        self._est = np.zeros(Q.NSE, dtype=np.int32)  # idq_mon_est_t: monitor_q.SE's words
        addr = (lambda name: C.addressof(C.c_uint8.in_dll(lib.dll, name)))  # noqa: E731
        self._dtc_cal_c = addr("idq_dtc_cal_default")
        self._cal = _Cal(addr("idq_frames_cal_default"), addr("idq_sup_cal_default"), self._dtc_cal_c,
                         self._mqc.ctypes.data, self._lqc.ctypes.data, self._mon.ctypes.data,
                         self._eqc.ctypes.data, self._emon.ctypes.data)  # fmt: skip
        self._pcal = C.addressof(self._cal)
        self._fn["idq_mon_init"](self._pst, self._pcal)
        self._fn["idq_mon_attach_estimator"](self._pst, self._est.ctypes.data)
        self.e_q = Q.SE.view(self._est, "e_q")
        self.e_ist = Q.SE.view(self._est, "e_ist")
        self.e_learned_q = Q.SE.view(self._est, "e_learned")
        self.e_qc = ref.e_qc
        # the blocks by name: views of the C state's words
        self._mi = self._words("mi", M.NMI)
        self.sup = self._words("sup", len(ref.sup))
        self.ic = self._words("ic", len(ref.ic))
        self.m_q = self._words("m_q", Q.NQ)
        self.m_ist = self._words("m_ist", len(ref.m_ist))
        self.l_q = self._words("l_q", Q.NQL)
        self.l_si = self._words("l_si", len(ref.l_si))
        self.learned_q = self._words("learned", len(ref.learned_q))
        self.lda_learned_q = self._words("lda_learned", len(ref.lda_learned_q))
        self._pdtc = self._pst + self._off["dtc"]
        self._cout = self._raw[self._off["out"]:self._off["out"] + _OUT_SIZE]
        self._cout_i = self._cout[:4].view(np.int32)
        self.m_st = np.zeros(len(ref.m_st))
        self.l_sf = np.zeros(len(ref.l_sf))
        self.out = np.zeros(M.NOUT, dtype=np.float64)
        self.view = M.OutView(self.out)
        self._buf = np.zeros(8, dtype=np.uint8)
        self._img = np.zeros(dtc.image_size(self.dtc_cal), dtype=np.uint8)
        self._li = (C.c_int32 * live.NLI)()
        self.li = np.frombuffer(self._li, dtype=np.int32)
        self.lf = live.make(np.float64)[0]
        self._stale = (C.c_bool * 2)()
        self._obd_ci, self._obd_cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
        self._req = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        self._ans = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        self._sync_out()

    def set_ci(self, ci: np.ndarray) -> None:
        """Another integer calibration (a monitor_q ``ci`` array, e.g. a vector file's) for the next calls: the
        detectors' and the monitor's words copied into the arrays the C calibration points at (the frame codec's,
        supervision's and the DTC memory's stay the library's: ValueError if ``ci`` differs there)."""
        ci = np.asarray(ci, dtype=np.int64)
        for name in ("sup_cal", "dtc_c", "dtc_mon"):
            if not np.array_equal(Q.CI.view(ci, name), Q.CI.view(self._ref.ci, name)):
                raise ValueError(f"the C fixed-point monitor's {name} is its library's: it cannot take another")
        self._mqc[:] = Q.CI.view(ci, "m_qc")
        self._lqc[:] = Q.CI.view(ci, "l_qc")
        self._mon[:M.NMCI] = ci[Q.CI_MON:Q.CI_MON + M.NMCI]
        self._mon[M.NMCI:] = Q.CI.view(ci, "mon_q")

    def set_ce(self, ce: np.ndarray) -> None:
        """Another estimator calibration (a monitor_q ``ce`` array) for the next calls."""
        ce = np.asarray(ce, dtype=np.int64)
        self._eqc[:] = Q.CE.view(ce, "e_qc")
        self._emon[:] = Q.CE.view(ce, "mon_qe")

    @property
    def estimator_enabled(self) -> bool:
        """The fault estimator runs (the calibration's monitor.estimator_enabled; set it before the first frame)."""
        return bool(self._mon[M.MC_EST])

    @estimator_enabled.setter
    def estimator_enabled(self, on: bool) -> None:
        self._ref.estimator_enabled = on
        self._mon[M.MC_EST] = int(bool(on))

    def load_estimator_learned(self, values: np.ndarray) -> None:
        """The estimator's learned values from the host's image (engineering units), before the first frame."""
        self.e_learned_q[:] = Q.e_learned_to_q(values)

    @property
    def e_learned(self) -> np.ndarray:
        return self.e_learned_q.astype(np.int64) * Q.E_LEARNED_LSB

    def _words(self, field: str, n: int) -> np.ndarray:
        o = self._off[field]
        return self._raw[o:o + 4 * n].view(np.int32)

    def warm_copy(self) -> CQMonitorCore:
        """A throwaway core of the same configuration (the host's warm-up)."""
        c = CQMonitorCore(dll=self.dll)
        c.estimator_enabled = self.estimator_enabled
        return c

    # ---- NVM: the C code writes and reads the images ----
    def dtc_image(self) -> bytes:
        self._fn["idm_dtc_to_image"](self._pdtc, self._dtc_cal_c, self._img.ctypes.data)
        return self._img.tobytes()

    def load_dtc_image(self, data: bytes) -> tuple[dtc.DtcState, int]:
        """An NVM image into the C memory (checked; a fresh memory when rejected): (the memory, dtc.IMG_*)."""
        buf = np.frombuffer(bytes(data) or b"\0", dtype=np.uint8).copy()
        status = int(self._fn["idm_dtc_from_image"](self._pdtc, buf.ctypes.data, len(data), self._dtc_cal_c))
        return self.dtc, status

    def load_learned(self, values: np.ndarray) -> None:
        self.learned_q[:] = Q.learned_to_q(values)

    @property
    def learned(self) -> np.ndarray:
        return self.learned_q.astype(np.int64) * Q.LEARNED_LSB

    @property
    def dtc(self) -> CQDtcSnapshot:
        """The C DTC memory now, decoded from its own image (a snapshot carrying that image: the NVM file's)."""
        img = self.dtc_image()
        st, status = dtc.from_image(img, self.dtc_cal)
        if status != dtc.IMG_OK:
            raise RuntimeError(f"the C core's DTC image does not decode ({dtc.IMG_STATUS_NAMES[status]})")
        snap = CQDtcSnapshot(self.dtc_cal)
        snap.d[:], snap.g[:], snap.m[:] = st.d, st.g, st.m
        snap.image = img
        return snap

    # ---- calls ----
    def _sync_out(self) -> None:
        o, ci = self.out, self._cout
        tick = int(self._cout_i[0])
        o[M.O_KIND] = int(ci[4:5].view(np.int8)[0])
        o[M.O_VERDICT] = int(ci[5:6].view(np.int8)[0])
        o[M.O_TICK] = tick
        for i, k in _OUT_U8:
            o[i] = int(ci[4 + k])
        if tick >= 0:
            y1, y2, th = (int(self._mi[k]) for k in (M.MI_MAP_RAW, M.MI_RPM_RAW, M.MI_IAC_RAW))
            o[M.O_Y1], o[M.O_Y2], o[M.O_THETA] = y1 * M._MAP_F, y2 * M._SPEED_F, th * M._IAC_F
        else:
            o[M.O_Y1] = o[M.O_Y2] = o[M.O_THETA] = np.nan

    def step(self, frame_id: int, data, now_ms: int) -> int:
        n = len(data)
        k = min(n, 8)
        self._buf[:k] = np.frombuffer(bytes(data[:k]), dtype=np.uint8)
        ev = int(self._fn["idq_mon_step"](self._pst, self._pcal, frame_id & 0xFFFFFFFF, n, self._buf.ctypes.data,
                                          now_ms & 0xFFFFFFFF))  # fmt: skip
        self._sync_out()
        return ev

    def status_check(self, data) -> int:
        return self._ref.status_check(data)

    def on_status(self, now_ms: int, data: bytes) -> int:
        return self.step(self._ref.ci[M._C_TID], data, now_ms)

    def on_time(self, now_ms: int) -> int:
        ev = int(self._fn["idq_mon_tick"](self._pst, self._pcal, now_ms & 0xFFFFFFFF))
        self._sync_out()
        return ev

    def poll_clear(self) -> int:
        return int(self._fn["idq_mon_poll_clear"](self._pst, self._pcal))

    def run_frames(self, ids, dlcs, data, now_ms) -> np.ndarray:
        """A recorded frame stream through idq_mon_run_frames (a negative id is a tick); the events per call."""
        ids32 = np.ascontiguousarray(ids, dtype=np.int32)
        dl = np.ascontiguousarray(dlcs, dtype=np.int32)
        d8 = np.ascontiguousarray(data, dtype=np.uint8)
        t = np.ascontiguousarray(np.asarray(now_ms, dtype=np.int64) & 0xFFFFFFFF, dtype=np.uint32)
        ev = np.zeros(len(ids32), dtype=np.uint32)
        self._fn["idq_mon_run_frames"](self._pst, self._pcal, ids32.ctypes.data, dl.ctypes.data, d8.ctypes.data,
                                       t.ctypes.data, ev.ctypes.data, len(ids32))  # fmt: skip
        self._sync_out()
        return ev.astype(np.int64)

    def sync_floats(self) -> None:
        """The float mirrors ``m_st`` / ``l_sf`` of the C Q states (the recording's telemetry)."""
        self.m_st[:] = Q.float_model_state(self.m_q, self._ref.m_qc, self._mi)
        self.l_sf[:Q.NQL] = self.l_q * self._ref._l_lsb
        if self.estimator_enabled:
            self.e_st[:] = np.nan_to_num(Q.EQ.to_float(self.e_q.astype(np.int64), self._ref.e_qc))

    # ---- live values and the OBD handler ----
    def live_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The live arrays (float64, int32): the integers from idq_mon_live, the floats from the C state's raw
        values as the Python core makes them."""
        self._fn["idq_mon_live"](self._pst, self._pcal, C.addressof(self._li), C.addressof(self._stale),
                                 C.addressof(self._stale) + 1)  # fmt: skip
        si = self._ref.si  # the reference's arrays as scratch: the monitor's raw values copied in
        si[:M.NMI] = self._mi.astype(np.int64) & np.where(_U32_ENTRIES, 0xFFFFFFFF, -1)
        Q.live_floats(si, self._ref.ci, self.lf)
        return self.lf, self.li

    def obd_request(self, request: bytes, functional: bool) -> tuple[bytes | None, bool]:
        """One diagnostic request through the Python dispatcher on the C memory's image; a change written back."""
        n = len(request)
        if n > self._req.size:
            return None, False
        lf, li = self.live_arrays()
        st = self.dtc
        self._req[:n] = np.frombuffer(bytes(request), dtype=np.uint8)
        before = st.generation
        k = uds_service.handle_k(self._req, n, bool(functional), st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li,
                                 self._obd_ci, self._obd_cb, self._ans)  # fmt: skip
        changed = st.generation != before
        if changed:  # a clear: the C memory becomes the cleared copy, its clear count moved
            img = np.frombuffer(dtc.to_image(st), dtype=np.uint8).copy()
            self._fn["idq_mon_load_cleared"](self._pst, self._pcal, img.ctypes.data, img.size)
        return (self._ans[:k].tobytes() if k else None), changed

    # ---- state by name (the C monitor's own integers) ----
    cycle_open = property(lambda self: bool(self._mi[M.MI_CYCLE_OPEN]))
    op_cycle = property(lambda self: int(self._mi[M.MI_OP_CYCLE]))
    frozen = property(lambda self: bool(self._mi[M.MI_FROZEN]))
    alarms = property(lambda self: int(self._mi[M.MI_ALARMS]))
    n_status = property(lambda self: int(self._mi[M.MI_N_STATUS]))
    n_status_bad = property(lambda self: int(self._mi[M.MI_N_STATUS_BAD]))
    n_unknown = property(lambda self: int(self._mi[M.MI_N_UNKNOWN]))
    last_now_ms = property(lambda self: int(self._mi[M.MI_LAST_NOW_MS]) & 0xFFFFFFFF)
    learned_gen = property(lambda self: int(self._mi[M.MI_LEARNED_GEN]))
    mode06_saturated = property(lambda self: int(self._mi[M.MI_MODE06_SAT]))
    mode06_refused = property(lambda self: int(self._mi[M.MI_MODE06_REF]))

    def live_values(self) -> obd_service.Live:
        lf, li = self.live_arrays()
        return M.live_from_arrays(lf, li)


# the MON_I entries that are uint32 (their C words' bits read unsigned)
_U32_ENTRIES = np.array([e.ctype == "u32" for e in M.MON_I.entries])
