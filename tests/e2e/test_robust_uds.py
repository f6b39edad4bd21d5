"""The diagnostic dispatcher (J1979 and OBD on UDS) on arbitrary bytes: every answer is a valid ISO 14229-1 /
J1979 answer or an allowed silence (simbench/robustness.py ``uds_problem``), and only an accepted clear
(14 FFFF33 / FFFFFF, or 04) changes the DTC memory."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, obd_service, uds_service
from idlemon.firmware.core.calibration import TABLE
from idlemon.simbench import robustness as R

CAL = dtc.make_cal(TABLE)
OBD_CAL = obd_service.make_cal(TABLE)
UCAL = uds_service.make_cal(TABLE)

sids = hst.sampled_from([0x10, 0x14, 0x19, 0x22, 0x3E, 0x59, 0x62, 0x03, 0x04, 0x01, 0x27, 0x7F])
subs = hst.sampled_from([0x00, 0x01, 0x02, 0x03, 0x04, 0x06, 0x0A, 0x42, 0x55, 0x80, 0x81, 0x82, 0xC2, 0xFF])
dids = hst.sampled_from([0xF400, 0xF401, 0xF40C, 0xF40B, 0xF441, 0xF600, 0xF6E1, 0xF6E3, 0xF6E0, 0xF800, 0xF802,
                         0xF806, 0xFD00, 0xFD01, 0xFD02, 0xFD03, 0xF190, 0x0000])  # fmt: skip
dtc_bytes = hst.sampled_from([b"\x05\x07\x00", b"\x01\x06\x00", b"\xc1\x00\x00", b"\x05\x07\x01", b"\xff\xff\x33",
                              b"\xff\xff\xff"])  # fmt: skip
requests = hst.one_of(
    hst.binary(min_size=0, max_size=64),
    hst.tuples(sids, subs, hst.binary(max_size=6)).map(lambda t: bytes([t[0], t[1]]) + t[2]),
    hst.tuples(subs, dtc_bytes, hst.integers(0, 255)).map(lambda t: bytes([0x19, t[0]]) + t[1] + bytes([t[2]])),
    hst.tuples(hst.sampled_from([0x19, 0x14]), hst.sampled_from([0x42, 0x55, 0xFF]), hst.binary(max_size=3)).map(
        lambda t: bytes([t[0], t[1], 0x33]) + t[2]
    ),
    hst.lists(dids, max_size=8).map(lambda ds: b"\x22" + b"".join(d.to_bytes(2, "big") for d in ds)),
    dtc_bytes.map(lambda b: b"\x14" + b),
)
live_floats = hst.one_of(hst.just(float("nan")), hst.floats(min_value=-1e6, max_value=1e6))


@settings(max_examples=400, deadline=None)
@given(requests, hst.booleans(), hst.integers(0, 2**16), live_floats, live_floats, hst.booleans())
def test_any_request_gets_a_valid_answer_or_silence(req, functional, seed, v1, v2, running):
    st = R.random_dtc_state(seed, CAL)
    before = dtc.to_image(st)
    live = obd_service.Live(map_kpa=v1, rpm=v2, coolant_c=v1, iac_pct=v2, engine_running=running, frames_rx=2**40,
                    supervision=tuple(range(len(obd_service.SUPERVISION_FIELDS))))  # fmt: skip
    ans = uds_service.handle(req, functional, st, live, OBD_CAL, UCAL)
    assert R.uds_problem(req, functional, ans) is None, (req.hex(), ans.hex() if ans else ans)
    if ans not in (b"\x54", b"\x44"):
        assert dtc.to_image(st) == before  # only an accepted clear writes
