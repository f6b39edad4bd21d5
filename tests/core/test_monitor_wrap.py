"""The monitor core on a 32-bit millisecond clock that wraps in the middle of a faulty operation cycle: the same
DTC life cycle, events and supervision counters as on a clock far from the wrap."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from idlemon.firmware.core import dtc, monitor
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host import lda_cal

sys.path.insert(0, str(Path(__file__).parent))
from test_learned_monitor import Drive, _signals  # noqa: E402


class WrappingDrive(Drive):
    """Drive whose host clock is a 32-bit counter (it hands the core now & 0xFFFFFFFF)."""

    def __init__(self, core, t0):
        self._t = 0
        super().__init__(core)
        self._t = t0

    @property
    def now(self):
        return self._t & 0xFFFFFFFF

    @now.setter
    def now(self, v):
        self._t += v - (self._t & 0xFFFFFFFF)  # Drive advances the clock by adding to now


def test_a_clock_wrap_mid_cycle_changes_nothing():
    sig = _signals(1, 20.0, pressure_fault_at=8.0)
    runs = []
    for t0 in (0, 2**32 - 10_000):  # the wrap 10 s into the cycle, 2 s after the fault's onset
        d = WrappingDrive(monitor.MonitorCore(lda_cal.load_array()), t0)
        d.cycle_of(*sig)
        runs.append(d)
    ref, wrapped = runs
    assert wrapped._t > 2**32  # the cycle did run across the wrap
    assert ref.status(dtc.PRESSURE) & dtc.PENDING  # the fault was found
    for i in range(dtc.N_DTC):
        assert wrapped.status(i) == ref.status(i), i
    assert wrapped.events == ref.events
    assert SV.counters(wrapped.core.sup) == SV.counters(ref.core.sup)
    assert np.array_equal(wrapped.core.m_st, ref.core.m_st)
