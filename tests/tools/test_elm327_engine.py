"""ELM327 protocol engine byte-exact: what a real ELM327 v1.5 prints (data sheet examples, adapter logs).

No bus: the exchange is a fake that records the request and returns scripted answer frames.
"""

import pytest
from idlemon.tools.tester.elm327 import (
    CanFrame,
    Elm327,
    ExchangeResult,
    Reassembly,
    flow_control_for,
)

VIN_FRAMES = [  # 0902 answer of the data sheet example (VIN 1D4GP00R55B123456), 8-byte frames
    CanFrame(0x7E8, bytes.fromhex("1014490201314434")),
    CanFrame(0x7E8, bytes.fromhex("2147503030523535")),
    CanFrame(0x7E8, bytes.fromhex("2242313233343536")),
]
PIDS_0100 = CanFrame(0x7E8, bytes.fromhex("064100BE3FA81355"))


class FakeBus:
    """exchange(): records every Exchange, answers from a script (a list of frames, or an ExchangeResult)."""

    def __init__(self, answer=None, extended_answer=None):
        self.requests = []
        self.answer = answer if answer is not None else [PIDS_0100]
        self.extended_answer = extended_answer if extended_answer is not None else []

    def __call__(self, ex):
        self.requests.append(ex)
        a = self.extended_answer if ex.frame.extended else self.answer
        return a if isinstance(a, ExchangeResult) else ExchangeResult(list(a))


def adapter(answer=None, **kw):
    bus = FakeBus(answer, kw.pop("extended_answer", None))
    return Elm327(bus, **kw), bus


def quiet(answer=None, **kw):
    """An adapter after python-OBD's first commands: echo off, protocol 6 set."""
    elm, bus = adapter(answer, **kw)
    elm.feed(b"ATE0\rATSP6\r")
    return elm, bus


# --- start-up, echo, prompt --------------------------------------------------------------------------------
def test_reset_banner_with_echo_and_without():
    elm, _ = adapter()
    assert elm.feed(b"ATZ\r") == b"ATZ\r\r\rELM327 v1.5\r\r>"
    assert elm.feed(b"ATE0\r") == b"ATE0\rOK\r\r>"  # echo of the command, then its answer
    assert elm.feed(b"ATH1\r") == b"OK\r\r>"
    assert elm.feed(b"ATWS\r") == b"\r\rELM327 v1.5\r\r>"
    assert elm.feed(b"ATI\r") == b"ATI\rELM327 v1.5\r\r>"  # ATWS restored echo on


def test_python_obd_connect_dialogue_byte_exact():
    elm, bus = adapter()
    assert elm.feed(b"ATZ\r") == b"ATZ\r\r\rELM327 v1.5\r\r>"
    assert elm.feed(b"ATE0\r") == b"ATE0\rOK\r\r>"
    assert elm.feed(b"ATH1\r") == b"OK\r\r>"
    assert elm.feed(b"ATL0\r") == b"OK\r\r>"
    assert elm.feed(b"AT RV\r") == b"12.6V\r\r>"
    assert elm.feed(b"ATSP0\r") == b"OK\r\r>"
    assert elm.feed(b"0100\r") == b"SEARCHING...\r7E8 06 41 00 BE 3F A8 13 \r\r>"
    assert elm.feed(b"ATDPN\r") == b"A6\r\r>"
    assert elm.feed(b"ATDP\r") == b"AUTO, ISO 15765-4 (CAN 11/500)\r\r>"
    assert elm.feed(b"0100\r") == b"7E8 06 41 00 BE 3F A8 13 \r\r>"  # searched once only
    assert [ex.frame for ex in bus.requests] == [CanFrame(0x7DF, bytes.fromhex("0201000000000000"))] * 2


def test_identification_and_voltage():
    elm, _ = quiet(voltage=13.82)
    assert elm.feed(b"ATI\r") == b"ELM327 v1.5\r\r>"
    assert elm.feed(b"AT@1\r") == b"OBDII to RS232 Interpreter\r\r>"
    assert elm.feed(b"ATRV\r") == b"13.8V\r\r>"


def test_linefeeds_and_defaults():
    elm, _ = quiet()
    assert elm.feed(b"ATL1\r") == b"OK\r\n\r\n>"
    assert elm.feed(b"0100\r") == b"41 00 BE 3F A8 13 \r\n\r\n>"
    assert elm.feed(b"ATD\r") == b"OK\r\r>"  # echoed under the old setting (off), answered under the new
    assert elm.feed(b"ATI\r") == b"ATI\rELM327 v1.5\r\r>"  # defaults: echo back on, linefeeds off
    assert Elm327(FakeBus(), linefeeds=True).feed(b"ATI\r") == b"ATI\rELM327 v1.5\r\n\r\n>"


def test_case_spaces_and_control_characters_are_ignored():
    elm, _ = quiet()
    assert elm.feed(b"a t\th 1\n\r") == b"OK\r\r>"
    assert elm.feed(b"01\x0000\r") == b"7E8 06 41 00 BE 3F A8 13 \r\r>"
    assert elm.feed(b"at s0\r") == b"OK\r\r>"
    assert elm.feed(b"0100\r") == b"7E8064100BE3FA813\r\r>"


def test_input_split_across_writes():
    elm, _ = quiet()
    assert elm.feed(b"AT") == b""
    assert elm.feed(b"I") == b""
    assert elm.feed(b"\r") == b"ELM327 v1.5\r\r>"


# --- answers: headers, spaces, multi-frame ---------------------------------------------------------------
def test_single_frame_headers_off_cuts_pci_and_padding():
    elm, _ = quiet()
    assert elm.feed(b"0100\r") == b"41 00 BE 3F A8 13 \r\r>"
    elm.feed(b"ATS0\r")
    assert elm.feed(b"0100\r") == b"4100BE3FA813\r\r>"


def test_multi_frame_headers_off_length_and_index_lines():
    elm, bus = quiet(VIN_FRAMES)
    assert elm.feed(b"0902\r") == (
        b"014\r0: 49 02 01 31 44 34 \r1: 47 50 30 30 52 35 35 \r2: 42 31 32 33 34 35 36 \r\r>"
    )
    assert bus.requests[-1].flow_control is True
    elm.feed(b"ATS0\r")
    assert elm.feed(b"0902\r") == b"014\r0:490201314434\r1:47503030523535\r2:42313233343536\r\r>"


def test_multi_frame_last_frame_padding_is_printed():
    frames = [CanFrame(0x7E8, bytes.fromhex("100A430401060507")),
              CanFrame(0x7E8, bytes.fromhex("21C1000101555555"))]
    elm, _ = quiet(frames)
    assert elm.feed(b"03\r") == b"00A\r0: 43 04 01 06 05 07 \r1: C1 00 01 01 55 55 55 \r\r>"


def test_multi_frame_headers_on_raw_frames():
    elm, _ = quiet(VIN_FRAMES)
    elm.feed(b"ATH1\r")
    assert elm.feed(b"0902\r") == (
        b"7E8 10 14 49 02 01 31 44 34 \r7E8 21 47 50 30 30 52 35 35 \r7E8 22 42 31 32 33 34 35 36 \r\r>"
    )
    elm.feed(b"ATS0\r")
    assert elm.feed(b"0902\r") == b"7E81014490201314434\r7E82147503030523535\r7E82242313233343536\r\r>"


def test_headers_on_with_dlc():
    elm, _ = quiet()
    elm.feed(b"ATH1\rATD1\r")
    assert elm.feed(b"0100\r") == b"7E8 8 06 41 00 BE 3F A8 13 \r\r>"


def test_every_ecu_that_answers_is_printed_in_arrival_order():
    frames = [PIDS_0100, CanFrame(0x7E9, bytes.fromhex("06410080000001AA"))]
    elm, _ = quiet(frames)
    assert elm.feed(b"0100\r") == b"41 00 BE 3F A8 13 \r41 00 80 00 00 01 \r\r>"
    elm.feed(b"ATH1\r")
    assert elm.feed(b"0100\r") == b"7E8 06 41 00 BE 3F A8 13 \r7E9 06 41 00 80 00 00 01 \r\r>"


def test_negative_answer_line():
    elm, _ = quiet([CanFrame(0x7E8, bytes.fromhex("037F011255555555"))])
    assert elm.feed(b"01020304050607\r") == b"7F 01 12 \r\r>"


def test_29_bit_protocol_headers():
    elm, bus = adapter([], extended_answer=[CanFrame(0x18DAF110, bytes.fromhex("064100BE3FA81300"), True)])
    elm.feed(b"ATE0\rATSP7\rATH1\r")
    assert elm.feed(b"0100\r") == b"18 DA F1 10 06 41 00 BE 3F A8 13 \r\r>"
    ex = bus.requests[-1]
    assert ex.frame == CanFrame(0x18DB33F1, bytes.fromhex("0201000000000000"), True)
    assert (ex.rx_code, ex.rx_mask) == (0x18DAF100, 0x1FFFFF00)
    elm.feed(b"ATS0\r")
    assert elm.feed(b"0100\r") == b"18DAF110064100BE3FA813\r\r>"


def test_caf0_sends_as_typed_and_prints_whole_frames():
    elm, bus = quiet([CanFrame(0x7E8, bytes.fromhex("04410C0C82555555"))])
    elm.feed(b"ATCAF0\r")
    assert elm.feed(b"02010C\r") == b"04 41 0C 0C 82 55 55 55 \r\r>"
    assert bus.requests[-1].frame == CanFrame(0x7DF, bytes.fromhex("02010C"))
    assert bus.requests[-1].flow_control is False
    assert elm.feed(b"0102030405060708\r") == b"04 41 0C 0C 82 55 55 55 \r\r>"  # 8 bytes allowed with CAF0


# --- requests: header, timeout, count, repeat -----------------------------------------------------------
def test_set_header_timeout_and_adaptive_timing():
    elm, bus = quiet()
    assert elm.feed(b"AT SH 7E0 \r") == b"OK\r\r>"
    assert elm.feed(b"ATST19\r") == b"OK\r\r>"
    assert elm.feed(b"ATAT2\r") == b"OK\r\r>"
    elm.feed(b"010C\r")
    ex = bus.requests[-1]
    assert ex.frame == CanFrame(0x7E0, bytes.fromhex("02010C0000000000"))
    assert (ex.rx_code, ex.rx_mask) == (0x7E8, 0x7F8)  # every 7E8-7EF answer
    assert ex.timeout_s == pytest.approx(0x19 * 0.004)
    assert ex.adaptive == 2
    elm.feed(b"ATST00\r010C\r")
    assert bus.requests[-1].timeout_s == pytest.approx(0.2)  # ST 00 = default 32 (200 ms)


def test_receive_address_filter():
    elm, bus = quiet()
    elm.feed(b"ATCRA7E9\r0100\r")
    assert (bus.requests[-1].rx_code, bus.requests[-1].rx_mask) == (0x7E9, 0x7FF)
    elm.feed(b"ATCRA\r0100\r")
    assert (bus.requests[-1].rx_code, bus.requests[-1].rx_mask) == (0x7E8, 0x7F8)


def test_fast_mode_count_suffix():
    elm, bus = quiet()
    assert elm.feed(b"01001\r") == b"41 00 BE 3F A8 13 \r\r>"
    assert bus.requests[-1].expect == 1
    assert bus.requests[-1].frame.data == bytes.fromhex("0201000000000000")
    elm.feed(b"09023\r")
    assert bus.requests[-1].expect == 3
    assert elm.feed(b"01000\r") == b"?\r\r>"  # count 0


def test_empty_line_repeats_last_command():
    elm, bus = quiet()
    elm.feed(b"010C1\r")
    assert elm.feed(b"\r") == b"41 00 BE 3F A8 13 \r\r>"
    assert [ex.frame.data[:3] for ex in bus.requests] == [bytes.fromhex("02010C")] * 2
    assert bus.requests[-1].expect == 1
    elm.feed(b"ATI\r")
    assert elm.feed(b"\r") == b"ELM327 v1.5\r\r>"  # AT commands repeat too
    assert Elm327(FakeBus()).feed(b"\r") == b"\r>"  # nothing to repeat: the echoed CR and the prompt


# --- errors ------------------------------------------------------------------------------------------------
def test_no_data_and_can_error():
    elm, bus = quiet([])
    assert elm.feed(b"0100\r") == b"NO DATA\r\r>"
    bus.answer = ExchangeResult([], "CAN ERROR")
    assert elm.feed(b"0100\r") == b"CAN ERROR\r\r>"
    bus.answer = ExchangeResult([PIDS_0100], "CAN ERROR")  # frames that came, then the fault
    assert elm.feed(b"0100\r") == b"41 00 BE 3F A8 13 \rCAN ERROR\r\r>"


def test_exchange_that_raises_is_a_can_error():
    def broken(ex):
        raise RuntimeError("driver bug")

    elm = Elm327(broken)
    elm.feed(b"ATE0\rATSP6\r")
    assert elm.feed(b"0100\r") == b"CAN ERROR\r\r>"
    assert elm.feed(b"ATI\r") == b"ELM327 v1.5\r\r>"


def test_automatic_search_that_finds_nothing():
    elm, bus = adapter([])
    elm.feed(b"ATE0\rATSP0\r")
    assert elm.feed(b"0100\r") == b"SEARCHING...\rUNABLE TO CONNECT\r\r>"
    assert [ex.frame.extended for ex in bus.requests] == [False, True]  # 11-bit, then 29-bit
    assert elm.feed(b"ATDPN\r") == b"A0\r\r>"
    assert elm.feed(b"ATDP\r") == b"AUTO\r\r>"


def test_automatic_search_finds_29_bit():
    elm, _ = adapter([], extended_answer=[CanFrame(0x18DAF110, bytes.fromhex("064100BE3FA81300"), True)])
    elm.feed(b"ATE0\r")
    assert elm.feed(b"0100\r") == b"SEARCHING...\r41 00 BE 3F A8 13 \r\r>"
    assert elm.feed(b"ATDPN\r") == b"A7\r\r>"


def test_protocol_memory_and_try_protocol():
    elm, _ = adapter()
    elm.feed(b"ATE0\r")
    assert elm.feed(b"ATSPA8\rATDPN\r") == b"OK\r\r>A8\r\r>"
    assert elm.feed(b"ATDP\r") == b"AUTO, ISO 15765-4 (CAN 11/250)\r\r>"
    assert elm.feed(b"ATTP6\rATDPN\r") == b"OK\r\r>6\r\r>"
    elm.feed(b"ATZ\rATE0\r")
    assert elm.feed(b"ATDPN\r") == b"A8\r\r>"  # ATZ restores what ATSP stored, not ATTP
    assert elm.feed(b"ATSPA\rATDP\r") == b"OK\r\r>SAE J1939 (CAN 29/250)\r\r>"  # "A" alone is protocol A


def test_non_can_protocols_cannot_connect():
    elm, bus = adapter()
    elm.feed(b"ATE0\rATSP3\r")
    assert elm.feed(b"0100\r") == b"UNABLE TO CONNECT\r\r>"
    assert bus.requests == []


def test_bad_input_answers_question_mark_and_sends_nothing():
    elm, bus = quiet()
    bad = (b"ATZZ", b"ATSH7E", b"ATST1", b"ATE2", b"01 0G", b"\x80\xff\x7f", b"0102030405060708", b"AT")
    for line in bad:
        assert elm.feed(line + b"\r") == b"?\r\r>", line
    assert bus.requests == []


def test_overlong_line():
    elm, bus = quiet()
    assert elm.feed(b"01" * 33 + b"\r") == b"?\r\r>"  # 66 characters > 64
    assert elm.feed(b"0" * 5000 + b"\r") == b"?\r\r>"
    assert bus.requests == []
    assert elm.feed(b"ATI\r") == b"ELM327 v1.5\r\r>"  # the next line is fine


# --- ISO-TP helpers ----------------------------------------------------------------------------------------
def test_flow_control_addresses():
    assert flow_control_for(VIN_FRAMES[0]) == CanFrame(0x7E0, bytes.fromhex("3000000000000000"))
    ff29 = CanFrame(0x18DAF110, bytes.fromhex("1014490201314434"), True)
    assert flow_control_for(ff29) == CanFrame(0x18DA10F1, bytes.fromhex("3000000000000000"), True)


def test_reassembly_tracks_incomplete_and_pending():
    asm = Reassembly()
    asm.add(VIN_FRAMES[0])
    assert asm.incomplete
    asm.add(VIN_FRAMES[1])
    assert asm.incomplete
    asm.add(VIN_FRAMES[2])
    assert not asm.incomplete and asm.frames == 3
    asm.add(CanFrame(0x7E9, bytes.fromhex("037F017855555555")))
    assert asm.pending and not asm.incomplete
    asm.add(CanFrame(0x7E9, bytes.fromhex("024400")))
    assert not asm.pending


def test_29_bit_headers_and_flow_control_switch():
    elm, bus = adapter([], extended_answer=[])
    elm.feed(b"ATE0\rATSP7\rATSH DA10F1\r0100\r")
    assert bus.requests[-1].frame.can_id == 0x18DA10F1  # 6 digits: priority 18 + the low 24 bits
    elm.feed(b"ATSH 1CDB33F1\r0100\r")
    assert bus.requests[-1].frame.can_id == 0x1CDB33F1  # 8 digits: the whole identifier
    elm.feed(b"ATCFC0\r0100\r")
    assert bus.requests[-1].flow_control is False
    elm.feed(b"ATCFC1\r0100\r")
    assert bus.requests[-1].flow_control is True
