"""The C port's monitor (firmware_c/monitor.h) behind the host layer: what ``MonitorEcu`` calls on a core, in C.

``CMonitorCore`` offers the part of ``monitor.MonitorCore``'s interface the host uses (``step``, ``on_time``,
``poll_clear``, ``out`` in the ``monitor.O_*`` layout, the blocks' states by name, ``dtc``, ``learned``,
``live_arrays``) over one C monitor state (``c_core.State``), plus what a C core does that the Python one leaves to
Python code: the OBD request through the C handler (``obd_request``: the diagnostic dispatcher
``idm_uds_handle``, J1979 and OBD on UDS as the calibration selects) and the DTC memory's NVM image written and
read by the C code (``dtc_image``, ``load_dtc_image``).

State access goes through numpy views of the C struct's fields (``c_core.State``; no copy): the detectors'
float32 states as float32, the integer blocks as int32 (the C words, signed), so the recording's jitted telemetry
reads the C state itself. ``dtc`` is a snapshot: the Python ``DtcState`` decoded from the C memory's own image
(status bytes, codes, freeze frames, the generation), taken when the host asks (on a DTC event, for a status),
carrying that image (``CDtcSnapshot.image``: the bytes the NVM file gets).

The calibration is the library's (generated from the calibration table into firmware_c/cal_default.c, so the
same values as the float32 Python core's); the data-driven detector's constants are the shipped calibration
file's, and a host that asks for another one is refused (``ConfigError``): rebuild the C calibration instead.
"""

from __future__ import annotations

import ctypes as C

import numpy as np
from idlemon.firmware.core import dtc
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.monitor import OutView
from idlemon.firmware.host import c_core, lda_cal

P = C.c_void_p
u8p = C.POINTER(C.c_uint8)
_OBD_ARGS = [u8p, C.c_uint32, C.c_bool, P, P, P, P, P, u8p, C.c_uint32]
# the C output struct's fields in the monitor.O_* array (the host reads that array, as for the Python core); the
# tick and the sample come from idm_mon_sample
_OUT_INT = (("kind", M.O_KIND), ("verdict", M.O_VERDICT), ("model_bits", M.O_MODEL_BITS),
            ("lda_bits", M.O_LDA_BITS), ("dec_bits", M.O_DEC_BITS), ("valve", M.O_VALVE),
            ("pressure", M.O_PRESSURE), ("valve_low", M.O_VALVE_LOW), ("valve_suspended", M.O_VALVE_SUSP),
            ("events", M.O_EVENTS), ("est_bits", M.O_EST_BITS))  # fmt: skip

_DLL: C.CDLL | None = None


def library() -> C.CDLL:
    """The C port's host library, loaded once (``c_core.CLibraryMissing`` naming `make cport` when not built)."""
    global _DLL
    if _DLL is None:
        dll = c_core.load()
        c_core.check_abi(dll)
        _DLL = dll
    return _DLL


class CDtcSnapshot(dtc.DtcState):
    """The C DTC memory at one moment, as the Python memory object, with the C image it was decoded from."""

    __slots__ = ("image",)


def _view(field, dtype) -> np.ndarray:
    return np.frombuffer(field, dtype=dtype)


class CMonitorCore:
    """One C monitor (state, calibration, the OBD handler's buffers) with MonitorCore's host-facing interface."""

    dtype = np.float32

    def __init__(self, lda_cal_array: np.ndarray | None = None, dll: C.CDLL | None = None,
                 lda_cal_i: np.ndarray | None = None):
        """``lda_cal_array``, ``lda_cal_i``: the data-driven detector's float and integer constants the host wants
        (None: the shipped file's); only the library's own are possible (ConfigError otherwise). Raises
        ``c_core.CLibraryMissing``."""
        self.dll = dll = dll if dll is not None else library()
        shipped = lda_cal.load_array(dtype=np.float32)
        shipped_i = lda_cal.cal_int(lda_cal.load())
        if (lda_cal_array is not None and not np.array_equal(np.asarray(lda_cal_array, np.float32), shipped)) or (
                lda_cal_i is not None and not np.array_equal(np.asarray(lda_cal_i, np.int64), shipped_i)):
            raise ConfigError("lda_calibration", "the C core runs the calibration built into its library "
                              "(firmware_c/cal_default.c): regenerate it (firmware_c/gen/gen_cal.py) and rebuild "
                              "with `make cport` instead of passing another one")  # fmt: skip
        # the Python float32 core of the same calibration: the C monitor's own values (c_core.make_cal) and the
        # constant arrays the recording's telemetry reads beside the C state
        self._ref = ref = M.MonitorCore(shipped, dtype=np.float32, lda_cal_i=shipped_i)
        self.sup_cal, self.m_cal, self.l_cal = ref.sup_cal, ref.m_cal, ref.l_cal
        self.dtc_cal = ref.dtc_cal
        # the fault estimator: none attached until the host enables it (``estimator_enabled``); until then the
        # recording's estimator arrays are the reference core's idle ones (the warm-up compiles that path)
        self._est: c_core.Est | None = None
        self.e_st, self.e_ist, self.e_cal = ref.e_st, ref.e_ist, ref.e_cal
        self.e_learned = ref.e_learned
        self._step, self._tick = dll.idm_mon_step, dll.idm_mon_tick
        self._poll, self._uds = dll.idm_mon_poll_clear, dll.idm_uds_handle
        self._to_img, self._from_img = dll.idm_dtc_to_image, dll.idm_dtc_from_image
        self._step.restype, self._step.argtypes = C.c_uint32, [P, P, C.c_uint32, C.c_uint32, u8p, C.c_uint32]
        self._tick.restype, self._tick.argtypes = C.c_uint32, [P, P, C.c_uint32]
        self._poll.restype, self._poll.argtypes = C.c_uint32, [P, P]
        self._uds.restype, self._uds.argtypes = C.c_uint32, _OBD_ARGS
        self._to_img.restype, self._to_img.argtypes = None, [P, P, u8p]
        self._from_img.restype, self._from_img.argtypes = C.c_int32, [P, u8p, C.c_uint32, P]
        # the binding's monitor: its state and calibration, initialised (idm_mon_init)
        self._mon = c_core.CMonitor(dll, ref)
        self.cal, self.st = self._mon.cal, self._mon.st
        self._pst, self._pcal = C.byref(self.st), C.byref(self.cal)
        self._dtc_cal_c = C.cast(C.addressof(C.c_uint8.in_dll(dll, "idm_dtc_cal_default")), P)
        self._obd_cal_c = C.cast(C.addressof(C.c_uint8.in_dll(dll, "idm_obd_cal_default")), P)
        self._pdtc = C.addressof(self.st.dtc)
        # the live values the C handler reads: computed on request (idm_mon_live), before each OBD request
        self._live = c_core.Live()
        self._plf = C.addressof(self._live) + c_core.Live.lf.offset
        self._pli = C.addressof(self._live) + c_core.Live.li.offset
        self._live_fn = dll.idm_mon_live
        self._live_fn.restype, self._live_fn.argtypes = None, [P] * 4
        self._buf = (C.c_uint8 * 8)()
        self._img = (C.c_uint8 * dtc.image_size(self.dtc_cal))()
        self._req = (C.c_uint8 * 4095)()
        self._ans = (C.c_uint8 * 4095)()
        st = self.st
        # the blocks' states by name: views of the C struct (int blocks as the signed 32-bit words)
        self.sup, self.ic = _view(st.sup, np.int32), _view(st.ic, np.int32)
        self.m_st, self.m_ist = _view(st.m_st, np.float32), _view(st.m_ist, np.int32)
        self.l_sf, self.l_si = _view(st.l_sf, np.float32), _view(st.l_si, np.int32)
        self.learned = _view(st.learned, np.float32)
        self.lda_learned = _view(st.lda_learned, np.float32)
        self.lf, self.li = _view(self._live.lf, np.float32), _view(self._live.li, np.int32)
        self._mi = c_core.mi_of(st)  # a record view: the fields by MON_I name
        self._sample = dll.idm_mon_sample
        self._sample.restype, self._sample.argtypes = None, [P] * 5
        self._tick_c, self._ys = C.c_int32(), (C.c_float * 3)()
        self._ps = (C.byref(self._tick_c), C.byref(self._ys, 0), C.byref(self._ys, 4), C.byref(self._ys, 8))
        self.out = np.zeros(M.NOUT, dtype=np.float64)
        self.view = OutView(self.out)
        self._sync_out()

    @property
    def estimator_enabled(self) -> bool:
        """The fault estimator runs (calibration monitor.estimator_enabled and a state attached), as in C."""
        return bool(self.cal.estimator) and self._est is not None

    @estimator_enabled.setter
    def estimator_enabled(self, on: bool) -> None:
        """Switch the fault estimator on (before the first frame, as the Python core's switch): its calibration
        switch in the C monitor's calibration, and a state of this host's attached (idm_mon_attach_estimator,
        which resets it); off: the switch only (the C monitor then runs no estimator, as with none attached)."""
        self._ref.estimator_enabled = bool(on)
        self.cal.estimator = int(bool(on))
        if on and self._est is None:
            self._est = c_core.attach_estimator(self.dll, self.st, self._ref)
            self.e_st, self.e_ist = _view(self._est.st, np.float32), _view(self._est.ist, np.int32)
            self.e_learned = _view(self._est.learned, np.float32)  # the host's image restores into it

    def _set_source(self, name: str, src: int) -> None:
        if int(src) == M.SRC_EST and not self.estimator_enabled:
            raise ConfigError(f"monitor.dtc_source_{name}", "'estimator' needs monitor.estimator_enabled = 1")
        setattr(self._ref, f"src_{name}", int(src))
        setattr(self.cal, f"src_{name}", int(src))

    src_valve = property(lambda self: int(self.cal.src_valve), lambda self, v: self._set_source("valve", v),
                         doc="SRC_* of P0507 / P0506 (the C monitor's calibration)")
    src_pressure = property(lambda self: int(self.cal.src_pressure),
                            lambda self, v: self._set_source("pressure", v),
                            doc="SRC_* of P0106 (the C monitor's calibration)")

    # ---- NVM: the C code writes and reads the images ----
    def dtc_image(self) -> bytes:
        """The DTC memory's NVM image, written by the C code (idm_dtc_to_image)."""
        self._to_img(self._pdtc, self._dtc_cal_c, self._img)
        return bytes(self._img)

    def load_dtc_image(self, data: bytes) -> tuple[CDtcSnapshot, int]:
        """Load an NVM image into the C memory (idm_dtc_from_image: checked, a fresh memory when rejected), before
        the first frame; (the memory as loaded, dtc.IMG_* status)."""
        buf = (C.c_uint8 * max(1, len(data))).from_buffer_copy(bytes(data) or b"\0")
        status = int(self._from_img(self._pdtc, buf, len(data), self._dtc_cal_c))
        return self.dtc, status

    def load_learned(self, values: np.ndarray) -> None:
        """The model-based detector's learned values from the host's image, before the first frame."""
        self.learned[:] = np.asarray(values, dtype=np.float32)

    @property
    def dtc(self) -> CDtcSnapshot:
        """The C DTC memory now, decoded from its own image (a snapshot: reading it never changes the memory)."""
        img = self.dtc_image()
        st, status = dtc.from_image(img, self.dtc_cal)
        snap = CDtcSnapshot(self.dtc_cal)
        snap.d[:], snap.g[:], snap.m[:] = st.d, st.g, st.m
        snap.image = img
        if status != dtc.IMG_OK:  # cannot happen for the C code's own image: say so loudly rather than mislead
            raise RuntimeError(f"the C core's DTC image does not decode ({dtc.IMG_STATUS_NAMES[status]})")
        return snap

    # ---- calls ----
    def _sync_out(self) -> None:
        o, out = self.st.out, self.out
        for name, i in _OUT_INT:
            out[i] = getattr(o, name)
        self._sample(self._pst, *self._ps)
        out[M.O_TICK] = self._tick_c.value
        out[M.O_Y1], out[M.O_Y2], out[M.O_THETA] = self._ys

    def step(self, frame_id: int, data, now_ms: int) -> int:
        """One received frame (``data`` as received, any length) through idm_mon_step; EV_* bits; ``out``."""
        n = len(data)
        C.memmove(self._buf, bytes(data[:8]), min(n, 8))
        ev = int(self._step(self._pst, self._pcal, frame_id & 0xFFFFFFFF, n, self._buf, now_ms & 0xFFFFFFFF))
        self._sync_out()
        return ev

    def status_check(self, data) -> int:
        """E2E status | counter << 8 of EngineStatus bytes (the host's simulated clock; the frame codec)."""
        return self._ref.status_check(data)

    def on_time(self, now_ms: int) -> int:
        ev = int(self._tick(self._pst, self._pcal, now_ms & 0xFFFFFFFF))
        self._sync_out()
        return ev

    def poll_clear(self) -> int:
        return int(self._poll(self._pst, self._pcal))

    def obd_request(self, request: bytes, functional: bool) -> tuple[bytes | None, bool]:
        """One diagnostic request through the C dispatcher (idm_uds_handle) on the C memory and live values:
        (the answer or None = silence, whether the memory's generation moved: a clear)."""
        n = len(request)
        if n > len(self._req):
            return None, False  # longer than ISO-TP carries on classic CAN: never from the stacks
        C.memmove(self._req, bytes(request), n)
        self._refresh_live()
        gen = self.st.dtc[dtc.N_DTC * dtc.D_N + dtc.G_GEN]
        k = int(self._uds(self._req, n, bool(functional), self._pdtc, self._dtc_cal_c, self._plf, self._pli,
                          self._obd_cal_c, self._ans, len(self._ans)))  # fmt: skip
        changed = self.st.dtc[dtc.N_DTC * dtc.D_N + dtc.G_GEN] != gen
        return (bytes(self._ans[:k]) if k else None), changed

    # ---- state by name (the C monitor's own integers) ----
    cycle_open = property(lambda self: bool(self._mi["cycle_open"]))
    op_cycle = property(lambda self: int(self._mi["op_cycle"]))
    frozen = property(lambda self: bool(self._mi["frozen"]))
    alarms = property(lambda self: int(self._mi["alarms"]))
    n_status = property(lambda self: int(self._mi["n_status"]))
    n_status_bad = property(lambda self: int(self._mi["n_status_bad"]))
    n_unknown = property(lambda self: int(self._mi["n_unknown"]))
    last_now_ms = property(lambda self: int(self._mi["last_now_ms"]) & 0xFFFFFFFF)
    learned_gen = property(lambda self: int(self._mi["learned_gen"]))
    mode06_saturated = property(lambda self: int(self._mi["mode06_saturated"]))
    mode06_refused = property(lambda self: int(self._mi["mode06_refused"]))

    def _refresh_live(self) -> None:
        self._live_fn(self._pst, self._pcal, self._plf, self._pli)

    def live_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The C live values (float32, int32) as of the last call (idm_mon_live): what the C OBD handler reads."""
        self._refresh_live()
        return self.lf, self.li
