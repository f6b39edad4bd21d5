"""Input check: NaN/inf/range/tick rejection and counters."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st_
from idlemon.firmware.core import csem
from idlemon.firmware.core import input_check as IC

CAL = IC.make_cal()
GOOD = (22.4, 800.0, 4.9)


def test_statuses_and_counters():
    ist = IC.make_state()
    assert IC.step(ist, CAL, *GOOD, 0) == IC.OK
    assert IC.step(ist, CAL, math.nan, 800.0, 4.9, 1) == IC.REJ_NONFINITE
    assert IC.step(ist, CAL, 22.4, math.inf, 4.9, 1) == IC.REJ_NONFINITE
    assert IC.step(ist, CAL, 22.4, 800.0, 15.5, 1) == IC.REJ_RANGE
    assert IC.step(ist, CAL, 5.0, 800.0, 4.9, 1) == IC.REJ_RANGE
    assert IC.step(ist, CAL, *GOOD, 0) == IC.REJ_TICK  # not advancing
    assert IC.step(ist, CAL, *GOOD, 1) == IC.OK
    assert IC.step(ist, CAL, *GOOD, 5) == IC.GAP
    assert ist[IC.I_GAP] == 4
    assert IC.step(ist, CAL, *GOOD, 6) == IC.OK and ist[IC.I_GAP] == 1
    assert (ist[IC.I_N_OK], ist[IC.I_N_NONFINITE], ist[IC.I_N_RANGE], ist[IC.I_N_TICK]) == (4, 2, 2, 1)
    assert (ist[IC.I_N_SKIPPED], ist[IC.I_N_GAPS]) == (3, 1)
    IC.reset(ist)
    assert ist[IC.I_LAST_TICK] == -1 and ist[IC.I_N_OK] == 0


def test_range_edges_accepted():
    ist = IC.make_state()
    lo = (CAL[IC.C_Y1_MIN], CAL[IC.C_Y2_MIN], CAL[IC.C_TH_MIN])
    hi = (CAL[IC.C_Y1_MAX], CAL[IC.C_Y2_MAX], CAL[IC.C_TH_MAX])
    assert IC.step(ist, CAL, *lo, 0) == IC.OK
    assert IC.step(ist, CAL, *hi, 1) == IC.OK


@settings(max_examples=200, deadline=None)
@given(st_.lists(st_.tuples(st_.floats(allow_nan=True, allow_infinity=True), st_.floats(-1e4, 1e4),
                            st_.floats(-20, 20), st_.integers(-5, 50)), max_size=40))  # fmt: skip
def test_counters_add_up(frames):
    ist = IC.make_state()
    accepted_ticks = []
    for y1, y2, th, tick in frames:
        s = IC.step(ist, CAL, y1, y2, th, tick)
        if IC.accepted(s):
            accepted_ticks.append(tick)
            ok_vals = all(math.isfinite(v) for v in (y1, y2, th))
            assert ok_vals
    n_rej = ist[IC.I_N_NONFINITE] + ist[IC.I_N_RANGE] + ist[IC.I_N_TICK]
    assert ist[IC.I_N_OK] + n_rej == len(frames)
    assert accepted_ticks == sorted(set(accepted_ticks))  # strictly increasing
    if accepted_ticks:
        assert ist[IC.I_N_SKIPPED] == accepted_ticks[-1] - accepted_ticks[0] - (len(accepted_ticks) - 1)


# --- declared ranges under adversarial frames ------------------------------------------------------------------

_vals = st_.floats(allow_nan=True, allow_infinity=True) | st_.sampled_from([10.0, 100.0, 300.0, 2000.0, 0.0, 15.0])


@settings(max_examples=150, deadline=None)
@given(st_.lists(st_.tuples(_vals, _vals, _vals, st_.integers(-3, 2**20)), min_size=1, max_size=80))
def test_any_frames_keep_the_state_in_its_declared_range(frames):
    cal = IC.make_cal()
    ist = IC.make_state()
    tick = 0
    for y1, y2, th, dt in frames:
        tick = max(0, min(csem.I32_MAX, tick + dt))
        IC.step(ist, cal, y1, y2, th, tick)
        assert IC.STATE.out_of_range(ist) == []
    assert IC.CALIB.out_of_range(cal) == []


def test_counters_saturate():
    cal = IC.make_cal()
    ist = IC.make_state()
    ist[IC.I_N_RANGE] = csem.I32_MAX
    ist[IC.I_N_SKIPPED] = csem.I32_MAX - 3
    IC.step(ist, cal, 0.0, 800.0, 5.0, 0)
    IC.step(ist, cal, 22.0, 800.0, 5.0, 0)
    IC.step(ist, cal, 22.0, 800.0, 5.0, 100)
    assert ist[IC.I_N_RANGE] == csem.I32_MAX and ist[IC.I_N_SKIPPED] == csem.I32_MAX
    assert IC.STATE.out_of_range(ist) == []


def test_negative_tick_is_rejected():
    """A negative tick is rejected, first frame or not (the detectors divide and compare only non-negative ticks:
    C and Python then agree on // and %); the int32 range's last tick is accepted as usual."""
    ist = IC.make_state()
    assert IC.step(ist, CAL, *GOOD, -1) == IC.REJ_TICK
    assert IC.step(ist, CAL, *GOOD, -(2**31)) == IC.REJ_TICK
    assert ist[IC.I_LAST_TICK] == -1 and ist[IC.I_N_TICK] == 2
    assert IC.step(ist, CAL, *GOOD, 7) == IC.OK
    assert IC.step(ist, CAL, *GOOD, -3) == IC.REJ_TICK
    assert IC.step(ist, CAL, *GOOD, csem.I32_MAX) == IC.GAP and ist[IC.I_LAST_TICK] == csem.I32_MAX
