"""ctypes binding of the C monitor step (firmware_c/monitor.h) for the tests, per call: the structs, calibration
and state comparison are the package's (firmware_py/host/c_core.py, which the benchmark uses too)."""

from __future__ import annotations

import ctypes as C

from idlemon.firmware.core import monitor as M
from idlemon.firmware.host import c_core

u32 = C.c_uint32


class Mon:
    """The C monitor on a loaded ``cbind.Lib``: one state, the calibration of ``core`` (a float32 MonitorCore
    built with the C port's default block calibrations); ``estimator``: a fault estimator state attached even while
    ``core``'s calibration has it off (c_core.attach_estimator)."""

    def __init__(self, clib, core: M.MonitorCore, estimator: bool = False):
        self.clib = clib
        d = clib.dll
        self.init, self.step = d.idm_mon_init, d.idm_mon_step
        self.tick, self.poll = d.idm_mon_tick, d.idm_mon_poll_clear
        P = C.c_void_p
        self.init.restype, self.init.argtypes = C.c_int32, [P, P]
        self.step.restype, self.step.argtypes = u32, [P, P, u32, u32, C.POINTER(C.c_uint8), u32]
        self.tick.restype, self.tick.argtypes = u32, [P, P, u32]
        self.poll.restype, self.poll.argtypes = u32, [P, P]
        c_core.check_abi(d)
        self.cal = c_core.make_cal(d, core)
        self.st = c_core.State()
        self.buf = (C.c_uint8 * 8)()
        self.init(C.byref(self.st), C.byref(self.cal))
        self.est = c_core.attach_estimator(d, self.st, core, always=estimator)

    def on_frame(self, frame_id: int, data: bytes, now_ms: int) -> int:
        n = len(data)
        C.memmove(self.buf, bytes(data[:8]).ljust(8, b"\0"), 8)
        return int(self.step(C.byref(self.st), C.byref(self.cal), frame_id & 0xFFFFFFFF, n, self.buf,
                             now_ms & 0xFFFFFFFF))  # fmt: skip

    def on_tick(self, now_ms: int) -> int:
        return int(self.tick(C.byref(self.st), C.byref(self.cal), now_ms & 0xFFFFFFFF))

    def poll_clear(self) -> int:
        return int(self.poll(C.byref(self.st), C.byref(self.cal)))


def differences(c: Mon, core: M.MonitorCore) -> list[str]:
    """The blocks where the C state differs from the Python core's arrays, bit for bit (empty: identical)."""
    return c_core.differences(c.st, core, c.clib.dll, c.cal, c.est)
