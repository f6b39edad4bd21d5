"""Helpers of the bus tests: unique virtual channels, the interface kinds, draining a bus (fixtures in conftest.py)."""

from __future__ import annotations

import itertools
import os
import socket
from dataclasses import dataclass
from pathlib import Path

import can
import can.interfaces.virtual as _virtual

_counter = itertools.count()


def unique_channel(prefix: str = "t") -> str:
    return f"{prefix}-{os.getpid()}-{next(_counter)}"


def _child_pids() -> set[int]:
    me = str(os.getpid())
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == me and fields[0] != "Z":
            out.add(int(d.name))
    return out


def _open_virtual() -> dict:
    with _virtual.channels_lock:
        return {k: len(v) for k, v in _virtual.channels.items()}


@dataclass
class Hub:
    port: int
    channel: str  # the hub's virtual channel: a virtual Bus on it in this process joins the hub

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/"


def vcan0_skip_reason() -> str | None:
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no socket.AF_CAN"
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        return f"the kernel has no SocketCAN ({exc.strerror}); on Linux: ip link add dev vcan0 type vcan"
    s.close()
    if not Path("/sys/class/net/vcan0").exists():
        return "no vcan0 interface (ip link add dev vcan0 type vcan && ip link set up vcan0)"
    return None


BUS_KINDS = ["virtual", "remote", "socketcan"]


@dataclass
class BusKind:
    """How to open the ECU's bus and the observer's bus for one interface kind."""

    name: str
    ecu_config: dict  # can.Bus kwargs for the ECU side
    rx_config: dict  # can.Bus kwargs for the observer side (the test)
    cli_args: list  # idlemon bus arguments reaching the same bus from another process ([] = impossible)

    def open_ecu(self) -> can.BusABC:
        return can.Bus(**self.ecu_config)

    def open_rx(self, **kw) -> can.BusABC:
        return can.Bus(**{**self.rx_config, **kw})


def drain(bus: can.BusABC, quiet_s: float = 0.3, limit: int = 10_000_000) -> list[can.Message]:
    """Every frame the bus receives until it has been quiet for quiet_s."""
    out = []
    while len(out) < limit:
        msg = bus.recv(timeout=quiet_s)
        if msg is None:
            break
        out.append(msg)
    return out
