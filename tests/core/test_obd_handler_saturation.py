"""Live values beyond a PID's range saturate before they are rounded (C semantics: no float-to-integer conversion
out of range), and the kernel keeps inside the buffers it is given."""

import math

import numpy as np
from idlemon.firmware.core import dtc, live, obd_service, uds_service

from .. import dtc_states


def ask(hexreq, **values):
    ans = uds_service.handle(bytes.fromhex(hexreq), False, dtc.init(dtc.make_cal()), obd_service.Live(**values))
    return None if ans is None else ans.hex(" ").upper()


def test_huge_and_infinite_values_saturate():
    for big in (1e300, math.inf, 2.0**63, 1e19):
        assert ask("01 0C 0B 05 0D 4C", rpm=big, map_kpa=big, coolant_c=big, speed_kph=big, iac_pct=big) == (
            "41 0C FF FF 0B FF 05 FF 0D FF 4C FF"), big  # fmt: skip
        assert ask("01 0C 0B 05 0D 4C", rpm=-big, map_kpa=-big, coolant_c=-big, speed_kph=-big, iac_pct=-big) == (
            "41 0C 00 00 0B 00 05 00 0D 00 4C 00"), big  # fmt: skip
    assert ask("22 F4 0C", rpm=math.inf) == "62 F4 0C FF FF"


def test_ties_round_half_up():
    # 800.125 rpm * 4 = 3200.5 -> 3201 (floor(x + 0.5)); 22.5 kPa -> 23; -39.5 C + 40 = 0.5 -> 1
    assert ask("01 0C 0B 05", rpm=800.125, map_kpa=22.5, coolant_c=-39.5) == "41 0C 0C 81 0B 17 05 01"


def _call(req, n_req, out):
    st = dtc_states.confirmed()
    lf, li = live.make()
    ci, cb = obd_service.cal_arrays(obd_service.default_cal(), uds_service.default_cal())
    return uds_service.handle_k(req, n_req, False, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out)


def test_kernel_stays_inside_its_buffers():
    req = obd_service.request_array(b"\x03")
    big = np.zeros(obd_service.MAX_ANSWER + 8, dtype=np.uint8)
    assert _call(req, 1, big) == 8 and big[:2].tolist() == [0x43, 3]
    assert _call(req, 100, big) == 8  # a length beyond the request array reads only the array
    assert _call(req, 0, big) == 0 and _call(req, -5, big) == 0
    short = np.zeros(obd_service.MIN_ANSWER - 1, dtype=np.uint8)
    assert _call(req, 1, short) == 0 and not short.any()  # a buffer below MIN_ANSWER bytes: nothing written
    least = np.zeros(obd_service.MIN_ANSWER, dtype=np.uint8)
    assert _call(req, 1, least) == 8 and least[:2].tolist() == [0x43, 3]
