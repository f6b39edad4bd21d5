"""Host layer: receive filters applied where the frames are delivered, on python-can's in-process virtual bus.

On SocketCAN a connection's ``can_filters`` are a kernel filter, and a CAN controller's acceptance filter keeps
refused frames out of its FIFO: a reader filtered to two diagnostic IDs never wakes for the sensor frames. On
python-can's ``virtual`` interface every frame is copied into every connection's receive queue and the filters
are applied later, in the reading thread (``BusABC.recv``): a filtered reader still takes every frame of the bus
out of its queue, and a request waits in that queue behind the sensor frames queued before it.

``filter_on_delivery(bus)`` gives a virtual-bus connection with filters a receive queue that takes only the
frames its filters accept (tested in the sending thread, as a controller's acceptance filter does in hardware).
What the connection receives is unchanged (``recv`` still applies the same filters); only the frames nobody will
read are no longer queued. Any other bus is returned as it is.
"""

from __future__ import annotations

import queue

import can
from can.interfaces import virtual


class _AcceptanceQueue(queue.Queue):
    """A virtual-bus receive queue that drops, at ``put``, the frames its connection's filters refuse."""

    def __init__(self, bus: can.BusABC, maxsize: int):
        super().__init__(maxsize)
        self._accepts = bus._matches_filters  # python-can's own filter test (the one recv applies)

    def put(self, item, block: bool = True, timeout: float | None = None) -> None:
        if self._accepts(item):
            super().put(item, block, timeout)


def filter_on_delivery(bus: can.BusABC) -> can.BusABC:
    """Apply ``bus``'s receive filters on delivery when it is a python-can virtual bus with filters (see the
    module doc); returns ``bus``. Call it before anything is sent on the channel (queued frames are dropped)."""
    if not isinstance(bus, virtual.VirtualBus) or not bus.filters:
        return bus
    with virtual.channels_lock:
        old = bus.queue
        new = _AcceptanceQueue(bus, old.maxsize)
        bus.channel[next(i for i, q in enumerate(bus.channel) if q is old)] = new
        bus.queue = new
    return bus
