"""Crash safety: SIGKILL a process that keeps storing DTCs, at random points, and restart it 20 times.

After every kill the image on disk must decode (magic, size, CRC) and hold every DTC the killed process had
acknowledged as confirmed-and-written, with a generation not older than its last acknowledged write.
"""

import os
import random
import signal
import subprocess
import sys
import time

import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")

CHILD = r"""
import sys
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.nvm import Nvm

cal = dtc.make_cal(TABLE)
nvm = Nvm(sys.argv[1], cal)
st, status = nvm.load()
scratch = dtc.init(cal)  # compile / load the cached kernels before the kill window opens
dtc.operation_cycle_start(scratch)
dtc.report(scratch, 0, True, 0)
dtc.set_monitor_result(scratch, 0xE3, 0x80, 1.0, 0.0, 2.0)
dtc.operation_cycle_end(scratch, True)
print("ready", status, st.generation, flush=True)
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
        print("ack", st.generation, mask, flush=True)
    dtc.operation_cycle_end(st, k % 2 == 0)
    if nvm.save_if_changed(st):
        mask = sum(1 << i for i in range(3) if st.status(i) & dtc.CONFIRMED)
        print("ack", st.generation, mask, flush=True)
    k += 1
"""

KILLS = 20


def test_sigkill_at_random_points_never_loses_a_confirmed_dtc(tmp_path):
    cal = dtc.make_cal(TABLE)
    path = tmp_path / "dtc.img"
    rng = random.Random(6)
    last_gen, last_mask, total_acks = -1, 0, 0
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    for _ in range(KILLS):
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True, env=env
        )
        try:
            ready = proc.stdout.readline().split()
            assert ready[0] == "ready", ready
            if last_gen >= 0:
                assert int(ready[1]) == dtc.IMG_OK and int(ready[2]) >= last_gen
            time.sleep(rng.uniform(0.0, 0.15))
        finally:
            proc.send_signal(signal.SIGKILL)
            out, _ = proc.communicate(timeout=10)
        acks = [line.split() for line in out.splitlines() if line.startswith("ack ")]
        # a line cut by the kill may be incomplete: only full lines count as acknowledged
        acks = [a for a in acks if len(a) == 3]
        total_acks += len(acks)
        if acks:
            last_gen, last_mask = int(acks[-1][1]), int(acks[-1][2])
        if last_gen < 0:
            continue
        st, status = dtc.from_image(path.read_bytes(), cal)
        assert status == dtc.IMG_OK, dtc.IMG_STATUS_NAMES[status]
        assert st.generation >= last_gen
        mask = sum(1 << i for i in range(3) if st.status(i) & dtc.CONFIRMED)
        assert mask & last_mask == last_mask, (mask, last_mask)
    assert proc.returncode == -signal.SIGKILL
    assert total_acks > 2 * KILLS, "the child wrote too little for the kills to land during writes"
    assert last_mask == 0b111  # all three DTCs got confirmed along the way
    print(f"{KILLS} kills, {total_acks} acknowledged writes")
