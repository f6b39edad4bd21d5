"""Shared fixtures of the test suite (pytest finds them here; test modules need no imports for them).

- ``no_bus_leaks``: fails a test that leaves a virtual bus open, a thread running or a child process alive
  (python-can's own test suite has the same kind of guard for virtual buses). Bus test modules turn it on for
  all their tests with ``pytestmark = pytest.mark.usefixtures("no_bus_leaks")``.
- ``hub``: a python-can-remote hub on 127.0.0.1 (never 0.0.0.0) in a thread, on a fresh virtual channel.
- ``bus_kind``: the interfaces the same suite runs on: virtual (one process), remote (through the hub),
  socketcan on vcan0 (skipped with the reason where the kernel has no SocketCAN or vcan0 is down).

- ``monitor_core``: the monitor cores a bus test runs for (``python``, ``c``); the C one needs the C port's host
  library, built once per session from firmware_c/ (``c_library``; skipped with a reason naming gcc and make where
  they are missing).

Helpers that are not fixtures (unique_channel, drain, BusKind, ...) are in tests/buses.py. ``make test`` runs
the suite in three worker processes (pytest-xdist): numba's cache files are locked per entry for that
(tests/numba_cache_lock.py), before any test module compiles or loads a kernel.

Hypothesis runs without its per-example deadline: a wall-clock limit is a timed test, and on a shared machine
an example's first call (a numba compile, a loaded neighbour) can take longer than the default 200 ms.
"""

from __future__ import annotations

import gc
import os
import signal
import threading
import time

import pytest
from hypothesis import settings

from . import compile_log, numba_cache_lock
from .buses import BUS_KINDS, BusKind, Hub, _child_pids, _open_virtual, unique_channel, vcan0_skip_reason

settings.register_profile("idlemon", deadline=None)
settings.load_profile("idlemon")

numba_cache_lock.install()
compile_log.install()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    # where the test runs (a worker), not in the controller that reports it
    compile_log.set_test(item.nodeid)
    yield
    compile_log.set_test(item.nodeid, finished=True)


@pytest.fixture
def no_bus_leaks(caplog):
    gc.collect()  # buses dropped by earlier tests are closed (and logged) now, not blamed on this test
    # what is alive now (imports, compiled kernels, session fixtures) is left out of the collections from here
    # on, so the one after the test goes through what the test made (a full collection takes 50-100 ms once the
    # suite's modules are loaded, and this guard runs around some 200 tests); a bus that this test drops is new
    # (or its refcount frees it at once), so it is still found and logged
    gc.freeze()
    caplog.clear()
    threads0 = set(threading.enumerate())
    virt0 = _open_virtual()
    kids0 = _child_pids()
    yield
    gc.collect()  # a bus dropped without shutdown() is closed by its __del__, which python-can logs
    records = caplog.get_records("setup") + caplog.get_records("call") + caplog.records
    unclosed = [r.getMessage() for r in records if "not properly shut down" in r.getMessage()]
    deadline = time.monotonic() + 3.0  # the hub's per-client buses close within 0.5 s of a disconnect
    while True:
        threads = [t for t in threading.enumerate() if t not in threads0 and t.is_alive()]
        virt = {k: n for k, n in _open_virtual().items() if n != virt0.get(k, 0)}
        kids = _child_pids() - kids0
        if not (threads or virt or kids) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    for pid in kids:  # processes this test started and left behind: end them, then fail the test
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
    assert not unclosed, f"test dropped buses without shutting them down: {unclosed}"
    assert not virt, f"test left virtual buses open: {virt}"
    assert not threads, f"test left threads running: {[t.name for t in threads]}"
    assert not kids, f"test left child processes: {sorted(kids)}"


@pytest.fixture
def hub():
    from can_remote.server import RemoteServer

    channel = unique_channel("hub")
    server = RemoteServer("127.0.0.1", 0, interface="virtual", channel=channel)
    assert server.server_address[0] == "127.0.0.1"
    th = threading.Thread(
        target=server.serve_forever, kwargs={"poll_interval": 0.05}, name="hub", daemon=True
    )
    th.start()
    try:
        yield Hub(server.server_port, channel)
    finally:
        server.shutdown()
        server.server_close()
        th.join(5)


@pytest.fixture(params=BUS_KINDS)
def bus_kind(request):
    kind = request.param
    if kind == "virtual":
        ch = unique_channel("v")
        yield BusKind(
            kind, {"interface": "virtual", "channel": ch}, {"interface": "virtual", "channel": ch}, []
        )
    elif kind == "remote":
        h = request.getfixturevalue("hub")
        yield BusKind(
            kind,
            {"interface": "remote", "channel": h.url},
            {"interface": "virtual", "channel": h.channel},
            ["-i", "remote", "-c", h.url],
        )
    else:
        reason = vcan0_skip_reason()
        if reason:
            pytest.skip(f"socketcan/vcan0 not available: {reason}")
        cfg = {"interface": "socketcan", "channel": "vcan0"}
        yield BusKind(kind, cfg, cfg, ["-i", "socketcan", "-c", "vcan0"])


@pytest.fixture(scope="session")
def c_library():
    """The C port's host library (firmware_c/build/host/libidm.so), built from source once per session."""
    from .cport import cbind

    missing = cbind.missing_tools()
    if missing:
        pytest.skip(f"the C port needs {', '.join(missing)} (Debian packages gcc, make)")
    cbind.build_locked()
    from idlemon.firmware.host import c_monitor

    return c_monitor.library()


@pytest.fixture(scope="session")
def c_fixed_library():
    """The C fixed-point build's host library (firmware_c/build/host/libidq.so), built from source once per
    session."""
    import subprocess

    from .cport import cbind

    missing = cbind.missing_tools()
    if missing:
        pytest.skip(f"the C fixed-point build needs {', '.join(missing)} (Debian packages gcc, make)")
    with cbind.make_lock():
        r = subprocess.run(["make", "-s", "-C", str(cbind.CDIR), "fixed-host"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"building the C fixed-point library failed:\n{r.stdout}\n{r.stderr}")
    from idlemon.firmware.host.c_fixed import FixedLib

    return FixedLib()


@pytest.fixture(params=("python", "c", "fixed", "c-fixed"))
def monitor_core(request):
    """A monitor core's name for MonitorEcu(core=...) / `idlemon monitor --core`; a C library built first."""
    if request.param == "c":
        request.getfixturevalue("c_library")
    if request.param == "c-fixed":
        request.getfixturevalue("c_fixed_library")
    return request.param
