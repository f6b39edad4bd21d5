"""The float32 golden vectors of the whole monitor step (tests/vectors/monitor_f32.txt.gz) replayed through the C
monitor (firmware_c/monitor.c, the C OBD dispatcher on its DTC memory): after every call of every scenario the
same event bits and OBD answer, and every word of every block's state, the output and the live values bit for bit
as the file says; the NVM image wherever the file records one. The expected state comes from the file alone (its
complete first dump and the changed words of each call), held in a float32 MonitorCore's arrays so that the
package's C-state comparison (firmware_py/host/c_core.py) reads it."""

from __future__ import annotations

import ctypes as C
from pathlib import Path

import numpy as np
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core import monitor as M
from idlemon.firmware.host import c_core, lda_cal
from idlemon.tools import golden

from .cbind import bytes_in, ptr
from .mon_bind import Mon, differences
from .obd_bind import Obd

VEC = Path(__file__).parent.parent / "vectors" / "monitor_f32.txt.gz"


class Expected:
    """The file's state of one scenario in a float32 MonitorCore's arrays (its step never called)."""

    def __init__(self, v: golden.Vectors, sc: golden.Scenario):
        self.v = v
        self.core = M.MonitorCore(lda_cal.load_array(dtype=np.float32), dtype=np.float32)
        self.arrs = {"si": self.core.si, "sf": self.core.sf, "lf": self.core.lf, "li": self.core.li,
                     "out": self.core.out, "ci": self.core.ci, "cf": self.core.cf}  # fmt: skip
        self.oci = golden.to_array(v.calib["obd_ci"], "w32")
        self.ocb = golden.to_array(v.calib["obd_cb"], "u8")
        for a in ("ci", "cf"):
            self.arrs[a][:] = golden.to_array(v.calib[a], v.arrays[a][1])
        for a in golden.STATE:
            self.arrs[a][:] = golden.to_array(sc.dump[a], v.arrays[a][1])

    def apply(self, changes: dict) -> None:
        for a, ch in changes.items():
            arr = self.oci if a == "obd_ci" else self.arrs[a]
            idx = np.fromiter(ch.keys(), dtype=np.int64)
            arr[idx] = golden.to_array(list(ch.values()), self.v.arrays[a][1])


class CRun:
    """The C monitor with the calibration the file holds (the expected core's arrays, as the C structs' words)."""

    def __init__(self, clib, exp: Expected, restore: dict):
        self.clib, self.exp = clib, exp
        self.mon = Mon(clib, exp.core, estimator=True)  # scenarios switch it on by a calibration record
        self.obd = Obd(clib)
        self.recal()
        st = self.mon.st
        if "dtc" in restore:  # what the host restores after init, before the first call (monitor.h)
            img = restore["dtc"]
            words = np.zeros(len(st.dtc), dtype=np.uint32)
            assert clib.dtc_from_image(ptr(words), bytes_in(img), len(img), clib.dtc_cal_default) == 0
            C.memmove(st.dtc, words.ctypes.data, words.nbytes)
        if "learned" in restore:
            vals = golden.to_array(restore["learned"], "f32")
            C.memmove(st.learned, vals.ctypes.data, vals.nbytes)

    def recal(self) -> None:
        """The monitor's calibration from the expected core's ci / cf (after a recorded change)."""
        core = self.exp.core
        self._keep = [np.ascontiguousarray(core.m_cal, np.float32), np.ascontiguousarray(core.l_cal, np.float32),
                      np.ascontiguousarray(core.ic_cal, np.float32), core.sup_cal.astype(np.int32),
                      core.m_cali.astype(np.int32), core.l_cali.astype(np.int32)]  # fmt: skip
        cal = c_core.make_cal(self.clib.dll, core)
        for name, arr in zip(("mfdi", "lda", "ic", "sup", "mfdi_i", "lda_i"), self._keep, strict=True):
            setattr(cal, name, C.c_void_p(arr.ctypes.data))
        self.mon.cal = cal
        self.ocal = self.obd.cal(self.exp.oci, self.exp.ocb)

    def call(self, c: golden.Call) -> tuple[int, bytes | None]:
        m = self.mon
        if c.kind == "R":
            C.memmove(m.buf, c.data, 8)
            ev = int(m.step(C.byref(m.st), C.byref(m.cal), c.frame_id, c.dlc, m.buf, c.now))
            return ev, None
        if c.kind == "T":
            return m.on_tick(c.now), None
        st = m.st
        rq = (C.c_uint8 * max(1, len(c.request))).from_buffer_copy(c.request or b"\0")
        out = (C.c_uint8 * obd_service.MAX_ANSWER)()
        lv = c_core.live_of(self.clib.dll, st, m.cal)  # computed on request, as a host does
        k = self.obd.uds(rq, len(c.request), c.functional, C.addressof(st.dtc), self.clib.dtc_cal_default,
                         C.addressof(lv.lf), C.addressof(lv.li), ptr(self.ocal), out, obd_service.MAX_ANSWER)
        return m.poll_clear(), bytes(out[:k])

    def image(self) -> bytes:
        out = (C.c_uint8 * self.exp.v.image_bytes)()
        self.clib.dtc_to_image(C.addressof(self.mon.st.dtc), self.clib.dtc_cal_default, out)
        return bytes(out)


def test_c_monitor_replays_the_float32_vectors_bit_for_bit(clib):
    v = golden.parse(golden.read(VEC))
    assert v.float_type == "f32"
    n = 0
    for sc in v.scenarios:
        exp = Expected(v, sc)
        run = CRun(clib, exp, sc.restore)
        assert not differences(run.mon, exp.core), (sc.name, "init")
        assert run.image() == sc.image, (sc.name, "init image")
        for k, c in enumerate(sc.calls):
            if c.cal_changes:
                exp.apply(c.cal_changes)
                run.recal()
            ev, ans = run.call(c)
            exp.apply(c.changes)
            where = f"{sc.name} call {k} ({c.kind})"
            assert ev == c.events, (where, ev, c.events)
            assert ans == c.answer, (where, ans, c.answer)
            bad = differences(run.mon, exp.core)
            assert not bad, (where, bad)
            if c.image is not None:
                assert run.image() == c.image, where
            n += 1
    assert n > 10000
    assert dtc.image_size(exp.core.dtc.cal) == v.image_bytes
