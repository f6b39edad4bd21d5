"""The C port's ctypes binding for the tests: firmware_c/gen/cbind.py (the C port's tooling is not part of the
installed package), loaded once and re-exported here."""

from __future__ import annotations

import contextlib
import fcntl
import importlib.util
import os
import sys
from pathlib import Path

_PATH = Path(__file__).resolve().parents[2] / "firmware_c" / "gen" / "cbind.py"
if "firmware_c_gen_cbind" not in sys.modules:
    _spec = importlib.util.spec_from_file_location("firmware_c_gen_cbind", _PATH)
    _mod = importlib.util.module_from_spec(_spec)
    sys.modules["firmware_c_gen_cbind"] = _mod
    _spec.loader.exec_module(_mod)
_m = sys.modules["firmware_c_gen_cbind"]

CDIR, ROOT, Lib, build, missing_tools = _m.CDIR, _m.ROOT, _m.Lib, _m.build, _m.missing_tools
ptr, bytes_in, u8buf, u32view, gen_module = _m.ptr, _m.bytes_in, _m.u8buf, _m.u32view, _m.gen_module


@contextlib.contextmanager
def make_lock():
    """A file lock around make on firmware_c/: test worker processes never run it there at the same time."""
    (CDIR / "build").mkdir(exist_ok=True)
    fd = os.open(CDIR / "build" / ".make.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def build_locked() -> None:
    """``build`` under ``make_lock``."""
    with make_lock():
        build()
