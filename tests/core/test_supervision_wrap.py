"""Frame supervision and the DTC debounce on a 32-bit wrapping millisecond clock, worst-case state ranges under
adversarial frames, saturating counters."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem, dtc
from idlemon.firmware.core import supervision as SV

CALS = SV.make_cal()
WRAP = 2**32

# (dt ms before the frame, e2e status, counter step, range flags): losses, a resync gap, a repeat, a bad CRC,
# a backwards clock, a silence that times out, a saturated value
SCRIPT = ([(5, 0, 1, 0)] * 30 + [(15, 0, 3, 0), (5, 0, 1, 0), (5, 2, 1, 0), (5, 0, 0, 0), (5, 0, 0, 0), (-40, 0, 1, 0)]
          + [(5, 0, 1, 0)] * 10 + [(300, 0, 5, 0), (1500, 0, 1, 0), (5, 0, 1, 1), (5, 1, 1, 0)] + [(5, 0, 1, 0)] * 20
          + [(90, 0, 1, 0), (5, 0, 9, 0)] + [(5, 0, 1, 0)] * 20)  # fmt: skip


def _run(t0, mask):
    s = SV.init()
    verdicts, timeouts = [], []
    t, c = t0, 0
    for dt, e2e, step, rf in SCRIPT:
        t += dt
        c = (c + step) % 16
        now = t & 0xFFFFFFFF if mask else t
        timeouts.append(int(SV.step_time(s, CALS, now)))
        verdicts.append(int(SV.step_frame(s, CALS, now, e2e, c, rf)))
    return s, verdicts, timeouts


def test_supervision_is_the_same_across_a_clock_wrap():
    ref, v_ref, t_ref = _run(1000, mask=False)
    assert {SV.V_USE_LOST, SV.V_RESYNC, SV.V_REJ_CRC, SV.V_REJ_REPEATED, SV.V_REJ_RANGE, SV.V_REJ_DLC} <= set(v_ref)
    assert ref[SV.S_N_TIMEOUTS] == 1 and ref[SV.S_N_LOST] > 0
    for t0, mask in ((WRAP - 200, True), (WRAP - 200, False), (WRAP - 1, True), (3 * WRAP - 700, False)):
        s, v, t = _run(t0, mask)
        assert v == v_ref and t == t_ref, t0
        keep = [i for i in range(SV.NS) if i != SV.S_LAST_RX_MS]
        assert np.array_equal(s[keep], ref[keep]), t0
        assert s[SV.S_LAST_RX_MS] == (ref[SV.S_LAST_RX_MS] - 1000 + t0) % WRAP


def test_dtc_debounce_is_the_same_across_a_clock_wrap():
    """U0100 qualifies after its calibrated debounce, counted on the 32-bit clock whatever the wrap."""
    need = float(CAL.value("dtc", "fail_ms_lost_comm"))
    assert need > 0
    for t0 in (0, WRAP - int(need) // 2, WRAP - 1):
        st_ = dtc.init(dtc.make_cal(CAL.TABLE))
        dtc.operation_cycle_start(st_)
        times = [t0 + k * 10 for k in range(int(need) // 10 + 2)]
        fails = [bool(dtc.report(st_, dtc.LOST_COMM, True, t & 0xFFFFFFFF, 22.0, 800.0, 0.0, 5.0, 80.0)
                      & dtc.EV_FAILED) for t in times]  # fmt: skip
        first = fails.index(True)
        assert times[first] - t0 == need, t0


frames = st.tuples(
    st.integers(-(2**31), 2**31 - 1) | st.sampled_from([0, 1, 5, 15, 25, 80, 1001, -5, 2**31 - 1]),
    st.sampled_from([0, 0, 0, 0, 1, 2]),
    st.integers(0, 15),
    st.sampled_from([0, 0, 0, 1, 7]),
)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(frames, min_size=1, max_size=120), st.booleans())
def test_any_frame_sequence_keeps_every_entry_in_its_declared_range(t0, seq, ign_toggle):
    s = SV.init()
    t = t0
    for k, (dt, e2e, counter, rf) in enumerate(seq):
        t += dt
        if ign_toggle and k % 17 == 16:
            SV.set_ignition(s, k % 34 != 16, t)
        SV.step_time(s, CALS, t)
        v = SV.step_frame(s, CALS, t, e2e, counter, rf)
        assert 0 <= v <= SV.V_REJ_RANGE
        assert SV.STATE.out_of_range(s) == []


def test_counters_saturate_at_int32():
    s = SV.init()
    SV.step_frame(s, CALS, 0, SV.E2E_OK, 0, 0)
    for i in (SV.S_N_RX, SV.S_N_USED, SV.S_N_CRC, SV.S_TICK):
        s[i] = csem.I32_MAX - 1
    for k in range(1, 4):
        SV.step_frame(s, CALS, 5 * k, SV.E2E_OK, k, 0)
        SV.step_frame(s, CALS, 5 * k, SV.E2E_WRONG_CRC, k, 0)
    assert s[SV.S_N_RX] == s[SV.S_N_USED] == s[SV.S_N_CRC] == s[SV.S_TICK] == csem.I32_MAX
    assert SV.STATE.out_of_range(s) == []
