"""The integration guide's C example (docs/porting.md, "The API") compiles with the project's warning flags, and its
calibration, the generated idm_mon_cal_default, holds the values the host's binding takes from the calibration
table (built, as the host library it links to, with the fault estimator and the UDS services: IDM_WITH_ESTIMATOR,
IDM_WITH_UDS); it compiles for the core's target build too (neither option)."""

from __future__ import annotations

import ctypes as C
import re
import subprocess

import numpy as np
from idlemon.firmware.core import monitor as M
from idlemon.firmware.host import c_core, lda_cal

from .cbind import CDIR, ROOT

FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wshadow", "-Werror", "-ffp-contract=off"]


def test_guide_example_compiles_and_its_calibration_is_the_tables(clib, tmp_path):
    text = (ROOT / "docs" / "porting.md").read_text()
    code = re.search(r"```c\n(#include \"cal_default.h\".*?)```", text, re.S).group(1)
    src = tmp_path / "guide.c"
    src.write_text(code + "\nconst idm_mon_cal_t *guide_cal(void);\nconst idm_mon_cal_t *guide_cal(void) "
                   "{ return cal; }\n")  # fmt: skip
    lib = tmp_path / "libguide.so"
    host = CDIR / "build" / "host"
    r = subprocess.run(["gcc", *FLAGS, "-DIDM_WITH_ESTIMATOR=1", "-DIDM_WITH_UDS=1", "-O2", "-fPIC", "-shared",
                        f"-I{CDIR}", "-o",
                        str(lib), str(src), f"-L{host}", "-lidm", f"-Wl,-rpath,{host}"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    # the same example compiles for the core's target build too (no estimator: its pointers NULL; no UDS services:
    # the J1979 handler)
    r0 = subprocess.run(["gcc", *FLAGS, "-O2", "-c", f"-I{CDIR}", "-o", str(tmp_path / "guide0.o"), str(src)],
                        capture_output=True, text=True)  # fmt: skip
    assert r0.returncode == 0, r0.stderr
    fn = C.CDLL(str(lib)).guide_cal
    fn.restype = C.POINTER(c_core.Cal)
    got = fn().contents
    want = c_core.make_cal(clib.dll, M.MonitorCore(lda_cal.load_array(dtype=np.float32), dtype=np.float32))
    for name in c_core.DEFAULT_CALS:  # the same generated block calibrations (the library is loaded once)
        assert getattr(got, name) == getattr(want, name), name
    for name, _ in c_core.Cal._fields_[len(c_core.DEFAULT_CALS) :]:
        a, b = getattr(got, name), getattr(want, name)
        assert (list(a) if hasattr(a, "__len__") else a) == (list(b) if hasattr(b, "__len__") else b), name
