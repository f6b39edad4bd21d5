"""The suite in two worker processes (``make test``: pytest-xdist, each test file in one worker).

Tests marked ``timing`` (they measure wall-clock time: real-time pacing, protocol timeouts, kills landing in a
window) run with no other test of the same run beside them, when ``make test`` runs the suite in two worker
processes (pytest-xdist); without workers nothing changes.

Two advisory locks (``fcntl.flock``) in a temp directory that the run's controller makes for its workers, held
around each test's whole protocol (setup, call, teardown: module fixtures that start with a test are inside it):
every test holds the run lock shared, a ``timing`` test holds it exclusively. To take it, a test first goes through
a turnstile that a waiting ``timing`` test keeps closed, so the other worker cannot keep the run lock shared for
ever. A background thread or process that a worker's session fixture keeps running is not held back. Loaded for the
whole suite by the root conftest.py.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

MARK = "timing"
# the CPU seconds each test file took in a measured run from an empty numba cache (its worker's CPU and its child
# processes'; ``python -m tests.compile_log LOG --write-order`` writes it from a run's compile log)
ORDER_FILE = Path(__file__).with_name("file_cpu.json")


_ENV = "IDLEMON_TEST_LOCK_DIR"


def pytest_configure(config):
    config.addinivalue_line("markers", f"{MARK}: measures wall-clock time; runs alone beside make test's other worker")
    if getattr(config, "workerinput", None) is None and (getattr(config.option, "numprocesses", None) or 0) > 1:
        # the controller of a run with workers: the workers it starts inherit the lock directory
        config._idlemon_lock_dir = tempfile.mkdtemp(prefix="idlemon-pytest-locks-")
        os.environ[_ENV] = config._idlemon_lock_dir
        if ORDER_FILE.exists() and hasattr(config.option, "loadscopereorder"):
            # xdist hands the files out in collection order (pytest_collection_modifyitems below sets it), not
            # sorted by their number of tests
            config.option.loadscopereorder = False


def pytest_collection_modifyitems(session, config, items):
    """With workers, the test files in the order of the CPU they took when last measured, the most first (a file
    not measured yet after them, in collection order): xdist hands the files out in collection order, and the
    longest jobs first keeps both cores busy to the end (the default order left a half-idle tail of long files,
    and started every worker on files that wait for one kernel's compile). A file's tests keep their order, its
    timing tests last."""
    if getattr(config, "workerinput", None) is None or not ORDER_FILE.exists():
        return
    try:
        cpu = json.loads(ORDER_FILE.read_text())
    except ValueError:
        return  # a damaged order file: the collection order, as without one
    first = {}
    for k, item in enumerate(items):
        first.setdefault(item.nodeid.split("::")[0], k)
    # within a file its timing tests last, one after the other (their locks are then taken once); the sort is
    # stable, so the tests keep their order otherwise
    items.sort(key=lambda it: (-float(cpu.get(f := it.nodeid.split("::")[0], 0.0)), first[f],
                               it.get_closest_marker(MARK) is not None))


def pytest_unconfigure(config):
    d = getattr(config, "_idlemon_lock_dir", None)
    if d:
        os.environ.pop(_ENV, None)
        shutil.rmtree(d, ignore_errors=True)


def _lock_paths(config) -> tuple[str, str] | None:
    # only in an xdist worker: a pytest that a test starts inherits the variable but is no worker
    d = os.environ.get(_ENV)
    if getattr(config, "workerinput", None) is None or not d:
        return None
    return os.path.join(d, "turnstile"), os.path.join(d, "run")


@contextlib.contextmanager
def _flock(path: str, how: int):
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, how)
        yield
    finally:
        os.close(fd)  # closing releases the lock


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    paths = _lock_paths(item.config)
    if paths is None:
        yield
        return
    turnstile, run = paths
    if item.get_closest_marker(MARK) is not None:
        # consecutive timing tests of this worker (a file's come last in it) keep the locks from the first to the
        # last: each one taking them anew waited again for the other workers' running tests to end
        held = getattr(item.config, "_idlemon_timing_held", None)
        if held is None:
            held = contextlib.ExitStack()
            held.enter_context(_flock(turnstile, fcntl.LOCK_EX))
            held.enter_context(_flock(run, fcntl.LOCK_EX))
            item.config._idlemon_timing_held = held
        try:
            yield
        finally:
            if nextitem is None or nextitem.get_closest_marker(MARK) is None:
                item.config._idlemon_timing_held = None
                held.close()
    else:
        with contextlib.ExitStack() as held:
            with _flock(turnstile, fcntl.LOCK_EX):
                held.enter_context(_flock(run, fcntl.LOCK_SH))
            yield
