"""The C CUSUM against firmware_py/core/cusum.py in float32: hypothesis-generated calibrations (from fitted
normals, as make_cal derives them) and residual sequences (NaN, inf, huge, tiny) through both; the statistic's
bits and the alarm identical after every sample."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import cusum

from .cbind import ptr

R = st.floats(width=32, allow_nan=True, allow_infinity=True) | st.floats(-50, 80, width=32)


@settings(max_examples=200, deadline=None)
@given(mu0=st.floats(-5, 5), shift=st.floats(-40, 40), sigma=st.floats(0.01, 10), h=st.floats(0.1, 1000),
       k=st.floats(1, 3), rs=st.lists(R, min_size=1, max_size=60))  # fmt: skip
def test_sequences_match(clib, mu0, shift, sigma, h, k, rs):
    cal = cusum.make_cal(mu0, mu0 + shift, sigma, h, h * k, dtype=np.float32)
    py = np.zeros(cusum.NS, dtype=np.float32)
    cusum.init(py, cal)
    c = np.zeros(1, dtype=np.float32)
    clib.cusum_reset(ptr(c), ptr(cal))
    assert c.view(np.uint32)[0] == py.view(np.uint32)[0]
    for r in rs:
        r = np.float32(r)
        want = bool(cusum.step(py, cal, r))
        got = bool(clib.cusum_step(ptr(c), ptr(cal), float(r)))
        assert got == want and c.view(np.uint32)[0] == py.view(np.uint32)[0], (r, c, py)
        assert bool(clib.cusum_alarm(ptr(c), ptr(cal))) == bool(cusum.alarm(py, cal))
