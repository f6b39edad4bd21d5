"""Fixtures of the tools tests: the ELM327 bridge's ECUs on a bus (one of each for the whole session, whichever
modules use them), the bridge, and the descriptor leak guard; see elm327_fixtures.py for what they build."""

from __future__ import annotations

import time

import pytest

from .elm327_fixtures import ECU_KINDS, RunningBridge, _fds, _start_ecu, _start_monitor


@pytest.fixture(scope="session")
def server_on_bus():
    ecu, stop = _start_ecu()
    try:
        yield ecu
    finally:
        stop()


@pytest.fixture(scope="session", params=ECU_KINDS)
def ecu_on_bus(request):
    kind = request.param
    if kind not in ("monitor", "server"):
        raise ValueError(f"IDLEMON_ELM327_ECU lists 'monitor' and/or 'server', not {kind!r}")
    ecu, stop = _start_monitor() if kind == "monitor" else _start_ecu()
    try:
        yield ecu
    finally:
        stop()


@pytest.fixture
def bridge_on():
    started = []

    def start(channel: str, transport: str = "pty", **engine_kw) -> RunningBridge:
        b = RunningBridge(channel, transport, **engine_kw)
        started.append(b)
        return b

    yield start
    for b in started:
        b.stop()


@pytest.fixture
def no_fd_leaks():
    before = _fds()
    yield
    deadline = time.monotonic() + 2.0
    while True:
        leaked = {fd: t for fd, t in _fds().items() if before.get(fd) != t and "pytest" not in t}
        leaked = {fd: t for fd, t in leaked.items() if t.startswith(("/dev/pts", "/dev/ptmx", "socket:"))}
        if not leaked or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not leaked, f"test left descriptors open: {leaked}"
