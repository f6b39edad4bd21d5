"""Persistence under power loss and bad images: SIGKILL at random points of a monitor that keeps storing DTCs
(the monitor host's own write path, restarted on its image each time), every truncation and bit flip of an image,
and `idlemon monitor --nvm BAD_FILE` starting and saying so. tests/host/test_nvm_crash.py kills a bare DTC-memory
writer; this kills the monitor host (frames -> core -> DTC events -> Nvm.save)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc
from idlemon.firmware.host.nvm import Nvm
from idlemon.tools import cli

from ..buses import unique_channel

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL") or not hasattr(os, "fork"), reason="POSIX only")

CAL = dtc.make_cal()


def _image_with_confirmed():
    st = dtc.init(CAL)
    for _ in range(2):
        dtc.operation_cycle_start(st)
        for i in range(3):
            for t in (5000, 7000):  # U0100 qualifies after 1 s of failing reports
                dtc.report(st, i, True, t, 25.0, 810.0, 0.0, 5.1, 85.0)
        dtc.operation_cycle_end(st, True)
    dtc.set_monitor_result(st, 0xE1, 0x80, 12.0, 0.0, 50.0)
    assert len(dtc.codes_with(st, dtc.CONFIRMED)) == 3
    return dtc.to_image(st)


IMAGE = _image_with_confirmed()


@pytest.mark.timing
def test_sigkill_at_random_points_loses_no_confirmed_dtc(tmp_path):
    path = tmp_path / "dtc.bin"
    out = subprocess.run([sys.executable, "-m", "idlemon.simbench.robustness", "kills", str(path), "--kills", "25",
                          "--seed", "4"], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["kills"] == 25 and res["crashes"] == 0 and res["hangs"] == 0
    assert res["problems"] == [] and res["lost_dtcs"] == 0 and res["bad_images"] == 0
    assert sum(res["load_statuses"].values()) == 25  # every monitor had loaded its image when it was killed
    # the kills land while the monitor is writing: the random window opens once the monitor has loaded its image,
    # so a slow machine does not spend it on the start (measured: about 170 writes for these 25 kills)
    assert res["acked_writes"] > 2 * 25
    assert res["last_confirmed_mask"] == 0b011  # P0507 and P0106 confirmed along the way (U0100 never)


def test_every_truncation_and_single_bit_flip_is_detected():
    for n in range(len(IMAGE)):
        st, status = dtc.from_image(IMAGE[:n], CAL)
        assert status != dtc.IMG_OK and st.generation == dtc.init(CAL).generation
    for bit in range(8 * len(IMAGE)):
        b = bytearray(IMAGE)
        b[bit // 8] ^= 1 << (bit % 8)
        assert dtc.from_image(bytes(b), CAL)[1] != dtc.IMG_OK, bit
    assert dtc.from_image(IMAGE + b"\0", CAL)[1] == dtc.IMG_BAD_SIZE


@settings(max_examples=300, deadline=None)
@given(hst.lists(hst.tuples(hst.integers(0, len(IMAGE) - 1), hst.integers(1, 255)), min_size=1, max_size=12),
       hst.integers(0, len(IMAGE)))  # fmt: skip
def test_corrupted_images_never_load_as_valid_and_never_raise(edits, cut):
    b = bytearray(IMAGE)
    for pos, x in edits:
        b[pos] ^= x
    st, status = dtc.from_image(bytes(b[:cut]), CAL)
    if status == dtc.IMG_OK:  # only when the edits cancelled out (CRC-32: any other change is caught here)
        assert bytes(b[:cut]) == IMAGE
    else:
        assert dtc.codes_with(st, dtc.CONFIRMED) == []


@pytest.mark.parametrize("content", [b"", b"IDTC", IMAGE[:-1], IMAGE[:40] + b"\xff" + IMAGE[41:], b"x" * 4096,
                                     IMAGE[:4] + b"\x09" + IMAGE[5:]], ids=["empty", "magic-only", "truncated",
                                     "flipped", "garbage", "other-version"])  # fmt: skip
def test_nvm_load_reports_bad_images_and_keeps_them_aside(tmp_path, content):
    path = tmp_path / "dtc.bin"
    path.write_bytes(content)
    nvm = Nvm(path, CAL)
    st, status = nvm.load()
    assert dtc.codes_with(st, dtc.CONFIRMED) == []
    if content:
        assert status not in (dtc.IMG_OK, dtc.IMG_EMPTY) and "rejected" in nvm.load_message
        assert (tmp_path / "dtc.bin.bad").read_bytes() == content and not path.exists()
    assert nvm.save(st) and dtc.from_image(path.read_bytes(), CAL)[1] == dtc.IMG_OK


@pytest.fixture
def monitor_cli(tmp_path, monkeypatch, capsys):
    """``idlemon monitor --nvm PATH --duration 0.5`` in this process (as ``main`` runs it from the shell), on a
    virtual channel of its own; the SIGINT/SIGTERM handlers the command installs are put back afterwards.
    Returns (exit code, stdout, stderr)."""
    monkeypatch.chdir(tmp_path)
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def run(nvm_arg):
        capsys.readouterr()
        try:
            rc = cli.main(["monitor", "-i", "virtual", "-c", unique_channel("nvm-cli"), "--nvm", str(nvm_arg),
                           "--duration", "0.5", "--report-every", "0"])  # fmt: skip
        finally:
            for sig, handler in saved.items():
                signal.signal(sig, handler)
        out = capsys.readouterr()
        return rc, out.out, out.err

    return run


def test_monitor_starts_on_a_bad_image_and_says_so(tmp_path, monitor_cli):
    bad = tmp_path / "dtc.bin"
    bad.write_bytes(IMAGE[:-7])
    rc, stdout, stderr = monitor_cli(bad)
    assert rc == 0, stderr
    assert "rejected (bad size" in stderr and "starting empty" in stderr
    assert (tmp_path / "dtc.bin.bad").exists()
    status = json.loads(stdout.strip().splitlines()[-1])
    assert all(v & dtc.CONFIRMED == 0 for v in status["dtcs"].values())
    assert dtc.from_image(bad.read_bytes(), CAL)[1] == dtc.IMG_OK  # a fresh image was written at the end


def test_monitor_starts_when_the_nvm_path_is_a_directory(tmp_path, monitor_cli):
    d = tmp_path / "adir"
    d.mkdir()
    rc, _, stderr = monitor_cli(d)
    assert rc == 0, stderr
    assert "cannot read" in stderr
    assert d.is_dir()


def test_monitor_keeps_confirmed_dtcs_of_a_good_image(tmp_path, monitor_cli):
    good = tmp_path / "dtc.bin"
    good.write_bytes(IMAGE)
    rc, stdout, stderr = monitor_cli(good)
    assert rc == 0, stderr
    status = json.loads(stdout.strip().splitlines()[-1])
    assert all(status["dtcs"][c] & dtc.CONFIRMED for c in ("P0507", "P0106", "U0100"))
    assert status["mil"] is True
