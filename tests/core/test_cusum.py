"""CUSUM block: the Page recursion on the Gaussian log-likelihood ratio, clamp, reset."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_
from idlemon.firmware.core import cusum


def _ref(r, mu0, mu1, sigma, h, smax):
    s, out = 0.0, []
    for x in r:
        llr = (mu1 - mu0) / sigma**2 * (x - (mu0 + mu1) / 2)
        s = min(smax, max(0.0, s + llr))
        out.append((s, s >= h))
    return out


@settings(max_examples=60, deadline=None)
@given(st_.lists(st_.floats(-10, 10), min_size=1, max_size=60), st_.floats(-1, 1), st_.floats(0.5, 3),
       st_.floats(0.1, 2), st_.floats(0.1, 20))  # fmt: skip
def test_matches_page_recursion(r, mu0, delta, sigma, h):
    cal = cusum.make_cal(mu0, mu0 + delta, sigma, h, 3 * h)
    st = np.zeros(cusum.NS)
    cusum.init(st, cal)
    for x, (s_ref, a_ref) in zip(r, _ref(r, mu0, mu0 + delta, sigma, h, 3 * h), strict=False):
        a = cusum.step(st, cal, x)
        assert st[cusum.S_S] == pytest.approx(s_ref, rel=1e-12, abs=1e-12)
        assert a == a_ref


def test_alarm_after_shift_and_clamp():
    cal = cusum.make_cal(0.0, 1.0, 1.0, 5.0, 8.0)
    st = np.zeros(cusum.NS)
    cusum.init(st, cal)
    assert not any(cusum.step(st, cal, 0.0) for _ in range(1000))
    assert st[0] == 0.0
    alarms = [cusum.step(st, cal, 1.0) for _ in range(30)]
    assert alarms.index(True) == 9  # +0.5 per sample: s = 5 after 10 samples
    assert st[0] == 8.0  # clamped
    cusum.reset(st, cal)
    assert st[0] == 0.0 and not cusum.alarm(st, cal)


def test_float32_state_stays_float32():
    cal = cusum.make_cal(0.0, 1.0, 1.0, 5.0, 8.0, dtype=np.float32)
    st = np.zeros(cusum.NS, np.float32)
    for _ in range(12):
        cusum.step(st, cal, np.float32(1.0))
    assert st.dtype == np.float32 and st[0] == np.float32(6.0)


def test_bad_config():
    with pytest.raises(ValueError):
        cusum.make_cal(0, 1, 0.0, 1, 2)
    with pytest.raises(ValueError):
        cusum.make_cal(0, 1, 1.0, 3, 2)
