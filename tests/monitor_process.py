"""`idlemon monitor --nvm FILE` in its own process on a python-can-remote hub, for the tests that restart or kill
the monitor: started and waited for (its start-up lines kept), polled through OBD (frames received), closed."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from idlemon.tools.tester import obd_client as oc


class MonitorProcess:
    def __init__(self, hub, nvm, *extra: str):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "idlemon.tools.cli", "monitor", "-i", "remote", "-c", hub.url, "--clock", "sim",
             "--nvm", str(nvm), "--report-every", "0", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        self.stderr = []
        deadline = time.monotonic() + 60.0
        while not self.stderr or "Ctrl-C stops" not in self.stderr[-1]:
            self.stderr.append(self.proc.stderr.readline())
            assert self.stderr[-1] or self.proc.poll() is None, f"monitor process died at start: {self.stderr}"
            assert time.monotonic() < deadline, f"monitor process did not start: {self.stderr}"

    def wait_for(self, client, n, timeout=60.0):
        """Until the monitor has received ``n`` sensor frames (its FD00 counters DID), exactly ``n``."""
        deadline = time.monotonic() + timeout
        rx = -1
        while time.monotonic() < deadline:
            ans = client.request(b"\x22\xfd\x00", True)
            rx = oc.decode_counters(ans)["frames_received"] if ans else -1
            if rx >= n:
                break
            time.sleep(0.1)
        assert rx == n

    def close(self) -> dict:
        """Stop it as Ctrl-C would; its final status (the last stdout line, JSON)."""
        self.proc.terminate()
        out, err = self.proc.communicate(timeout=30)
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])
