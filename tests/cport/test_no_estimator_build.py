"""The target image's build of the monitor, without the fault estimator (IDM_WITH_ESTIMATOR 0, the default): a
calibration that switches the estimator on or names it a DTC source is refused at idm_mon_init with
IDM_MON_INIT_NO_ESTIMATOR (a reported fault, never silent), the state has no place for it, and the host library
(built with it) accepts the same calibration."""

from __future__ import annotations

import ctypes as C
import re
import subprocess

import numpy as np
from idlemon.firmware.core import monitor as M
from idlemon.firmware.host import c_core, lda_cal

from .cbind import CDIR

SHIM = r"""
#include "mon_cal_default.h"
int32_t shim_init(int32_t estimator, int32_t src_v, int32_t src_p);
uint32_t shim_size(void);
static idm_mon_t mon;
int32_t shim_init(int32_t estimator, int32_t src_v, int32_t src_p)
{
    idm_mon_cal_t cal = idm_mon_cal_default; /* the generated calibration (no estimator pointers here) and these */
    int32_t st;
    uint8_t data[8] = {0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u};
    cal.estimator = estimator;
    cal.src_valve = src_v;
    cal.src_pressure = src_p;
    st = idm_mon_init(&mon, &cal);
    (void)idm_mon_step(&mon, &cal, 0x100u, 8u, data, 5u); /* it runs all the same (a bad CRC here) */
    return st;
}
uint32_t shim_size(void) { return (uint32_t)sizeof(idm_mon_t); }
"""


def _core_sources() -> list[str]:
    line = next(x for x in (CDIR / "Makefile").read_text().splitlines() if x.startswith("CORE_SRC :="))
    return line.split(":=", 1)[1].split()


def test_a_build_without_the_estimator_refuses_a_calibration_that_wants_it(clib, tmp_path):
    assert "fault_estimator.c" not in _core_sources()
    (tmp_path / "shim.c").write_text(SHIM)
    lib = tmp_path / "libnoest.so"
    r = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-O1", "-fPIC",
                        "-shared", f"-I{CDIR}", "-o", str(lib), str(tmp_path / "shim.c"),
                        *(str(CDIR / s) for s in [*_core_sources(), "mon_cal_default.c"])],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    d = C.CDLL(str(lib))
    d.shim_init.restype, d.shim_init.argtypes = C.c_int32, [C.c_int32] * 3
    d.shim_size.restype = C.c_uint32
    ok, no_est = 0, 1  # IDM_MON_INIT_OK, IDM_MON_INIT_NO_ESTIMATOR (monitor.h)
    text = (CDIR / "monitor.h").read_text()
    assert re.search(r"#define IDM_MON_INIT_NO_ESTIMATOR \(\(int32_t\)1\)", text)
    assert d.shim_init(0, M.SRC_MODEL, M.SRC_MODEL) == ok
    assert d.shim_init(0, M.SRC_EITHER, M.SRC_LDA) == ok
    assert d.shim_init(1, M.SRC_MODEL, M.SRC_MODEL) == no_est
    assert d.shim_init(0, M.SRC_EST, M.SRC_MODEL) == no_est
    assert d.shim_init(0, M.SRC_MODEL, M.SRC_EST) == no_est
    # no pointer to an estimator state: the host library's state less one pointer
    assert d.shim_size() == C.sizeof(c_core.State) - C.sizeof(C.c_void_p)
    # the host library has the estimator: the same wish is accepted
    core = M.MonitorCore(lda_cal.load_array(dtype=np.float32), dtype=np.float32)
    core.estimator_enabled = True
    cal, st = c_core.make_cal(clib.dll, core), c_core.State()
    init = clib.dll.idm_mon_init
    init.restype, init.argtypes = C.c_int32, [C.c_void_p, C.c_void_p]
    assert init(C.byref(st), C.byref(cal)) == ok
