"""Learned values across drive cycles, monitor level: MonitorCore's operation cycles, the DTC two-trip
confirmation of a fault that persists into the next cycle from key-on, the calibration switch, a DTC clear."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import dtc, model_fdi, monitor, obd_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.host import lda_cal
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S


def _signals(seed, duration, cold=0.3, **faults):
    b = plant.simulate_batch(S.from_args(seed=seed, cold=cold, duration=duration, **faults).table, t_keep=0.0)
    return b.y1[0], b.y2[0], b.theta[0]


class Drive:
    """Feeds a MonitorCore the frames of operation cycles as the simulator ECU sends them (5 ms clock)."""

    def __init__(self, core):
        self.core = core
        self.now = 0
        self.cycle = 0
        self.events = 0

    def _status(self, k, on):
        data, _ = F.pack_status(k & 0xF, on, on, False, self.cycle, 90.0, k * 0.005)
        self.events |= self.core.on_status(self.now, data)

    def cycle_of(self, y1, y2, th):
        self.cycle += 1
        for k in range(y1.size):
            if k % 20 == 0:
                self._status(k // 20, True)
            data, _ = F.pack_sensors(k & 0xF, y1[k], y2[k], th[k])
            self.events |= self.core.on_sensor(self.now, data).events
            self.now += 5
        for j in range(10):  # 1 s with the ignition off: the cycle ends
            self._status(j, False)
            self.now += 100

    def status(self, idx):
        return self.core.dtc.status(idx)


@pytest.fixture
def drive():
    return Drive(monitor.MonitorCore(lda_cal.load_array()))


@pytest.mark.parametrize(("fault", "idx"), [("valve_fault_at", dtc.VALVE), ("pressure_fault_at", dtc.PRESSURE)])
def test_fault_mid_cycle_one_then_from_key_on_confirms_with_mil(drive, fault, idx):
    drive.cycle_of(*_signals(1, 30.0, **{fault: 15.0}))
    st = drive.status(idx)
    assert st & dtc.PENDING and not st & dtc.CONFIRMED and not dtc.mil_on(drive.core.dtc)
    assert drive.events & monitor.EV_LEARNED and drive.core.learned[model_fdi.L_VALID] == 1.0
    drive.cycle_of(*_signals(2, 20.0, cold=0.0, **{fault: 0.0}))
    st = drive.status(idx)
    assert st & dtc.CONFIRMED and st & dtc.WIR and dtc.mil_on(drive.core.dtc)
    other = dtc.PRESSURE if idx == dtc.VALVE else dtc.VALVE
    assert drive.status(other) & (dtc.PENDING | dtc.TFSLC) == 0  # isolated
    drive.cycle_of(*_signals(3, 20.0, cold=1.0, **{fault: 0.0}))  # a third faulty cycle: still failing
    assert drive.status(idx) & dtc.TFTOC and dtc.mil_on(drive.core.dtc)


def test_healthy_engine_stays_clean_over_cycles(drive):
    for seed, cold, dur in ((3, 1.0, 20.0), (4, 0.0, 15.0), (5, 0.5, 15.0), (6, 0.0, 15.0)):
        drive.cycle_of(*_signals(seed, dur, cold=cold))
        for i in (dtc.VALVE, dtc.PRESSURE):
            assert drive.status(i) & (dtc.TF | dtc.PENDING | dtc.TFSLC) == 0, (seed, i)
    assert drive.core.learned[model_fdi.L_VALID] == 1.0 and drive.core.learned[model_fdi.L_BHAT] == 0.0


def test_switched_off_every_cycle_starts_cold(monkeypatch):
    sec = CAL.TABLE["monitor"]
    monkeypatch.setitem(sec, "keep_learned", dataclasses.replace(sec["keep_learned"], value=0))
    drive = Drive(monitor.MonitorCore(lda_cal.load_array()))
    drive.cycle_of(*_signals(1, 30.0, valve_fault_at=15.0))
    assert drive.status(dtc.VALVE) & dtc.PENDING
    drive.cycle_of(*_signals(2, 20.0, valve_fault_at=0.0))
    assert not drive.status(dtc.VALVE) & dtc.CONFIRMED  # the key-on fault is learned as the engine's offset
    assert not drive.events & monitor.EV_LEARNED and not drive.core.learned.any()


def test_dtc_clear_forgets_the_learned_values(drive):
    drive.cycle_of(*_signals(1, 30.0, pressure_fault_at=15.0))
    assert drive.core.learned[model_fdi.L_BHAT] > 1.5
    gen = drive.core.learned_gen
    lv = obd_service.Live()
    ans = obd_service.handle(b"\x04", False, drive.core.dtc, lv, obd_service.make_cal())
    assert ans == b"\x44"
    drive.events = 0
    data, _ = F.pack_status(0, False, False, False, drive.cycle, 90.0, 0.0)
    drive.core.on_status(drive.now, data)  # the next frame notices the clear
    assert drive.core.learned_gen == gen + 1 and not drive.core.learned.any()
    assert drive.core.poll_clear() == 0  # once
    # the repaired (here: still biased) sensor is re-learned from scratch: no key-on failure
    drive.cycle_of(*_signals(2, 15.0, pressure_fault_at=0.0))
    assert drive.status(dtc.PRESSURE) & dtc.TF == 0


def test_resync_after_a_gap_keeps_the_learned_baseline(drive):
    drive.cycle_of(*_signals(1, 20.0))
    learned = drive.core.learned.copy()
    y1, y2, th = _signals(2, 12.0, valve_fault_at=0.0)
    drive.cycle += 1
    for k in range(y1.size):
        if k % 20 == 0:
            drive._status(k // 20, True)
        if 800 <= k < 1200:  # 2 s without sensor frames: timeout, then re-initialisation
            drive.now += 5
            drive.core.on_time(drive.now)
            continue
        data, _ = F.pack_sensors(k & 0xF, y1[k], y2[k], th[k])
        drive.events |= drive.core.on_sensor(drive.now, data).events
        drive.now += 5
    assert drive.events & monitor.EV_RESYNC
    assert drive.core.m_st[model_fdi.F_BASE] == pytest.approx(learned[model_fdi.L_BASE], abs=1.0)
    assert drive.core.m_ist[model_fdi.I_FIRST_V] >= 1200  # alarmed again after the gap
    assert np.isfinite(drive.core.m_st).all()
