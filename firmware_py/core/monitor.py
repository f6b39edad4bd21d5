"""The monitor core: one sensor frame through supervision, both detectors and the DTC memory.

This is the composition a C port writes as its `monitor_step`: plain numbers and bytes in, decisions and DTC
events out, no bus, clock, file or logging inside. The host (firmware_py/host/monitor_ecu.py) owns the bus, reads
the LDA calibration file, and calls

    core = MonitorCore(lda_cal.load_array())
    core.on_sensor(now_ms, data)   # every EngineSensors frame (8 bytes as received)
    core.on_status(now_ms, data)   # every EngineStatus frame: ignition, operation cycle, coolant
    core.on_time(now_ms)           # periodically (and before each frame): notices silence -> U0100

The path of one frame, the freezing of the detectors while the stream is timed out and the learned values kept
across operation cycles: docs/monitor.md and docs/architecture.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem, cusum, dtc, lda_detector, model_fdi, obd_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.core.errors import ConfigError

SOURCES = ("model", "lda", "either", "both")
# the decision-to-DTC mapping as an integer enum (index into SOURCES), chosen once at construction
SRC_MODEL, SRC_LDA, SRC_EITHER, SRC_BOTH = range(4)

# event bits of one call (host: log them, persist on DTC changes)
EV_DTC = 1  # the DTC memory changed (dtc.generation moved)
EV_RESYNC = 2  # detectors re-initialised after a gap
EV_TIMEOUT = 4  # the sensor stream timed out (U0100 failing, detectors frozen)
EV_CYCLE_END = 8
EV_CYCLE_START = 16
EV_ALARM = 32  # a detector raised a new alarm
EV_LEARNED = 64  # the learned values changed (captured at a cycle end, or forgotten after a clear): persist them


@dataclass
class FrameOut:
    """What one sensor frame did (the host logs it; all plain numbers)."""

    verdict: int = SV.V_REJ_DLC
    tick: int = -1
    y1: float = float("nan")
    y2: float = float("nan")
    theta: float = float("nan")
    model_bits: int = 0
    lda_bits: int = 0
    valve: bool = False  # the decisions that drive the DTCs (valve: P0507, valve_low: P0506, pressure: P0106)
    pressure: bool = False
    valve_low: bool = False
    valve_suspended: bool = False  # the model-based valve test is suspended by its enable conditions
    events: int = 0


def _source(name: str) -> int:
    v = str(CAL.value("monitor", name))
    if v not in SOURCES:
        raise ConfigError(name, f"must be one of {SOURCES}, got {v!r}")
    return SOURCES.index(v)


def _flag(name: str) -> bool:
    v = CAL.value("monitor", name)
    if v not in (0, 1):
        raise ConfigError(name, f"must be 0 or 1, got {v!r}")
    return bool(v)


class MonitorCore:
    """Frame supervision, the model-based and the data-driven detector, the DTC memory and the live values of
    one monitor. Time is always an argument (``now_ms``: the monitor's clock in ms, bus timestamps in real time
    or simulated time; the host decides). The ``on_*`` methods return event bits (``EV_*``) and never raise."""

    def __init__(self, lda_cal: np.ndarray, dtype=np.float64, dtc_state: dtc.DtcState | None = None,
                 learned: np.ndarray | None = None):  # fmt: skip
        """``lda_cal``: the data-driven detector's constant array (lda_detector.NCAL values, K_* layout), built by
        the host from the calibration file (firmware_py/host/lda_cal.py ``cal_array``); cast to ``dtype``.
        ``dtype``: the arithmetic of both detectors (np.float64 or np.float32).
        ``dtc_state``: the DTC memory restored from the host's NVM image, else a fresh one.
        ``learned``: model_fdi.NL learned values kept from an earlier run (the host's image), else none.
        Raises ConfigError on a bad calibration (never later: the on_* methods report, they do not raise)."""
        lda_cal = np.asarray(lda_cal)
        if lda_cal.shape != (lda_detector.NCAL,):
            raise ConfigError("lda_cal", f"shape {lda_cal.shape}, expected ({lda_detector.NCAL},)")
        self.dtype = dtype
        self.sup_cal = SV.make_cal()
        self.sup = SV.init()
        self.ic_cal = IC.make_cal(dtype)
        self.ic = IC.make_state()  # the LDA detector's input check (model_fdi checks inside its step)
        self.m_cal = model_fdi.make_cal(dtype)
        self.m_st, self.m_ist = model_fdi.make_state(dtype)
        self.l_cal = lda_cal.astype(dtype)
        self.l_sf, self.l_si = lda_detector.new_state(dtype)
        self.src_valve = _source("dtc_source_valve")
        self.src_pressure = _source("dtc_source_pressure")
        self.mode06_saturated = 0  # set_monitor_result statuses acted on: a clipped value (verdict kept)
        self.mode06_refused = 0  # ... a result the memory refused (it would have read as the wrong verdict)
        self.dtc_cal = dtc.make_cal()
        self.dtc = dtc_state if dtc_state is not None else dtc.init(self.dtc_cal)
        self.keep_learned = _flag("keep_learned")
        self.learned = np.zeros(model_fdi.NL, dtype=dtype)  # keep-alive memory (L_VALID 0, b_hat 0: none)
        if learned is not None:
            self.learned[:] = learned
        self.learned_gen = 0
        self._learned_now = np.zeros(model_fdi.NL, dtype=dtype)
        # the data-driven detector's learned healthy reference: kept across cycles in memory only (not in the
        # host's image: a restarted monitor re-learns it)
        self.lda_learned = np.zeros(lda_detector.NL, dtype=dtype)
        self._lda_learned_now = np.zeros(lda_detector.NL, dtype=dtype)
        self._clears_seen = int(self.dtc.g[dtc.G_CLEARS])
        self._mode06_tests = self._mode06_table()
        self._reset_detectors()
        self.live = obd_service.Live()
        self.cycle_open = False  # the first EngineStatus with the ignition on starts a cycle
        self.op_cycle = -1
        self.coolant_min = float("inf")
        self.coolant_max = float("-inf")
        self.frozen = False
        self.alarms = 0
        self.n_status = 0
        self.n_status_bad = 0
        self._gap_ms = 0  # gap before the last accepted sensor frame (the U0100 test's value when it passes)
        self._last_sensor_ms: int | None = None  # last accepted sensor frame / good status frame: live data age
        self._last_status_ms: int | None = None
        self.stale_ms = int(CAL.value("frames", "sensor_lost_ms"))
        self.last_now_ms = 0
        self.report_ms = int(CAL.value("monitor", "report_every_ms"))
        self._last_report_ms = -1  # < 0: nothing reported yet (times are 32-bit, compared wrap-safe)
        self._last_valve = self._last_press = self._last_valve_low = False
        self.warmup_rise_c = float(CAL.value("monitor", "warmup_rise_c"))
        self.warmup_min_c = float(CAL.value("monitor", "warmup_min_c"))
        self._lost_failing = False

    # ---- detectors ----
    def _reset_detectors(self, learned: np.ndarray | None = None, lda_learned: np.ndarray | None = None) -> None:
        IC.reset(self.ic)
        if learned is not None and self.keep_learned:
            model_fdi.reset_learned(self.m_st, self.m_ist, self.m_cal, learned)
        else:
            model_fdi.reset(self.m_st, self.m_ist)
        if lda_learned is not None and self.keep_learned:
            lda_detector.reset_learned(self.l_sf, self.l_si, self.l_cal, lda_learned)
        else:
            lda_detector.init(self.l_sf, self.l_si, self.l_cal)

    def _resync_detectors(self) -> None:
        """Re-initialise after a gap, keeping what the model-based detector has learned so far."""
        model_fdi.learned(self.m_st, self.m_ist, self.m_cal, self._learned_now)
        lda_detector.learned(self.l_sf, self.l_si, self.l_cal, self._lda_learned_now)
        self._reset_detectors(self._learned_now, self._lda_learned_now)

    def poll_clear(self) -> int:
        """Notice a DTC clear made since the last call (by the OBD handler): forget the learned values and
        restart the model-based detector cold. Called per frame; the host may call it after an OBD request."""
        n = int(self.dtc.g[dtc.G_CLEARS])
        if n == self._clears_seen:
            return 0
        self._clears_seen = n
        if not self.keep_learned:
            return 0
        self.learned[:] = 0
        self.lda_learned[:] = 0
        self.learned_gen += 1
        model_fdi.reset(self.m_st, self.m_ist)
        return EV_LEARNED

    def _valve_low(self, model_on: bool, lda_on: bool) -> bool:
        """P0506 (less air): the data-driven detector was trained on the paper's valve fault only (more air) and
        does not tell the sign, so it cannot name P0506 alone ("lda" gives none); "both" asks it to agree."""
        if self.src_valve == SRC_MODEL or self.src_valve == SRC_EITHER:
            return model_on
        if self.src_valve == SRC_BOTH:
            return model_on and lda_on
        return False

    @staticmethod
    def _combine(src: int, model_on: bool, lda_on: bool) -> bool:
        if src == SRC_MODEL:
            return model_on
        if src == SRC_LDA:
            return lda_on
        if src == SRC_EITHER:
            return model_on or lda_on
        return model_on and lda_on

    # ---- frames ----
    def on_time(self, now_ms: int) -> int:
        """Notice silence at ``now_ms`` [ms]: once the sensor stream has been silent for the timeout, U0100 fails
        and the detectors are frozen (their tests "not completed") until frames return. Returns EV_* bits."""
        self.last_now_ms = now_ms
        ev = 0
        if SV.step_time(self.sup, self.sup_cal, now_ms):
            if not self.frozen:
                self.frozen = True
                ev |= EV_TIMEOUT
            ev |= self._report(dtc.LOST_COMM, True, now_ms)
            self._lost_failing = True
        return ev

    def on_sensor(self, now_ms: int, data: bytes) -> FrameOut:
        """One EngineSensors frame: ``data`` its bytes as received (any length: a wrong one is a verdict),
        ``now_ms`` its time [ms]. Supervision, then both detectors on the accepted sample, the DTC source
        combination and the DTC reports. Returns a ``FrameOut``: the verdict, the sample (y1 kPa, y2 rpm,
        theta %), both detectors' status bits, the decisions that drive the DTCs and the EV_* events."""
        out = FrameOut()
        out.events = self.on_time(now_ms) | self.poll_clear()
        s = F.unpack_sensors(data)
        prev_rx = int(self.sup[SV.S_LAST_RX_MS]) if self.sup[SV.S_LAST_COUNTER] >= 0 else None
        v = SV.step_frame(self.sup, self.sup_cal, now_ms, s.status, s.counter, s.range_flags)
        out.verdict = v
        if v >= SV.V_REJ_DLC:
            return out
        self._gap_ms = csem.elapsed_ms(csem.u32(now_ms), prev_rx) if prev_rx is not None else 0
        self._last_sensor_ms = csem.u32(now_ms)
        if v == SV.V_RESYNC or self.frozen:
            self._resync_detectors()
            self.frozen = False
            out.events |= EV_RESYNC
        tick = int(self.sup[SV.S_TICK])
        out.tick, out.y1, out.y2, out.theta = tick, s.map_kpa, s.speed_rpm, s.iac_pct
        self.live.map_kpa, self.live.rpm, self.live.iac_pct = s.map_kpa, s.speed_rpm, s.iac_pct
        mb = int(model_fdi.step(self.m_st, self.m_ist, self.m_cal, s.map_kpa, s.speed_rpm, s.iac_pct, tick))
        lb = int(lda_detector.step(self.l_sf, self.l_si, self.l_cal, self.ic, self.ic_cal,
                                   s.map_kpa, s.speed_rpm, s.iac_pct, tick))  # fmt: skip
        out.model_bits, out.lda_bits = mb, lb
        if lb & (lda_detector.ST_ALARM_V | lda_detector.ST_ALARM_P):
            self.alarms += 1
            out.events |= EV_ALARM
        lda_v = self.l_si[lda_detector.I_ALARM_V] >= 0
        lda_p = self.l_si[lda_detector.I_ALARM_P] >= 0
        valve = self._combine(self.src_valve, bool(mb & model_fdi.D_VALVE), bool(lda_v))
        valve_low = self._valve_low(bool(mb & model_fdi.D_VALVE_LOW), bool(lda_v))
        press = self._combine(self.src_pressure, bool(mb & model_fdi.D_PRESS), bool(lda_p))
        out.valve, out.pressure, out.valve_low = valve, press, valve_low
        held = bool(mb & (model_fdi.D_HOLD | model_fdi.D_REJECTED))
        # a suspended model-based valve test is not completed: P0507 / P0506 get no result (neither pass nor fail)
        suspended = bool(mb & model_fdi.D_SUSP) and self.src_valve != SRC_LDA
        out.valve_suspended = suspended
        # Report a test result when it changes, and otherwise every report_ms: the DTC memory's debouncing
        # works on time, not on the number of reports, and this keeps its cost off most frames.
        due = self._last_report_ms < 0 or csem.elapsed_ms(csem.u32(now_ms), self._last_report_ms) >= self.report_ms
        changed = valve != self._last_valve or press != self._last_press or valve_low != self._last_valve_low
        if not held and (due or changed):
            if not suspended:
                out.events |= self._report(dtc.VALVE, valve, now_ms)
                out.events |= self._report(dtc.VALVE_LOW, valve_low, now_ms)
                self._last_valve, self._last_valve_low = valve, valve_low
            out.events |= self._report(dtc.PRESSURE, press, now_ms)
            self._last_press = press
        if due or self._lost_failing:
            out.events |= self._report(dtc.LOST_COMM, False, now_ms)
            self._lost_failing = False
        if due:
            self._last_report_ms = csem.u32(now_ms)
        return out

    def _report(self, idx: int, failed: bool, now_ms: int) -> int:
        gen = self.dtc.generation
        lv = self.live
        self._mode06(idx, now_ms)  # the deciding test's value goes with its result
        dtc.report(self.dtc, idx, failed, int(now_ms), lv.map_kpa, lv.rpm, lv.speed_kph, lv.iac_pct, lv.coolant_c)
        return EV_DTC if self.dtc.generation != gen else 0

    # ---- mode 06 ----
    def _mode06_table(self) -> dict[int, tuple[int, int, float, float]]:
        """entry -> (MID, TID, min, max) of the test that decides it; ConfigError when a limit does not fit."""
        c = lambda name: int(CAL.value("dtc", name))  # noqa: E731
        gap_limit = float(CAL.value("frames", "sensor_lost_ms"))
        table = {
            dtc.VALVE: (c("mid_valve_cusum"), c("tid_valve_cusum"), 0.0, 1.0),
            dtc.PRESSURE: (c("mid_pressure_cusum"), c("tid_pressure_cusum"), 0.0, 1.0),
            dtc.LOST_COMM: (c("mid_frames_gap"), c("tid_frames_gap"), 0.0, gap_limit),
            dtc.VALVE_LOW: (c("mid_valve_low_cusum"), c("tid_valve_low_cusum"), 0.0, 1.0),
        }
        for mid, tid, lo, hi in table.values():
            if not dtc.limits_fit(self.dtc_cal, mid, tid, lo, hi):
                raise ConfigError(f"dtc mode 06 test {mid:02X}/{tid:02X}",
                                  f"limits {lo:g} .. {hi:g} do not fit its unit/scaling ID")  # fmt: skip
        return table

    def _ratio(self, src: int, f_cusum: int, k_cusum: int, lda_alarm: int) -> float:
        """Decision statistic / threshold of one DTC, combined over the detectors as its DTC source says: the
        model-based CUSUM over its threshold (its alarm: >= 1); the data-driven decision is a latched two-stage
        alarm, so its part is 2.00 while latched, else 0.00; either = the larger, both = the smaller."""
        model = float(self.m_st[f_cusum + cusum.S_S]) / float(self.m_cal[k_cusum + cusum.C_H])
        lda = 2.0 if self.l_si[lda_alarm] >= 0 else 0.0
        if src == SRC_MODEL:
            return model
        if src == SRC_LDA:
            return lda
        return max(model, lda) if src == SRC_EITHER else min(model, lda)

    def _mode06(self, idx: int, now_ms: int) -> None:
        """The mode 06 candidate of entry idx's deciding test, in its scaled unit, just before its report."""
        if idx == dtc.VALVE:
            value = self._ratio(self.src_valve, model_fdi.F_CV, model_fdi.K_CV, lda_detector.I_ALARM_V)
        elif idx == dtc.PRESSURE:  # either side of the pressure test: the larger statistic
            value = max(self._ratio(self.src_pressure, model_fdi.F_CP, model_fdi.K_CP, lda_detector.I_ALARM_P),
                        self._ratio(self.src_pressure, model_fdi.F_CPL, model_fdi.K_CPL, lda_detector.I_ALARM_P))
        elif idx == dtc.VALVE_LOW:  # as _valve_low decides: the data-driven detector cannot name P0506 alone
            src = SRC_MODEL if self.src_valve == SRC_EITHER else self.src_valve
            low = (model_fdi.F_CVL, model_fdi.K_CVL, lda_detector.I_ALARM_V)
            value = 0.0 if src == SRC_LDA else self._ratio(src, *low)
        elif self.sup[SV.S_TIMED_OUT]:
            value = float(csem.elapsed_ms(csem.u32(now_ms), int(self.sup[SV.S_LAST_RX_MS])))  # the silence so far
        else:
            value = float(self._gap_ms)  # the gap before the frame that passed the test
        mid, tid, lo, hi = self._mode06_tests[idx]
        status = dtc.set_monitor_result(self.dtc, mid, tid, value, lo, hi)
        if status & dtc.MON_SATURATED:
            self.mode06_saturated += 1
        if status & dtc.MON_REFUSED:
            self.mode06_refused += 1

    def valve_suspended_pct(self) -> float:
        """Share of this cycle's tested idle time in which the valve test was suspended, % (0 before any)."""
        ns = int(self.m_ist[model_fdi.I_N_SUSP])
        nt = int(self.m_ist[model_fdi.I_N_TESTED])
        return 100.0 * ns / (ns + nt) if ns + nt > 0 else 0.0

    def live_values(self) -> obd_service.Live:
        """The live values with the supervision counters refreshed (for the OBD handler). A value whose source
        has been silent for longer than the frame timeout (``frames.sensor_lost_ms``: key-off with the engine
        ECU gone, or U0100 failing) is NaN, "not available": its PID is left out, never shown as current."""
        c = SV.counters(self.sup)
        lv = self.live
        now = csem.u32(self.last_now_ms)  # ages on the 32-bit clock, wrap-safe
        sensors_stale = (self._last_sensor_ms is None or csem.elapsed_ms(now, self._last_sensor_ms) > self.stale_ms
                         or self.frozen)  # fmt: skip
        status_stale = self._last_status_ms is None or csem.elapsed_ms(now, self._last_status_ms) > self.stale_ms
        lv.frames_rx = c["rx"]
        lv.frames_rejected = c["wrong_dlc"] + c["wrong_crc"] + c["repeated"] + c["out_of_range"]
        lv.frame_gaps = c["timeouts"] + c["resyncs"] + c["late"]
        lv.alarms = self.alarms
        lv.supervision = tuple(c[name] for name in obd_service.SUPERVISION_FIELDS)
        lv.enable = (int(self.m_ist[model_fdi.I_N_TESTED]), int(self.m_ist[model_fdi.I_N_SUSP]))
        if not (sensors_stale or status_stale):
            return lv
        nan = float("nan")  # a copy: the live values the DTC memory's freeze frames take stay as they are
        out = dataclasses.replace(lv)
        if sensors_stale:
            out.map_kpa = out.rpm = out.iac_pct = nan
        if status_stale:
            out.coolant_c = out.speed_kph = nan
            out.engine_running = False
        return out

    def on_status(self, now_ms: int, data: bytes) -> int:
        """One EngineStatus frame (``data`` as received, ``now_ms`` [ms]): ignition on starts an operation cycle
        (restoring the learned values), ignition off or a new cycle number ends it (DTC life cycle, learned
        values captured); coolant for the warm-up decision. A bad frame is counted and ignored. Returns EV_*."""
        st = F.unpack_status(data)
        self.n_status += 1
        if st.status != F.E2E_OK:
            self.n_status_bad += 1
            return 0
        ev = self.poll_clear()
        self.last_now_ms = now_ms
        self._last_status_ms = csem.u32(now_ms)
        self.live.coolant_c = st.coolant_c
        self.live.speed_kph = 0.0  # the idle monitor's vehicle stands still (no speed signal on this bus)
        self.live.engine_running = st.engine_running
        if st.ignition_on:
            if self.cycle_open and 0 <= self.op_cycle != st.operation_cycle:
                ev |= self._cycle_end(now_ms)  # a new cycle without the ignition-off frame in between
            if not self.cycle_open:
                ev |= self._cycle_start(now_ms, st.operation_cycle)
        elif self.cycle_open:
            ev |= self._cycle_end(now_ms)
        self.op_cycle = st.operation_cycle
        if self.cycle_open:
            self.coolant_min = min(self.coolant_min, st.coolant_c)
            self.coolant_max = max(self.coolant_max, st.coolant_c)
        SV.set_ignition(self.sup, st.ignition_on, now_ms)
        return ev

    def _cycle_end(self, now_ms: int) -> int:
        gen = self.dtc.generation
        warm_up = (self.coolant_max - self.coolant_min >= self.warmup_rise_c
                   and self.coolant_max >= self.warmup_min_c)  # fmt: skip
        dtc.operation_cycle_end(self.dtc, warm_up)
        self.cycle_open = False
        ev = EV_CYCLE_END | (EV_DTC if self.dtc.generation != gen else 0)
        if self.keep_learned:
            model_fdi.learned(self.m_st, self.m_ist, self.m_cal, self.learned)
            lda_detector.learned(self.l_sf, self.l_si, self.l_cal, self.lda_learned)
            self.learned_gen += 1
            ev |= EV_LEARNED
        return ev

    def _cycle_start(self, now_ms: int, cycle_id: int) -> int:
        """A cycle starts; the id lets a monitor restarted mid-drive resume the cycle its image was in."""
        gen = self.dtc.generation
        dtc.operation_cycle_start(self.dtc, cycle_id)
        self.cycle_open = True
        self.coolant_min, self.coolant_max = float("inf"), float("-inf")
        self._reset_detectors(self.learned, self.lda_learned)
        self.frozen = False
        return EV_CYCLE_START | (EV_DTC if self.dtc.generation != gen else 0)
