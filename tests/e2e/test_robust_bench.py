"""`idlemon bench robustness` end to end on a tiny budget: the JSON has every must-be-zero key and they are all 0."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_robustness_small_run_prints_json_with_zero_failures():
    out = subprocess.run([sys.executable, "-m", "idlemon.tools.cli", "bench", "robustness", "--json", "--frames",
                          "6000", "--requests", "500", "--kills", "4", "--isotp", "30", "--floods", "1",
                          "--envelope", "1"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    res = json.loads(out.stdout)
    for key in ("crashes", "hangs", "false_dtcs", "lost_dtcs", "uncounted_lost_frames"):
        assert res[key] == 0, (key, res["examples"])
    tried = res["tried"]
    assert sum(v for k, v in tried.items() if k.startswith("frame_")) >= 6000
    assert tried["obd_requests"] == 500 and tried["kills"] == 4 and tried["flood_runs"] == 1
    assert tried["uds_requests"] == 500  # the J1979 + OBD-on-UDS dispatcher fuzzed too
    # every first byte on every DLC on both request IDs, twice (clear-request filler, random filler)
    assert tried["isotp_first_byte_frames"] == 2 * 2 * (1 + 8 * 256) and res["memory_changed"] == 0
    assert res["all_zero"] is True
    # one healthy envelope run went through the monitor host with bad frames (its verdicts are in the zero keys);
    # its false DTCs are counted apart, by code
    assert tried["envelope_runs"] == 1 and tried["envelope_bad_frames"] > 0
    assert res["envelope_false_dtcs"] == sum(res["envelope_false_dtcs_by_code"].values())
