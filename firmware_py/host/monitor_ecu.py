"""Host layer: the monitor ECU on a python-can bus.

One `can.Notifier` on the bus feeds this monitor (sensor, status and truth frames): every frame's bytes go to the
portable core's jitted step (`MonitorCore.step`: firmware_py/core/monitor.py) under one lock that the OBD server
also takes, so a scan tool always sees a consistent DTC memory. Diagnostics have their own receive path, as in an
ECU whose diagnostic mailbox is apart from the sensor messages: with ``obd_bus`` (a second connection to the same
bus, filtered to the two request IDs; ``obd_bus_for`` opens one) the OBD server's ISO-TP stacks read it through
their own notifier, so a request never waits in the queue behind a backlog of sensor frames (a fast-forwarded
simulator sends several times what the monitor processes per second). Without it they share the monitor's bus and
notifier. While a diagnostic exchange is going on (``ObdServer.busy``) the receive thread yields the processor
after each frame, so the diagnostic threads run ahead of the sensor backlog. The DTC image is persisted
atomically whenever it changes and at shutdown; the recording is written in column batches. With a DTC image
the learned values of the model-based detector and of the fault estimator (kept across operation cycles,
monitor_core) are persisted in ``<nvm>.learn`` (nvm.LearnedNvm) at every cycle end and after a DTC clear, and
restored at start (the estimator's into its state when it is enabled, ``estimator=True``; kept as they were in the
file while it is not).

Clocks (`clock=`):
  "bus"  real time: the frames' bus timestamps (HIL, hardware, a real-time simulator)
  "sim"  simulated time for fast-forwarded runs: every EngineStatus frame is 100 ms, every sensor frame after it
         5 ms more; when nothing arrives at all, time runs at wall-clock speed, so silence still times out.
A watchdog thread calls the core's `tick` (`on_time`) every `tick_s` so that silence is noticed without any frame.
``tick_s=None`` runs no watchdog: for a stream faster than real time (a fast-forwarded simulator on the bus clock),
where wall-clock silence is not bus silence; silence is then noticed from the frames' own timestamps.
Per frame the host moves bytes only: the frame's ID, bytes and time into the step, the event bits and the step's
output array (verdict, sample, decisions) out; it builds text only when something happened.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path

import can
import numba as nb
import numpy as np
from idlemon.firmware.core import csem, dtc, lda_detector, learned_image, model_fdi, monitor
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.monitor import MonitorCore
from idlemon.firmware.host import lda_cal

_O = monitor  # output array offsets: monitor.O_*

log = logging.getLogger(__name__)

# recording channels, in the order of the per-frame row: the blocks name their own values (TELEMETRY)
_SIGNALS = ("signals/y1_kpa", "signals/y2_rpm", "signals/theta_cmd_pct")
_TRUTH = ("truth/tfd_nm", "truth/load_nm", "truth/valve_fault", "truth/pressure_fault")
_DECISIONS = ("decisions/model_valve", "decisions/model_pressure",
              *(f"decisions/{n}" for n in lda_detector.DECISIONS), "decisions/dtc_valve", "decisions/dtc_pressure",
              "dtc/mil")  # fmt: skip
_DTC_STATES = tuple(f"dtc/{n}_{s}" for n in dtc.ENTRY_NAMES for s in ("pending", "confirmed"))  # host-written
_LOWER = ("model/cusum_valve_low", "decisions/valve_suspended", "decisions/model_valve_low", "decisions/dtc_valve_low")
# the fault estimator (written while it is enabled): its telemetry, the true fault sizes beside its estimates (the
# SimTruth frame's active bits times the sizes the host is told: the frame has no room for the sizes), its alarms
_EST = (*(f"estimator/{n}" for n in FE.TELEMETRY), "truth/valve_bias_pct", "truth/map_bias_kpa",
        "decisions/est_valve", "decisions/est_pressure", "decisions/est_valve_low")  # fmt: skip
CHANNELS = (
    *_SIGNALS, *_TRUTH, *(f"model/{n}" for n in model_fdi.TELEMETRY), *(f"lda/{n}" for n in lda_detector.TELEMETRY),
    *_DECISIONS, *(f"supervision/{n}" for n in SV.TELEMETRY), *_DTC_STATES, *_LOWER, *_EST,
)
_CH = {c: i for i, c in enumerate(CHANNELS)}
_I_MODEL = len(_SIGNALS) + len(_TRUTH)
_I_LDA = _I_MODEL + len(model_fdi.TELEMETRY)
_I_DEC = _I_LDA + len(lda_detector.TELEMETRY)
_I_SUP = _I_DEC + len(_DECISIONS)
_I_DTC = _I_SUP + len(SV.TELEMETRY)
_I_LOW = _I_DTC + len(_DTC_STATES)
_I_EST = _I_LOW + len(_LOWER)
_I_EST_TRUTH = _I_EST + len(FE.TELEMETRY)


@nb.njit(cache=True)
def _fill_row(buf, n, st, cal, sf, si, lc, sup, out, truth, mil, dtc_row, est_on, e_st, e_cal, sizes):
    """Recording row n of buf in CHANNELS order from the step's output array ``out`` (monitor.O_*), the truth
    values (tfd, load, valve, pressure), the host's DTC states and, with ``est_on``, the fault estimator's
    telemetry beside the true fault sizes (the active bits times ``sizes``: valve %, MAP kPa) (jitted: some 70
    values per frame in one call)."""
    row = buf[n]
    row[0], row[1], row[2] = out[_O.O_Y1], out[_O.O_Y2], out[_O.O_THETA]
    for i in range(4):
        row[3 + i] = truth[i]
    model_bits = np.int64(out[_O.O_MODEL_BITS])
    model_fdi.telemetry(row, _I_MODEL, st, cal)
    if np.int64(out[_O.O_LDA_BITS]) & lda_detector.ST_FRAME:  # the LDA channels once per frame mean (0.25 s)
        lda_detector.telemetry(row, _I_LDA, sf, lc)
    row[_I_DEC] = 1.0 if model_bits & model_fdi.D_VALVE else 0.0
    row[_I_DEC + 1] = 1.0 if model_bits & model_fdi.D_PRESS else 0.0
    lda_detector.decisions(row, _I_DEC + 2, si)
    row[_I_DEC + 4] = out[_O.O_VALVE]
    row[_I_DEC + 5] = out[_O.O_PRESSURE]
    row[_I_DEC + 6] = 1.0 if mil else 0.0
    row[_I_LOW] = st[model_fdi.F_CVL]
    row[_I_LOW + 1] = 1.0 if model_bits & model_fdi.D_SUSP else 0.0
    row[_I_LOW + 2] = 1.0 if model_bits & model_fdi.D_VALVE_LOW else 0.0
    row[_I_LOW + 3] = out[_O.O_VALVE_LOW]
    if np.int64(out[_O.O_TICK]) % 20 == 0:  # counters change slowly: every 100 ms is enough
        SV.telemetry(row, _I_SUP, sup)
    for i in range(dtc_row.shape[0]):
        row[_I_DTC + i] = dtc_row[i]
    if est_on:
        FE.telemetry(row, _I_EST, e_st, e_cal)
        row[_I_EST_TRUTH] = truth[2] * sizes[0]
        row[_I_EST_TRUTH + 1] = truth[3] * sizes[1]
        eb = np.int64(out[_O.O_EST_BITS])
        row[_I_EST_TRUTH + 2] = 1.0 if eb & FE.D_VALVE else 0.0
        row[_I_EST_TRUTH + 3] = 1.0 if eb & FE.D_PRESS else 0.0
        row[_I_EST_TRUTH + 4] = 1.0 if eb & FE.D_VALVE_LOW else 0.0


def warm_up(core: MonitorCore) -> None:
    """Compile (or load from numba's cache) every jitted function of the frame path before the first frame.

    Without it the first frames wait for the compiler (seconds on a fresh install): late frames in real time, and
    a gap the watchdog could take for silence. A throwaway core of the same configuration runs a few frames."""
    if isinstance(core, MonitorCore):
        tmp = type(core)(core.l_cal, dtype=core.dtype, lda_cal_i=core.l_cali)
    elif hasattr(core, "warm_copy"):
        tmp = core.warm_copy()
    else:
        tmp = type(core)(dll=core.dll)
    status = F.pack_status(0, True, True, False, 1, 80.0, 0.0)[0]
    tmp.status_check(status)
    tmp.step(F.STATUS_ID, status, 0)
    for k in range(3):
        tmp.step(F.SENSOR_ID, F.pack_sensors(k, 22.46, 800.0, 4.935)[0], 5 * k)
    tmp.step(0x7E8, bytearray(8), 15)
    tmp.on_time(20)
    tmp.poll_clear()
    if isinstance(tmp, MonitorCore) or hasattr(tmp, "live_values"):
        tmp.live_values()
    if hasattr(tmp, "sync_floats"):
        tmp.sync_floats()
    buf = np.full((1, len(CHANNELS)), np.nan)
    _fill_row(buf, 0, tmp.m_st, tmp.m_cal, tmp.l_sf, tmp.l_si, tmp.l_cal, tmp.sup, tmp.out, np.zeros(4), False,
              np.zeros(len(_DTC_STATES)), True, tmp.e_st, tmp.e_cal, np.zeros(2))  # fmt: skip


def obd_bus_for(config: dict, table=None) -> can.BusABC:
    """A second connection to the bus of ``config`` (``can.Bus`` keyword arguments), filtered to the OBD request
    IDs: the monitor's diagnostic receive path (on the virtual interface the filters keep the other frames out of
    its queue, as a kernel or controller filter does: ``bus_filter``). Raises what ``can.Bus`` raises (an
    interface that allows one handle only: use the shared bus then)."""
    from idlemon.firmware.core.calibration import TABLE
    from idlemon.firmware.host.bus_filter import filter_on_delivery

    ids = (table or TABLE)["frames"]
    filters = [{"can_id": int(ids[k].value), "can_mask": 0x7FF, "extended": False}
               for k in ("obd_functional_id", "obd_request_id")]  # fmt: skip
    return filter_on_delivery(can.Bus(**{**config, "can_filters": filters}))


class _Rx(can.Listener):
    """The monitor's listener on the notifier (kept apart: can.Listener.stop means something else)."""

    def __init__(self, ecu: MonitorEcu):
        self.ecu = ecu

    def on_message_received(self, msg: can.Message) -> None:
        ecu = self.ecu
        ecu.on_message_received(msg)
        obd = ecu.obd
        if obd is not None and obd.busy():
            time.sleep(0)  # a diagnostic exchange is on: let its threads run before the next sensor frame

    def on_error(self, exc: Exception) -> None:
        self.ecu.on_error(exc)


# The monitor cores the host runs: the jitted Python core (float64 unless ``dtype``), the C port (float32,
# firmware_c/ through c_monitor.CMonitorCore: frames, ticks, OBD requests and NVM images all go to the C code),
# the fixed-point core in Python (core/fixed/monitor_q.py, integer only) and its C build (firmware_c/fixed/ through
# c_qmonitor.CQMonitorCore: frames, ticks and NVM images in C; OBD requests by the Python handler on its memory).
CORES = ("python", "c", "fixed", "c-fixed")


class MonitorEcu:
    """The monitor ECU: receive, supervise, detect, keep DTCs, serve OBD, persist, record."""

    def __init__(self, bus: can.BusABC, *, nvm_path: str | Path | None = None, recording=None,
                 clock: str = "bus", serve_obd: bool = True, lda_calibration: dict | None = None,
                 tick_s: float | None = 0.05, dtype=np.float64, obd_bus: can.BusABC | None = None,
                 core: str = "python", truth_sizes: tuple[float, float] | None = None,
                 estimator: bool = False):  # fmt: skip
        """``core``: one of CORES (``"c"`` raises ``c_core.CLibraryMissing`` naming `make cport` when the C
        port's host library is not built; it runs in float32 whatever ``dtype``). ``estimator``: run the fault
        estimator beside the paper's detectors (calibration monitor.estimator_enabled; every core),
        from the learned values of the ``.learn`` file when there is one."""
        if clock not in ("bus", "sim"):
            raise ValueError(f"clock must be 'bus' or 'sim', got {clock!r}")
        if core not in CORES:
            raise ConfigError("core", f"must be one of {', '.join(CORES)}, got {core!r}")
        self.core_name = core
        self.bus = bus
        self.obd_bus = obd_bus  # the diagnostic receive path (the caller owns and shuts it down), or None
        self.obd_notifier: can.Notifier | None = None
        self.clock = clock
        self.lock = threading.RLock()
        self.nvm = None
        self.learn_nvm = None
        state = learned = None
        self.nvm_status = None
        self.lda_calibration = lda_calibration if lda_calibration is not None else lda_cal.load()
        ccore = None
        if core == "c":
            from idlemon.firmware.host.c_monitor import CMonitorCore

            given = None if lda_calibration is None else lda_cal.cal_array(lda_calibration, np.float32)
            given_i = None if lda_calibration is None else lda_cal.cal_int(lda_calibration)
            ccore = CMonitorCore(given, lda_cal_i=given_i)
        elif core == "c-fixed":
            from idlemon.firmware.host.c_qmonitor import CQMonitorCore

            ccore = CQMonitorCore(lda_cal.cal_array(self.lda_calibration), lda_cal.cal_int(self.lda_calibration))
        if nvm_path is not None:
            from idlemon.firmware.host.nvm import LearnedNvm, Nvm

            if ccore is None:
                self.nvm = Nvm(nvm_path, dtc.make_cal())
            else:  # the C code writes and checks the image
                self.nvm = Nvm(nvm_path, ccore.dtc_cal, to_image=lambda st: st.image,
                               from_image=lambda data, cal: ccore.load_dtc_image(data))  # fmt: skip
            state, self.nvm_status = self.nvm.load()
            self.learn_nvm = LearnedNvm(Path(nvm_path).with_name(Path(nvm_path).name + ".learn"))
            learned, _ = self.learn_nvm.load()
        m_learned = None if learned is None else learned[:learned_image.E0]
        if ccore is None and core == "fixed":
            from idlemon.firmware.core.fixed.monitor_q import MonitorQCore

            self.core = MonitorQCore(lda_cal.cal_array(self.lda_calibration), dtc_state=state, learned=m_learned,
                                     lda_cal_i=lda_cal.cal_int(self.lda_calibration))  # fmt: skip
        elif ccore is None:
            self.core = MonitorCore(lda_cal.cal_array(self.lda_calibration), dtype=dtype, dtc_state=state,
                                    learned=m_learned, lda_cal_i=lda_cal.cal_int(self.lda_calibration))  # fmt: skip
        else:
            self.core = ccore
            if learned is not None:
                ccore.load_learned(m_learned)
        self._e_kept = np.zeros(FE.NL)  # the estimator's values as loaded: written back unchanged while it is off
        if learned is not None:
            self._e_kept[:] = learned[learned_image.E0:]
        if estimator:
            self.core.estimator_enabled = True
            if learned is not None:
                if core in ("fixed", "c-fixed"):  # their learned values are Q words: converted from the image's units
                    self.core.load_estimator_learned(self._e_kept)
                else:
                    self.core.e_learned[:] = self._e_kept
        warm_up(self.core)
        self._sync_floats = getattr(self.core, "sync_floats", None)
        self.recording = recording
        self.serve_obd = serve_obd
        self.tick_s = tick_s
        self.notifier: can.Notifier | None = None
        self.obd = None
        self.events: list[tuple[float, str]] = []  # (sim time s, text): the timeline of what happened
        self.timeline_limit = 10_000
        self.errors = 0  # exceptions caught in the receive path (counted, logged, never fatal)
        self.last_error: BaseException | None = None
        self.frames_other = 0
        self.truth = np.full(4, math.nan)  # tfd, load, valve, pressure (recording only)
        # the fault sizes of the simulated engine (valve %, MAP kPa; recording only): the SimTruth frame says when a
        # fault is active, not how large (NaN: not known, the recording's true sizes are then NaN)
        self.truth_sizes = np.array(truth_sizes if truth_sizes is not None else (math.nan, math.nan), np.float64)
        self._t0_bus: float | None = None
        self._sim_ms = -F.STATUS_PERIOD_MS  # the first EngineStatus frame is t = 0
        self._sens_since_status = 0
        self._last_status_counter = -1  # sim clock: the last status frame that moved it
        self._last_rx_wall = time.monotonic()
        self._silence_started_ms: int | None = None
        self._stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        self._prev_status = [self.core.dtc.status(i) for i in range(dtc.N_DTC)]  # a loaded image is the baseline
        self._mil = dtc.mil_on(self.core.dtc)
        self._dtc_row = np.zeros(len(_DTC_STATES))  # pending, confirmed (0/1) per DTC entry, for the recording
        self._dtc_states()
        self._prev_dec = 0  # monitor.DEC_* bits of the last sensor frame

    # ---- life cycle ----
    def start(self) -> MonitorEcu:
        self.notifier = can.Notifier(self.bus, [_Rx(self)], timeout=0.05)
        if self.serve_obd:
            from idlemon.firmware.host.obd_isotp import ObdServer

            bus, notifier = self.bus, self.notifier
            if self.obd_bus is not None:
                bus = self.obd_bus
                notifier = self.obd_notifier = can.Notifier(self.obd_bus, [], timeout=0.05)
            handle = getattr(self.core, "obd_request", None)  # the C core: its own OBD handler on its memory
            self.obd = ObdServer(bus, notifier, state_fn=lambda: self.core.dtc, live_fn=self.core.live_arrays,
                                 lock=self.lock, on_change=self._persist, handle_fn=handle)  # fmt: skip
            self.obd.start()
        self._stop.clear()
        if self.tick_s is not None:
            self._watchdog = threading.Thread(target=self._watch, name="monitor-watchdog", daemon=True)
            self._watchdog.start()
        return self

    def stop(self) -> None:
        """Stop receiving, persist the memory, close the recording. Safe to call twice."""
        self._stop.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=2.0)
            self._watchdog = None
        if self.obd is not None:
            self.obd.stop()
            self.obd = None
        if self.obd_notifier is not None:
            self.obd_notifier.stop(timeout=2.0)
            self.obd_notifier = None
        if self.notifier is not None:
            self.notifier.stop(timeout=2.0)
            self.notifier = None
        with self.lock:
            self.core.poll_clear()  # a clear answered after the last frame: forget the learned values too
            self._persist_learned()
            if self.nvm is not None:
                self.nvm.close(self.core.dtc)
            if self.recording is not None:
                self.recording.close()
                self.recording = None

    def __enter__(self) -> MonitorEcu:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- clock ----
    def _now_ms(self, msg: can.Message) -> int:
        if self.clock == "bus":
            if self._t0_bus is None:
                self._t0_bus = msg.timestamp
            return csem.round_half_up((msg.timestamp - self._t0_bus) * 1000.0)
        return self._sim_ms + F.SENSOR_PERIOD_MS * self._sens_since_status

    @property
    def sim_time_s(self) -> float:
        return (self._sim_ms + F.SENSOR_PERIOD_MS * self._sens_since_status) / 1000.0

    def _watch(self) -> None:
        lost_s = SV.timeout_ms(self.core.sup_cal) / 1000.0
        while not self._stop.wait(self.tick_s):
            with self.lock:
                if not SV.started(self.core.sup):
                    continue  # no silence before the first frame
                idle = time.monotonic() - self._last_rx_wall
                if self.clock == "sim":
                    # Nothing arrives at all: a fast-forwarded simulator that stopped. Only a silence as long as
                    # the timeout moves simulated time (at wall speed), so a slow sender never shifts the clock.
                    if idle <= lost_s:
                        continue
                    self._sim_ms += int(self.tick_s * 1000)
                    now = self._sim_ms + F.SENSOR_PERIOD_MS * self._sens_since_status
                    if self._silence_started_ms is None:
                        self._silence_started_ms = now
                        self._sim_ms += int(lost_s * 1000)
                        now += int(lost_s * 1000)
                else:
                    now = self.core.last_now_ms + int(idle * 1000)
                self._after(self.core.on_time(now), now)

    # ---- receive ----
    def on_message_received(self, msg: can.Message) -> None:
        try:
            with self.lock:
                if self._receive(msg):
                    self._last_rx_wall = time.monotonic()  # handling time is not silence
        except Exception as exc:  # a host bug must not kill the receive thread: count, log, go on
            self.errors += 1
            self.last_error = exc
            if self.errors in (1, 10, 100) or self.errors % 1000 == 0:  # every error counted, some logged
                log.exception("monitor: error %d handling frame %s", self.errors, msg)

    def on_error(self, exc: Exception) -> bool:
        self.errors += 1
        self.last_error = exc
        log.error("monitor: bus error: %s", exc)
        return True

    def _receive(self, msg: can.Message) -> bool:
        """Handle one frame; True if it came from the engine ECU (sensor or status): only those end a silence.
        A scan tool polling every 200 ms on a silent engine bus must not hide the lost engine ECU."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            self.frames_other += 1
            return False
        fid = msg.arbitration_id
        core = self.core
        if fid == F.SENSOR_ID:
            self._last_rx_wall = time.monotonic()
            self._silence_started_ms = None
            now = self._now_ms(msg)
            ev = core.step(fid, msg.data, now)
            v = int(core.out[_O.O_VERDICT])
            # sim clock: only the sender's own frames are 5 ms each; a frame rejected for its length, CRC or a
            # repeated counter is not one of them (garbage on the sensor ID would otherwise run the clock ahead:
            # false late frames and gaps, and the clock stepping back at the next status frame)
            if self.clock == "sim" and v != SV.V_REJ_DLC and v != SV.V_REJ_CRC and v != SV.V_REJ_REPEATED:
                self._sens_since_status += 1
            dec = int(core.out[_O.O_DEC_BITS])
            if ev or dec != self._prev_dec:
                self._after(ev, now, dec)
            if self.recording is not None and v < SV.V_REJ_DLC:
                self._record(now, core.view)
        elif fid == F.STATUS_ID:
            self._last_rx_wall = time.monotonic()
            self._silence_started_ms = None
            if self.clock == "sim":
                # only the sender's next status frame is 100 ms on: not a bad or a repeated one
                chk = core.status_check(msg.data)
                if chk & 0xFF == F.E2E_OK and chk >> 8 != self._last_status_counter:
                    self._last_status_counter = chk >> 8
                    self._sim_ms += F.STATUS_PERIOD_MS
                    self._sens_since_status = 0
            now = self._now_ms(msg)
            ev = core.step(fid, msg.data, now)
            if ev:
                self._after(ev, now)
        elif fid == F.TRUTH_ID:
            tr = F.unpack_truth(bytes(msg.data))
            if tr.status == F.E2E_OK:
                self.truth[:] = (tr.tfd_nm, tr.load_nm, float(tr.valve_fault), float(tr.pressure_fault))
            return False
        else:
            core.step(fid, msg.data, core.last_now_ms)  # counted by the core (n_unknown), ignored
            self.frames_other += 1
            return False
        return True

    # ---- events, persistence, recording ----
    def _event(self, now_ms: int, text: str, level: str = "INFO", kind: str = "monitor") -> None:
        """One event of the timeline; in the recording at ``events/<kind>`` with its level (WARN: a DTC confirmed
        or the MIL on; INFO: pending DTCs, alarms, cycles; DEBUG: gaps and learned values)."""
        t = now_ms / 1000.0
        if len(self.events) < self.timeline_limit:
            self.events.append((t, text))
        log.info("t=%.3f s %s", t, text)
        if self.recording is not None:
            self.recording.event(t, kind, text, level)

    def _after(self, ev: int, now_ms: int, dec: int | None = None) -> None:
        """Events of one call (EV_* bits) and, for a sensor frame, its decision bits (monitor.DEC_*)."""
        if ev == 0:
            if dec is not None:
                self._decisions(now_ms, dec)
            return
        if ev & monitor.EV_TIMEOUT:
            self._event(now_ms, "sensor frames timed out: detectors frozen, U0100 test failing", "DEBUG", "bus")
        if ev & monitor.EV_RESYNC:
            self._event(now_ms, "sensor frames back: detectors re-initialised", "DEBUG", "bus")
        if ev & monitor.EV_CYCLE_END:
            self._event(now_ms, f"operation cycle {self.core.op_cycle} ended (ignition off)", kind="cycle")
        if ev & monitor.EV_CYCLE_START:
            self._event(now_ms, f"operation cycle {self.core.op_cycle} started (ignition on)", kind="cycle")
        if ev & monitor.EV_LEARNED:
            lv = self.core.learned
            if not lv.any():
                self._event(now_ms, "learned values forgotten (DTC clear): the detector re-learns", "DEBUG", "cycle")
            else:
                self._event(now_ms, f"learned values kept: r_N baseline {lv[model_fdi.L_BASE]:.1f} rpm "
                            f"({'valid' if lv[model_fdi.L_VALID] else 'not learned yet'}), MAP bias "
                            f"{lv[model_fdi.L_BHAT]:.2f} kPa", "DEBUG", "cycle")  # fmt: skip
            self._persist_learned()
        if dec is not None:
            self._decisions(now_ms, dec)
        if ev & monitor.EV_DTC:
            self._dtc_changes(now_ms)
            self._persist(self.core.dtc)

    _DEC_NAMES = ((monitor.DEC_MODEL_VALVE, "model-based valve alarm"),
                  (monitor.DEC_MODEL_PRESSURE, "model-based pressure alarm"),
                  (monitor.DEC_LDA_VALVE, "data-driven valve alarm"),
                  (monitor.DEC_LDA_PRESSURE, "data-driven pressure alarm"),
                  (monitor.DEC_MODEL_VALVE_LOW, "model-based valve (less air) alarm"))  # fmt: skip

    def _decisions(self, now_ms: int, dec: int) -> None:
        if dec == self._prev_dec:
            return
        for bit, name in self._DEC_NAMES:
            now, was = dec & bit, self._prev_dec & bit
            if now and not was:
                self._event(now_ms, f"{name} raised", kind="detectors")
            elif was and not now:
                self._event(now_ms, f"{name} cleared", kind="detectors")
        self._prev_dec = dec

    def _dtc_changes(self, now_ms: int) -> None:
        st = self.core.dtc
        self._mil = dtc.mil_on(st)
        for i in range(dtc.N_DTC):
            new = st.status(i)
            old = self._prev_status[i]
            if new == old:
                continue
            code = dtc.dtc_to_str(st.code(i))
            parts = []
            for bit, name in ((0x04, "pending"), (0x08, "confirmed"), (0x80, "MIL on")):
                if new & bit and not old & bit:
                    parts.append(name)
                elif old & bit and not new & bit:
                    parts.append(f"no longer {name}" if name != "MIL on" else "MIL off")
            if parts:
                warn = (new & ~old) & (dtc.CONFIRMED | dtc.WIR)  # newly confirmed, or the MIL newly on
                self._event(now_ms, f"{code}: {', '.join(parts)} (status 0x{new:02X})", "WARN" if warn else "INFO",
                            "dtc")  # fmt: skip
            self._prev_status[i] = new
        self._dtc_states()

    def _dtc_states(self) -> None:
        st = self.core.dtc
        for i in range(dtc.N_DTC):
            s = st.status(i)
            self._dtc_row[2 * i] = 1.0 if s & dtc.PENDING else 0.0
            self._dtc_row[2 * i + 1] = 1.0 if s & dtc.CONFIRMED else 0.0

    def _persist(self, state) -> None:
        self._dtc_changes(self.core.last_now_ms)  # also after a clear by a tester (MIL, events)
        if self.nvm is not None:
            self.nvm.save_if_changed(state)
        if self.core.poll_clear():  # the OBD handler cleared the memory: the learned values go too
            self._persist_learned()

    def _estimator_learned(self) -> np.ndarray:
        """The fault estimator's learned values: its state's while it runs, else those the file had."""
        return np.asarray(self.core.e_learned if self.core.estimator_enabled else self._e_kept, dtype=np.float64)

    def learned_values(self) -> np.ndarray:
        """The learned values as the ``.learn`` image holds them: the model-based detector's, then the fault
        estimator's."""
        return np.concatenate([np.asarray(self.core.learned, dtype=np.float64), self._estimator_learned()])

    def estimator_learned_text(self) -> str:
        """The fault estimator's learned values in words (what the next operation cycle's key-on check gets)."""
        e = self._estimator_learned()
        if e[FE.L_VALID] != 1.0:
            return "fault estimator: no learned values (it learns from scratch)"
        return (f"fault estimator learned values: flow factor {e[FE.L_G]:+.4f}, valve bias {e[FE.L_FV]:+.3f} %, "
                f"MAP bias {e[FE.L_FP]:+.3f} kPa")

    def _persist_learned(self) -> None:
        if self.learn_nvm is not None:
            self.learn_nvm.save(self.learned_values())

    def _record(self, now_ms: int, out) -> None:
        """One recording row; ``out``: the core's output by name (``core.view``; the row reads ``core.out``)."""
        core = self.core
        rec = self.recording
        if self._sync_floats is not None:  # a fixed-point core: its Q states in engineering units for the row
            self._sync_floats()
        _fill_row(rec.buffer, rec.pending, core.m_st, core.m_cal, core.l_sf, core.l_si, core.l_cal, core.sup, core.out,
                  self.truth, self._mil, self._dtc_row, core.estimator_enabled, core.e_st, core.e_cal,
                  self.truth_sizes)  # fmt: skip
        rec.commit(now_ms / 1000.0)

    # ---- reporting ----
    def wait_received(self, n_sensor: int, timeout: float = 30.0, poll_s: float = 0.001) -> bool:
        """Wait until n_sensor sensor frames have been received (a fast sender is ahead of the monitor's queue);
        True when they have, False after timeout seconds."""
        deadline = time.monotonic() + timeout
        while SV.received(self.core.sup) < n_sensor:
            if time.monotonic() >= deadline:
                return False
            time.sleep(poll_s)
        return True

    def status(self) -> dict:
        """Counters and DTCs, for the command line and tests."""
        with self.lock:
            st = self.core.dtc
            return {
                "core": self.core_name,
                "supervision": SV.counters(self.core.sup),
                "status_frames": self.core.n_status, "status_frames_bad": self.core.n_status_bad,
                "other_frames": self.frames_other, "host_errors": self.errors,
                "alarms": self.core.alarms,
                "dtcs": {dtc.dtc_to_str(st.code(i)): st.status(i) for i in range(dtc.N_DTC)},
                "mil": dtc.mil_on(st),
                "obd_requests": self.obd.requests if self.obd else 0,
                "mode06_refused": self.core.mode06_refused, "mode06_saturated": self.core.mode06_saturated,
            }  # fmt: skip
