"""Property tests of the ELM327 line parser (hypothesis): any bytes are answered, never raise or hang;
chunking, case and ignored characters do not change an answer; hex requests reach the bus byte-exact."""

import string

from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.tools.tester.elm327 import MAX_LINE, CanFrame, Elm327, ExchangeResult

ANSWER = [CanFrame(0x7E8, bytes.fromhex("064100BE3FA81355"))]
AT_COMMANDS = ["ATI", "AT@1", "ATRV", "ATDP", "ATDPN", "ATH1", "ATH0", "ATS0", "ATS1", "ATL0", "ATAT2", "ATST64",
               "ATSH7E0", "ATSP6", "ATSPA8", "ATTP7", "ATCAF0", "ATCAF1", "ATD1", "ATD0", "ATM0", "ATCRA7E8"]
IGNORED = st.sampled_from([" ", "\t", "\n", "\x00", "\x01", "\x1b"])  # spaces and control characters


class Recorder:
    def __init__(self):
        self.requests = []

    def __call__(self, ex):
        self.requests.append(ex)
        return ExchangeResult(list(ANSWER))


def quiet():
    rec = Recorder()
    elm = Elm327(rec)
    elm.feed(b"ATE0\rATSP6\r")
    return elm, rec


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_any_bytes_get_an_answer_and_a_prompt(data):
    elm, _ = quiet()
    out = elm.feed(data + b"\r")
    assert out.endswith(b">")
    assert elm.feed(b"ATD\rATE0\rATI\r").endswith(b">ELM327 v1.5\r\r>")  # and it still works


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200), st.lists(st.integers(0, 200), max_size=8))
def test_chunking_does_not_change_the_output(data, cuts):
    data = data + b"\r"
    whole, _ = quiet()
    parts, _ = quiet()
    expected = whole.feed(data)
    edges = sorted({min(c, len(data)) for c in cuts} | {0, len(data)})
    got = b"".join(parts.feed(data[a:b]) for a, b in zip(edges, edges[1:], strict=False))
    assert got == expected


def _noisy(text: str, draw) -> str:
    out = []
    for ch in text:
        out.append(ch.lower() if draw(st.booleans()) else ch)
        if draw(st.booleans()):
            out.append(draw(IGNORED))
    return "".join(out)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(AT_COMMANDS), st.data())
def test_case_and_ignored_characters_do_not_matter(command, data):
    clean, _ = quiet()
    noisy, _ = quiet()
    text = _noisy(command, data.draw)
    assert noisy.feed(text.encode() + b"\r") == clean.feed(command.encode() + b"\r")


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=1, max_size=7), st.one_of(st.none(), st.integers(1, 15)), st.data())
def test_hex_requests_reach_the_bus_byte_exact(payload, count, data):
    elm, rec = quiet()
    text = payload.hex() + ("" if count is None else f"{count:X}")
    out = elm.feed(_noisy(text, data.draw).encode() + b"\r")
    if len(text) > MAX_LINE:
        assert out == b"?\r\r>"
        return
    assert out == b"41 00 BE 3F A8 13 \r\r>"
    (ex,) = rec.requests
    assert ex.frame == CanFrame(0x7DF, (bytes((len(payload),)) + payload).ljust(8, b"\0"))
    assert ex.expect == count


NOT_HEX = st.text(alphabet=string.printable.upper(), min_size=1, max_size=40).filter(
    lambda s: not "".join(s.split()).startswith("AT") and any(c not in string.hexdigits + string.whitespace for c in s)
)


@settings(max_examples=200, deadline=None)
@given(NOT_HEX)
def test_anything_else_is_a_question_mark_and_stays_off_the_bus(line):
    elm, rec = quiet()
    line = line.replace("\r", "")
    assert elm.feed(line.encode() + b"\r") == b"?\r\r>"
    assert rec.requests == []
