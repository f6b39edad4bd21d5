"""dtc_raw.csv (tests/vectors: the DTC memory alone through its raw API) replayed through the C memory's API
(idm_dtc_report_raw, idm_dtc_set_monitor_raw, idm_dtc_cycle_start / end, idm_dtc_clear): every result and every
word of the memory after each operation, bit for bit."""

from __future__ import annotations

import csv
import ctypes as C
from pathlib import Path

import numpy as np
from idlemon.firmware.core import dtc
from idlemon.firmware.host import c_core
from idlemon.tools.commands import vectors as cmd_vectors

from .cbind import ptr

VEC = Path(__file__).resolve().parents[1] / "vectors" / "dtc_raw.csv"
ND, NG, NM = dtc.N_DTC * dtc.D_N, dtc.G_N, dtc.N_MON * dtc.M_N


def test_c_memory_replays_dtc_raw(clib):
    with open(VEC, newline="") as f:
        head, *rows = list(csv.reader(f))
    assert len(head) == 4 + ND + NG + NM
    mem = clib.words("dtc_state")
    clib.dtc_init(ptr(mem))
    cal = clib.dtc_cal_default
    ff = (C.c_int32 * 7)(*cmd_vectors.DTC_FF)
    ev = np.zeros(dtc.N_DTC, dtype=np.uint32)
    seen = set()
    for r in rows:
        op, a = r[1], [int(x) for x in r[2].split(";")] if r[2] else []
        if op == "report_raw":
            got = str(clib.dtc_report_raw(ptr(mem), cal, a[0], bool(a[1]), a[2] & 0xFFFFFFFF, C.addressof(ff)))
        elif op == "set_monitor_raw":
            got = str(clib.dtc_set_monitor_raw(ptr(mem), cal, a[0], a[1], bool(a[2]), bool(a[3]), a[4], a[5]))
        elif op in ("cycle_start", "cycle_end"):
            fn = clib.dtc_cycle_start if op == "cycle_start" else clib.dtc_cycle_end
            fn(ptr(mem), cal, a[0] if op == "cycle_start" else bool(a[0]), ptr(ev))
            got = ";".join(str(int(x)) for x in ev)
        else:
            clib.dtc_clear(ptr(mem))
            got = ""
        assert got == r[3], r[:4]
        w = np.array([int(x) for x in r[4:]], dtype=np.int64)
        want = c_core.dtc_words(w[:ND].reshape(dtc.N_DTC, dtc.D_N), w[ND : ND + NG],
                                w[ND + NG :].reshape(dtc.N_MON, dtc.M_N))  # fmt: skip
        assert (mem == want).all(), r[:4]
        seen.add((op, got))
    assert (("report_raw", str(dtc.EV_BAD_INDEX)) in seen and ("set_monitor_raw", str(dtc.MON_REFUSED)) in seen
            and ("set_monitor_raw", str(dtc.MON_SATURATED)) in seen)  # fmt: skip
