"""The fault estimator allocates nothing per frame: numba NRT statistics over 0, n and 10 n frames of its loop."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import fault_estimator as FE
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S
from numba.core.runtime import _nrt_python, rtsys


def _allocs():
    s = rtsys.get_allocation_stats()
    return s.alloc + s.mi_alloc


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_no_allocation_per_frame(dtype):
    _nrt_python.memsys_enable_stats()
    try:
        b = plant.simulate_batch(S.named("fig3-faulty").table)
        n = 2000
        sig = [np.ascontiguousarray(a[0, 3000:3000 + 10 * n], dtype=dtype) for a in (b.y1, b.y2, b.theta)]
        sig[0][500] = np.nan  # a rejected frame and a gap on the way
        ticks = np.arange(10 * n, dtype=np.int64)
        ticks[700:] += 2
        dec = np.empty(10 * n, np.int64)
        cal = FE.make_cal(dtype)
        st, ist = FE.make_state(dtype)
        FE.run_frames(st, ist, cal, *(a[:n] for a in sig), ticks[:n], dec[:n])  # compile
        counts = []
        for m in (0, n, 10 * n):
            FE.reset(st, ist)
            a0 = _allocs()
            FE.run_frames(st, ist, cal, *(a[:m] for a in sig), ticks[:m], dec[:m])
            counts.append(_allocs() - a0)
        assert counts[0] == counts[1] == counts[2], counts
        assert (dec[: 10 * n] & FE.D_VALVE).any()  # the loop really ran the estimator (the valve fault is in)
    finally:
        _nrt_python.memsys_disable_stats()
