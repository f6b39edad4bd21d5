"""Crash safety: SIGKILL a process that keeps storing DTCs, at random points, and restart it 20 times.

After every kill the image on disk must decode (magic, size, CRC) and hold every DTC the killed process had
acknowledged as confirmed-and-written, with a generation not older than its last acknowledged write.

The writer is a bare DTC memory on ``Nvm`` (tests/e2e/test_robust_nvm.py kills the whole monitor host). One
driver process imports and warms the kernels once, then forks each writer: a forked writer opens and loads the
image from disk exactly as a freshly started process does, without paying an interpreter start per kill (that
start was most of this test's time, and it is not what the test is about). The driver only forks, kills and
passes on what the writer said and the image it left; every check is made here.
"""

import json
import signal
import subprocess
import sys

import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")

DRIVER = r"""
import json, os, random, select, signal, sys, time
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.nvm import Nvm

path, kills, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
cal = dtc.make_cal(TABLE)


def writer(wfd):
    nvm = Nvm(path, cal)
    st, status = nvm.load()
    os.write(wfd, f"ready {status} {st.generation}\n".encode())
    tick = 0
    k = int(st.g[dtc.G_CYCLES])
    while True:
        dtc.operation_cycle_start(st)
        idx = k % 3
        for _ in range(3):
            tick += 1000
            dtc.report(st, idx, True, tick, 22.0 + k % 7, 800.0, 0.0, 4.9, 80.0)
            dtc.set_monitor_result(st, 0xE3, 0x80, float(k % 300), 0.0, 250.0)
        if nvm.save_if_changed(st):
            mask = sum(1 << i for i in range(3) if st.status(i) & dtc.CONFIRMED)
            os.write(wfd, f"ack {st.generation} {mask}\n".encode())
        dtc.operation_cycle_end(st, k % 2 == 0)
        if nvm.save_if_changed(st):
            mask = sum(1 << i for i in range(3) if st.status(i) & dtc.CONFIRMED)
            os.write(wfd, f"ack {st.generation} {mask}\n".encode())
        k += 1


scratch = dtc.init(cal)  # compile / load the cached kernels before the first fork, not in the kill window
dtc.operation_cycle_start(scratch)
dtc.report(scratch, 0, True, 0)
dtc.set_monitor_result(scratch, 0xE3, 0x80, 1.0, 0.0, 2.0)
dtc.operation_cycle_end(scratch, True)
rng = random.Random(seed)
for _ in range(kills):
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            writer(w)
        finally:
            os._exit(3)
    os.close(w)
    buf = b""
    while b"\n" not in buf and select.select([r], [], [], 60)[0]:  # the random window opens once it is ready
        b = os.read(r, 65536)
        if not b:
            break
        buf += b
    time.sleep(rng.uniform(0.0, 0.15))
    os.kill(pid, signal.SIGKILL)
    _, wstatus = os.waitpid(pid, 0)
    while b := os.read(r, 65536):
        buf += b
    os.close(r)
    try:
        image = open(path, "rb").read().hex()
    except FileNotFoundError:
        image = None
    sig = os.WTERMSIG(wstatus) if os.WIFSIGNALED(wstatus) else None
    print(json.dumps({"out": buf.decode(errors="replace"), "signal": sig, "image": image}), flush=True)
"""

KILLS = 20


@pytest.mark.timing
def test_sigkill_at_random_points_never_loses_a_confirmed_dtc(tmp_path):
    cal = dtc.make_cal(TABLE)
    path = tmp_path / "dtc.img"
    proc = subprocess.run([sys.executable, "-c", DRIVER, str(path), str(KILLS), "6"], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(runs) == KILLS
    last_gen, last_mask, total_acks = -1, 0, 0
    for run in runs:
        assert run["signal"] == signal.SIGKILL, run  # killed while writing, never ended by itself
        lines = run["out"].split("\n")[:-1]  # a line cut by the kill is incomplete: only full lines count
        ready = lines[0].split()
        assert ready[0] == "ready", run["out"][:200]
        if last_gen >= 0:
            assert int(ready[1]) == dtc.IMG_OK and int(ready[2]) >= last_gen
        acks = [line.split() for line in lines[1:] if line.startswith("ack ")]
        acks = [a for a in acks if len(a) == 3]
        total_acks += len(acks)
        if acks:
            last_gen, last_mask = int(acks[-1][1]), int(acks[-1][2])
        if last_gen < 0:
            continue
        st, status = dtc.from_image(bytes.fromhex(run["image"]), cal)
        assert status == dtc.IMG_OK, dtc.IMG_STATUS_NAMES[status]
        assert st.generation >= last_gen
        mask = sum(1 << i for i in range(3) if st.status(i) & dtc.CONFIRMED)
        assert mask & last_mask == last_mask, (mask, last_mask)
    assert total_acks > 2 * KILLS, "the child wrote too little for the kills to land during writes"
    assert last_mask == 0b111  # all three DTCs got confirmed along the way
    print(f"{KILLS} kills, {total_acks} acknowledged writes")
