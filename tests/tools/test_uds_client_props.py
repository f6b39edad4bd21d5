"""The J1979-2 tester's decoders and its answer translation on arbitrary answer bytes: a ValueError or ObdError
(the CLI's 'malformed answer'), never another exception; well-formed answers from the real handler round-trip."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, obd_service, uds_service
from idlemon.simbench import robustness as R
from idlemon.tools.tester import obd_client as oc
from idlemon.tools.tester import uds_client as uc

CAL = dtc.make_cal()
LIVE = obd_service.Live(map_kpa=22.46, rpm=800.5, speed_kph=0.0, coolant_c=85.0, iac_pct=4.93)
heads = hst.sampled_from([b"\x59\x42", b"\x59\x55", b"\x59\x02", b"\x59\x0a", b"\x59\x04", b"\x59\x03", b"\x62\xf4",
                          b"\x62\xf6", b"\x62\xf8", b"\x54", b"\x7f\x19", b""])  # fmt: skip
answers = hst.tuples(heads, hst.binary(max_size=40)).map(lambda t: t[0] + t[1])
jrequests = hst.sampled_from([b"\x03", b"\x07", b"\x0a", b"\x04", b"\x01\x0c\x0b", b"\x01\x01", b"\x02\x02\x00",
                              b"\x02\x0b\x01\x0c\x01", b"\x06\x00", b"\x06\xe1", b"\x09\x02",
                              b"\x22\xfd\x01"])  # fmt: skip


class Canned:
    """An ObdClient stand-in that answers every request with the given bytes."""

    def __init__(self, answer):
        self.answer = answer

    def request(self, data, functional=True, timeout=None):
        return self.answer


class Handler:
    """An ObdClient stand-in backed by the real dispatcher (no bus)."""

    def __init__(self, st):
        self.st = st

    def request(self, data, functional=True, timeout=None):
        ans = uds_service.handle(data, functional, self.st, LIVE)
        if ans is not None and ans[0] == 0x7F:
            raise oc.ObdError(ans[1], ans[2])
        return ans


@settings(max_examples=300, deadline=None)
@given(answers, jrequests, hst.booleans())
def test_malformed_answers_raise_value_error_only(ans, req, functional):
    for decoder in (uc.decode_uds_dtcs, uc.split_dids, uc.decode_snapshot):
        try:
            decoder(ans)
        except ValueError:
            pass
    try:
        uc.UdsTester(Canned(ans)).request(req, functional)
    except (ValueError, oc.ObdError):
        pass


@settings(max_examples=60, deadline=None)
@given(hst.integers(0, 2**16), jrequests, hst.booleans())
def test_translated_answers_equal_the_j1979_answers(seed, req, functional):
    st = R.random_dtc_state(seed, CAL)
    if req[0] == 0x04:
        return  # changes the memory; covered by the CLI test
    try:
        got = uc.UdsTester(Handler(st)).request(req, functional)
    except oc.ObdError:
        got = "NRC"
    want = obd_service.handle(req, functional, st.copy(), LIVE)
    want = "NRC" if want is not None and want[0] == 0x7F else want
    assert got == want or (want is None and got == "NRC"), (req.hex(), got, want)
