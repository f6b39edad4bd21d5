"""ELM327 protocol engine: the AT/hex dialogue of an ELM327 v1.5 adapter, bytes in, bytes out, no I/O.

``Elm327(exchange)`` is a pure state machine (can-isotp style: the logic here, threads and python-can in
``tools/tester/elm327_bridge.py``). ``feed(data) -> bytes`` takes what the client wrote and returns what a real
ELM327 prints back (echo, answer lines, the ``>`` prompt); ``execute(command) -> list[str]`` runs one
command line and returns its answer lines (no echo, no prompt). The bus is reached only through the
injected ``exchange(Exchange) -> ExchangeResult`` callable: one request frame out, every frame that the
receive filter accepts back, in arrival order (the host sends the ISO-TP flow control and decides when the
answer is complete, using ``Reassembly`` and the timing fields of ``Exchange``). Tests inject a fake.

What it understands and prints (the output rules, the settings, the protocols, bad input): docs/elm327.md.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

VERSION = "ELM327 v1.5"
DEVICE_ID = "OBDII to RS232 Interpreter"  # AT@1
MAX_LINE = 64  # characters of one command line (ignored characters not counted)
DEFAULT_ST = 0x32  # ATST unit: 4 ms
ST_UNIT_S = 0.004
PENDING_TIMEOUT_S = 5.0  # ISO 15765-4 P2*: after NRC 0x78 (response pending)

FUNCTIONAL_11 = 0x7DF
FUNCTIONAL_29 = 0x18DB33F1
TESTER_29 = 0xF1

PROTOCOL_NAMES = {
    "0": "AUTO",
    "1": "SAE J1850 PWM",
    "2": "SAE J1850 VPW",
    "3": "ISO 9141-2",
    "4": "ISO 14230-4 (KWP 5BAUD)",
    "5": "ISO 14230-4 (KWP FAST)",
    "6": "ISO 15765-4 (CAN 11/500)",
    "7": "ISO 15765-4 (CAN 29/500)",
    "8": "ISO 15765-4 (CAN 11/250)",
    "9": "ISO 15765-4 (CAN 29/250)",
    "A": "SAE J1939 (CAN 29/250)",
    "B": "USER1 CAN (11* /125)",
    "C": "USER2 CAN (11* /50)",
}
CAN_PROTOCOLS = {"6": False, "7": True, "8": False, "9": True}  # protocol -> 29-bit identifiers


@dataclass(frozen=True)
class CanFrame:
    """One classic CAN frame (what the host sends or received)."""

    can_id: int
    data: bytes
    extended: bool = False


@dataclass(frozen=True)
class Exchange:
    """One request on the bus and how to collect its answers (everything the host needs, nothing more)."""

    frame: CanFrame  # the request frame as it goes on the bus
    rx_code: int  # accept received frames with (id & rx_mask) == rx_code and the same id length
    rx_mask: int
    timeout_s: float  # ATST: wait for the first frame, and after each frame while a message is incomplete
    expect: int | None  # fast-mode response count: stop once this many frames came and none is incomplete
    adaptive: int  # ATAT 0/1/2: 1 and 2 shorten the wait for further answers after one came
    flow_control: bool  # send the ISO-TP flow control for a first frame (ATCFC1, with CAF1)
    caf: bool  # CAN auto formatting: frames are ISO-TP frames

    def accepts(self, frame: CanFrame) -> bool:
        return frame.extended == self.frame.extended and (frame.can_id & self.rx_mask) == self.rx_code


@dataclass
class ExchangeResult:
    frames: list[CanFrame] = field(default_factory=list)  # accepted frames, in arrival order
    error: str | None = None  # "CAN ERROR", "BUS BUSY" ...: printed after the frames


ExchangeFn = Callable[[Exchange], ExchangeResult]


# --- ISO-TP helpers shared with the host -------------------------------------------------------------------
def frame_type(data: bytes) -> int:
    """ISO 15765-2 PCI type: 0 single, 1 first, 2 consecutive, 3 flow control; -1 for an empty frame."""
    return data[0] >> 4 if data else -1


def flow_control_for(frame: CanFrame) -> CanFrame:
    """The flow control an ELM327 sends for ``frame`` (a first frame): ``30 00 00`` padded with 00, to the
    responder's physical address (11-bit: its ID - 8; 29-bit: 18DA<responder>F1 with the bytes swapped)."""
    data = bytes((0x30, 0x00, 0x00)) + bytes(5)
    if frame.extended:
        src = frame.can_id & 0xFF
        dst = (frame.can_id >> 8) & 0xFF
        return CanFrame((frame.can_id & 0x1FFF0000) | (src << 8) | dst, data, True)
    return CanFrame((frame.can_id - 8) & 0x7FF, data, False)


class Reassembly:
    """Tracks the ISO-TP messages in a stream of answer frames: which responders still owe frames.

    ``add(frame)`` per accepted frame; ``incomplete`` is True while some first frame's length is not yet
    covered by its consecutive frames; ``frames`` counts every frame added; ``pending`` is True after an
    NRC 0x78 (response pending) single frame, until that responder sends another frame.
    """

    def __init__(self) -> None:
        self.frames = 0
        self._left: dict[tuple[int, bool], int] = {}  # responder -> bytes still expected
        self._pending: set[tuple[int, bool]] = set()

    def add(self, frame: CanFrame) -> None:
        self.frames += 1
        key = (frame.can_id, frame.extended)
        kind = frame_type(frame.data)
        self._pending.discard(key)
        if kind == 0:
            self._left.pop(key, None)
            n = frame.data[0] & 0x0F
            body = frame.data[1 : 1 + n]
            if len(body) == 3 and body[0] == 0x7F and body[2] == 0x78:
                self._pending.add(key)
        elif kind == 1 and len(frame.data) >= 2:
            total = ((frame.data[0] & 0x0F) << 8) | frame.data[1]
            self._left[key] = max(0, total - len(frame.data[2:]))
        elif kind == 2 and key in self._left:
            self._left[key] = max(0, self._left[key] - len(frame.data[1:]))
        if self._left.get(key) == 0:
            del self._left[key]

    @property
    def incomplete(self) -> bool:
        return bool(self._left)

    @property
    def pending(self) -> bool:
        return bool(self._pending)


# --- the engine --------------------------------------------------------------------------------------------
@dataclass
class Settings:
    """The adapter's volatile settings (reset by ATZ / ATWS / ATD)."""

    echo: bool = True
    linefeeds: bool = False
    headers: bool = False
    spaces: bool = True
    dlc: bool = False
    caf: bool = True
    cfc: bool = True
    adaptive: int = 1
    st: int = DEFAULT_ST
    header: int | None = None  # ATSH value; None = the protocol's functional address
    header_digits: int = 0  # 3, 6 or 8: how ATSH gave it
    rx_filter: int | None = None  # ATCRA value; None = automatic (7E8-7EF / 18DAF1xx)
    protocol: str = "0"  # current protocol digit
    auto: bool = True  # automatic search allowed (ATSP 0 / ATSP An)
    detected: str | None = None  # protocol found by the automatic search


# (pattern, handler name) in matching order; the argument group, if any, goes to the handler.
_AT_COMMANDS = (
    (r"Z", "_at_reset"),
    (r"WS", "_at_reset"),
    (r"D", "_at_defaults"),
    (r"I", "_at_identify"),
    (r"@1", "_at_device"),
    (r"E([01])", "_at_echo"),
    (r"L([01])", "_at_linefeeds"),
    (r"H([01])", "_at_headers"),
    (r"S([01])", "_at_spaces"),
    (r"D([01])", "_at_dlc"),
    (r"M([01])", "_at_ok"),
    (r"AL", "_at_ok"),
    (r"NL", "_at_ok"),
    (r"PC", "_at_ok"),
    (r"SPA?([0-9A-C])", "_at_set_protocol"),
    (r"TPA?([0-9A-C])", "_at_try_protocol"),
    (r"DP", "_at_describe"),
    (r"DPN", "_at_describe_number"),
    (r"RV", "_at_voltage"),
    (r"SH([0-9A-F]{3}|[0-9A-F]{6}|[0-9A-F]{8})", "_at_header"),
    (r"CAF([01])", "_at_caf"),
    (r"CFC([01])", "_at_cfc"),
    (r"AT([012])", "_at_adaptive"),
    (r"ST([0-9A-F]{2})", "_at_timeout"),
    (r"CRA([0-9A-F]{3}|[0-9A-F]{8})?", "_at_receive_address"),
)
_AT_RE = [(re.compile(p + r"\Z"), h) for p, h in _AT_COMMANDS]
_HEX = re.compile(r"[0-9A-F]+\Z")
_RESET = "\0reset"  # execute() result of ATZ / ATWS: _respond prints the start-up banner


class Elm327:
    """ELM327 v1.5 command interpreter over an injected bus exchange (see the module doc)."""

    def __init__(self, exchange: ExchangeFn, *, voltage: float = 12.6, bitrate: int = 500_000,
                 linefeeds: bool = False, protocol: str = "0"):
        if protocol not in PROTOCOL_NAMES:
            raise ValueError(f"protocol {protocol!r} is not one of {''.join(PROTOCOL_NAMES)}")
        self.exchange = exchange
        self.voltage = float(voltage)
        self.rate_250k = int(bitrate) == 250_000
        self.linefeeds_default = bool(linefeeds)
        self.stored_protocol = (protocol, protocol == "0")  # ATSP memory (survives ATZ): digit, automatic
        self._current = ""  # command being executed (for the A of ATSP An)
        self.settings = Settings()
        self._line = bytearray()  # command being typed (ignored characters dropped)
        self._overflow = False
        self.last_command = ""  # repeated by an empty line
        self.requests = 0  # counters for the host / tests
        self.errors = 0
        self._defaults()

    # -- input ----------------------------------------------------------------------------------------------
    def feed(self, data: bytes) -> bytes:
        """Process what the client wrote; return everything the adapter prints in reply."""
        out = bytearray()
        for b in bytes(data):
            if self.settings.echo:
                out.append(b)
            if b == 0x0D:
                line = self._line.decode("latin-1")
                overflow = self._overflow
                self._line.clear()
                self._overflow = False
                out += self._respond(line, overflow)
            elif b < 0x20 or b == 0x20:
                continue  # spaces and control characters are ignored
            elif len(self._line) >= MAX_LINE:
                self._overflow = True
            else:
                self._line.append(b)
        return bytes(out)

    def discard_input(self) -> None:
        """Forget a partly typed command (a new client connected)."""
        self._line.clear()
        self._overflow = False

    def _respond(self, line: str, overflow: bool) -> bytes:
        if overflow:
            lines = ["?"]
        else:
            command = line.upper()
            if command == "":
                command = self.last_command
            if command == "":
                return b">"
            self.last_command = command
            lines = self.execute(command)
        eol = self._eol()
        if lines == [_RESET]:
            return (eol + eol + VERSION + eol + eol + ">").encode("latin-1")
        return ("".join(s + eol for s in lines) + eol + ">").encode("latin-1")

    def _eol(self) -> str:
        return "\r\n" if self.settings.linefeeds else "\r"

    # -- one command ----------------------------------------------------------------------------------------
    def execute(self, command: str) -> list[str]:
        """The answer lines of one command (upper case, ignored characters removed). Never raises."""
        command = "".join(ch for ch in command.upper() if ord(ch) > 0x20)
        self._current = command
        if command.startswith("AT"):
            body = command[2:]
            for pattern, handler in _AT_RE:
                m = pattern.match(body)
                if m:
                    return getattr(self, handler)(*m.groups())
            return ["?"]
        return self._obd(command)

    # -- AT commands ----------------------------------------------------------------------------------------
    def _defaults(self) -> None:
        self.settings = Settings(linefeeds=self.linefeeds_default)
        self._select(*self.stored_protocol)

    def _select(self, digit: str, auto: bool) -> None:
        s = self.settings
        s.protocol = digit
        s.auto = auto
        s.detected = None

    def _at_reset(self) -> list[str]:
        self._defaults()
        return [_RESET]

    def _at_defaults(self) -> list[str]:
        self._defaults()
        return ["OK"]

    def _at_identify(self) -> list[str]:
        return [VERSION]

    def _at_device(self) -> list[str]:
        return [DEVICE_ID]

    def _at_ok(self, *_args) -> list[str]:
        return ["OK"]

    def _at_echo(self, v: str) -> list[str]:
        self.settings.echo = v == "1"
        return ["OK"]

    def _at_linefeeds(self, v: str) -> list[str]:
        self.settings.linefeeds = v == "1"
        return ["OK"]

    def _at_headers(self, v: str) -> list[str]:
        self.settings.headers = v == "1"
        return ["OK"]

    def _at_spaces(self, v: str) -> list[str]:
        self.settings.spaces = v == "1"
        return ["OK"]

    def _at_dlc(self, v: str) -> list[str]:
        self.settings.dlc = v == "1"
        return ["OK"]

    def _at_set_protocol(self, digit: str) -> list[str]:
        auto = digit == "0" or len(self._current) == 6  # ATSP An: automatic, trying n first
        self.stored_protocol = (digit, auto)
        self._select(digit, auto)
        return ["OK"]

    def _at_try_protocol(self, digit: str) -> list[str]:
        self._select(digit, digit == "0" or len(self._current) == 6)
        return ["OK"]

    def _at_describe(self) -> list[str]:
        s = self.settings
        shown = s.detected or (s.protocol if s.protocol != "0" else None)
        if not s.auto:
            return [PROTOCOL_NAMES[s.protocol]]
        return ["AUTO" if shown is None else "AUTO, " + PROTOCOL_NAMES[shown]]

    def _at_describe_number(self) -> list[str]:
        s = self.settings
        return ["A" + (s.detected or s.protocol)] if s.auto else [s.protocol]

    def _at_voltage(self) -> list[str]:
        return [f"{self.voltage:.1f}V"]

    def _at_header(self, value: str) -> list[str]:
        self.settings.header = int(value, 16)
        self.settings.header_digits = len(value)
        return ["OK"]

    def _at_caf(self, v: str) -> list[str]:
        self.settings.caf = v == "1"
        return ["OK"]

    def _at_cfc(self, v: str) -> list[str]:
        self.settings.cfc = v == "1"
        return ["OK"]

    def _at_adaptive(self, v: str) -> list[str]:
        self.settings.adaptive = int(v)
        return ["OK"]

    def _at_timeout(self, value: str) -> list[str]:
        v = int(value, 16)
        self.settings.st = v if v else DEFAULT_ST
        return ["OK"]

    def _at_receive_address(self, value: str | None) -> list[str]:
        self.settings.rx_filter = None if value is None else int(value, 16)
        return ["OK"]

    # -- OBD requests ---------------------------------------------------------------------------------------
    def _obd(self, command: str) -> list[str]:
        if not _HEX.match(command):
            return ["?"]
        expect = None
        if len(command) % 2:
            expect = int(command[-1], 16)
            command = command[:-1]
            if expect == 0:
                return ["?"]
        payload = bytes.fromhex(command)
        s = self.settings
        if not payload or len(payload) > (7 if s.caf else 8):
            return ["?"]
        self.requests += 1
        lines: list[str] = []
        if s.auto and s.detected is None:
            lines.append("SEARCHING...")
            first = s.protocol if s.protocol in CAN_PROTOCOLS else None
            order = [first] if first else []
            order += [p for p in (self._can_protocol(False), self._can_protocol(True)) if p not in order]
            for digit in order:
                result = self._send(payload, expect, CAN_PROTOCOLS[digit])
                if result.frames:
                    s.detected = digit
                    return lines + self._format(result)
                if result.error:
                    self.errors += 1
                    return lines + [result.error]
            return lines + ["UNABLE TO CONNECT"]
        digit = s.detected if s.auto else s.protocol
        if digit not in CAN_PROTOCOLS:
            return ["UNABLE TO CONNECT"]
        result = self._send(payload, expect, CAN_PROTOCOLS[digit])
        if result.error:
            self.errors += 1
        if not result.frames:
            return [result.error or "NO DATA"]
        return self._format(result)

    def _can_protocol(self, extended: bool) -> str:
        if extended:
            return "9" if self.rate_250k else "7"
        return "8" if self.rate_250k else "6"

    def _send(self, payload: bytes, expect: int | None, extended: bool) -> ExchangeResult:
        s = self.settings
        if extended:
            can_id = FUNCTIONAL_29
            if s.header is not None:
                can_id = s.header if s.header_digits == 8 else (0x18 << 24) | (s.header & 0xFFFFFF)
            can_id &= 0x1FFFFFFF
            tester = can_id & 0xFF
            code, mask = (0x18DA0000 | (tester << 8)), 0x1FFFFF00
        else:
            can_id = FUNCTIONAL_11 if s.header is None else s.header & 0x7FF
            code, mask = 0x7E8, 0x7F8
        if s.rx_filter is not None:
            code, mask = s.rx_filter, (0x1FFFFFFF if extended else 0x7FF)
        data = (bytes((len(payload),)) + payload).ljust(8, b"\0") if s.caf else payload
        ex = Exchange(frame=CanFrame(can_id, data, extended), rx_code=code, rx_mask=mask,
                      timeout_s=s.st * ST_UNIT_S, expect=expect, adaptive=s.adaptive,
                      flow_control=s.caf and s.cfc, caf=s.caf)
        try:
            result = self.exchange(ex)
        except Exception:  # the host reports bus faults as results; a bug there must not kill the adapter
            return ExchangeResult([], "CAN ERROR")
        return result if isinstance(result, ExchangeResult) else ExchangeResult([], "CAN ERROR")

    # -- answer formatting ----------------------------------------------------------------------------------
    def _hex(self, data: bytes) -> str:
        if self.settings.spaces:
            return "".join(f"{b:02X} " for b in data)
        return data.hex().upper()

    def _ident(self, frame: CanFrame) -> str:
        s = self.settings
        if frame.extended:
            text = self._hex(frame.can_id.to_bytes(4, "big"))
        else:
            text = f"{frame.can_id:03X}" + (" " if s.spaces else "")
        if s.dlc:
            text += f"{len(frame.data):X}" + (" " if s.spaces else "")
        return text

    def _format(self, result: ExchangeResult) -> list[str]:
        s = self.settings
        lines = []
        for frame in result.frames:
            data = frame.data
            kind = frame_type(data)
            if not s.caf:
                body = self._hex(data)
            elif kind == 0 and 1 <= (data[0] & 0x0F) <= len(data) - 1:
                n = data[0] & 0x0F
                body = self._hex(data[: 1 + n] if s.headers else data[1 : 1 + n])
            elif s.headers or kind not in (1, 2) or (kind == 1 and len(data) < 2):
                body = self._hex(data)
            elif kind == 1:
                total = ((data[0] & 0x0F) << 8) | data[1]
                lines.append(f"{total:03X}")
                body = "0:" + (" " if s.spaces else "") + self._hex(data[2:])
            else:
                body = f"{data[0] & 0x0F:X}:" + (" " if s.spaces else "") + self._hex(data[1:])
            lines.append((self._ident(frame) if s.headers else "") + body)
        if result.error:
            lines.append(result.error)
        return lines
