"""The answer buffer a host gives the OBD handler: any size from MIN_ANSWER up. Every answer but service 22's fits
MIN_ANSWER (its three terms are each reached here, byte counts exact), a service 22 answer longer than the buffer
is NRC 14 (byte-exact, on both sides of the boundary), and a shorter buffer gets no answer."""

import dataclasses

import numpy as np
from idlemon.firmware.core import dtc, live, obd_service, uds_service
from idlemon.firmware.core.calibration import TABLE

MIN = obd_service.MIN_ANSWER
VIN = TABLE["obd"]["vin"].value.encode()


def ask(req_hex, buffer, st=None, functional=False, live=None):
    st = st if st is not None else dtc.init(dtc.make_cal())
    ans = uds_service.handle(bytes.fromhex(req_hex), functional, st, live, buffer=buffer)
    return None if ans is None else ans.hex()


def test_the_least_buffer_of_this_build():
    assert MIN == max(1 + 6 * 6, 1 + 9 * dtc.N_MON, 6 + 5 * dtc.N_DTC) == 64
    assert ask("3e00", MIN - 1) is None and ask("3e00", MIN) == "7e00"  # below it: silence, even for 2 bytes


def test_mode06_on_one_mid_holding_every_test_fills_the_least_buffer():
    """The 06 term: a table that puts all N_MON tests at MID E1 (TIDs 80 ..): 1 + 9 N_MON = 64 bytes."""
    sec = dict(TABLE["dtc"])
    for k, c in sec.items():
        if k.startswith("mid_"):
            sec[k] = dataclasses.replace(c, value=0xE1)
    tids = iter(range(0x80, 0x80 + dtc.N_MON))
    for k, c in sec.items():
        if k.startswith("tid_"):
            sec[k] = dataclasses.replace(c, value=next(tids))
    st = dtc.init(dtc.make_cal({**TABLE, "dtc": sec}))
    ans = ask("06e1", MIN, st)
    assert len(bytes.fromhex(ans)) == 1 + 9 * dtc.N_MON == MIN
    assert ans == ask("06e1", obd_service.MAX_ANSWER, st)
    assert ans.startswith("46e180") and ans[2 + 18 * 6 :].startswith(f"e1{0x80 + 6:02x}")


def test_service_02_with_six_bitmaps_and_19_42_with_every_dtc_fit():
    """The 02 term (6 PID / frame pairs of 4-byte bitmaps, 37 bytes) and the 19 term (19 42 with every DTC, 26)."""
    ans = ask("02" + "0000" * 6, MIN)
    assert len(bytes.fromhex(ans)) == 1 + 6 * 6 and ans.startswith("420000")
    st = dtc.init(dtc.make_cal())
    st.d[:, dtc.D_STATUS] = dtc.CONFIRMED
    ans = ask("194233" + "08ff", MIN, st)
    assert len(bytes.fromhex(ans)) == 6 + 5 * dtc.N_DTC
    assert ans[:12] == "594233ffe004" and ans[12:22] == f"{TABLE['uds']['severity'].value:02x}05070008"


def test_service_22_answer_longer_than_the_buffer_is_nrc_14():
    vin3 = ("f802" + VIN.hex()) * 3  # three VINs: 1 + 3 * 19 = 58 bytes
    assert ask("22" + "f802" * 3, MIN) == "62" + vin3
    # + the CVN (2 + 4): 64 bytes, exactly the buffer; + the ECU name (2 + 20): 80 > 64
    cvn = obd_service.table_cvn(TABLE).hex()
    assert ask("22" + "f802" * 3 + "f806", MIN) == "62" + vin3 + "f806" + cvn
    assert ask("22" + "f802" * 3 + "f806", MIN - 1) is None  # below the least buffer: silence
    assert ask("22" + "f802" * 3 + "f80a", MIN) == "7f2214"
    assert ask("22" + "f802" * 3 + "f80a", MIN, functional=True) == "7f2214"  # 14 is sent to a functional one
    assert ask("22" + "f802" * 3 + "f80a", 80)[:2] == "62" and ask("22" + "f802" * 3 + "f80a", 79) == "7f2214"


def test_service_22_nrc_14_with_the_record_that_does_not_fit():
    """The DID whose record goes past the buffer may be any kind: live PIDs (2 and 1 bytes), a PID bitmap, the
    counters, the enable statistics, the supervision counters: one byte short of the answer, 14."""
    live = obd_service.Live(35.5, 800.25, 0.0, 85.0, 4.9, True, 10, 1, 2, 3, tuple(range(10)), (5, 6))
    head = "f802" * 3 + "f806"  # 64 bytes of answer
    for did, n in (("f40c", 2), ("f40b", 1), ("f400", 4), ("fd00", 16), ("fd04", 8), ("fd03", 40)):
        fits = ask("22" + head + did, 64 + 2 + n, live=live)
        assert len(fits) == 2 * (66 + n) and fits[2 * 64 : 2 * 66] == did, did
        assert fits[: 2 * 64] == ask("22" + head, MIN)
        assert ask("22" + head + did, 65 + n, live=live) == "7f2214", did
    assert ask("22" + head + "fd04", 74, live=live).endswith("fd040000000500000006")


def test_kernel_writes_nothing_past_the_buffer():
    """A view into a larger array: the handler writes inside the buffer it is given, up to its last byte."""
    st = dtc.init(dtc.make_cal())
    ci, cb = obd_service.cal_arrays(obd_service.default_cal(), uds_service.default_cal())
    lf, li = live.make()
    backing = np.full(MIN + 16, 0xAA, dtype=np.uint8)
    out = backing[:MIN]
    for req in (b"\x22\xf8\x02\xf8\x02\xf8\x02\xf8\x06", b"\x22\xf8\x02\xf8\x02\xf8\x02\xf8\x0a", b"\x09\x0a"):
        r = obd_service.request_array(req)
        k = uds_service.handle_k(r, r.size, False, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out)
        assert 0 < k <= MIN and (backing[MIN:] == 0xAA).all(), req.hex()
