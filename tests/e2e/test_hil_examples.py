"""The example HIL suite (examples/hil) passes as a user runs it through a hub, on the C port's monitor: `pytest
examples/hil --can-hub --hil-core c`, in a process of its own, the kit's plugin loaded from its entry point.
(`make test` collects the suite itself too, testpaths in pyproject.toml: that is its run on the in-process
virtual bus, on the Python core.)"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples" / "hil"
N_TESTS = len(re.findall(r"^def test_", "".join(p.read_text() for p in EXAMPLES.glob("test_*.py")), re.M))


@pytest.mark.bus
def test_example_suite_passes_through_a_hub_on_the_c_core(c_library):
    # --hil-timeout 10: what is checked is the path through the hub, not the answer time (a loaded machine once
    # kept a 22 FD 01 answer past the default 2 s)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", str(EXAMPLES), "--can-hub",
                           "--hil-core", "c", "--hil-timeout", "10"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert N_TESTS >= 5 and f"{N_TESTS} passed" in proc.stdout, proc.stdout[-2000:]
    assert "ECU under test the monitor ECU (c core)" in proc.stdout, proc.stdout[:2000]
