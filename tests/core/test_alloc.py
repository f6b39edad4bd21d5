"""Zero allocations per frame: numba NRT allocation statistics over 0, n and 10 n frames of the jitted loops of the
model-based detector and the fault estimator."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import fault_estimator, model_fdi
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from ..nrt import allocs, counting

# (detector, first frame of the drive used): the estimator's window starts later in the drive, as it always has
DETECTORS = [(model_fdi, 0), (fault_estimator, 3000)]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("det,start", DETECTORS, ids=["model_fdi", "fault_estimator"])
def test_no_allocation_per_frame(det, start, dtype):
    with counting():
        b = plant.simulate_batch(S.named("fig3-faulty").table)
        n = 2000
        sig = [np.ascontiguousarray(a[0, start:start + 10 * n], dtype=dtype) for a in (b.y1, b.y2, b.theta)]
        sig[0][500] = np.nan  # a rejected frame and a gap on the way
        ticks = np.arange(10 * n, dtype=np.int64)
        ticks[700:] += 2
        dec = np.empty(10 * n, np.int64)
        cal, cali = det.make_cal(dtype), det.make_cal_i()
        st, ist = det.make_state(dtype)
        det.run_frames(st, ist, cal, cali, *(a[:n] for a in sig), ticks[:n], dec[:n])  # compile
        counts = []
        for m in (0, n, 10 * n):
            det.reset(st, ist)
            a0 = allocs()
            det.run_frames(st, ist, cal, cali, *(a[:m] for a in sig), ticks[:m], dec[:m])
            counts.append(allocs() - a0)
        # the same count for 0, n and 10 n frames: what there is comes from unboxing the call's arguments
        assert counts[0] == counts[1] == counts[2], counts
        assert (dec[: 10 * n] & det.D_VALVE).any()  # the loop really ran the detector (the valve fault is in)
