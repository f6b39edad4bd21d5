"""ctypes binding of the C OBD handler (firmware_c/obd_service.h, uds_service.h) on the C port's host library,
beside tests/cport/cbind.py: the handler's prototypes, its calibration and live structs built from the Python
arrays (``obd_service.cal_arrays``, ``live.make``) and the DTC memory as the 32-bit words of the C struct."""

from __future__ import annotations

import ctypes as C

import numpy as np
from idlemon.firmware.core import dtc, live, obd_service
from idlemon.firmware.host import c_core

from .cbind import ptr

ABI = {"obd_cal": 30, "live_f": 31, "live_i": 32}  # idm_abi_size's cases (firmware_c/target/abi.c)
P = C.c_void_p
u8p = C.POINTER(C.c_uint8)
ARGS = [u8p, C.c_uint32, C.c_bool, P, P, P, P, P, u8p, C.c_uint32]
OBD_CAL_BYTES = 4 * obd_service.NCI + obd_service.NCB


class Obd:
    """The handler's two entry points on a loaded ``cbind.Lib``, with its default calibration's address."""

    def __init__(self, clib):
        self.clib = clib
        self.j1979 = clib.dll.idm_obd_j1979
        self.j1979.restype, self.j1979.argtypes = C.c_uint32, [*ARGS, C.c_bool]
        self.uds = clib.dll.idm_uds_handle
        self.uds.restype, self.uds.argtypes = C.c_uint32, ARGS
        self.cal_default = C.cast(C.addressof(C.c_uint8.in_dll(clib.dll, "idm_obd_cal_default")), P)

    def size(self, what: str) -> int:
        return int(self.clib.abi_size(ABI[what]))

    def cal(self, ci: np.ndarray, cb: np.ndarray) -> np.ndarray:
        """The C calibration struct (integer entries, then the identification bytes, then padding) as bytes."""
        buf = np.zeros(self.size("obd_cal"), dtype=np.uint8)
        buf[: 4 * obd_service.NCI] = np.asarray(ci, dtype="<i4").view(np.uint8)
        buf[4 * obd_service.NCI : OBD_CAL_BYTES] = cb
        return buf

    def handle(self, req: bytes, functional: bool, words: np.ndarray, lf32: np.ndarray, li: np.ndarray,
               cal: np.ndarray, out_size: int = obd_service.MAX_ANSWER, j1979: bool = False,
               uds_dids: bool = False) -> bytes | None:  # fmt: skip
        """One request through the C handler (the dispatcher, or with j1979 the J1979 handler); ``words`` is the
        C DTC memory (service 04 / 14 clear it in place). Returns the answer, None = no answer."""
        rq = (C.c_uint8 * max(1, len(req))).from_buffer_copy(req or b"\0")
        out = (C.c_uint8 * out_size)()
        lf = np.ascontiguousarray(lf32, dtype=np.float32)
        li = np.ascontiguousarray(li, dtype=np.int32)
        args = (rq, len(req), functional, ptr(words), self.clib.dtc_cal_default, ptr(lf), ptr(li), ptr(cal), out,
                out_size)  # fmt: skip
        k = self.j1979(*args, uds_dids) if j1979 else self.uds(*args)
        assert k <= max(out_size, obd_service.MAX_ANSWER)
        return bytes(out[:k]) if k else None


def dtc_words(st: dtc.DtcState) -> np.ndarray:
    """The Python memory as the C struct's 32-bit words (entries, globals, mode 06 tests)."""
    return c_core.dtc_words(st.d, st.g, st.m)


def live_sizes() -> tuple[int, int]:
    return 4 * live.NLF, 4 * live.NLI
