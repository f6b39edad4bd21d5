"""Which bus the bench uses, and the python-can-remote hub the kit can start on 127.0.0.1.

``BusConfig`` holds what ``--can-interface``, ``--can-channel`` and ``--can-bitrate`` named (validated once by
the project's ``busargs``: unknown interfaces, ``udp_multicast`` and a missing channel are refused with the field
named). Every node of the bench opens its own ``can.Bus`` from it (``open``), so the simulator ECU, the tester and
the harness, and the monitor ECU when it is the device under test, meet as separate nodes would on a real bus.
The default, an in-process ``virtual`` bus, gets a fresh channel per test: nothing leaks from one test to the next.

On every other interface the bench's own nodes (the simulator ECU, the harness, the tester) share one handle, as
they would share the test PC's one CAN adapter (``SharedBus``): the frames they send leave in the order they were
sent, and reach each other locally. That order matters on a python-can-remote hub, where separate connections are
separate queues: a tester request sent on its own connection could overtake the simulator's last frames on theirs
and be answered from an older state. An adapter that allows one handle per channel is served the same way. The
device under test (the project's monitor, or yours) is another node: its own handle, its own connection.
"""

from __future__ import annotations

import itertools
import os
import queue
import threading
from dataclasses import dataclass, field, replace
from typing import Any

import can
from idlemon.firmware.core import frames as F
from idlemon.tools import busargs

_counter = itertools.count()

# What each bench node needs to receive (the rest is filtered where the interface can: on a hub, by the server)
TESTER_FILTERS = [{"can_id": 0x7E8, "can_mask": 0x7FF, "extended": False}]
SIM_FILTERS = [{"can_id": F.HARNESS_ID, "can_mask": 0x7FF, "extended": False}]


def unique_channel(prefix: str = "hil") -> str:
    """A virtual channel name no other test of this process uses."""
    return f"{prefix}-{os.getpid()}-{next(_counter)}"


@dataclass(frozen=True)
class BusConfig:
    """The bench's bus: python-can ``can.Bus`` keyword arguments (``interface``, ``channel``, ``bitrate`` ...).

    ``hub``: the kit's hub, if any.
    """

    config: dict = field(default_factory=dict)
    hub: Hub | None = None

    @property
    def interface(self) -> str:
        return self.config["interface"]

    @property
    def in_process(self) -> bool:
        """True for ``virtual``: every node must live in this Python process."""
        return self.interface == "virtual"

    def describe(self) -> str:
        return busargs.describe(self.config)

    def for_test(self) -> BusConfig:
        """A virtual bus gets a fresh channel per test; every other interface is the bus the user named."""
        if self.in_process and self.config.get("channel") in (None, busargs.DEFAULT_CHANNEL):
            return replace(self, config={**self.config, "channel": unique_channel()})
        return self

    def open(self, **kw: Any) -> can.BusABC:
        """Open a handle of its own on the bus (the caller shuts it down). ``ConfigError`` names the failing field."""
        return busargs.open_bus(None, **{**self.config, **kw})

    def cli_args(self) -> list[str]:
        """The same bus as ``idlemon`` command-line arguments (for an ECU in another process); [] for virtual."""
        if self.in_process:
            return []
        out = ["-i", self.interface, "-c", str(self.config["channel"])]
        if self.config.get("bitrate"):
            out += ["-b", str(self.config["bitrate"])]
        return out


def resolve(interface: str | None, channel: str | None, bitrate: int | None, *, hub: Hub | None = None) -> BusConfig:
    """Validate the options into a ``BusConfig`` (``ConfigError`` naming the field). Default: ``virtual``."""
    if hub is not None:
        interface, channel = "remote", hub.url
    cfg = busargs.bus_config(None, interface=interface or busargs.DEFAULT_INTERFACE, channel=channel,
                             bitrate=bitrate)  # fmt: skip
    return BusConfig(cfg, hub=hub)


class Hub:
    """A python-can-remote hub on 127.0.0.1 (never 0.0.0.0), a free port, in a thread of this process.

    Every node joins it as a ``remote`` client (``ws://127.0.0.1:PORT/``), from this process or from others;
    the server bridges them on one private virtual channel."""

    def __init__(self):
        from can_remote.server import RemoteServer

        self.channel = unique_channel("hub")
        self.server = RemoteServer("127.0.0.1", 0, interface="virtual", channel=self.channel)
        if self.server.server_address[0] != "127.0.0.1":  # pragma: no cover - the constructor bound elsewhere
            self.server.server_close()
            raise RuntimeError(f"the hub bound {self.server.server_address}, not loopback")
        self.port = self.server.server_port
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05},
                                        name="idlemon-hil-hub", daemon=True)  # fmt: skip
        self._thread.start()

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(5)


def _matches(filters, msg: can.Message) -> bool:
    if not filters:
        return True
    for f in filters:
        mask = f["can_mask"]
        if (msg.arbitration_id & mask) == (f["can_id"] & mask) and f.get("extended", msg.is_extended_id) == (
            msg.is_extended_id
        ):
            return True
    return False


class SharedBus:
    """One real handle shared by this process's bench nodes (see the module doc); ``handle`` gives each node a
    ``can.BusABC`` of its own: what one node sends goes on the bus and to the other nodes' queues."""

    def __init__(self, bus: can.BusABC):
        self.bus = bus
        self._lock = threading.Lock()
        self._handles: list[NodeBus] = []
        self.notifier = can.Notifier(bus, [self._dispatch], timeout=0.05)

    def _dispatch(self, msg: can.Message, sender: NodeBus | None = None) -> None:
        for h in list(self._handles):
            if h is not sender and _matches(h.node_filters, msg):
                h.queue.put(msg)

    def send(self, msg: can.Message, timeout: float | None, sender: NodeBus) -> None:
        with self._lock:  # one frame at a time on the real handle, in the order of the calls
            self.bus.send(msg, timeout)
            self._dispatch(msg, sender)

    def handle(self, can_filters=None) -> NodeBus:
        h = NodeBus(self, can_filters)
        self._handles.append(h)
        return h

    def remove(self, handle: NodeBus) -> None:
        if handle in self._handles:
            self._handles.remove(handle)

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


class NodeBus(can.BusABC):
    """One bench node's view of a ``SharedBus`` (receives what matches its filters, from the bus and the others)."""

    def __init__(self, shared: SharedBus, can_filters=None):
        self.shared = shared
        self.node_filters = list(can_filters or [])
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.channel_info = f"bench node on {shared.bus.channel_info}"
        super().__init__(channel=None)

    def _recv_internal(self, timeout):
        try:
            return self.queue.get(timeout=timeout) if timeout is None or timeout > 0 else self.queue.get_nowait(), True
        except queue.Empty:
            return None, True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.shared.send(msg, timeout, self)

    def shutdown(self) -> None:
        self.shared.remove(self)
        super().shutdown()


class Nodes:
    """The bench nodes' handles for one test: separate ``virtual`` buses in this process, else one ``SharedBus``."""

    def __init__(self, cfg: BusConfig):
        self.cfg = cfg
        self.shared = None
        if not cfg.in_process:  # the real handle receives only what some bench node needs
            self.shared = SharedBus(cfg.open(can_filters=TESTER_FILTERS + SIM_FILTERS))

    def open(self, can_filters=None) -> can.BusABC:
        if self.shared is None:
            return self.cfg.open(can_filters=can_filters)
        return self.shared.handle(can_filters)

    def close(self) -> None:
        if self.shared is not None:
            self.shared.close()
