"""The ISO-TP server's handler call: the jitted kernel on the server's own buffers, fed either the monitor step's
live arrays or a ``Live``; the same answers as the bytes-in/bytes-out handler, and no NRT allocation beyond the
kernel's argument wrapping per request."""

import numpy as np
import pytest
from idlemon.firmware.core import dtc, live, obd_service, uds_service
from idlemon.firmware.host.obd_isotp import WARM_UP_REQUESTS, ObdServer

from .. import dtc_states
from ..nrt import counting, stats

LIVE = obd_service.Live(map_kpa=22.46, rpm=800.5, speed_kph=0.0, coolant_c=85.0, iac_pct=4.93, engine_running=True,
                        frames_rx=2**40, supervision=tuple(range(10)), enable=(7, 8))  # fmt: skip
MORE = (b"\x22\xfd\x00\xfd\x03\xfd\x04", b"\x01\x05\x0b\x0c\x0d\x4c", b"\x27\x01", b"\x22", b"", b"\x41\x00")


def _server(st, live_fn):
    return ObdServer(None, None, state_fn=lambda: st, live_fn=live_fn)


def test_answers_from_a_live_and_from_the_live_arrays_are_the_handlers():
    lf, li = live.make(np.float32)
    obd_service.fill_live(LIVE, lf, li)
    for req in (*WARM_UP_REQUESTS, *MORE):
        for functional in (False, True):
            want_st, a_st, b_st = dtc_states.confirmed(), dtc_states.confirmed(), dtc_states.confirmed()
            want = uds_service.handle(req, functional, want_st, LIVE)
            assert _server(a_st, lambda: LIVE).answer(req, functional) == want, req.hex()
            assert _server(b_st, lambda: (lf, li)).answer(req, functional) == want, req.hex()
            assert dtc.to_image(a_st) == dtc.to_image(b_st) == dtc.to_image(want_st)


def test_counters_beyond_32_bits_saturate_as_the_steps_do():
    ans = _server(dtc_states.confirmed(), lambda: LIVE).answer(b"\x22\xfd\x00", False)
    assert ans.hex(" ").upper() == "62 FD 00 7F FF FF FF 00 00 00 00 00 00 00 00 00 00 00 00"


def test_a_request_costs_no_nrt_allocation_beyond_the_argument_wrapping():
    st = dtc_states.confirmed()
    server = _server(st, lambda: LIVE)
    reqs = [r for r in (*WARM_UP_REQUESTS, *MORE) if r != b"\x04" and r[:1] != b"\x14"]  # keep the memory
    for req in reqs:
        server.answer(req, False)
    counts = []
    with counting():
        for req in reqs:
            before = stats()
            server.answer(req, False)
            after = stats()
            counts.append((after.alloc - before.alloc, after.free - before.free))
    assert len(set(counts)) == 1, counts  # the same for every request, short or long answer
    allocs, frees = counts[0]
    assert allocs == frees <= 13  # one wrapper per array argument of the kernel, freed on return


class _Warmed(Exception):
    pass


def test_warm_up_compiles_the_live_arrays_float_type(monkeypatch):
    from idlemon.firmware.host import obd_isotp

    def warm_up(cal, ucal, dtype):
        raise _Warmed(np.dtype(dtype))  # stops start() there: no bus in this test

    monkeypatch.setattr(obd_isotp, "warm_up", warm_up)
    lf, li = live.make(np.float32)
    for live_fn, want in ((lambda: (lf, li), np.float32), (lambda: LIVE, np.float64)):
        with pytest.raises(_Warmed) as got:
            ObdServer(None, None, state_fn=dtc_states.confirmed, live_fn=live_fn).start()
        assert got.value.args[0] == want
