"""Host layer of the ELM327 bridge: the bus exchange on python-can, and the pty / TCP transports.

``BusExchange(bus)`` is the ``exchange`` callable of ``tools/elm327.Elm327``: it sends the request frame
(functional 0x7DF unless ATSH set another header), collects every frame the receive filter accepts
(0x7E8-0x7EF by default: every ECU that answers), sends the ISO-TP flow control ``30 00 00`` for each first
frame to that ECU's physical ID (responder - 8), and stops:

- after ``timeout_s`` (ATST, 200 ms by default) without a first frame -> the engine prints NO DATA;
- while a multi-frame answer is incomplete, ``timeout_s`` after each frame;
- after an NRC 0x78 (response pending), up to 5 s for that ECU's next frame;
- otherwise after the adaptive wait (ATAT1: 4 x the slowest recent first-answer latency + 10 ms, at least
  20 ms; ATAT2: 2 x + 5 ms, at least 10 ms; never more than ``timeout_s``; ATAT0: ``timeout_s``) with no
  further frame -- a slower second ECU needs ATAT0 or a larger ATST, as with a real ELM327;
- at once when the fast-mode count (``01001``) is reached and no message is incomplete.

A failed send (``can.CanError``, ``OSError``) answers ``CAN ERROR``; so does a receive fault the notifier
reports. Frames are read through a ``can.Notifier`` and queued only while an exchange runs.

Transports (one client at a time, like the adapter; the engine's settings persist across clients):

- ``PtyBridge``: a pseudo-terminal (``path`` is the slave, e.g. ``/dev/pts/3``). The bridge keeps the slave
  open itself, so a client that closes it (even in the middle of an answer) does not hang the pty up; the
  next client opens the same path.
- ``TcpBridge``: a TCP server on a loopback address only (``127.0.0.1:35000`` is what Wi-Fi adapters use);
  a client that disconnects, even mid-answer, is dropped and the next one accepted.

Both write without blocking. Output the client does not read stays queued (beyond the kernel's buffers:
the pty's, or a 4 KB socket send buffer) up to ``TX_BUFFER`` (512) bytes like the ELM327's transmit
buffer; what would exceed it is dropped and the adapter prints ``BUFFER FULL`` (then ``>``) once the client
reads again. On the pty, new input also discards queued output: it can only be an answer that a client
which has gone away never read (a real ELM327 abandons an answer when a character arrives, too).
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import os
import queue
import select
import socket
import threading
import time
import tty

import can
from idlemon.tools.tester.elm327 import (
    PENDING_TIMEOUT_S,
    CanFrame,
    Elm327,
    Exchange,
    ExchangeResult,
    Reassembly,
    flow_control_for,
    frame_type,
)

from idlemon.errors import ConfigError

log = logging.getLogger(__name__)

TX_BUFFER = 512  # bytes: the ELM327's RS232 transmit buffer
POLL_S = 0.05  # how often serving threads look at their stop flag
WAS_FULL = b"\rBUFFER FULL\r\r>"
SOCKET_SNDBUF = 4096  # TCP send buffer: small, so a client that stops reading meets BUFFER FULL soon


class _Listener(can.Listener):
    def __init__(self, owner: BusExchange):
        self.owner = owner

    def on_message_received(self, msg: can.Message) -> None:
        self.owner._received(msg)

    def on_error(self, exc: Exception) -> None:
        self.owner.bus_error = exc
        log.warning("bus receive failed: %s", exc)


class BusExchange:
    """The engine's ``exchange`` on a python-can bus (see the module doc). ``close()`` stops the notifier."""

    def __init__(self, bus: can.BusABC, notifier: can.Notifier | None = None):
        self.bus = bus
        self._queue: queue.Queue = queue.Queue()
        self._active: Exchange | None = None
        self._own_notifier = notifier is None
        self.notifier = notifier if notifier is not None else can.Notifier(bus, [], timeout=POLL_S)
        self._listener = _Listener(self)
        self.notifier.add_listener(self._listener)
        self.latency_s = 0.0  # slowest recent request -> first answer (decays by 1/2 per answered request)
        self.bus_error: Exception | None = None
        self.exchanges = 0
        self.send_errors = 0

    def _received(self, msg: can.Message) -> None:
        ex = self._active
        if ex is None or msg.is_error_frame or msg.is_remote_frame:
            return
        frame = CanFrame(msg.arbitration_id, bytes(msg.data), bool(msg.is_extended_id))
        if ex.accepts(frame):
            self._queue.put((time.monotonic(), frame))

    def close(self) -> None:
        self.notifier.remove_listener(self._listener)
        if self._own_notifier:
            self.notifier.stop()

    def _send(self, frame: CanFrame) -> bool:
        try:
            self.bus.send(can.Message(arbitration_id=frame.can_id, data=frame.data,
                                      is_extended_id=frame.extended), timeout=0.05)
            return True
        except (can.CanError, OSError, ValueError) as exc:
            self.send_errors += 1
            log.debug("send failed: %s", exc)
            return False

    def _adaptive_wait(self, ex: Exchange) -> float:
        if ex.adaptive == 1:
            wait = max(0.020, 4 * self.latency_s + 0.010)
        elif ex.adaptive == 2:
            wait = max(0.010, 2 * self.latency_s + 0.005)
        else:
            wait = ex.timeout_s
        return min(wait, ex.timeout_s)

    def __call__(self, ex: Exchange) -> ExchangeResult:
        self.exchanges += 1
        if self.bus_error is not None:
            return ExchangeResult([], "CAN ERROR")
        while not self._queue.empty():
            self._queue.get_nowait()
        self._active = ex
        try:
            return self._collect(ex)
        finally:
            self._active = None

    def _collect(self, ex: Exchange) -> ExchangeResult:
        t_sent = time.monotonic()
        if not self._send(ex.frame):
            return ExchangeResult([], "CAN ERROR")
        deadline = t_sent + ex.timeout_s
        frames: list[CanFrame] = []
        asm = Reassembly()
        error = None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                t, frame = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if not frames:
                self.latency_s = max(t - t_sent, self.latency_s / 2)
            frames.append(frame)
            asm.add(frame)
            if ex.flow_control and frame_type(frame.data) == 1 and not self._send(flow_control_for(frame)):
                error = "CAN ERROR"
                break
            if ex.expect is not None and asm.frames >= ex.expect and not asm.incomplete and not asm.pending:
                break
            if asm.pending:
                deadline = t + PENDING_TIMEOUT_S
            elif asm.incomplete:
                deadline = t + ex.timeout_s
            else:
                deadline = t + self._adaptive_wait(ex)
        if error is None and self.bus_error is not None:
            error = "CAN ERROR"
        return ExchangeResult(frames, error)


# --- transports -------------------------------------------------------------------------------------------
class _Output:
    """Non-blocking writer with the ELM327's 512-byte transmit buffer (BUFFER FULL when it overflows)."""

    def __init__(self, write):
        self._write = write  # write(bytes) -> bytes written; raises BlockingIOError / OSError
        self.pending = bytearray()
        self.full = False  # output was dropped; BUFFER FULL is queued
        self.dropped = 0

    def put(self, data: bytes) -> None:
        if self.full:
            self.dropped += len(data)
            return
        self.pending += data
        self.flush()
        if len(self.pending) > TX_BUFFER:
            keep = TX_BUFFER - len(WAS_FULL)
            self.dropped += len(self.pending) - keep
            del self.pending[keep:]
            self.pending += WAS_FULL
            self.full = True

    def flush(self) -> None:
        while self.pending:
            try:
                n = self._write(bytes(self.pending))
            except BlockingIOError:
                return
            if not n:
                return
            del self.pending[:n]
        self.full = False

    def clear(self) -> None:
        self.pending.clear()
        self.full = False


class _Bridge:
    """Serving thread common to the transports: read, ``engine.feed``, write."""

    name = "elm327"

    def __init__(self, engine: Elm327):
        self.engine = engine
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.clients = 0

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("bridge already started")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._close()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        try:
            self._serve()
        except BaseException as exc:  # kept for the owner (tests, CLI); never dies silently
            self.error = exc
            log.exception("ELM327 bridge stopped")

    def _serve(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError


class PtyBridge(_Bridge):
    """The engine on a pseudo-terminal; ``path`` is what the client opens."""

    name = "elm327-pty"

    def __init__(self, engine: Elm327):
        super().__init__(engine)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.output = _Output(lambda b: os.write(self.master, b))

    def _serve(self) -> None:
        while not self._stop.is_set():
            want_w = [self.master] if self.output.pending else []
            r, w, _ = select.select([self.master], want_w, [], POLL_S)
            if w:
                self.output.flush()
            if not r:
                continue
            try:
                data = os.read(self.master, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:  # EIO: no slave open (cannot happen while we hold it); keep serving
                if exc.errno != errno.EIO:
                    raise
                time.sleep(POLL_S)
                continue
            if data:
                self.output.clear()  # an answer the client never read is stale once it types again
                self.output.put(self.engine.feed(data))

    def _close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master = self.slave = -1


def parse_tcp_address(text: str) -> tuple[str, int]:
    """``127.0.0.1:35000``, ``localhost:35000``, ``[::1]:35000``, ``35000`` -> (host, port); loopback only."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "127.0.0.1", text
    host = host.strip("[]") or "127.0.0.1"
    if host == "localhost":
        host = "127.0.0.1"
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError("tcp", f"{text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ConfigError("tcp", f"{text!r}: port {port} is outside 0-65535")
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise ConfigError("tcp", f"{text!r}: {host!r} is not an IP address (use 127.0.0.1)") from None
    if not addr.is_loopback:
        raise ConfigError("tcp", f"{text!r}: only loopback addresses are allowed (127.0.0.1, ::1)")
    return str(addr), port


class TcpBridge(_Bridge):
    """The engine on a loopback TCP server, one client at a time; ``address`` is the bound (host, port)."""

    name = "elm327-tcp"

    def __init__(self, engine: Elm327, host: str = "127.0.0.1", port: int = 35000):
        super().__init__(engine)
        host, port = parse_tcp_address(f"[{host}]:{port}")
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.server = socket.socket(family, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.server.bind((host, port))
        except OSError as exc:
            self.server.close()
            raise ConfigError("tcp", f"cannot listen on {host}:{port}: {exc.strerror}") from None
        self.server.listen(1)
        self.server.setblocking(False)
        self.address = self.server.getsockname()[:2]
        self.conn: socket.socket | None = None

    def _serve(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.server], [], [], POLL_S)
            if not r:
                continue
            try:
                conn, _peer = self.server.accept()
            except BlockingIOError:
                continue
            self.clients += 1
            self.conn = conn
            try:
                self._client(conn)
            finally:
                self.conn = None
                conn.close()

    def _client(self, conn: socket.socket) -> None:
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_SNDBUF)
        out = _Output(conn.send)
        self.engine.discard_input()
        while not self._stop.is_set():
            r, w, _ = select.select([conn], [conn] if out.pending else [], [], POLL_S)
            try:
                if w:
                    out.flush()
                if not r:
                    continue
                data = conn.recv(4096)
                if not data:
                    return  # client closed
                out.put(self.engine.feed(data))
            except BlockingIOError:
                continue
            except OSError as exc:  # reset / broken pipe: the client went away, mid-answer or not
                log.debug("client dropped: %s", exc)
                return

    def _close(self) -> None:
        try:
            self.server.close()
        except OSError:
            pass
