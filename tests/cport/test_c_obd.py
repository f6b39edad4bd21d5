"""The C OBD handler (firmware_c/obd_service.c, uds_service.c) against the jitted one (obd_service.j1979_k,
uds_service.handle_k): hypothesis-generated requests shaped per service (the strategies of the kernels' own
differential test: PID, MID, DID lists, every 19 report, clears), random DTC memories (reached by the block's
operations, any field anywhere in its range, or every field at an edge of it), live values, calibrations and
answer buffer sizes, through the kernel with float32 and with float64 live arrays and through the C handler with
the float32 values: the same answer bytes (or the same silence) and the same DTC memory afterwards, word for word
(04 and 14 clear it)."""

from __future__ import annotations

import ctypes as C

import numba as nb
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, live, obd_service, uds_service

from ..core.test_obd_handler_differential import lives, memories, obd_cals, requests, ucals
from .obd_bind import OBD_CAL_BYTES, Obd, dtc_words

CAL = dtc.make_cal()


@hst.composite
def edge_memory(draw):
    """Every field at an edge of its range (counters at 254 / 255, all four freeze frames stored, 16-bit values at
    0 / 32767 / 32768 / 65535, the coolant at -40 / 215, ticks at 0 / 2**32 - 1)."""
    st = dtc.init(CAL)
    edge = lambda *v: draw(hst.sampled_from(v))  # noqa: E731
    for i in range(dtc.N_DTC):
        d = st.d[i]
        d[dtc.D_STATUS] = edge(0x00, 0x50, 0x08, 0x2F, 0x89, 0xFF)
        for f in (dtc.D_FAIL_CYC, dtc.D_PASS_CYC, dtc.D_WARMUPS):
            d[f] = edge(0, 1, 254, 255)
        d[dtc.D_PERM] = edge(0, 1)
        d[dtc.D_FF_SEQ] = edge(0, 1, 2, 3, 4, 5, 5, 0xFFFFFFFF)
        d[dtc.D_FF_MAP], d[dtc.D_FF_RPM], d[dtc.D_FF_IAC] = (edge(0, 1, 32767, 32768, 65535) for _ in range(3))
        d[dtc.D_FF_SPEED] = edge(0, 255)
        d[dtc.D_FF_COOLANT] = edge(-40, 0, 215)
        d[dtc.D_FF_TICK] = edge(0, 0xFFFFFFFF)
        d[dtc.D_FF_FV], d[dtc.D_FF_FP] = edge(dtc.FF_NA, -1, 0, 32767), edge(dtc.FF_NA, -1, 0, 32767)
    st.g[dtc.G_WARMUPS_CLR] = edge(0, 255)
    st.g[dtc.G_CLEARS] = edge(0, 0xFFFFFFFF)
    st.g[dtc.G_GEN] = edge(0, 0xFFFFFFFF)
    for j in range(dtc.N_MON):
        st.m[j, dtc.M_VALUE], st.m[j, dtc.M_MIN], st.m[j, dtc.M_MAX] = (edge(0, 1, 32767, 32768, 65535)
                                                                        for _ in range(3))  # fmt: skip
        st.m[j, dtc.M_VALID] = edge(0, 1)
    return st


MEMORIES = hst.one_of(memories, edge_memory())
OUT_SIZES = hst.one_of(
    hst.sampled_from([obd_service.MAX_ANSWER] * 3 + [obd_service.MAX_ANSWER + 100, obd_service.MAX_ANSWER - 1]),
    hst.sampled_from([obd_service.MIN_ANSWER - 1, obd_service.MIN_ANSWER]), hst.integers(obd_service.MIN_ANSWER, 320))



def _kernel(req, functional, st, lf, li, ci, cb, out_size, uds_dids=None):
    mem = st.copy()
    out = np.zeros(out_size, dtype=np.uint8)
    r = obd_service.request_array(req)
    args = (r, r.size, functional, mem.d, mem.g, mem.m, mem.cal.c, mem.cal.mon, lf, li, ci, cb, out)
    k = uds_service.handle_k(*args) if uds_dids is None else obd_service.j1979_k(*args, uds_dids)
    return (bytes(out[:k]) if k else None), mem


def _live(lv):
    lf32, li = live.make(np.float32)
    obd_service.fill_live(lv, lf32, li)  # the float values rounded to float32, as a float32 monitor holds them
    return lf32, lf32.astype(np.float64), li


def _both(clib, req, functional, st, lv, cal, ucal, out_size, uds_dids=None):
    ci, cb = obd_service.cal_arrays(cal, ucal)
    lf32, lf64, li = _live(lv)
    want32, mem32 = _kernel(req, functional, st, lf32, li, ci, cb, out_size, uds_dids)
    want64, mem64 = _kernel(req, functional, st, lf64, li, ci, cb, out_size, uds_dids)
    obd = Obd(clib)
    words = dtc_words(st)
    got = obd.handle(req, functional, words, lf32, li, obd.cal(ci, cb), out_size, j1979=uds_dids is not None,
                     uds_dids=bool(uds_dids))  # fmt: skip
    where = (req.hex(), functional, ucal.protocol if ucal else None, out_size)
    assert want32 == want64, where
    assert got == want32, where
    assert (words == dtc_words(mem32)).all(), where
    assert (dtc_words(mem32) == dtc_words(mem64)).all(), where
    return got


@settings(max_examples=300, deadline=None)
@given(requests, hst.booleans(), MEMORIES, lives, obd_cals, ucals, OUT_SIZES)
def test_c_dispatcher_answers_as_the_kernel(clib, req, functional, st, lv, cal, ucal, out_size):
    _both(clib, req, functional, st, lv, cal, ucal, out_size)


@settings(max_examples=100, deadline=None)
@given(requests, hst.booleans(), MEMORIES, lives, obd_cals, ucals, hst.integers(0, 1), OUT_SIZES)
def test_c_j1979_handler_answers_as_the_kernel(clib, req, functional, st, lv, cal, ucal, uds_dids, out_size):
    _both(clib, req, functional, st, lv, cal, ucal, out_size, uds_dids)


def test_c_least_buffer_is_the_kernels(clib):
    """The C entries take a buffer from IDM_OBD_MIN_ANSWER bytes (obd_service.MIN_ANSWER) and cut a service 22
    answer longer than it with 14, as the kernels do."""
    st = dtc.init(CAL)
    lv = obd_service.Live()
    for req in (b"\x3e\x00", b"\x22" + b"\xf8\x02" * 3 + b"\xf8\x06", b"\x22" + b"\xf8\x02" * 3 + b"\xf8\x0a"):
        for size in (obd_service.MIN_ANSWER - 1, obd_service.MIN_ANSWER):
            for j1979 in (None, 1):
                got = _both(clib, req, False, st, lv, obd_service.make_cal(), uds_service.make_cal(), size, j1979)
                assert (got is None) == (size < obd_service.MIN_ANSWER), req.hex()
                assert got in (None, b"\x7f\x22\x14") or len(got) <= size


def test_struct_sizes_and_the_generated_calibration(clib):
    obd = Obd(clib)
    assert obd.size("live_f") == live.LIVE_F.size_bytes(4) and obd.size("live_i") == live.LIVE_I.size_bytes()
    assert OBD_CAL_BYTES <= obd.size("obd_cal") < OBD_CAL_BYTES + 4
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
    raw = np.ctypeslib.as_array((C.c_uint8 * OBD_CAL_BYTES).from_address(obd.cal_default.value))
    assert bytes(raw) == bytes(obd.cal(ci, cb)[:OBD_CAL_BYTES])


def test_default_calibration_answers(clib):
    """A few requests through the C handler on its generated default calibration (the table's)."""
    obd = Obd(clib)
    st = dtc.init(dtc.make_cal())
    dtc.operation_cycle_start(st, 1)
    dtc.report(st, dtc.VALVE, True, 0, 22.5, 800.125, 0.0, 4.9, 85.0)
    lv = obd_service.Live(22.5, 800.125, 0.0, 85.0, 4.9, True, 10, 1, 2, 3)
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
    lf32, _, li = _live(lv)
    default = np.ctypeslib.as_array((C.c_uint8 * obd.size("obd_cal")).from_address(obd.cal_default.value)).copy()
    for req in (b"\x09\x02", b"\x09\x06", b"\x01\x00\x0c\x05", b"\x07", b"\x19\x02\xff", b"\x22\xfd\x00\xf8\x0a",
                b"\x10\x01", b"\x04"):  # fmt: skip
        want, mem = _kernel(req, False, st, lf32, li, ci, cb, obd_service.MAX_ANSWER)
        words = dtc_words(st)
        assert want is not None
        assert obd.handle(req, False, words, lf32, li, default) == want, req.hex()
        assert (words == dtc_words(mem)).all()


_CODES = [int(c) for c in CAL.c[:, dtc.C_CODE]]
stored_reads = hst.one_of(
    hst.builds(lambda rt, code, rec: bytes([0x19, rt, code >> 8, code & 0xFF, 0x00, rec]),
               hst.sampled_from([0x04, 0x06, 0x84, 0x86]), hst.sampled_from(_CODES),
               hst.sampled_from([0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0xFF])),
    hst.builds(lambda p: bytes([0x02, *[x for pair in p for x in pair]]),
               hst.lists(hst.tuples(hst.sampled_from(obd_service.PIDS_02), hst.integers(0, 4)), min_size=1,
                         max_size=6)),
    hst.sampled_from([b"\x19\x03", b"\x22\xfd\x01\xfd\x02", b"\x0a", b"\x19\x55\x33", b"\x06\xe1", b"\x06\xe3"]),
)  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(stored_reads, hst.booleans(), edge_memory(), lives)
def test_c_reads_of_stored_records_answer_as_the_kernel(clib, req, functional, st, lv):
    """Requests that read what the memory stores (freeze frames by number, 19 04 / 06 of each DTC, every extended
    record, the records DIDs, mode 06 results) on memories at the edges of their ranges."""
    _both(clib, req, functional, st, lv, obd_service.make_cal(), uds_service.make_cal(), obd_service.MAX_ANSWER)


@nb.njit(cache=True)
def _ff_reference(pid, values):
    """The reference's service 02 / 19 04 encoding of one freeze-frame PID (pid_value_put of the scaled field, as
    j1979_k and handle_k call it) for each field value: its one or two bytes, big-endian, as an integer."""
    got = np.zeros(values.size, dtype=np.int64)
    out = np.zeros(2, dtype=np.uint8)
    for k in range(values.size):
        v = values[k]
        n = obd_service.pid_value_put(pid, v / 100.0, v / 4.0, float(v), float(v), v / 100.0, out, 0, 2)
        got[k] = out[0] if n == 1 else (np.int64(out[0]) << 8) | out[1]
    return got


def test_c_freeze_frame_pids_in_integers_for_every_field_value(clib):
    """The C handler encodes the freeze-frame PIDs (MAP, rpm, speed, coolant, IAC) from the stored integer fields
    without a double: the same bytes as the reference's double encoding of the scaled value for every value of each
    field's range (and past it on both sides)."""
    fn = clib.dll.idm_obd_ff_pid_put
    fn.restype, fn.argtypes = C.c_int32, [C.c_uint32, C.c_void_p, C.c_void_p, C.c_int32, C.c_int32]
    entry = (C.c_int32 * dtc.D_N)()
    out = (C.c_uint8 * 2)()
    field = {0x0B: dtc.D_FF_MAP, 0x0C: dtc.D_FF_RPM, 0x4C: dtc.D_FF_IAC, 0x0D: dtc.D_FF_SPEED, 0x05: dtc.D_FF_COOLANT}
    for pid, f in field.items():
        values = np.arange(-300, 65536 + 300, dtype=np.int64) if f != dtc.D_FF_COOLANT else np.arange(-300, 600)
        want = _ff_reference(pid, values)
        for v, w in zip(values.tolist(), want.tolist(), strict=True):
            entry[f] = v
            n = fn(pid, entry, out, 0, 2)
            assert (out[0] if n == 1 else (out[0] << 8) | out[1]) == w, (hex(pid), v)
