"""The DTC kernels allocate nothing per step: a jitted driver loop of n reports / cycles costs numba's NRT the
same number of allocations whatever n is (tracemalloc does not see numba allocations)."""

import numba
import numpy as np
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE

from ..nrt import counting, stats


@numba.njit
def _drive(d, g, c, m, mc, scale, events, n):
    for k in range(n):
        if k % 500 == 0:
            dtc._cycle_start_k(d, g)
        dtc._set_mon_k(m, mc, scale, d, 0xE1, 0x80, float(k % 300) / 100.0, 0.0, 2.0)
        dtc._report_k(d, g, c, k % 3, (k // 7) % 3 == 0, k, 22.0, 800.0, 0.0, 4.9, 80.0, 0.1, 1.8)
        dtc._publish_k(m, mc, d, k % 3)
        if k % 500 == 499:
            dtc._cycle_end_k(d, g, c, True, events)


def test_kernels_do_not_allocate():
    cal = dtc.make_cal(TABLE)
    st = dtc.init(cal)
    events = np.zeros(dtc.N_DTC, np.int64)
    args = (st.d, st.g, cal.c, st.m, cal.mon, cal.mon_scale, events)
    _drive(*args, 10)  # compile
    counts = []
    with counting():
        for n in (100, 10_000):
            before = stats()
            _drive(*args, n)
            counts.append(stats().alloc - before.alloc)
    # the call itself costs a few (argument wrapping, the same for any n); the loop body none
    assert counts[1] == counts[0] and counts[0] <= 10, counts
    assert st.g[dtc.G_CYCLES] > 0 and dtc.codes_with(st, dtc.CONFIRMED)  # the loop did real work
    assert st.m[0, dtc.M_VALID] == 1  # ... mode 06 results published too
