"""``idlemon elm327`` as a separate process, reaching the ECU through a python-can-remote hub on 127.0.0.1;
bad arguments answered with exit code 2 and a one-line message."""

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from idlemon.tools import cli

from . import elm327_fixtures as fx

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks", "no_fd_leaks")]
ROOT = Path(__file__).parent.parent.parent


def read_until(fd: int, end=b">", timeout=5.0) -> bytes:
    """Read from a socket or pty descriptor until ``end`` (or the timeout: never blocks longer)."""
    buf = b""
    deadline = time.monotonic() + timeout
    while not buf.endswith(end):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            break
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        buf += chunk
    return buf


@pytest.fixture
def ecu_behind_hub(hub):
    ecu, stop = fx._start_ecu(hub.channel)
    try:
        yield hub
    finally:
        stop()


def start_bridge(hub, *where):
    cmd = [sys.executable, "-m", "idlemon.tools.cli", "elm327", "-i", "remote", "-c", hub.url, *where]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    ready, _, _ = select.select([p.stdout], [], [], 30.0)
    if not ready:
        p.kill()
        p.wait()
        pytest.fail("idlemon elm327 printed nothing within 30 s")
    return p, p.stdout.readline().decode().strip()


def stop_bridge(p) -> str:
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=10)
    assert p.returncode == 0, err
    p.stdout.close()
    p.stderr.close()
    return err.decode()


def test_tcp_bridge_process(ecu_behind_hub):
    p, where = start_bridge(ecu_behind_hub, "--tcp", "127.0.0.1:0")
    try:
        assert where.startswith("socket://127.0.0.1:")
        port = int(where.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.sendall(b"ATE0\r")
            assert read_until(s.fileno()) == b"ATE0\rOK\r\r>"
            s.sendall(b"0100\r")
            assert read_until(s.fileno()) == b"SEARCHING...\r41 00 88 38 00 11 \r\r>"
            s.sendall(b"ATH1\r")
            assert read_until(s.fileno()) == b"OK\r\r>"
            s.sendall(b"03\r")
            assert read_until(s.fileno()) == b"7E8 06 43 02 05 07 01 06 \r\r>"
    finally:
        err = stop_bridge(p)
    assert "2 requests" in err


def test_pty_bridge_process(ecu_behind_hub):
    p, path = start_bridge(ecu_behind_hub, "--pty", "--protocol", "6")
    try:
        assert path.startswith("/dev/pts/")
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, b"ATE0\r")
            assert read_until(fd) == b"ATE0\rOK\r\r>"
            os.write(fd, b"ATDPN\r")
            assert read_until(fd) == b"6\r\r>"
            os.write(fd, b"0101\r")
            assert read_until(fd) == b"41 01 82 44 00 00 \r\r>"  # MIL on, 2 confirmed DTCs, CCM incomplete
        finally:
            os.close(fd)
    finally:
        stop_bridge(p)


@pytest.mark.parametrize("argv, field", [
    (["--tcp", "0.0.0.0:35000"], "tcp"),
    (["--tcp", "192.168.1.5:35000"], "tcp"),
    (["--tcp", "127.0.0.1:99999"], "tcp"),
    (["--pty", "--voltage", "-1"], "voltage"),
    (["--pty", "--protocol", "X"], "protocol"),
    (["--pty", "--duration", "0"], "duration"),
    (["--pty", "-i", "udp_multicast"], "interface"),
])
def test_bad_arguments_exit_2(argv, field, capsys):
    assert cli.main(["elm327", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"idlemon elm327: error: {field}:") and err.count("\n") == 1


def test_pty_or_tcp_is_required(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["elm327"])
    assert e.value.code == 2
