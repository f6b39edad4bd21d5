"""Fixtures of the C port's tests: the host library, built once per session (per worker process) from firmware_c/
with the system gcc; the build holds a file lock, so two workers never run make on firmware_c/ at once."""

from __future__ import annotations

import pytest

from . import cbind


@pytest.fixture(scope="session")
def clib() -> cbind.Lib:
    missing = cbind.missing_tools()
    if missing:
        pytest.skip(f"the C port needs {', '.join(missing)} (Debian packages gcc, make)")
    cbind.build_locked()
    return cbind.Lib()


@pytest.fixture(scope="session")
def qlib():
    """The C fixed-point build's host library (firmware_c/fixed), built once per session."""
    import subprocess

    from idlemon.firmware.host import c_fixed

    missing = cbind.missing_tools()
    if missing:
        pytest.skip(f"the C fixed-point build needs {', '.join(missing)} (Debian packages gcc, make)")
    with cbind.make_lock():
        r = subprocess.run(["make", "-s", "-C", str(cbind.CDIR), "fixed-host"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"building the C fixed-point library failed:\n{r.stdout}\n{r.stderr}")
    return c_fixed.FixedLib()
