"""The jitted OBD handler against the reference one (tests/core/ref_obd.py): the same answer bytes and the same DTC
memory afterwards, over random requests, random DTC memories, random live values and random calibrations."""

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, live, obd_service, uds_service
from idlemon.firmware.core.calibration import TABLE

from . import ref_obd

CAL = dtc.make_cal(TABLE)
OBD_CAL = obd_service.make_cal(TABLE)
UCAL = uds_service.make_cal(TABLE)
U16 = hst.integers(0, 0xFFFF)
BYTE = hst.integers(0, 0xFF)


# --- DTC memories -------------------------------------------------------------------------------------------
@hst.composite
def reached_memory(draw):
    """A memory after a random history of the DTC block's own operations (what a running monitor can hold)."""
    st = dtc.init(CAL)
    vals = hst.just(float("nan")) | hst.floats(-50.0, 20000.0)
    for t in range(draw(hst.integers(0, 25))):
        k = draw(hst.integers(0, 5))
        if k <= 1:
            dtc.report(st, draw(hst.integers(0, dtc.N_DTC - 1)), draw(hst.booleans()), 700 * t,
                       *(draw(vals) for _ in range(5)))  # fmt: skip
        elif k == 2:
            dtc.operation_cycle_end(st, draw(hst.booleans()))
        elif k == 3:
            dtc.operation_cycle_start(st, draw(hst.none() | hst.integers(0, 5)))
        elif k == 4:
            j = draw(hst.integers(0, dtc.N_MON - 1))
            lo = draw(hst.floats(0.0, 5.0))
            dtc.set_monitor_result(st, int(CAL.mon[j, dtc.MC_MID]), int(CAL.mon[j, dtc.MC_TID]),
                                   draw(hst.floats(-100.0, 2000.0)), lo, lo + draw(hst.floats(0.0, 500.0)))  # fmt: skip
        else:
            dtc.clear(st)
    return st


@hst.composite
def any_memory(draw):
    """Every field anywhere inside its range, consistent or not (ties of freeze-frame sequence numbers too)."""
    st = dtc.init(CAL)
    for i in range(dtc.N_DTC):
        d = st.d[i]
        d[dtc.D_STATUS] = draw(BYTE)
        for f in (dtc.D_FAIL_CYC, dtc.D_PASS_CYC, dtc.D_WARMUPS):
            d[f] = draw(BYTE)
        d[dtc.D_PERM] = draw(hst.integers(0, 1))
        d[dtc.D_FF_SEQ] = draw(hst.integers(0, 3))
        d[dtc.D_FF_MAP], d[dtc.D_FF_RPM], d[dtc.D_FF_IAC] = draw(U16), draw(U16), draw(U16)
        d[dtc.D_FF_SPEED] = draw(BYTE)
        d[dtc.D_FF_COOLANT] = draw(hst.integers(-40, 215))
        d[dtc.D_FF_TICK] = draw(hst.integers(0, 0xFFFFFFFF))
        d[dtc.D_FF_FV], d[dtc.D_FF_FP] = draw(hst.integers(-32768, 32767)), draw(hst.integers(-32768, 32767))
    st.g[dtc.G_WARMUPS_CLR] = draw(BYTE)
    for j in range(dtc.N_MON):
        st.m[j, dtc.M_VALUE], st.m[j, dtc.M_MIN], st.m[j, dtc.M_MAX] = draw(U16), draw(U16), draw(U16)
        st.m[j, dtc.M_VALID] = draw(hst.integers(0, 1))
    return st


memories = hst.one_of(reached_memory(), any_memory())

# --- live values, calibrations, requests ----------------------------------------------------------------------
# |x| <= 1e15: the reference converts floor(x + 0.5) to a 64-bit integer before it saturates, which C (and numba)
# leave undefined beyond 2**63; the kernels saturate first (tests/core/test_obd_handler_saturation.py)
fl = hst.one_of(hst.just(float("nan")), hst.floats(-1e15, 1e15), hst.floats(-100.0, 20000.0),
                hst.sampled_from([22.5, 800.125, 254.5, 0.5, -0.5, 16383.875]))  # fmt: skip
count = hst.integers(0, 2**31 - 1)
lives = hst.builds(
    obd_service.Live, map_kpa=fl, rpm=fl, speed_kph=fl, coolant_c=fl, iac_pct=fl, engine_running=hst.booleans(),
    frames_rx=count, frames_rejected=count, frame_gaps=count, alarms=count,
    supervision=hst.one_of(hst.just(()), hst.tuples(*[count] * len(obd_service.SUPERVISION_FIELDS))),
    enable=hst.one_of(hst.just(()), hst.tuples(count, count)),
)  # fmt: skip
text = hst.text(hst.characters(min_codepoint=0x20, max_codepoint=0x7E), min_size=0, max_size=20)
obd_cals = hst.builds(
    lambda base, vin, calid, name, pids, dids, std, refuse: dataclasses.replace(
        base, vin=vin.encode().ljust(17, b"0")[:17], calid=calid.encode().ljust(16, b"\0")[:16],
        ecu_name=name.encode().ljust(20, b"\0")[:20], max_pids=pids, max_dids=dids, obd_standard=std,
        refuse_clear_running=refuse),
    hst.just(OBD_CAL), text, text, text, hst.sampled_from([6, 6, 6, 1, 3]), hst.sampled_from([6, 6, 1, 2, 64]),
    hst.integers(1, 255),
    hst.booleans(),
)  # fmt: skip
ucals = hst.builds(
    lambda proto, ftb, sev, p2, p2s: dataclasses.replace(UCAL, protocol=proto, ftb=ftb, severity=sev, p2_ms=p2,
                                                         p2_star_ms=10 * p2s),
    hst.sampled_from(("both", "both", "j1979", "j1979-2")),
    hst.tuples(*[hst.sampled_from([0, 0x29, 0xFF])] * dtc.N_DTC), BYTE, U16, U16,
)  # fmt: skip

SIDS = [0x01, 0x02, 0x03, 0x04, 0x06, 0x07, 0x09, 0x0A, 0x10, 0x14, 0x19, 0x22, 0x3E, 0x05, 0x27, 0x41, 0x62,
        0x7F, 0xFF]  # fmt: skip
PIDS = [*obd_service.PIDS_01, *obd_service.PIDS_02, 0x02, 0x60, 0xFF]
MIDS = [0x00, 0x20, 0x40, 0x60, 0x80, 0xA0, 0xC0, 0xE0, 0xE1, 0xE2, 0xE3, 0xE5, 0x01]
DIDS = [0xFD00, 0xFD01, 0xFD02, 0xFD03, 0xFD04, 0xFD05, 0xF400, 0xF401, 0xF405, 0xF40B, 0xF40C, 0xF40D, 0xF41C,
        0xF420, 0xF430, 0xF440, 0xF441, 0xF44C, 0xF460, 0xF600, 0xF6E0, 0xF6E1, 0xF6E2, 0xF6E3, 0xF6E5, 0xF800,
        0xF802, 0xF804, 0xF806, 0xF80A, 0xF810, 0x1234]  # fmt: skip
DTC3 = [bytes((c >> 8, c & 0xFF, f)) for c in (0x0507, 0x0106, 0xC100, 0x0506, 0x1234) for f in (0, 0x29)]
REPORTS = [0x01, 0x02, 0x03, 0x04, 0x06, 0x0A, 0x42, 0x55, 0x14, 0x81, 0x82, 0x84, 0x86, 0x8A, 0xC2]


def _req(sid, *parts):
    return bytes([sid]) + b"".join(bytes(p) if isinstance(p, (list, tuple)) else p for p in parts)


def _did_list(lo, hi):
    return hst.builds(lambda ds: _req(0x22, b"".join(d.to_bytes(2, "big") for d in ds)),
                      hst.lists(hst.sampled_from(DIDS), min_size=lo, max_size=hi))  # fmt: skip


requests = hst.one_of(
    hst.binary(min_size=1, max_size=40),
    hst.builds(lambda s, b: _req(s, b), hst.sampled_from(SIDS), hst.lists(BYTE, max_size=8)),
    hst.builds(lambda p: _req(0x01, p), hst.lists(hst.sampled_from(PIDS), min_size=1, max_size=7)),
    hst.builds(lambda p: _req(0x01, p), hst.lists(hst.sampled_from(obd_service.PIDS_01), min_size=1, max_size=6)),
    hst.builds(lambda p: _req(0x02, [x for pair in p for x in pair]),
               hst.lists(hst.tuples(hst.sampled_from(PIDS), hst.integers(0, 4)), max_size=7)),
    hst.builds(lambda p: _req(0x02, p), hst.sampled_from(PIDS).map(lambda x: [x])),
    hst.builds(lambda m: _req(0x06, m), hst.lists(hst.sampled_from(MIDS), max_size=7)),
    hst.builds(lambda i: _req(0x09, i), hst.lists(hst.sampled_from([0, 2, 4, 6, 0x0A, 0x20]), max_size=2)),
    _did_list(1, 6), _did_list(1, 6), _did_list(0, 66),
    hst.builds(lambda r, rest: _req(0x19, [r], rest), hst.sampled_from(REPORTS), hst.lists(BYTE, max_size=5)),
    hst.builds(_req, hst.just(0x19), hst.sampled_from([0x01, 0x02, 0x81, 0x82]).map(lambda r: [r]),
               hst.sampled_from([0x00, 0x04, 0x08, 0x10, 0x50, 0xFF]).map(lambda m: [m])),
    hst.builds(_req, hst.just(0x19), hst.sampled_from([[0x03], [0x0A], [0x83], [0x8A]])),
    hst.builds(_req, hst.just(0x19), hst.sampled_from([[0x55], [0xD5]]), hst.sampled_from([[0x33], [0x33], [0x34]])),
    hst.builds(_req, hst.just(0x19), hst.sampled_from([[0x42], [0xC2]]), hst.sampled_from([[0x33], [0x33], [0x34]]),
               hst.lists(hst.sampled_from([0x00, 0x04, 0x08, 0x20, 0x40, 0x50, 0xE0, 0xFF]), min_size=2, max_size=2)),
    hst.builds(_req, hst.just(0x19), hst.sampled_from([[0x04], [0x06], [0x84], [0x86]]), hst.sampled_from(DTC3),
               hst.sampled_from([0, 1, 2, 3, 4, 5, 0xFE, 0xFF]).map(lambda r: [r])),
    hst.sampled_from([b"\x14\xff\xff\x33", b"\x14\xff\xff\xff", b"\x14\x05\x07\x00", b"\x10\x01", b"\x10\x81",
                      b"\x10\x03", b"\x3e\x00", b"\x3e\x80", b"\x3e\x01", b"\x04", b"\x03", b"\x07", b"\x0a"]),
)  # fmt: skip


def _same_memory(a, b):
    return np.array_equal(a.d, b.d) and np.array_equal(a.g, b.g) and np.array_equal(a.m, b.m)


@settings(max_examples=600, deadline=None)
@given(requests, hst.booleans(), memories, lives, obd_cals, ucals)
def test_dispatcher_answers_as_the_reference(req, functional, st, lv, cal, ucal):
    mine, theirs = st.copy(), st.copy()
    want = ref_obd.handle(req, functional, theirs, lv, cal, ucal)
    got = uds_service.handle(req, functional, mine, lv, cal, ucal)
    assert got == want, (req.hex(), functional, ucal.protocol)
    assert _same_memory(mine, theirs)


BUFFERS = hst.one_of(hst.integers(obd_service.MIN_ANSWER - 2, 320), hst.just(obd_service.MIN_ANSWER))


@settings(max_examples=300, deadline=None)
@given(requests, hst.booleans(), memories, lives, obd_cals, ucals, BUFFERS)
def test_dispatcher_answers_as_the_reference_in_a_short_buffer(req, functional, st, lv, cal, ucal, buffer):
    """A buffer shorter than ISO-TP's 4,095 bytes: the same answer, except 14 for a service 22 answer longer than
    the buffer and silence below MIN_ANSWER."""
    mine, theirs = st.copy(), st.copy()
    want = ref_obd.handle(req, functional, theirs, lv, cal, ucal, buffer)
    got = uds_service.handle(req, functional, mine, lv, cal, ucal, buffer)
    assert got == want, (req.hex(), functional, ucal.protocol, buffer)
    assert _same_memory(mine, theirs)


@settings(max_examples=150, deadline=None)
@given(requests, hst.booleans(), memories, lives, obd_cals)
def test_j1979_handler_answers_as_the_reference(req, functional, st, lv, cal):
    mine, theirs = st.copy(), st.copy()
    want = ref_obd.handle_j1979(req, functional, theirs, lv, cal)
    assert obd_service.handle(req, functional, mine, lv, cal) == want, req.hex()
    assert _same_memory(mine, theirs)


f32 = hst.just(float("nan")) | hst.floats(-(2.0**49), 2.0**49, width=32)


@settings(max_examples=80, deadline=None)
@given(requests, hst.booleans(), memories, hst.tuples(*[f32] * 5))
def test_float32_live_arrays_answer_as_their_float64_values(req, functional, st, values):
    """A monitor running in float32 hands float32 live arrays: the kernels widen each value to float64 before the
    J1979 formula, so the answer is the reference's on the same (float32-exact) values."""
    lv = obd_service.Live(*values, engine_running=False)
    lf, li = live.make(np.float32)
    obd_service.fill_live(lv, lf, li)
    ci, cb = obd_service.cal_arrays(OBD_CAL, UCAL)
    out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
    mine, theirs = st.copy(), st.copy()
    r = obd_service.request_array(req)
    k = uds_service.handle_k(r, r.size, functional, mine.d, mine.g, mine.m, CAL.c, CAL.mon, lf, li, ci, cb, out)
    want = ref_obd.handle(req, functional, theirs, lv, OBD_CAL, UCAL)
    assert (bytes(out[:k]) if k else None) == want, req.hex()


def test_fill_live_writes_every_live_entry():
    assert sorted(obd_service._LIVE_I_AT.tolist()) == list(range(live.NLI))
    lf, li = live.make()
    lv = obd_service.Live(1.0, 2.0, 3.0, 4.0, 5.0, True, 2**40, -3, 7, 8, tuple(range(10, 20)), (21, 22))
    obd_service.fill_live(lv, lf, li)
    assert lf.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert li.tolist() == [1, 1, 1, 2**31 - 1, 0, 7, 8, *range(10, 20), 21, 22]  # counters saturate to [0, 2**31 - 1]
