"""The data-driven detector never evaluates a frame on two samples in a row once a half-frame needs at least
MIN_HALF_LOW valid samples (the declared low end of min_half): the monitor's report rule waits one frame after a
frame evaluation and relies on the next frame not evaluating one. Below that low end it can happen (the
counterexample), so the declared range is where the rule holds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as LD
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.host import lda_cal

CAL = lda_cal.load_array(dtype=np.float64)
ICAL = IC.make_cal(np.float64)
X0P, X0T = float(CAL[LD.K_X0_P]), float(CAL[LD.K_X0_T])


def _frames(cali: np.ndarray, steps) -> list[bool]:
    """ST_FRAME of each call: ``steps`` of (tick advance, rejected sample)."""
    sf, si = LD.new_state(np.float64)
    LD.init(sf, si, CAL, cali)
    ist = IC.make_state()
    tick, out = 100, []
    for adv, bad in steps:
        tick += adv
        y1 = np.nan if bad else X0P
        out.append(bool(LD.step(sf, si, CAL, cali, ist, ICAL, y1, 800.0, X0T, tick) & LD.ST_FRAME))
    return out


def _cal_i(half: int, min_half: int) -> np.ndarray:
    cali = LD.make_cal_i()
    cali[LD.KI_HALF], cali[LD.KI_MIN_HALF] = half, min_half
    return cali


@settings(max_examples=150, deadline=None)
@given(half=st.integers(LD.MIN_HALF_LOW, 8), extra=st.integers(0, 5),
       steps=st.lists(st.tuples(st.integers(1, 20), st.booleans()), min_size=2, max_size=160))  # fmt: skip
def test_no_two_frames_in_a_row(half, extra, steps):
    cali = _cal_i(half, min(half, LD.MIN_HALF_LOW + extra))
    got = _frames(cali, steps)
    assert not any(a and b for a, b in zip(got, got[1:], strict=False))


def test_below_the_low_end_two_frames_in_a_row():
    """min_half 2, half-frames of 50: the sample after a lost last tick closes a half with a frame, and the last
    tick of the next half (two samples in it) closes another."""
    steps = [(1, False)] * 148 + [(2, False), (49, False)]  # ticks 101..248, 250 (249 lost), 299
    got = _frames(_cal_i(50, 2), steps)
    assert got[-2] and got[-1]
    assert not _frames(_cal_i(50, LD.MIN_HALF_LOW), steps)[-1]


def test_declared_range_refuses_min_half_below_the_low_end():
    with pytest.raises(ConfigError, match="min_half"):
        LD.make_cal_i(min_half=LD.MIN_HALF_LOW - 1)
