"""The ELM327 bridge passes OBD-on-UDS requests through as a real adapter does: raw hex request bytes out
(functional 7DF, or the ATSH header), the ECU's answer printed in the adapter's formats, byte-exact.
Server memory and live values: tests/elm327_fixtures.py (P0106, P0507 confirmed; 846.25 rpm, 24 kPa, 85 C)."""

import can
import pytest
from idlemon.firmware.core import dtc
from idlemon.tools.tester import uds_client as uc
from idlemon.tools.tester.elm327 import Elm327
from idlemon.tools.tester.elm327_bridge import BusExchange

from . import elm327_fixtures as fx

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks")]


@pytest.fixture
def elm(server_on_bus):
    bus = can.Bus(interface="virtual", channel=server_on_bus.channel)
    ex = BusExchange(bus)
    engine = Elm327(ex)
    engine.feed(b"ATE0\rATSP6\r")
    yield engine
    ex.close()
    bus.shutdown()
    server_on_bus.holder["st"] = fx.confirmed_p0106_p0507()  # after the clear


def lines(out: bytes) -> list[str]:
    assert out.endswith(b"\r\r>"), out
    return out[:-3].decode().split("\r")


def test_read_data_by_identifier_single_and_multi_frame(elm):
    assert lines(elm.feed(b"22F40C\r")) == ["62 F4 0C 0D 39 "]
    assert lines(elm.feed(b"22F40CF40BF405\r")) == ["00B", "0: 62 F4 0C 0D 39 F4 ", "1: 0B 18 F4 05 7D 55 55 "]
    elm.feed(b"ATH1\r")
    assert lines(elm.feed(b"22F40D\r")) == ["7E8 04 62 F4 0D 00 "]


def test_read_dtc_information_multi_frame(elm):
    assert lines(elm.feed(b"19423308FF\r")) == ["010", "0: 59 42 33 FF E0 04 ", "1: 40 05 07 00 AF 40 01 ",
                                                 "2: 06 00 AF 55 55 55 55 "]  # fmt: skip
    assert lines(elm.feed(b"195533\r")) == ["00D", "0: 59 55 33 FF 04 05 ", "1: 07 00 AF 01 06 00 AF "]


def test_session_tester_present_clear_and_negative_answers(elm):
    assert lines(elm.feed(b"1001\r")) == ["50 01 00 32 01 F4 "]
    assert lines(elm.feed(b"3E00\r")) == ["7E 00 "]
    assert lines(elm.feed(b"3E80\r")) == ["NO DATA"]  # suppressPosRsp: nothing comes back
    assert lines(elm.feed(b"1914\r")) == ["NO DATA"]  # functional: no NRC 12
    elm.feed(b"ATSH7E0\r")
    assert lines(elm.feed(b"1914\r")) == ["7F 19 12 "]
    assert lines(elm.feed(b"14FFFF33\r")) == ["54 "]
    assert lines(elm.feed(b"19423308FF\r")) == ["59 42 33 FF E0 04 "]




def message(out_lines: list[str]) -> bytes:
    """One answer message from the adapter's lines (headers off): a single frame, or the length line + parts."""
    if len(out_lines) == 1:
        return bytes.fromhex(out_lines[0])
    data = b"".join(bytes.fromhex(line.split(":", 1)[1]) for line in out_lines[1:])
    return data[: int(out_lines[0], 16)]


def test_the_monitor_answers_uds_through_the_bridge(ecu_on_bus):
    """The same reads against the full monitor ECU (and the server): its DTCs, permanent DTCs and live speed."""
    bus = can.Bus(interface="virtual", channel=ecu_on_bus.channel)
    ex = BusExchange(bus)
    try:
        engine = Elm327(ex)
        engine.feed(b"ATE0\rATSP6\r")
        want = {d for d in ("P0106", "P0507", "U0100")
                if dtc.dtc_from_str(d) in dtc.codes_with(ecu_on_bus.memory, dtc.CONFIRMED)}  # fmt: skip
        got = uc.decode_uds_dtcs(message(lines(engine.feed(b"19423308FF\r"))))
        assert {r["code"] for r in got} == want and {"P0106", "P0507"} <= want
        perm = uc.decode_uds_dtcs(message(lines(engine.feed(b"195533\r"))))
        assert {r["code"] for r in perm} == {dtc.dtc_to_str(c) for c in dtc.permanent_codes(ecu_on_bus.memory)}
        j1979 = lines(engine.feed(b"010C\r"))  # the live speed as service 01 gives it now (or NO DATA when stale)
        uds = lines(engine.feed(b"22F40C\r"))
        if j1979 == ["NO DATA"]:
            assert uds == ["NO DATA"]
        else:
            assert message(uds)[:3] == b"\x62\xf4\x0c" and message(uds)[3:] == message(j1979)[2:]
    finally:
        ex.close()
        bus.shutdown()
