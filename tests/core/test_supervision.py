"""Frame supervision: every bad frame counted by reason, losses bridged, gaps re-synchronised, silence noticed."""

import numpy as np
import pytest
from idlemon.firmware.core import supervision as SV


@pytest.fixture
def sup():
    return SV.init(), SV.make_cal()


def feed(st, cal, now, counter, e2e=SV.E2E_OK, flags=0):
    return SV.step_frame(st, cal, now, e2e, counter, flags)


def test_clean_stream_uses_every_frame(sup):
    st, cal = sup
    verdicts = [feed(st, cal, 5 * k, k % 16) for k in range(100)]
    assert verdicts == [SV.V_USE] * 100
    c = SV.counters(st)
    assert c["rx"] == 100 and c["used"] == 100 and c["late"] == 0 and c["lost_frames"] == 0
    assert st[SV.S_TICK] == 99


@pytest.mark.parametrize(
    ("e2e", "counter_step", "flags", "verdict", "name"),
    [
        (SV.E2E_WRONG_DLC, 1, 0, SV.V_REJ_DLC, "wrong_dlc"),
        (SV.E2E_WRONG_CRC, 1, 0, SV.V_REJ_CRC, "wrong_crc"),
        (SV.E2E_OK, 0, 0, SV.V_REJ_REPEATED, "repeated"),
        (SV.E2E_OK, 1, 1, SV.V_REJ_RANGE, "out_of_range"),
    ],
)
def test_bad_frames_rejected_and_counted_by_reason(sup, e2e, counter_step, flags, verdict, name):
    st, cal = sup
    feed(st, cal, 0, 0)
    assert feed(st, cal, 5, counter_step, e2e, flags) == verdict
    c = SV.counters(st)
    assert c[name] == 1 and c["rx"] == 2 and c["used"] == 1
    # the stream goes on afterwards
    assert feed(st, cal, 10, 2) in (SV.V_USE, SV.V_USE_LOST)


def test_lost_frames_bridged_and_counted(sup):
    st, cal = sup
    feed(st, cal, 0, 14)
    assert feed(st, cal, 15, 1) == SV.V_USE_LOST  # 15 and 0 lost (wrap)
    assert SV.counters(st)["lost_frames"] == 2
    assert st[SV.S_TICK] == 3


def test_long_jump_resynchronises(sup):
    st, cal = sup
    feed(st, cal, 0, 0)
    assert feed(st, cal, 50, 10) == SV.V_RESYNC
    c = SV.counters(st)
    assert c["wrong_sequence"] == 1 and c["resyncs"] == 1 and c["late"] == 1
    assert st[SV.S_TICK] == 10


def test_silence_times_out_then_resyncs(sup):
    st, cal = sup
    for k in range(10):
        feed(st, cal, 5 * k, k)
    assert SV.step_time(st, cal, 45 + 1250) == 0
    assert SV.step_time(st, cal, 45 + 1251) == 1
    assert SV.step_time(st, cal, 5000) == 1
    assert SV.counters(st)["timeouts"] == 1
    assert feed(st, cal, 5000, 3) == SV.V_RESYNC
    assert SV.step_time(st, cal, 5001) == 0
    assert st[SV.S_TICK] == 9 + (5000 - 45) // 5


def test_ignition_off_silence_is_not_a_fault(sup):
    st, cal = sup
    feed(st, cal, 0, 0)
    SV.set_ignition(st, False, 10)
    assert SV.step_time(st, cal, 100_000) == 0
    SV.set_ignition(st, True, 100_000)
    assert feed(st, cal, 100_005, 7) == SV.V_USE
    assert SV.counters(st)["timeouts"] == 0 and SV.counters(st)["late"] == 0


def test_random_mix_every_frame_accounted(sup):
    st, cal = sup
    rng = np.random.default_rng(1)
    counter, now = 0, 0
    for _ in range(5000):
        now += int(rng.integers(1, 30))
        counter = (counter + int(rng.integers(0, 6))) % 16
        feed(st, cal, now, counter, int(rng.integers(0, 3)), int(rng.random() < 0.05))
    c = SV.counters(st)
    rejected = c["wrong_dlc"] + c["wrong_crc"] + c["repeated"] + c["out_of_range"]
    assert c["rx"] == 5000 == c["used"] + rejected
