"""The whole monitor step allocates nothing per frame: over a faulty two-cycle drive of more than 10^5 frames with bad
frames, foreign IDs, a sensor silence and watchdog ticks mixed in, numba's NRT counts no allocation in the jitted
loop nor through the host's wrapper, and tracemalloc sees no Python memory kept by the wrapper's calls."""

from __future__ import annotations

import threading
import tracemalloc

import numpy as np
import pytest
from idlemon.firmware.core import dtc, monitor
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host import lda_cal
from idlemon.simbench import monitor_stream as MS

from ..nrt import allocs, counting

# tracemalloc sees every thread's allocations: those of other threads (a worker's session fixtures keep servers
# running; pytest-xdist's messages travel in an execnet thread) and the snapshots' own are left out, found by a
# frame of threading's thread start, of execnet or of tracemalloc on the allocation's stack (enough frames kept)
_FRAMES = 128
_NOT_OURS = [tracemalloc.Filter(False, threading.__file__, all_frames=True),
             tracemalloc.Filter(False, "*/execnet/*", all_frames=True),
             tracemalloc.Filter(False, tracemalloc.__file__, all_frames=True)]  # fmt: skip


def _kept(snap0, snap1) -> tuple[int, list]:
    """Bytes allocated between the two snapshots and still held by this test's thread, and the largest sources."""
    s0, s1 = snap0.filter_traces(_NOT_OURS), snap1.filter_traces(_NOT_OURS)
    diff = s1.compare_to(s0, "lineno")
    return sum(d.size_diff for d in diff), [str(d) for d in diff[:5]]


@pytest.fixture(scope="module")
def stream():
    return MS.faulty_two_cycles(seconds=260.0)


def _check_outcome(core, s):
    assert np.count_nonzero(s.ids >= 0) >= 100_000
    assert dtc.codes_with(core.dtc, dtc.CONFIRMED) == [0x0507, 0x0106]  # both faults confirmed in cycle 2
    assert core.dtc.status(dtc.LOST_COMM) & dtc.PENDING  # the silence failed U0100's test
    c = SV.counters(core.sup)
    assert c["wrong_crc"] > 0 and c["wrong_dlc"] > 0 and c["repeated"] > 0 and c["timeouts"] == 1
    assert core.n_unknown == s.count(MS.FOREIGN_ID) and core.n_status_bad > 0


def test_the_jitted_loop_allocates_nothing(stream):
    s = stream
    events = np.zeros(s.n, np.int64)
    warm = monitor.MonitorCore(lda_cal.load_array())
    monitor.run_frames(*warm.args, s.ids[:50], s.dlcs[:50], s.data[:50], s.now_ms[:50], events[:50])  # compile
    core = monitor.MonitorCore(lda_cal.load_array())
    with counting():
        a0 = allocs()
        monitor.run_frames(*core.args, s.ids, s.dlcs, s.data, s.now_ms, events)
        assert allocs() - a0 == 0
    _check_outcome(core, s)
    assert events.any()


def test_the_host_wrapper_keeps_nothing_and_drives_the_same_step(stream):
    s = stream
    frames = [(int(i), bytes(d[:n]), int(t)) for i, n, d, t in zip(s.ids, s.dlcs, s.data, s.now_ms, strict=True)]
    ref = monitor.MonitorCore(lda_cal.load_array())
    monitor.run_frames(*ref.args, s.ids, s.dlcs, s.data, s.now_ms, np.zeros(s.n, np.int64))
    core = monitor.MonitorCore(lda_cal.load_array())
    core.step(F.STATUS_ID, bytearray(8), 0)  # compiled, and the wrapper's first-call state set up
    core.on_time(0)
    core = monitor.MonitorCore(lda_cal.load_array())
    step, tick = core.step, core.on_time
    tracemalloc.start(_FRAMES)
    try:
        with counting():
            a0 = allocs()
            snap0 = tracemalloc.take_snapshot()
            for fid, data, t in frames:
                if fid < 0:
                    tick(t)
                else:
                    step(fid, data, t)
            snap1 = tracemalloc.take_snapshot()
            assert allocs() - a0 == 0
    finally:
        tracemalloc.stop()
    kept, where = _kept(snap0, snap1)
    assert kept < 2048, f"{kept} bytes kept over {len(frames)} calls: {where}"
    _check_outcome(core, s)
    for name in ("si", "sf", "lf", "li", "out"):  # bit for bit what the jitted loop computed
        assert np.array_equal(getattr(core, name), getattr(ref, name), equal_nan=True), name
