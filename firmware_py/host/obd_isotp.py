"""Host layer: the OBD-II ISO-TP server of the monitor ECU (can-isotp on a python-can bus).

Three ISO-TP stacks on the host's bus and ``can.Notifier`` (they read through the notifier and never call
``bus.recv``, so the monitor's own listener keeps receiving sensor frames):

- functional (``FilteredStack``, a ``NotifierBasedCanStack``): receive-only (listen mode) on 0x7DF (IDs from the
  "frames" calibrations); a functional request is always a single frame;
- physical (``FilteredStack``): rx 0x7E0; it reassembles physical multi-frame requests and sends their flow
  control; the tester's flow controls it hands to the sender;
- sender (``DirectStack``: can-isotp's state machine without threads): tx 0x7E8, every answer (also to functional
  requests); its first or single frame leaves in the thread that has the answer, its consecutive frames in the
  notifier's thread that received the flow control, so no frame of an answer waits for a hand-over to another
  thread (each a wait for the interpreter lock on a loaded host). Frames padded to 8 bytes with 0x55; STmin/block
  size from the "obd" calibrations.

A single-frame request is served in the notifier's thread that received it; a reassembled one by a worker thread
per receiving stack. Both call the portable diagnostic dispatcher (``uds_service.handle_k``: J1979 services via
``obd_service``, OBD on UDS itself) under ``lock``, the lock the monitor host also holds while it calls
``dtc.report`` and the cycle functions, so a request always sees a consistent memory. A ticker thread calls the
sender while an answer is pending (STmin-paced consecutive frames; an answer whose flow control never comes).
The sender judges N_Bs on the frames' bus times (``DirectStack._late``), not on when its thread gets to them.
The server owns the kernel's buffers (request, answer, live values: preallocated once, used under ``lock``) and
its calibration arrays (built once); a request costs the kernel no allocation.

Use from the monitor host::

    lock = threading.RLock()
    server = ObdServer(bus, notifier, state_fn=lambda: memory, live_fn=current_live, lock=lock,
                       on_change=persist)  # on_change(state) after a request changed the memory (04)
    server.start()
    ...
    server.stop()

A request that arrives while the previous answer is still pending (a multi-frame answer waiting for the
tester's flow control) abandons that answer (counted in ``abandoned``): at most one answer is pending.

``state_fn`` returns the current ``DtcState`` (the host may replace the object, e.g. after loading the NVM
image); ``live_fn`` returns the live arrays ``(lf, li)`` the monitor step writes (``core/live.py``), or an
``obd_service.Live``, which the server copies into its own live arrays (``obd_service.fill_live``).
``handle_fn(request, functional) -> (answer, changed)``, when given, answers instead of the Python dispatcher (the
C core's handler on its own memory: firmware_py/host/c_monitor.py). Counters: ``requests``, ``answers``, ``silent``,
``errors`` (ISO-TP faults reported by can-isotp, kept in ``last_error``; never raised), ``ignored`` (frames that
ISO 15765-2's receive rules say to ignore, by reason, never passed to can-isotp).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable

import can
import isotp
import numpy as np
from idlemon.firmware.core import dtc, live, obd_service, uds_service
from idlemon.firmware.core.calibration import TABLE

log = logging.getLogger(__name__)


def isotp_params(table=None) -> dict:
    """can-isotp parameters from the "obd" calibration section.

    Timeouts: ISO 15765-2 leaves N_Bs and N_Cr at 1000 ms (can-isotp's defaults); ISO 15765-4, for emissions-
    related diagnostics, sets N_Bs (the sender's wait for a flow control) to 75 ms and N_Cr (the receiver's wait
    for the next consecutive frame) to 150 ms: a multi-frame answer whose flow control does not come is given up
    after 75 ms, a request cut short after 150 ms. N_As / N_Ar (25 ms, a frame's transmission) are the CAN
    driver's, not can-isotp's.
    """
    sec = (table or TABLE)["obd"]
    return dict(
        tx_padding=int(sec["tx_padding"].value),
        tx_data_min_length=8,
        tx_data_length=8,
        stmin=int(sec["stmin_ms"].value),
        blocksize=int(sec["blocksize"].value),
        wftmax=0,
        max_frame_size=4095,
        rx_flowcontrol_timeout=int(sec["n_bs_ms"].value),
        rx_consecutive_frame_timeout=int(sec["n_cr_ms"].value),
    )


# Reasons a frame addressed to the server is ignored before can-isotp sees it (ISO 15765-2 / -4 receive rules
# that can-isotp 2.0 does not apply on classic CAN).
IGNORE_SF_DL_ZERO = "sf_dl_zero"  # SF_DL = 0 is the CAN FD escape; on a classic frame it is ignored
IGNORE_SF_DL_LONG = "sf_dl_long"  # SF_DL larger than the frame carries
IGNORE_FF_DL_SHORT = "ff_dl_short"  # FF_DL < 8: a message that fits a single frame cannot start with a FF
IGNORE_FUNCTIONAL_MULTI = "functional_multi"  # FF/CF/FC on the functional ID: functional requests are single frames
IGNORE_BAD_TYPE = "bad_type"  # empty frame, PCI type 4..15, a CAN FD or remote frame
IGNORE_REASONS = (IGNORE_SF_DL_ZERO, IGNORE_SF_DL_LONG, IGNORE_FF_DL_SHORT, IGNORE_FUNCTIONAL_MULTI, IGNORE_BAD_TYPE)


def classic_rx_violation(data: bytes, functional: bool, is_fd: bool = False, is_remote: bool = False) -> str | None:
    """Why ISO 15765-2/-4 say a received classic-CAN diagnostic frame is to be ignored, or None to accept it.

    Args:
        data: the CAN frame's data bytes (normal 11-bit addressing: byte 0 is the PCI).
        functional: the frame came on the functional request ID (0x7DF).
        is_fd, is_remote: python-can's flags; the OBD IDs carry classic data frames only.
    Returns:
        one of ``IGNORE_REASONS``, or None.
    """
    if is_fd or is_remote or len(data) == 0 or len(data) > 8:
        return IGNORE_BAD_TYPE
    pci = data[0] >> 4
    if pci > 3:
        return IGNORE_BAD_TYPE
    if pci == 0:
        sf_dl = data[0] & 0x0F
        if sf_dl == 0:
            return IGNORE_SF_DL_ZERO
        if sf_dl > len(data) - 1:
            return IGNORE_SF_DL_LONG
        return None
    if functional:
        return IGNORE_FUNCTIONAL_MULTI
    if pci == 1:
        if len(data) < 2:
            return IGNORE_BAD_TYPE
        ff_dl = ((data[0] & 0x0F) << 8) | data[1]
        if 0 < ff_dl < 8:  # 0 is the escape to a 32-bit FF_DL; can-isotp refuses it by its max_frame_size
            return IGNORE_FF_DL_SHORT
    return None



def _screened(stack, msg: can.Message) -> bool:
    """What both stacks do first with a frame on their receive ID: True when it is done with here, counted as
    ignored (an ISO 15765-2 violation, by reason) or a single-frame request served at once by the owner (a single
    frame during a reception still goes to can-isotp: it aborts that reception)."""
    why = classic_rx_violation(bytes(msg.data), stack._functional, msg.is_fd, msg.is_remote_frame)
    if why is not None:
        stack.ignored[why] += 1
        return True
    if stack._on_frame is not None:
        stack._on_frame()
    data = msg.data
    return bool(stack._on_single_frame is not None and data[0] >> 4 == 0 and stack.rx_state == stack.RxState.IDLE
            and stack._on_single_frame(bytes(data[1 : 1 + (data[0] & 0x0F)])))  # fmt: skip

class FilteredStack(isotp.NotifierBasedCanStack):
    """A NotifierBasedCanStack that queues only the frames of its own receive ID that ISO 15765-2 accepts.

    can-isotp's stack puts every bus frame into its reader and wakes its thread for it; on a bus carrying 200
    sensor frames per second (20,000 in fast-forwarded runs) that is most of the monitor's cost. Frames of other
    IDs can never concern this stack, so they are dropped here, before the queue. Frames of its own ID that the
    standard says to ignore (``classic_rx_violation``) are dropped too and counted in ``ignored`` by reason:
    can-isotp would take a classic frame ``00 01 04 ..`` for a CAN FD escape and execute service 04. With
    ``on_flow_control`` the flow controls go there (to the stack that sends the answers) instead of to can-isotp.
    """

    def __init__(self, bus, notifier, *args, address: isotp.Address, functional: bool = False, on_frame=None,
                 on_single_frame=None, on_flow_control=None, **kwargs):  # fmt: skip
        self._rx_id = address.get_rx_arbitration_id()
        self._functional = functional
        self._on_frame = on_frame  # called for every frame this stack takes (the server notes diagnostic activity)
        # on_single_frame(payload) -> True when it served a single-frame request itself (the server's fast path)
        self._on_single_frame = on_single_frame
        # on_flow_control(msg): the flow controls go there (to the stack that sends the answers), not to can-isotp
        self._on_flow_control = on_flow_control
        self.ignored = dict.fromkeys(IGNORE_REASONS, 0)
        super().__init__(bus, notifier, *args, address=address, **kwargs)

    def _on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id != self._rx_id or msg.is_extended_id:
            return
        if _screened(self, msg):
            return
        data = msg.data
        if self._on_flow_control is not None and data[0] >> 4 == 3:
            self._on_flow_control(msg)
            return
        super()._on_message_received(msg)


class DirectStack(isotp.TransportLayerLogic):
    """can-isotp's ISO-TP state machine driven from the notifier's thread, without can-isotp's own threads.

    ``NotifierBasedCanStack`` hands every frame from the notifier's thread to a relay thread and then to its main
    thread, and every answer from the caller to that main thread: three waits for the interpreter lock per frame
    exchange, each up to the switch interval (5 ms) on a host whose other threads are busy. Here the listener
    (``on_message_received``, the notifier's thread) applies ``classic_rx_violation`` (counted in ``ignored``),
    then feeds the frame to can-isotp's ``process()`` at once, so a flow control (to the tester) or the
    consecutive frames it allows (from the tester) leave in the same thread, and ``send`` puts the first frame on
    the bus before it returns. can-isotp builds and parses every frame and keeps every ISO-TP timer (its
    documented use without threads: ``process()`` called by the owner). A flow control or consecutive frame is
    judged against N_Bs / N_Cr on its bus time when it arrives (``_late``). ``tick()`` is the owner's periodic
    call for can-isotp's own timeouts (a frame that never comes) and for consecutive frames paced by an STmin;
    ``tick_delay()`` says when the next one is due. All calls into the state machine hold ``_lock``.

    Args:
        bus: the python-can bus the frames are sent on.
        address: the ``isotp.Address`` (rx/tx IDs).
        params: can-isotp parameters (``isotp_params``).
        functional: the stack receives on the functional ID (multi-frame PCI types are ignored there).
        on_frame: called for every frame the stack takes (diagnostic activity).
        on_single_frame: ``on_single_frame(payload) -> bool``: a single-frame request while no reception is open,
            served by the owner in this thread when it returns True.
        on_request: ``on_request(payload)`` for a payload can-isotp reassembled (multi-frame, or a single frame
            that interrupted a reception), called in the thread that completed it, outside ``_lock``; without
            it the payloads stay in can-isotp's receive queue (``recv``).
        on_active: called when a transfer opens (the owner's ticker then calls ``tick``).
        error_handler: can-isotp's error handler (ISO-TP faults are reported, never raised).
    """

    TICK_S = 0.005  # period of tick() while a transfer is open: the timeouts are noticed within 5 ms

    def __init__(self, bus: can.BusABC, address: isotp.Address, params: dict, *, functional: bool = False,
                 on_frame=None, on_single_frame=None, on_request=None, on_active=None, error_handler=None):  # fmt: skip
        self.bus = bus
        self._rx_id = address.get_rx_arbitration_id()
        self._functional = functional
        self._on_frame = on_frame
        self._on_single_frame = on_single_frame
        self._on_request = on_request
        self._on_active = on_active
        self._inbox: collections.deque = collections.deque()  # frames fed to the next process() call
        self._lock = threading.Lock()
        self.ignored = dict.fromkeys(IGNORE_REASONS, 0)
        # N_Bs / N_Cr are judged on the frames' bus times (``_late``); can-isotp's own timers, which it reads when
        # it processes a frame, are kept at ISO 15765-2's 1000 ms, for a transfer whose next frame never comes
        self.n_bs_s = params.get("rx_flowcontrol_timeout", 1000) / 1000.0
        self.n_cr_s = params.get("rx_consecutive_frame_timeout", 1000) / 1000.0
        params = dict(params, rx_flowcontrol_timeout=max(1000, int(1000 * self.n_bs_s)),
                      rx_consecutive_frame_timeout=max(1000, int(1000 * self.n_cr_s)))  # fmt: skip
        self._t_tx: float | None = None  # bus time of the last frame this stack sent
        self._t_rx: float | None = None  # bus time of the last first or consecutive frame it received
        super().__init__(rxfn=self._rx, txfn=self._tx, address=address, error_handler=error_handler, params=params)

    # -- can-isotp's I/O ------------------------------------------------------------------------------------
    def _rx(self, timeout: float) -> isotp.CanMessage | None:  # never blocks: the frames are already here
        return self._inbox.popleft() if self._inbox else None

    def _tx(self, msg: isotp.CanMessage) -> None:
        self._t_tx = time.time()  # the clock python-can's virtual bus and SocketCAN stamp frames with
        self.bus.send(can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=msg.is_extended_id,
                                  is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch))  # fmt: skip

    def _run(self, raise_errors: bool = False) -> list[bytes]:
        """One pass of can-isotp's state machine (caller holds ``_lock``); returns the payloads it completed
        (taken from can-isotp's receive queue when there is an ``on_request`` to hand them to). A bus that refuses
        a frame (``bus.send`` raising) ends the transfer on the way; the error is raised to the caller with
        ``raise_errors``, else reported to the error handler (never raised into the notifier's thread, which would
        end it)."""
        done: list[bytes] = []
        try:
            self.process()
        except Exception as exc:
            self.stop_sending()
            self.stop_receiving()
            if raise_errors:
                raise
            if self.error_handler is not None:
                self.error_handler(exc)
        while self._on_request is not None:
            req = self.recv(block=False)
            if req is None:
                return done
            done.append(bytes(req))

    def _deliver(self, done: list[bytes], was_active: bool) -> None:
        if not was_active and self._on_active is not None and self.active():
            self._on_active()
        if self._on_request is not None:
            for req in done:
                self._on_request(req)

    @staticmethod
    def _bus_time(msg: can.Message) -> float:
        """The frame's bus time: its timestamp when it is on this host's wall clock (python-can's virtual bus,
        SocketCAN, the python-can-remote hub), else (an interface with a clock of its own) its arrival here."""
        now = time.time()
        return msg.timestamp if now - 10.0 < msg.timestamp <= now + 1.0 else now

    def _late(self, pci: int, t: float) -> isotp.errors.IsoTpError | None:
        """ISO 15765-4's timeouts on bus times (caller holds ``_lock``): a flow control more than N_Bs after this
        stack's last frame, a consecutive frame more than N_Cr after the frame before it (the last one received,
        or the flow control sent). The transfer is ended and the error returned; None for a frame in time.

        can-isotp reads its timers when it processes a frame: a frame that came in time but was processed late (the
        process descheduled, the receiving thread waiting for the interpreter lock) would end the transfer, and a
        complete answer would be lost although every frame was in time."""
        if pci == 3 and self.tx_state == self.TxState.WAIT_FC and self._t_tx is not None:
            if t - self._t_tx > self.n_bs_s:
                self.stop_sending()
                gap = 1e3 * (t - self._t_tx)
                return isotp.errors.FlowControlTimeoutError(
                    f"flow control {gap:.0f} ms after the last frame (N_Bs {1e3 * self.n_bs_s:.0f} ms)"
                )
        elif pci == 2 and self.rx_state == self.RxState.WAIT_CF:
            ref = max(self._t_tx or 0.0, self._t_rx or 0.0)
            if t - ref > self.n_cr_s:
                self.stop_receiving()
                gap = 1e3 * (t - ref)
                return isotp.errors.ConsecutiveFrameTimeoutError(
                    f"consecutive frame {gap:.0f} ms after the frame before (N_Cr {1e3 * self.n_cr_s:.0f} ms)"
                )
        return None

    # -- the owner's interface ------------------------------------------------------------------------------
    def active(self) -> bool:
        """A transfer is open: a reception, or an answer not completely sent."""
        return self.rx_state != self.RxState.IDLE or self.transmitting()

    def on_message_received(self, msg: can.Message) -> None:
        """The notifier's listener."""
        if msg.arbitration_id != self._rx_id or msg.is_extended_id or msg.is_error_frame:
            return
        if _screened(self, msg):
            return
        data = msg.data
        pci = data[0] >> 4
        with self._lock:
            t = self._bus_time(msg)
            late = self._late(pci, t)
            if late is None:
                if pci in (1, 2):
                    self._t_rx = t
                was_active = self.active()
                self._inbox.append(isotp.CanMessage(arbitration_id=msg.arbitration_id, data=bytes(data),
                                                    extended_id=False, is_fd=False))  # fmt: skip
                done = self._run()
        if late is not None:
            if self.error_handler is not None:
                self.error_handler(late)
            return  # the late frame is not processed: the transfer it belonged to has ended
        self._deliver(done, was_active)

    def send_now(self, payload: bytes) -> bool:
        """Send ``payload``: a single frame, or a first frame whose consecutive frames follow the tester's flow
        control. A previous answer still pending (its flow control not come) is abandoned first: returns True then
        (at most one answer is pending, so a request flood cannot queue answers without bound). Raises what
        ``bus.send`` raises for the first frame."""
        with self._lock:
            abandoned = self.transmitting()
            if abandoned:
                self.stop_sending()
                self.clear_tx_queue()
            was_active = self.active()
            self.send(payload)
            done = self._run(raise_errors=True)  # the caller counts an answer that did not go out
        self._deliver(done, was_active)
        return abandoned

    def tick(self) -> None:
        """The periodic call while a transfer is open: timeouts, STmin-paced consecutive frames."""
        with self._lock:
            was_active = self.active()
            done = self._run()
        self._deliver(done, was_active)

    def tick_delay(self) -> float | None:
        """Seconds until ``tick`` is due, or None while no transfer is open."""
        with self._lock:
            if self.is_tx_transmitting_cf() and not self.is_rx_active():
                return min(self.next_cf_delay() or 0.0, self.TICK_S)
            return self.TICK_S if self.active() else None


# One request of every kind the handler answers (J1979 and OBD on UDS), for warm_up
WARM_UP_REQUESTS = (
    b"\x01\x00", b"\x01\x01\x41", b"\x01\x0c\x0b\x05", b"\x02\x02\x00", b"\x02\x0b\x00\x0c\x00", b"\x03",
    b"\x07", b"\x0a", b"\x06\x00", b"\x06\xe1", b"\x09\x02", b"\x22\xfd\x00", b"\x22\xfd\x01", b"\x22\xfd\x02",
    b"\x22\xf4\x01", b"\x19\x02\xff", b"\x19\x42\x33\x08\xff", b"\x19\x55\x33", b"\x19\x03",
    b"\x19\x04\x05\x07\x00\x00", b"\x22\xf6\x00", b"\x22\xf8\x02", b"\x04", b"\x14\xff\xff\x33",
)  # fmt: skip


def warm_up(cal, ucal, live_dtype=np.float64) -> None:
    """Compile (or load from numba's cache) the service handler's jitted paths before the first request.

    On a fresh install the first answers of each kind otherwise wait for the compiler, seconds: longer than a scan
    tool waits (NO DATA). A scratch DTC memory with a confirmed DTC answers one request of every kind, on float64
    live arrays and, when the monitor hands the server live arrays of another type (``live_dtype``: float32 for
    detectors in float32), on those too."""
    st = dtc.init(dtc.make_cal())
    for cycle in (1, 2):
        dtc.operation_cycle_start(st, cycle)
        dtc.report(st, 0, True, cycle * 1000, 22.5, 800.0, 0.0, 5.0, 80.0)
        dtc.operation_cycle_end(st, True)
    lv = obd_service.Live(22.5, 800.0, 0.0, 80.0, 5.0, True)
    for req in WARM_UP_REQUESTS:
        for functional in (True, False):
            uds_service.handle(req, functional, st, lv, cal, ucal)
    if np.dtype(live_dtype) != np.float64:
        lf, li = live.make(live_dtype)
        ci, cb = obd_service.cal_arrays(cal, ucal)
        req = obd_service.request_array(b"\x01\x0c")
        out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        uds_service.handle_k(req, req.size, False, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out)


class ObdServer:
    """OBD-II server: answers 0x7DF / 0x7E0 requests on 0x7E8 from the DTC memory and live values."""

    def __init__(
        self,
        bus: can.BusABC,
        notifier: can.Notifier,
        state_fn: Callable,
        live_fn: Callable,
        lock=None,
        on_change: Callable | None = None,
        table=None,
        handle_fn: Callable | None = None,
    ):
        table = table or TABLE
        ids = table["frames"]
        self.bus = bus
        self.notifier = notifier
        self.state_fn = state_fn
        self.live_fn = live_fn
        self.lock = lock if lock is not None else threading.RLock()
        self.on_change = on_change
        # handle_fn(request, functional) -> (answer or None, memory changed): another core's handler (the C
        # port's, on its own memory and live values) in place of the Python dispatcher; called under ``lock``
        self.handle_fn = handle_fn
        self.cal = obd_service.make_cal(table)
        self.ucal = uds_service.make_cal(table)  # which protocols (J1979, J1979-2) the dispatcher serves
        # the handler kernel's arrays: calibration (built once), request / answer / live buffers (used under lock)
        self._ci, self._cb = obd_service.cal_arrays(self.cal, self.ucal)
        self._req = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)  # ISO-TP's largest message on classic CAN
        self._out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        self._lf, self._li = live.make(np.float64)
        self.functional_id = int(ids["obd_functional_id"].value)
        self.rx_id = int(ids["obd_request_id"].value)
        self.tx_id = int(ids["obd_response_id"].value)
        self.params = isotp_params(table)
        self.requests = 0
        self.answers = 0
        self.silent = 0
        self.abandoned = 0  # answers dropped because a newer request came before they were taken
        self.errors = 0
        self._ignored_stopped = dict.fromkeys(IGNORE_REASONS, 0)  # counts of stacks already stopped
        self.last_error: Exception | None = None
        self.last_activity = -1.0  # time.monotonic() of the last diagnostic frame taken or answer sent
        self._stop = threading.Event()
        self._wake = threading.Event()  # an answer went out as a first frame: the ticker starts calling the sender
        self._threads: list[threading.Thread] = []
        self.physical: isotp.NotifierBasedCanStack | None = None  # receives physical requests (multi-frame too)
        self.functional: isotp.NotifierBasedCanStack | None = None
        self.sender: DirectStack | None = None  # sends every answer; takes the tester's flow controls

    # -- life cycle -----------------------------------------------------------------------------------------
    def start(self) -> None:
        if self._threads:
            raise RuntimeError("ObdServer already started")
        if self.handle_fn is None:  # (another core's handler has nothing to compile)
            with self.lock:
                lv = self.live_fn()  # the monitor's live arrays (their float type is what the kernel is compiled for)
            warm_up(self.cal, self.ucal, lv[0].dtype if isinstance(lv, tuple) else np.float64)
        addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=self.tx_id, rxid=self.rx_id)
        self.sender = DirectStack(self.bus, addr, self.params, on_active=self._wake.set, error_handler=self._on_error)
        self.physical = FilteredStack(self.bus, self.notifier, address=addr, error_handler=self._on_error,
                                      params=self.params, on_frame=self._note_activity,
                                      on_single_frame=lambda req: self._serve_now(req, False),
                                      on_flow_control=self.sender.on_message_received)  # fmt: skip
        faddr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=self.tx_id, rxid=self.functional_id)
        self.functional = FilteredStack(
            self.bus,
            self.notifier,
            address=faddr,
            functional=True,
            on_frame=self._note_activity,
            on_single_frame=lambda req: self._serve_now(req, True),
            error_handler=self._on_error,
            params=dict(self.params, listen_mode=True),
        )
        self.physical.start()
        self.functional.start()
        self._stop.clear()
        ticker = threading.Thread(target=self._tick, daemon=True, name="obd-server-ticker")
        ticker.start()
        self._threads.append(ticker)
        for stack, functional in ((self.physical, False), (self.functional, True)):
            t = threading.Thread(
                target=self._serve,
                args=(stack, functional),
                daemon=True,
                name=f"obd-server-{'functional' if functional else 'physical'}",
            )
            t.start()
            self._threads.append(t)

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads = []
        for stack in (self.functional, self.physical):
            if stack is not None:
                stack.stop()
                for k, v in stack.ignored.items():
                    self._ignored_stopped[k] += v
        self.functional = self.physical = self.sender = None

    def __enter__(self) -> ObdServer:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- work -----------------------------------------------------------------------------------------------
    @property
    def ignored(self) -> dict[str, int]:
        """Frames on the request IDs ignored by ISO 15765-2's receive rules, by reason (both stacks, since creation)."""
        out = dict(self._ignored_stopped)
        for stack in (self.physical, self.functional):
            if stack is not None:
                for k, v in stack.ignored.items():
                    out[k] += v
        return out

    def _note_activity(self) -> None:
        self.last_activity = time.monotonic()

    def busy(self, window_s: float = 0.02) -> bool:
        """True while a diagnostic exchange is going on: a request frame came within ``window_s``, or an answer
        is being sent. The monitor host yields the processor between sensor frames then (its priority path)."""
        if time.monotonic() - self.last_activity < window_s:
            return True
        sender = self.sender
        return sender is not None and sender.transmitting()

    def _on_error(self, error: Exception) -> None:
        self.errors += 1
        self.last_error = error
        log.debug("ISO-TP: %s", error)

    def answer(self, request: bytes, functional: bool) -> bytes | None:
        """Run the service handler on one request under the memory lock (also usable without a bus)."""
        n = len(request)
        if self.handle_fn is not None:
            with self.lock:
                ans, changed = self.handle_fn(request, bool(functional))
                if changed and self.on_change is not None:
                    self.on_change(self.state_fn())
            return ans
        with self.lock:
            st = self.state_fn()
            lv = self.live_fn()
            if isinstance(lv, tuple):
                lf, li = lv  # the monitor step's live arrays
            else:
                obd_service.fill_live(lv, self._lf, self._li)
                lf, li = self._lf, self._li
            if n > self._req.size:  # longer than ISO-TP carries: never from the stacks, kept safe for direct callers
                self._req = np.zeros(n, dtype=np.uint8)
            self._req[:n] = np.frombuffer(request, dtype=np.uint8)
            before = st.generation
            k = uds_service.handle_k(self._req, n, bool(functional), st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li,
                                     self._ci, self._cb, self._out)  # fmt: skip
            ans = bytes(self._out[:k]) if k else None
            changed = st.generation != before
            if changed and self.on_change is not None:
                self.on_change(st)
        return ans

    def _serve_now(self, req: bytes, functional: bool) -> bool:
        """The fast path: a single-frame request is answered in the receiving thread (no hand-over to the stack's
        and the server's threads: each costs a thread switch on a loaded host). Returns True when served."""
        if self.physical is None or self._stop.is_set():
            return False
        self._respond(req, functional)
        return True

    def _respond(self, req: bytes, functional: bool) -> None:
        self.requests += 1
        try:
            ans = self.answer(req, functional)
        except Exception as exc:  # a bug must not kill the server thread: count it
            self._on_error(exc)
            log.exception("OBD service handler failed on %s", req.hex())
            return
        if ans is None:
            self.silent += 1
            return
        try:
            # A new request before the tester took the previous answer (e.g. it never sent the flow control of a
            # multi-frame answer) abandons that answer: the newest request wins, at most one answer is pending,
            # and a request flood cannot queue answers without bound.
            sender = self.sender
            if sender is None:  # stopped meanwhile
                return
            if sender.send_now(ans):
                self.abandoned += 1
            self.answers += 1
            self.last_activity = time.monotonic()
        except Exception as exc:
            self._on_error(exc)

    def _tick(self) -> None:
        """The ticker thread: while an answer is being sent, calls the sender for consecutive frames paced by the
        tester's STmin and can-isotp's own timeout of a flow control that never comes (a late one is refused on its
        bus time when it arrives); otherwise it sleeps until an answer starts."""
        while not self._stop.is_set():
            self._wake.clear()
            sender = self.sender
            due = None
            if sender is not None:
                sender.tick()
                due = sender.tick_delay()
            self._wake.wait(0.5 if due is None else due)

    def _serve(self, stack: isotp.NotifierBasedCanStack, functional: bool) -> None:
        """Requests can-isotp reassembled (multi-frame ones, and single frames that ended a reception)."""
        while not self._stop.is_set():
            req = stack.recv(block=True, timeout=0.1)
            if req is not None:
                self._respond(bytes(req), functional)
