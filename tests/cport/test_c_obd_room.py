"""The C handler's room checks at every buffer size around a long service 22 answer: its writer leaves out what
does not fit below the buffer's cap and service 22 answers 7F 22 14 for a record whose end passes it, where the
reference checks each record's room before writing it. For each request, every answer buffer size from the least
(IDM_OBD_MIN_ANSWER) to just past the answer's length gives the kernel's answer (the whole answer or NRC 0x14)."""

from __future__ import annotations

from idlemon.firmware.core import dtc, obd_service, uds_service

from .test_c_obd import _both

REQUESTS = (
    b"\x22\xfd\x03\xfd\x01\xfd\x02",  # supervision counters, DTC records, freeze frames (40 + 29 + 57 bytes)
    b"\x22\xfd\x02\xfd\x05\xf8\x02\xf8\x0a",  # freeze frames, their estimates, VIN, ECU name
    b"\x22\xf6\xe1\xf6\x00\xfd\x00\xf4\x0c\xf8\x04",  # mode 06 tests of MID E1, a bitmap, counters, a PID, CALID
)


def _memory() -> dtc.DtcState:
    """Four stored freeze frames (every entry failed once), so the freeze-frame DIDs are at their longest."""
    st = dtc.init(dtc.make_cal())
    dtc.operation_cycle_start(st, 1)
    for t in (0, 5000):  # each entry's failing report, then again past its debounce time
        for i in range(dtc.N_DTC):
            dtc.report(st, i, True, t + i, 22.5 + i, 800.25, 3.0, 4.9, 85.0)
    assert all(st.d[i][dtc.D_FF_SEQ] != 0 for i in range(dtc.N_DTC))
    return st


def test_every_buffer_size_around_a_long_answer(clib):
    st = _memory()
    lv = obd_service.Live(22.5, 800.125, 0.0, 85.0, 4.9, True, 10, 1, 2, 3, tuple(range(1, 11)), (7, 2))
    cal, ucal = obd_service.make_cal(), uds_service.make_cal()
    for req in REQUESTS:
        full = _both(clib, req, False, st, lv, cal, ucal, obd_service.MAX_ANSWER)
        assert full is not None and full[0] == 0x62 and len(full) > obd_service.MIN_ANSWER, req.hex()
        for size in range(obd_service.MIN_ANSWER, len(full) + 2):
            got = _both(clib, req, False, st, lv, cal, ucal, size)
            assert got == (full if size >= len(full) else b"\x7f\x22\x14"), (req.hex(), size)
