"""Fixtures of the C port's tests: the host library, built once per session from firmware_c/ with the system gcc."""

from __future__ import annotations

import pytest

from . import cbind


@pytest.fixture(scope="session")
def clib() -> cbind.Lib:
    missing = cbind.missing_tools()
    if missing:
        pytest.skip(f"the C port needs {', '.join(missing)} (Debian packages gcc, make)")
    cbind.build()
    return cbind.Lib()
