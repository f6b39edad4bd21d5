"""The monitor core: one received frame through supervision, both detectors and the DTC memory, as jitted functions.

This is the composition a C port writes as its ``monitor_step``: the 8 received bytes, their frame ID and length
and the time in, event bits out, the state in flat arrays; no bus, clock, file or logging inside. Two entry points
(numba-jitted, allocation-free, never raising):

    ev = step(si, sf, ci, cf, lf, li, out, frame_id, dlc, data, now_ms)   # every received frame
    ev = tick(si, sf, ci, cf, lf, li, out, now_ms)                        # periodically: silence -> U0100
    ev = poll_clear(si, sf, ci, cf, lf, li, out)                          # after an OBD request

``frame_id``: the 11-bit ID; ``dlc``: the received length; ``data``: a uint8 array of at least 8 bytes (read only
when ``dlc`` is 8); ``now_ms``: the monitor's 32-bit millisecond clock (compared wrap-safe). The EngineSensors
frame goes through the E2E check and supervision to both detectors and the DTC reports; the EngineStatus frame
drives the operation cycles (ignition on / off, the cycle counter), the coolant warm-up decision and the learned
values; any other ID is counted and ignored. The host (firmware_py/host/monitor_ecu.py) only moves bytes between
the bus, the clock, the NVM files and these functions.

The arrays (each declared once below: ``layout.Layout`` entries for the monitor's own values, ``Regions`` for the
blocks packed into them; offsets come from the declaration):

    si  int64   integer state: the monitor's (MON_I), supervision, both input checks, both detectors' counters,
                the DTC memory (status bytes, freeze frames, mode 06 results)
    sf  float   the detectors' float state and learned values (the detectors' type: float64 or float32)
    ci  int64   integer calibration: the monitor's (MON_CI: frame IDs, DTC sources, report interval, mode 06
                test IDs and raw limits, the warm-up rule in raw coolant), supervision's, the DTC memory's
    cf  float   the detectors' calibration (their type) and the monitor's mode 06 gains (MON_CF)

The monitor's own quantities are integers in the frames' raw units (the last received values, the coolant
extremes of the cycle, the freeze frames, the mode 06 limits): nothing at the monitor level is a double. The only
float arithmetic outside the detectors is one product and rounding per CUSUM mode 06 value, in the detectors'
type, and the live values (the decoded values, as the OBD handler reads them).
    lf, li      the live values the OBD handler reads (firmware_py/core/live.py), written at the end of every call
    out float64 what the last call did (OUT: frame kind, verdict, tick, sample, detector bits, decisions, events)

``MonitorCore`` is the thin host-side wrapper that builds the arrays from the calibration table, keeps the
attribute names the host and tests read (``core.sup``, ``core.dtc``, ``core.m_st``, ...: numpy views into the
arrays) and adapts the live arrays to ``obd_service.Live``. The path of one frame, the freezing of the detectors
while the stream is timed out and the learned values kept across operation cycles: docs/monitor.md.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem, cusum, dtc, lda_detector, live, model_fdi, obd_service
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout

# Compiled without numba's reference counting (as the detector blocks): nothing here allocates, and the count
# updates of the block views would cost more than the step. The per-frame functions are inlined into the entry
# points (a call that passes the views costs some 30 ns); the rarer ones (a DTC report, a status frame) are calls,
# compiled once (compile time).
_CORE = {"cache": True, "_nrt": False}
_INL = {"cache": True, "_nrt": False, "inline": "always"}

SOURCES = ("model", "lda", "either", "both", "estimator")
# the decision-to-DTC mapping as an integer enum (index into SOURCES), chosen once at construction; "either" and
# "both" combine the paper's two detectors, "estimator" is the fault estimator alone (it must be enabled)
SRC_MODEL, SRC_LDA, SRC_EITHER, SRC_BOTH, SRC_EST = range(5)

# event bits of one call (host: log them, persist on DTC changes)
EV_DTC = 1  # the DTC memory changed (dtc.generation moved)
EV_RESYNC = 2  # detectors re-initialised after a gap
EV_TIMEOUT = 4  # the sensor stream timed out (U0100 failing, detectors frozen)
EV_CYCLE_END = 8
EV_CYCLE_START = 16
EV_ALARM = 32  # a detector raised a new alarm
EV_LEARNED = 64  # the learned values changed (captured at a cycle end, or forgotten after a clear): persist them

# frame kinds (OUT kind)
K_NONE, K_SENSOR, K_STATUS, K_UNKNOWN = range(4)
V_NONE = -1  # OUT verdict of a call that was not a sensor frame

# decision bits (OUT dec_bits): what the host's timeline shows as raised / cleared
DEC_MODEL_VALVE = 1
DEC_MODEL_PRESSURE = 2
DEC_LDA_VALVE = 4
DEC_LDA_PRESSURE = 8
DEC_MODEL_VALVE_LOW = 16
DEC_EST_VALVE = 32  # the fault estimator's (0 while it is not enabled)
DEC_EST_PRESSURE = 64
DEC_EST_VALVE_LOW = 128

_cnt = "saturating at 2**31 - 1"
_I32 = csem.I32_MAX
_U32 = csem.U32_MASK

# ---- the monitor's own integer state ----
MON_I = Layout("monitor state (integer)")
MI_CYCLE_OPEN = MON_I.add("cycle_open", "i32", "-", 0, 1,
                          "1 between the first ignition-on status frame and the cycle's end")
MI_OP_CYCLE = MON_I.add("op_cycle", "i32", "-", -1, 65535,
                        "operation cycle counter of the last good status frame (-1 = none)")
MI_FROZEN = MON_I.add("frozen", "i32", "-", 0, 1,
                      "1 while the stream is timed out: detectors frozen until frames return")
MI_ALARMS = MON_I.add("alarms", "i32", "-", 0, _I32, "detector alarms raised; " + _cnt)
MI_N_STATUS = MON_I.add("n_status", "i32", "frame", 0, _I32, "status frames received; " + _cnt)
MI_N_STATUS_BAD = MON_I.add("n_status_bad", "i32", "frame", 0, _I32,
                            "status frames with a wrong length or CRC (ignored); " + _cnt)
MI_N_UNKNOWN = MON_I.add("n_unknown", "i32", "frame", 0, _I32,
                         "frames of any other ID handed to the step (ignored); " + _cnt)
MI_GAP_MS = MON_I.add("gap_ms", "i32", "ms", csem.I32_MIN, _I32,
                      "gap before the last accepted sensor frame (the U0100 test's value when it passes)")
MI_HAVE_SENSOR = MON_I.add("have_sensor", "i32", "-", 0, 1, "1 once a sensor frame was accepted")
MI_LAST_SENSOR_MS = MON_I.add("last_sensor_ms", "u32", "ms", 0, _U32,
                              "time of the last accepted sensor frame (live values' age)")
MI_HAVE_STATUS = MON_I.add("have_status", "i32", "-", 0, 1, "1 once a good status frame was received")
MI_LAST_STATUS_MS = MON_I.add("last_status_ms", "u32", "ms", 0, _U32, "time of the last good status frame")
MI_LAST_NOW_MS = MON_I.add("last_now_ms", "u32", "ms", 0, _U32,
                           "the clock at the last sensor frame, tick or good status frame")
MI_HAVE_REPORT = MON_I.add("have_report", "i32", "-", 0, 1, "1 once the periodic report ran")
MI_LAST_REPORT_MS = MON_I.add("last_report_ms", "u32", "ms", 0, _U32, "time of the last periodic report")
MI_LAST_VALVE = MON_I.add("last_valve", "i32", "-", 0, 1, "P0507 decision last reported")
MI_LAST_PRESS = MON_I.add("last_press", "i32", "-", 0, 1, "P0106 decision last reported")
MI_LAST_VALVE_LOW = MON_I.add("last_valve_low", "i32", "-", 0, 1, "P0506 decision last reported")
MI_LOST_FAILING = MON_I.add("lost_failing", "i32", "-", 0, 3,
                            "1 after U0100 failed until the next passing report; 2: the sensor frame that ended the"
                            " silence (at last_sensor_ms) owes U0100's failing report to the next call; 3 (within a"
                            " call): that frame ends a second silence, the first one's owed report made")
MI_CLEARS_SEEN = MON_I.add("clears_seen", "i32", "-", 0, _I32, "DTC clears already acted on (the DTC memory's count)")
MI_LEARNED_GEN = MON_I.add("learned_gen", "i32", "-", 0, _I32, "learned values captured or forgotten; " + _cnt)
MI_MODE06_SAT = MON_I.add("mode06_saturated", "i32", "-", 0, _I32, "mode 06 results clipped (verdict kept); " + _cnt)
MI_MODE06_REF = MON_I.add("mode06_refused", "i32", "-", 0, _I32, "mode 06 results the memory refused; " + _cnt)
MI_ENGINE_RUNNING = MON_I.add("engine_running", "i32", "-", 0, 1, "engine running (last good status frame)")
# the last received values in the frames' raw units (freeze frames, live values): valid once have_sensor /
# have_status is 1 (before: "not available")
MI_MAP_RAW = MON_I.add("map_raw", "i32", "0.01 kPa", 0, 65535, "MAP of the last accepted sensor frame, raw")
MI_RPM_RAW = MON_I.add("rpm_raw", "i32", "0.25 rpm", -32768, 32767, "speed of the last accepted sensor frame, raw")
MI_IAC_RAW = MON_I.add("iac_raw", "i32", "0.001 %", 0, 65535, "IAC command of the last accepted sensor frame, raw")
MI_COOLANT_RAW = MON_I.add("coolant_raw", "i32", "0.1 C", -32768, 32767, "coolant of the last good status frame, raw")
MI_COOLANT_MIN = MON_I.add("coolant_min_raw", "i32", "0.1 C", -32768, 32767,
                           "lowest coolant of the cycle, raw (32767 before its first status frame)")
MI_COOLANT_MAX = MON_I.add("coolant_max_raw", "i32", "0.1 C", -32768, 32767,
                           "highest coolant of the cycle, raw (-32768 before its first status frame)")
MI_REPORT_PENDING = MON_I.add("report_pending", "i32", "-", 0, 31,
                              "periodic reports still to make, one bit per DTC entry (1 << dtc.VALVE ...); 16: the"
                              " reports wanted on the last frame that wanted one waited (a data-driven frame"
                              " evaluation on it)")
NMI = MON_I.size
COOLANT_NONE_MIN, COOLANT_NONE_MAX = 32767, -32768  # the cycle's extremes before its first status frame

_inf = math.inf

# ---- the monitor's integer calibration ----
MON_CI = Layout("monitor calibration (integer)")
MC_SENSOR_ID = MON_CI.add("sensor_id", "i32", "-", 0, 0x7FF, "EngineSensors frame ID (frames.sensor_id)")
MC_STATUS_ID = MON_CI.add("status_id", "i32", "-", 0, 0x7FF, "EngineStatus frame ID (frames.status_id)")
MC_SRC_VALVE = MON_CI.add("src_valve", "i32", "-", 0, 4,
                          "SRC_* detector(s) driving P0507 / P0506 (monitor.dtc_source_valve)")
MC_SRC_PRESSURE = MON_CI.add("src_pressure", "i32", "-", 0, 4,
                             "SRC_* detector(s) driving P0106 (monitor.dtc_source_pressure)")
MC_KEEP_LEARNED = MON_CI.add("keep_learned", "i32", "-", 0, 1,
                             "1: learned values carry over operation cycles (monitor.keep_learned)")
MC_REPORT_MS = MON_CI.add("report_ms", "i32", "ms", 1, 60000,
                          "test results reported at least this often (monitor.report_every_ms)")
MC_STALE_MS = MON_CI.add("stale_ms", "i32", "ms", 1, 600000,
                         "live values older than this are not available (frames.sensor_lost_ms)")
MC_EST = MON_CI.add("estimator", "i32", "-", 0, 1,
                    "1: the fault estimator runs, reports its mode 06 tests and freeze-frame estimates "
                    "(monitor.estimator_enabled)")
# the mode 06 tests in dtc.MONITOR_TESTS order: the test deciding each DTC entry (entry order), then the
# estimator's magnitude tests
_T06 = dtc.ENTRY_NAMES + tuple(t[0] for t in dtc.MONITOR_TESTS[dtc.N_DECIDING:])
MC_MID0 = MON_CI.size  # mode 06 (MID, TID) of each test
for _e in _T06:
    MON_CI.add(f"mid_{_e}", "i32", "-", 1, 255, f"mode 06 MID of the test {_e}")
    MON_CI.add(f"tid_{_e}", "i32", "-", 1, 255, f"mode 06 TID of the test {_e}")
MC_WARMUP_RISE = MON_CI.add("warmup_rise_raw", "i32", "0.1 C", 0, 2550,
                            "a warm-up cycle: coolant rose at least this much (monitor.warmup_rise_c) ...")
MC_WARMUP_MIN = MON_CI.add("warmup_min_raw", "i32", "0.1 C", -400, 2150,
                           "... and reached at least this temperature (monitor.warmup_min_c)")
MC_LIM0 = MON_CI.size  # mode 06 limits (min, max) of each test, raw
for _e in _T06:
    MON_CI.add(f"min_{_e}", "i32", "raw", -32768, 65535, f"mode 06 lower limit of the test {_e}, raw")
    MON_CI.add(f"max_{_e}", "i32", "raw", -32768, 65535, f"mode 06 upper limit of the test {_e}, raw")
MC_ROW0 = MON_CI.size  # the row of that test in the DTC memory's mode 06 table (found once, not per report)
for _e in _T06:
    MON_CI.add(f"row_{_e}", "i32", "-", 0, dtc.N_MON - 1, f"mode 06 table row of the test {_e}")
NMCI = MON_CI.size

# ---- the monitor's float calibration (the detectors' type): the mode 06 values' gains ----
MON_CF = Layout("monitor calibration (float, the detectors' type)")
MF_G_VALVE = MON_CF.add("g_valve", "f", "raw", 0.0, 1e6,
                        "mode 06: the valve CUSUM to the raw unit of its test, 1 / (h scale)")
MF_G_PRESS = MON_CF.add("g_pressure", "f", "raw", 0.0, 1e6, "the pressure CUSUM's, 1 / (h scale)")
MF_G_PRESS_LOW = MON_CF.add("g_pressure_low", "f", "raw", 0.0, 1e6, "the lower pressure CUSUM's, 1 / (h scale)")
MF_G_VALVE_LOW = MON_CF.add("g_valve_low", "f", "raw", 0.0, 1e6, "the lower valve CUSUM's, 1 / (h scale)")
MF_Q_LDA_VALVE = MON_CF.add("q_lda_valve", "f", "raw", 0.0, 65535.0,
                            "the data-driven detector's latched alarm (2.00) in the valve test's raw unit")
MF_Q_LDA_PRESS = MON_CF.add("q_lda_pressure", "f", "raw", 0.0, 65535.0, "... in the pressure test's raw unit")
MF_GE_VALVE = MON_CF.add("ge_valve", "f", "raw", 0.0, 1e6,
                         "source 'estimator': the estimator's valve CUSUM to the valve test's raw unit, 1 / (h scale)")
MF_GE_PRESS = MON_CF.add("ge_pressure", "f", "raw", 0.0, 1e6, "... its pressure CUSUM's, 1 / (h scale)")
MF_GE_PRESS_LOW = MON_CF.add("ge_pressure_low", "f", "raw", 0.0, 1e6, "... its lower pressure CUSUM's")
MF_GE_VALVE_LOW = MON_CF.add("ge_valve_low", "f", "raw", 0.0, 1e6, "... its lower valve CUSUM's")
MF_Q_VALVE_EST = MON_CF.add("q_valve_est", "f", "raw", 0.0, 1e6,
                            "mode 06: the valve bias estimate (%) to the valve_est test's raw unit, 1 / scale")
MF_Q_VALVE_LOW_EST = MON_CF.add("q_valve_low_est", "f", "raw", 0.0, 1e6, "... to the valve_low_est test's")
MF_Q_PRESS_EST = MON_CF.add("q_pressure_est", "f", "raw", 0.0, 1e6,
                            "the MAP bias estimate (kPa) to the pressure_est test's raw unit, 1 / scale")
NMCF = MON_CF.size

# ---- what the last call did (float64; integers exact) ----
OUT = Layout("monitor step output")
O_KIND = OUT.add("kind", "i32", "-", 0, 3, "K_*: sensor, status or unknown frame, or none (a tick)")
O_VERDICT = OUT.add("verdict", "i32", "-", -1, 6, "supervision verdict SV.V_* of a sensor frame (-1: not one)")
O_TICK = OUT.add("tick", "i32", "frame", -1, _I32, "the accepted frame's sample tick (-1: not accepted)")
O_Y1 = OUT.add("y1", "f", "kPa", 0.0, 655.35, "MAP of the accepted frame (NaN: none)")
O_Y2 = OUT.add("y2", "f", "rpm", -8192.0, 8191.75, "speed of the accepted frame (NaN: none)")
O_THETA = OUT.add("theta", "f", "%", 0.0, 65.535, "IAC command of the accepted frame (NaN: none)")
O_MODEL_BITS = OUT.add("model_bits", "i32", "-", 0, 63, "model-based detector's D_* bits")
O_LDA_BITS = OUT.add("lda_bits", "i32", "-", 0, 63, "data-driven detector's ST_* bits")
O_DEC_BITS = OUT.add("dec_bits", "i32", "-", 0, 255, "DEC_*: the detectors' standing decisions")
O_VALVE = OUT.add("valve", "i32", "-", 0, 1, "P0507 decision (the DTC source's combination)")
O_PRESSURE = OUT.add("pressure", "i32", "-", 0, 1, "P0106 decision")
O_VALVE_LOW = OUT.add("valve_low", "i32", "-", 0, 1, "P0506 decision")
O_VALVE_SUSP = OUT.add("valve_suspended", "i32", "-", 0, 1,
                       "the model-based valve test is suspended by its enable conditions")
O_EVENTS = OUT.add("events", "i32", "-", 0, 127, "EV_* bits of the call")
O_EST_BITS = OUT.add("est_bits", "i32", "-", 0, 63, "fault estimator's D_* bits (0 while it is not enabled)")
NOUT = OUT.size


class Regions:
    """Blocks packed one after the other into one flat array: name, length; offsets from the declaration order."""

    def __init__(self, title: str):
        self.title = title
        self.regions: list[tuple[str, int, int, str]] = []
        self.size = 0

    def add(self, name: str, n: int, doc: str) -> int:
        off = self.size
        self.regions.append((name, off, int(n), doc))
        self.size += int(n)
        return off

    def view(self, arr: np.ndarray, name: str) -> np.ndarray:
        for nm, off, n, _ in self.regions:
            if nm == name:
                return arr[off:off + n]
        raise KeyError(name)

    def markdown(self) -> str:
        rows = ["| offset | length | block | meaning |", "|---|---|---|---|"]
        rows += [f"| {off} | {n} | `{nm}` | {doc} |" for nm, off, n, doc in self.regions]
        return "\n".join(rows)

    def size_bytes(self, entry_bytes: int = 4) -> int:
        return self.size * entry_bytes


_ND, _NM = dtc.N_DTC, dtc.N_MON
SI = Regions("integer state (int64 here; int32 / uint32 entries)")
SI_MON = SI.add("mon", NMI, "the monitor's own (MON_I)")
SI_SUP = SI.add("sup", SV.NS, "frame supervision (supervision.STATE)")
SI_IC = SI.add("ic", IC.NI, "the data-driven detector's input check (input_check.STATE)")
SI_MIST = SI.add("m_ist", model_fdi.NI, "model-based detector, integer part (model_fdi I_*)")
SI_LSI = SI.add("l_si", lda_detector.NI, "data-driven detector, integer part (lda_detector I_*)")
SI_DTC_D = SI.add("dtc_d", _ND * dtc.D_N, "DTC memory per entry (dtc D_*, N_DTC rows)")
SI_DTC_G = SI.add("dtc_g", dtc.G_N, "DTC memory, global (dtc G_*)")
SI_DTC_M = SI.add("dtc_m", _NM * dtc.M_N, "mode 06 results (dtc M_*, N_MON rows)")
SI_DTC_EV = SI.add("dtc_ev", _ND, "scratch: per-entry events of a cycle end")
SI_EIST = SI.add("e_ist", FE.NI, "fault estimator, integer part (fault_estimator I_*; used while enabled)")
NSI = SI.size

SF = Regions("float state (the detectors' type)")
SF_MST = SF.add("m_st", model_fdi.NF, "model-based detector (model_fdi F_*)")
SF_LSF = SF.add("l_sf", lda_detector.NF, "data-driven detector (lda_detector F_*)")
SF_LEARNED = SF.add("learned", model_fdi.NL, "model-based learned values kept across cycles (model_fdi L_*)")
SF_LDA_LEARNED = SF.add("lda_learned", lda_detector.NL, "data-driven learned reference (lda_detector L_*)")
SF_LEARNED_NOW = SF.add("learned_now", model_fdi.NL, "scratch: the learned values at a resync")
SF_LDA_LEARNED_NOW = SF.add("lda_learned_now", lda_detector.NL, "scratch: the learned reference at a resync")
SF_EST = SF.add("e_st", FE.NF, "fault estimator (fault_estimator F_*; used while enabled)")
SF_ELEARNED = SF.add("e_learned", FE.NL, "fault estimator's learned values kept across cycles (fault_estimator L_*)")
NSF = SF.size

CI = Regions("integer calibration (int64 here; int32 entries)")
CI_MON = CI.add("mon", NMCI, "the monitor's own (MON_CI)")
CI_SUP = CI.add("sup_cal", SV.NC, "frame supervision (supervision.CALIB)")
CI_DTC_C = CI.add("dtc_c", _ND * dtc.C_N, "DTC memory per entry (dtc C_*: code, debounce ticks, cycle counts)")
CI_DTC_MON = CI.add("dtc_mon", _NM * dtc.MC_N, "mode 06 tests (dtc MC_*: MID, TID, UASID, signed, entry)")
CI_MCALI = CI.add("m_cali", model_fdi.NCI, "model-based detector's integer calibration (model_fdi KI_*)")
CI_LCALI = CI.add("l_cali", lda_detector.NCI, "data-driven detector's integer calibration (lda_detector KI_*)")
CI_ECALI = CI.add("e_cali", FE.NCI, "fault estimator's integer calibration (fault_estimator KI_*)")
NCI = CI.size

CF = Regions("float calibration (the detectors' type)")
CF_MON = CF.add("mon", NMCF, "the monitor's own (MON_CF: the mode 06 values' gains)")
CF_IC = CF.add("ic_cal", IC.NC, "the data-driven detector's input check (input_check.CALIB)")
CF_MCAL = CF.add("m_cal", model_fdi.NC, "model-based detector (model_fdi K_*)")
CF_LCAL = CF.add("l_cal", lda_detector.NCAL, "data-driven detector (lda_detector K_*, from the LDA calibration file)")
CF_ECAL = CF.add("e_cal", FE.NC, "fault estimator (fault_estimator K_*)")
NCF = CF.size

# absolute offsets of the monitor's own entries
_CYC, _OPC, _FRZ, _ALM = SI_MON + MI_CYCLE_OPEN, SI_MON + MI_OP_CYCLE, SI_MON + MI_FROZEN, SI_MON + MI_ALARMS
_NST, _NSTB, _NUNK, _GAP = SI_MON + MI_N_STATUS, SI_MON + MI_N_STATUS_BAD, SI_MON + MI_N_UNKNOWN, SI_MON + MI_GAP_MS
_HSEN, _LSEN = SI_MON + MI_HAVE_SENSOR, SI_MON + MI_LAST_SENSOR_MS
_HSTA, _LSTA, _NOW = SI_MON + MI_HAVE_STATUS, SI_MON + MI_LAST_STATUS_MS, SI_MON + MI_LAST_NOW_MS
_HREP, _LREP = SI_MON + MI_HAVE_REPORT, SI_MON + MI_LAST_REPORT_MS
_LV, _LP, _LVL = SI_MON + MI_LAST_VALVE, SI_MON + MI_LAST_PRESS, SI_MON + MI_LAST_VALVE_LOW
_LOST, _RPEND = SI_MON + MI_LOST_FAILING, SI_MON + MI_REPORT_PENDING
_CLR, _LGEN = SI_MON + MI_CLEARS_SEEN, SI_MON + MI_LEARNED_GEN
_M6S, _M6R, _RUN = SI_MON + MI_MODE06_SAT, SI_MON + MI_MODE06_REF, SI_MON + MI_ENGINE_RUNNING
_MAPR, _RPMR, _IACR, _COOLR = SI_MON + MI_MAP_RAW, SI_MON + MI_RPM_RAW, SI_MON + MI_IAC_RAW, SI_MON + MI_COOLANT_RAW
_CMIN, _CMAX = SI_MON + MI_COOLANT_MIN, SI_MON + MI_COOLANT_MAX
_C_SID, _C_TID = CI_MON + MC_SENSOR_ID, CI_MON + MC_STATUS_ID
_C_SRCV, _C_SRCP, _C_KEEP = CI_MON + MC_SRC_VALVE, CI_MON + MC_SRC_PRESSURE, CI_MON + MC_KEEP_LEARNED
_C_REP, _C_STALE, _C_MID = CI_MON + MC_REPORT_MS, CI_MON + MC_STALE_MS, CI_MON + MC_MID0
_C_RISE, _C_WMIN, _C_LIM, _C_ROW = CI_MON + MC_WARMUP_RISE, CI_MON + MC_WARMUP_MIN, CI_MON + MC_LIM0, CI_MON + MC_ROW0
_F_GV, _F_GP, _F_GPL = CF_MON + MF_G_VALVE, CF_MON + MF_G_PRESS, CF_MON + MF_G_PRESS_LOW
_F_GVL, _F_QLV, _F_QLP = CF_MON + MF_G_VALVE_LOW, CF_MON + MF_Q_LDA_VALVE, CF_MON + MF_Q_LDA_PRESS
_F_GEV, _F_GEP = CF_MON + MF_GE_VALVE, CF_MON + MF_GE_PRESS
_F_GEPL, _F_GEVL = CF_MON + MF_GE_PRESS_LOW, CF_MON + MF_GE_VALVE_LOW
_F_QEV, _F_QEVL, _F_QEP = CF_MON + MF_Q_VALVE_EST, CF_MON + MF_Q_VALVE_LOW_EST, CF_MON + MF_Q_PRESS_EST
_C_EST = CI_MON + MC_EST

# decode scalings of the frames (DBC factors; the products are IEEE doubles as in frames.py)
_MAP_F, _SPEED_F, _IAC_F, _COOL_F = F.MAP.factor, F.SPEED.factor, F.IAC.factor, F.COOLANT.factor

# indices into the tuple of block views (``_views``)
V_SUP, V_SUPC, V_IC, V_ICC, V_MST, V_MIST, V_MCAL, V_LSF, V_LSI, V_LCAL = range(10)
V_D, V_G, V_M, V_EV, V_C, V_MON, V_MCF, V_LRN, V_LLRN, V_LRN_NOW, V_LLRN_NOW, V_MCALI, V_LCALI = range(10, 23)
V_EST, V_EIST, V_ECAL, V_ECALI, V_ELRN = range(23, 28)

# the estimator's magnitude tests (indices into dtc.MONITOR_TESTS)
_TEST_NAMES = tuple(t[0] for t in dtc.MONITOR_TESTS)
_T_VALVE_EST = _TEST_NAMES.index("valve_est")
_T_VALVE_LOW_EST = _TEST_NAMES.index("valve_low_est")
_T_PRESSURE_EST = _TEST_NAMES.index("pressure_est")


def _block_views(si, sf, ci, cf):
    """The blocks' own arrays as views into the packed ones (no copy, no allocation). A C port has these as the
    members of its state and calibration structs. Compiled twice from this one body, as ``_views`` and ``views``."""
    return (si[SI_SUP:SI_SUP + SV.NS], ci[CI_SUP:CI_SUP + SV.NC],
            si[SI_IC:SI_IC + IC.NI], cf[CF_IC:CF_IC + IC.NC],
            sf[SF_MST:SF_MST + model_fdi.NF], si[SI_MIST:SI_MIST + model_fdi.NI], cf[CF_MCAL:CF_MCAL + model_fdi.NC],
            sf[SF_LSF:SF_LSF + lda_detector.NF], si[SI_LSI:SI_LSI + lda_detector.NI],
            cf[CF_LCAL:CF_LCAL + lda_detector.NCAL],
            si[SI_DTC_D:SI_DTC_D + _ND * dtc.D_N].reshape((_ND, dtc.D_N)), si[SI_DTC_G:SI_DTC_G + dtc.G_N],
            si[SI_DTC_M:SI_DTC_M + _NM * dtc.M_N].reshape((_NM, dtc.M_N)), si[SI_DTC_EV:SI_DTC_EV + _ND],
            ci[CI_DTC_C:CI_DTC_C + _ND * dtc.C_N].reshape((_ND, dtc.C_N)),
            ci[CI_DTC_MON:CI_DTC_MON + _NM * dtc.MC_N].reshape((_NM, dtc.MC_N)), cf[CF_MON:CF_MON + NMCF],
            sf[SF_LEARNED:SF_LEARNED + model_fdi.NL], sf[SF_LDA_LEARNED:SF_LDA_LEARNED + lda_detector.NL],
            sf[SF_LEARNED_NOW:SF_LEARNED_NOW + model_fdi.NL],
            sf[SF_LDA_LEARNED_NOW:SF_LDA_LEARNED_NOW + lda_detector.NL],
            ci[CI_MCALI:CI_MCALI + model_fdi.NCI], ci[CI_LCALI:CI_LCALI + lda_detector.NCI],
            sf[SF_EST:SF_EST + FE.NF], si[SI_EIST:SI_EIST + FE.NI], cf[CF_ECAL:CF_ECAL + FE.NC],
            ci[CI_ECALI:CI_ECALI + FE.NCI], sf[SF_ELEARNED:SF_ELEARNED + FE.NL])  # fmt: skip


def _jit_copy(fn, name: str, doc: str, **options):
    """``fn``'s code compiled with ``options`` as a function of its own ``name``: numba's cache names an entry by
    the function's qualified name and keys it by signature and bytecode, not by the compile options, so one
    Python function compiled under two option sets would share (and overwrite) one cache entry."""
    code = fn.__code__.replace(co_name=name, co_qualname=name)
    f = type(fn)(code, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    f.__qualname__, f.__doc__, f.__module__ = name, doc, fn.__module__
    return nb.njit(**options)(f)


# the step's own views (no reference counting), and the same views counted, for a driver compiled with numba's
# reference counting (a batch loop that allocates its runs' arrays); a counted caller must not call ``_views``
_views = _jit_copy(_block_views, "_views", "The block views for the step (no reference counting).", **_CORE)
views = _jit_copy(_block_views, "views", "The block views, reference counted (for counted batch drivers).", cache=True)


# ---- decisions ----
@nb.njit(**_INL)
def combine(src, model_on, lda_on):
    """One DTC's decision from the two detectors' as its source (SRC_*) says."""
    if src == SRC_MODEL:
        return model_on
    if src == SRC_LDA:
        return lda_on
    if src == SRC_EITHER:
        return model_on or lda_on
    return model_on and lda_on


@nb.njit(**_INL)
def valve_low(src_valve, model_on, lda_on):
    """P0506 (less air): the data-driven detector was trained on the paper's valve fault only (more air) and does
    not tell the sign, so it cannot name P0506 alone ("lda" gives none); "both" asks it to agree."""
    if src_valve == SRC_MODEL or src_valve == SRC_EITHER:
        return model_on
    if src_valve == SRC_BOTH:
        return model_on and lda_on
    return False


@nb.njit(**_CORE)
def ratio(src, m_st, m_cal, l_si, f_cusum, k_cusum, lda_alarm):
    """Decision statistic / threshold of one DTC (double), combined over the detectors as its source says: the
    model-based CUSUM over its threshold (its alarm: >= 1); the data-driven decision is a latched two-stage alarm,
    so its part is 2.00 while latched, else 0.00; either = the larger, both = the smaller."""
    model = np.float64(m_st[f_cusum + cusum.S_S]) / np.float64(m_cal[k_cusum + cusum.C_H])
    lda = 2.0 if l_si[lda_alarm] >= 0 else 0.0
    if src == SRC_MODEL:
        return model
    if src == SRC_LDA:
        return lda
    if src == SRC_EITHER:
        return lda if lda > model else model
    return lda if lda < model else model


@nb.njit(**_INL)
def _qratio(src, s, g, lda_on, q_lda):
    """One DTC's decision statistic over its threshold in its mode 06 test's raw unit (the detectors' float type),
    combined over the detectors as its source says (as ``ratio``): the model-based CUSUM times its gain
    1 / (h scale), the data-driven detector's latched alarm as 2.00 (``q_lda``) or 0."""
    model = s * g
    lda = q_lda if lda_on else q_lda - q_lda
    if src == SRC_MODEL:
        return model
    if src == SRC_LDA:
        return lda
    if src == SRC_EITHER:
        return lda if lda > model else model
    return lda if lda < model else model


@nb.njit(**_INL)
def _mode06_float(q, lo, hi):
    """(raw, above, below, nan) of a float candidate q in raw units: floor(q + 0.5) saturated first (the
    comparisons before the conversion), and the verdict of the unrounded value against the raw limits."""
    if q != q:
        return 0, False, False, True
    ft = type(q)
    big = ft(1.0e9)
    if q >= big:
        r = 1000000000
    elif q <= -big:
        r = -1000000000
    else:
        r = int(math.floor(q + csem.fconst(0.5, q)))
    return r, q > ft(hi), q < ft(lo), False


@nb.njit(**_INL)
def _set06_raw(si, ci, V, t, r, above, below, nan):
    """Test t's (dtc.MONITOR_TESTS order) raw mode 06 candidate to the DTC memory; the clip / refusal counters."""
    if nan:
        status = dtc.MON_REFUSED
    else:
        status = dtc._set_mon_raw_k(V[V_M], V[V_MON], V[V_D], ci[_C_ROW + t], r, above, below, ci[_C_LIM + 2 * t],
                                    ci[_C_LIM + 2 * t + 1])  # fmt: skip
    if status & dtc.MON_SATURATED:
        si[_M6S] = csem.sat_add(si[_M6S], 1)
    if status & dtc.MON_REFUSED:
        si[_M6R] = csem.sat_add(si[_M6R], 1)


@nb.njit(**_CORE)
def _set06_float(si, ci, V, t, q):
    """Test t's float candidate q, already in its raw unit (one product in the detectors' type), rounded."""
    r, above, below, nan = _mode06_float(q, ci[_C_LIM + 2 * t], ci[_C_LIM + 2 * t + 1])
    _set06_raw(si, ci, V, t, r, above, below, nan)


@nb.njit(**_INL)
def _mode06(si, ci, V, idx, now):
    """The mode 06 candidates of entry idx's tests, in their raw units, just before its report: the deciding
    test's (of the entry's DTC source), and with the estimator enabled its magnitude test of the entry. Integer
    arithmetic but for the float tests' one product and rounding in the detectors' float type."""
    sup, m_st, l_si, mcf, e_st = V[V_SUP], V[V_MST], V[V_LSI], V[V_MCF], V[V_EST]
    src_v = ci[_C_SRCV]
    lda_v = l_si[lda_detector.I_ALARM_V] >= 0
    if idx == dtc.VALVE:
        if src_v == SRC_EST:
            q = e_st[FE.F_CV + cusum.S_S] * mcf[MF_GE_VALVE]
        else:
            q = _qratio(src_v, m_st[model_fdi.F_CV + cusum.S_S], mcf[MF_G_VALVE], lda_v, mcf[MF_Q_LDA_VALVE])
        _set06_float(si, ci, V, idx, q)
    elif idx == dtc.PRESSURE:  # either side of the pressure test: the larger statistic
        src_p = ci[_C_SRCP]
        if src_p == SRC_EST:
            a = e_st[FE.F_CP + cusum.S_S] * mcf[MF_GE_PRESS]
            b = e_st[FE.F_CPL + cusum.S_S] * mcf[MF_GE_PRESS_LOW]
        else:
            lda_p = l_si[lda_detector.I_ALARM_P] >= 0
            a = _qratio(src_p, m_st[model_fdi.F_CP + cusum.S_S], mcf[MF_G_PRESS], lda_p, mcf[MF_Q_LDA_PRESS])
            b = _qratio(src_p, m_st[model_fdi.F_CPL + cusum.S_S], mcf[MF_G_PRESS_LOW], lda_p, mcf[MF_Q_LDA_PRESS])
        _set06_float(si, ci, V, idx, b if b > a else a)
    elif idx == dtc.VALVE_LOW:  # as valve_low decides: the data-driven detector cannot name P0506 alone
        src = SRC_MODEL if src_v == SRC_EITHER else src_v
        g = mcf[MF_G_VALVE_LOW]
        if src == SRC_LDA:
            q = g - g
        elif src == SRC_EST:
            q = e_st[FE.F_CVL + cusum.S_S] * mcf[MF_GE_VALVE_LOW]
        else:
            q = _qratio(src, m_st[model_fdi.F_CVL + cusum.S_S], g, lda_v, mcf[MF_Q_LDA_VALVE])
        _set06_float(si, ci, V, idx, q)
    else:  # the gap test counts whole ms (its unit is 1 ms per bit: MonitorCore checks it)
        if sup[SV.S_TIMED_OUT] != 0:
            r = csem.elapsed_ms(now, sup[SV.S_LAST_RX_MS])  # the silence so far
        else:
            r = si[_GAP]  # the gap before the frame that passed the test
        lo = ci[_C_LIM + 2 * idx]
        hi = ci[_C_LIM + 2 * idx + 1]
        _set06_raw(si, ci, V, idx, r, r > hi, r < lo, False)
    if ci[_C_EST] != 0 and idx != dtc.LOST_COMM:  # the estimated magnitude against the entry's side
        if idx == dtc.VALVE:
            _set06_float(si, ci, V, _T_VALVE_EST, e_st[FE.F_FV] * mcf[MF_Q_VALVE_EST])
        elif idx == dtc.VALVE_LOW:
            _set06_float(si, ci, V, _T_VALVE_LOW_EST, e_st[FE.F_FV] * mcf[MF_Q_VALVE_LOW_EST])
        else:
            _set06_float(si, ci, V, _T_PRESSURE_EST, e_st[FE.F_FP] * mcf[MF_Q_PRESS_EST])


@nb.njit(**_INL)
def _ff_coolant(c_raw):
    """A freeze frame's coolant (whole C, -40 .. 215) of a raw coolant (0.1 C): round half up, saturated."""
    if c_raw <= -400:
        return -40
    r = (c_raw + 405) // 10 - 40  # a non-negative operand: C's and Python's division agree
    return 215 if r > 215 else r


@nb.njit(**_INL)
def _ff_est(x):
    """A freeze frame's estimate field (0.01 unit per bit, -32767 .. 32767) of an estimate in the detectors' float
    type: one product and floor(. + 0.5), saturated (the comparisons before the conversion); NaN: FF_NA."""
    if x != x:
        return dtc.FF_NA
    q = x * csem.fconst(100.0, x)
    ft = type(q)
    if q >= ft(32767.0):
        return 32767
    if q <= ft(-32767.0):
        return -32767
    return int(math.floor(q + csem.fconst(0.5, q)))


@nb.njit(**_INL)
def _report(si, ci, V, idx, failed, now):
    """One test result to the DTC memory (its mode 06 values first, the freeze-frame values from the last received
    raw values: MAP 0.01 kPa as received, speed 0.25 rpm (negative: 0), IAC 0.001 % rounded half up to 0.01 %,
    coolant 0.1 C to whole C; none received: 0 and -40 C; the estimates 0.01 % / 0.01 kPa, FF_NA while the
    estimator does not run); EV_DTC when the memory changed."""
    g = V[V_G]
    gen = g[dtc.G_GEN]
    _mode06(si, ci, V, idx, now)
    if si[_HSEN] != 0:
        ff_map, ff_iac = si[_MAPR], (si[_IACR] + 5) // 10
        ff_rpm = si[_RPMR] if si[_RPMR] > 0 else 0
    else:
        ff_map, ff_rpm, ff_iac = 0, 0, 0
    ff_cool = _ff_coolant(si[_COOLR]) if si[_HSTA] != 0 else -40
    ff_fv, ff_fp = dtc.FF_NA, dtc.FF_NA
    if ci[_C_EST] != 0:
        ff_fv = _ff_est(V[V_EST][FE.F_FV])
        ff_fp = _ff_est(V[V_EST][FE.F_FP])
    ev = dtc._report_raw_k(V[V_D], g, V[V_C], idx, failed, now, ff_map, ff_rpm, 0, ff_iac, ff_cool, ff_fv, ff_fp)
    if not ev & dtc.EV_BAD_INDEX:
        dtc._publish_k(V[V_M], V[V_MON], V[V_D], idx)
    return EV_DTC if g[dtc.G_GEN] != gen else 0


# ---- detectors ----
@nb.njit(**_CORE)
def _reset_estimator(ci, V):
    """A new operation cycle: the fault estimator from its learned values (the key-on check decides what stays:
    docs/estimator.md), or cold without keep_learned."""
    if ci[_C_EST] != 0:
        if ci[_C_KEEP] != 0:
            FE.reset_learned(V[V_EST], V[V_EIST], V[V_ECAL], V[V_ELRN])
        else:
            FE.reset(V[V_EST], V[V_EIST])


@nb.njit(**_CORE)
def _reset_detectors(ci, V, restore, learned, lda_learned):
    IC.reset(V[V_IC])
    keep = restore and ci[_C_KEEP] != 0
    if keep:
        model_fdi.reset_learned(V[V_MST], V[V_MIST], V[V_MCAL], V[V_MCALI], learned)
        lda_detector.reset_learned(V[V_LSF], V[V_LSI], V[V_LCAL], V[V_LCALI], lda_learned)
    else:
        model_fdi.reset(V[V_MST], V[V_MIST])
        lda_detector.init(V[V_LSF], V[V_LSI], V[V_LCAL], V[V_LCALI])


@nb.njit(**_CORE)
def _resync_detectors(ci, V):
    """Re-initialise after a gap, keeping what the detectors have learned so far."""
    model_fdi.learned(V[V_MST], V[V_MIST], V[V_MCAL], V[V_MCALI], V[V_LRN_NOW])
    lda_detector.learned(V[V_LSF], V[V_LSI], V[V_LCAL], V[V_LCALI], V[V_LLRN_NOW])
    _reset_detectors(ci, V, True, V[V_LRN_NOW], V[V_LLRN_NOW])


@nb.njit(**_INL)
def _poll_clear(si, ci, V):
    """Notice a DTC clear made since the last call (by the OBD handler): forget the learned values and restart the
    model-based detector cold. EV_LEARNED when it did."""
    n = V[V_G][dtc.G_CLEARS]
    if n == si[_CLR]:
        return 0
    si[_CLR] = n
    if ci[_C_KEEP] == 0:
        return 0
    V[V_LRN][:] = 0.0
    V[V_LLRN][:] = 0.0
    V[V_ELRN][:] = 0.0  # (the estimator keeps running: a clear does not change the engine)
    si[_LGEN] = csem.sat_add(si[_LGEN], 1)
    model_fdi.reset(V[V_MST], V[V_MIST])
    return EV_LEARNED


@nb.njit(**_INL)
def _report_lost(si, ci, V, now):
    f = bool(False)  # noqa: UP018 (U0100 failing through _reports' one compile: no literal, no other signature)
    return _reports(si, ci, V, f, f, f, f, f, f, now, not f)


@nb.njit(**_INL)
def _owed_lost(si, ci, V):
    """U0100's failing report that the sensor frame ending a silence left to the next call (a tick, a sensor frame
    or a good status frame), made first, at that frame's time (last_sensor_ms) and with the silence's length (the
    gap before it): the DTC memory sees the failure until the silence ended, as that frame would have reported it
    (``_report_lost``: one call, compiled once)."""
    si[_LOST] = 1
    return _report_lost(si, ci, V, si[_LSEN])


@nb.njit(**_INL)
def _on_time(si, ci, V, now, report):
    """Notice silence: once the sensor stream has been silent for the timeout, U0100 fails and the detectors are
    frozen (their tests "not completed") until frames return. ``report``: U0100's failing report made here (a
    tick); else left to ``_sensor``, which makes it or leaves it owed once the frame is decoded."""
    ev = 0
    if si[_LOST] == 2:
        ev = _owed_lost(si, ci, V)
    si[_NOW] = now
    if SV.step_time(V[V_SUP], V[V_SUPC], now):
        if si[_FRZ] == 0:
            si[_FRZ] = 1
            ev |= EV_TIMEOUT
        if report:
            ev |= _report_lost(si, ci, V, now)
            si[_LOST] = 1
    return ev


@nb.njit(**_INL)
def _lda_dec(l_si):
    dec = 0
    if l_si[lda_detector.I_ALARM_V] >= 0:
        dec |= DEC_LDA_VALVE
    if l_si[lda_detector.I_ALARM_P] >= 0:
        dec |= DEC_LDA_PRESSURE
    return dec


@nb.njit(**_INL)
def _sensor(si, ci, out, V, dlc, data, now):
    """One EngineSensors frame: supervision, both detectors on the accepted sample, the DTC sources, the reports."""
    owed = si[_LOST] == 2  # this frame makes U0100's report owed by an earlier frame: no other report
    ev = _on_time(si, ci, V, now, False) | _poll_clear(si, ci, V)
    out[O_KIND] = K_SENSOR
    sup = V[V_SUP]
    # the stream is timed out at this frame (it ends the silence if accepted): no report on this frame either
    silent = sup[SV.S_IGNITION] != 0 and sup[SV.S_LAST_COUNTER] >= 0 and sup[SV.S_TIMED_OUT] != 0
    e2e = F.e2e_check_k(ci[_C_SID], dlc, data)
    counter, flags, m_raw, s_raw, i_raw = 0, 0, 0, 0, 0
    if e2e != F.E2E_WRONG_DLC:
        counter, flags, m_raw, s_raw, i_raw = F.sensors_raw_k(data)
    if silent:  # U0100 failing: owed by a frame the supervision may accept (E2E good, no range flag), else made now
        if e2e == F.E2E_OK and flags == 0:
            si[_LOST] = 3 if owed else 2  # 3: it would end a second silence, the first one's owed report made
        else:
            ev |= _report_lost(si, ci, V, now)
            si[_LOST] = 1
    silent = silent or owed
    had_prev = sup[SV.S_LAST_COUNTER] >= 0
    prev_rx = sup[SV.S_LAST_RX_MS]
    v = SV.step_frame(sup, V[V_SUPC], now, e2e, counter, flags)
    out[O_VERDICT] = v
    if v >= SV.V_REJ_DLC:
        if si[_LOST] >= 2:  # a repeated counter: the silence goes on, U0100's failing report on this frame
            ev |= _report_lost(si, ci, V, now)
            si[_LOST] = 1
        out[O_DEC_BITS] = _lda_dec(V[V_LSI])  # the data-driven decisions stand; the model-based bits are 0
        return ev
    si[_GAP] = csem.elapsed_ms(now, prev_rx) if had_prev else 0
    si[_LSEN] = now
    si[_HSEN] = 1
    if v == SV.V_RESYNC or si[_FRZ] != 0:
        _resync_detectors(ci, V)
        si[_FRZ] = 0
        ev |= EV_RESYNC
        silent = True  # no report on a frame that resynchronises the detectors: the wanted ones wait a frame
    tk = sup[SV.S_TICK]
    y1 = m_raw * _MAP_F
    y2 = s_raw * _SPEED_F
    th = i_raw * _IAC_F
    out[O_TICK] = tk
    out[O_Y1] = y1
    out[O_Y2] = y2
    out[O_THETA] = th
    si[_MAPR] = m_raw
    si[_RPMR] = s_raw
    si[_IACR] = i_raw
    if si[_LOST] == 3:
        # it ends a second silence with no call since the first one ended (no watchdog tick): it made the first
        # one's owed report and resynchronised the detectors, and owes its own; its sample goes to no detector
        # (they restart from the next frame), so that no frame carries a report, a restart and both detectors
        si[_LOST] = 2
    else:
        l_si = V[V_LSI]
        m_st = V[V_MST]
        ft = m_st.dtype.type  # the detectors get the sample in their float type (no double arithmetic in float32)
        mb = model_fdi.step(m_st, V[V_MIST], V[V_MCAL], V[V_MCALI], ft(y1), ft(y2), ft(th), tk)
        lb = lda_detector.step(V[V_LSF], l_si, V[V_LCAL], V[V_LCALI], V[V_IC], V[V_ICC], ft(y1), ft(y2), ft(th), tk)
        out[O_MODEL_BITS] = mb
        out[O_LDA_BITS] = lb
        if lb & (lda_detector.ST_ALARM_V | lda_detector.ST_ALARM_P):
            si[_ALM] = csem.sat_add(si[_ALM], 1)
            ev |= EV_ALARM
        lda_v = l_si[lda_detector.I_ALARM_V] >= 0
        lda_p = l_si[lda_detector.I_ALARM_P] >= 0
        src_v = ci[_C_SRCV]
        dec = _lda_dec(l_si)
        if mb & model_fdi.D_VALVE:
            dec |= DEC_MODEL_VALVE
        if mb & model_fdi.D_PRESS:
            dec |= DEC_MODEL_PRESSURE
        if mb & model_fdi.D_VALVE_LOW:
            dec |= DEC_MODEL_VALVE_LOW
        if ci[_C_EST] != 0:  # the fault estimator: one call, and its decisions where it is a source (a call, rare path)
            eb = FE.step(V[V_EST], V[V_EIST], V[V_ECAL], V[V_ECALI], ft(y1), ft(y2), ft(th), tk)
            out[O_EST_BITS] = eb
            dec |= _est_dec(eb)
            valve, v_low, press, held, suspended = _decide_est(ci, mb, eb, lda_v, lda_p)
        else:  # the paper's two detectors only (the default): as before the estimator was wired in
            valve = combine(src_v, (mb & model_fdi.D_VALVE) != 0, lda_v)
            v_low = valve_low(src_v, (mb & model_fdi.D_VALVE_LOW) != 0, lda_v)
            press = combine(ci[_C_SRCP], (mb & model_fdi.D_PRESS) != 0, lda_p)
            held = (mb & (model_fdi.D_HOLD | model_fdi.D_REJECTED)) != 0
            # a suspended valve test is not completed: P0507 / P0506 get no result (neither pass nor fail)
            suspended = (mb & model_fdi.D_SUSP) != 0 and src_v != SRC_LDA
        out[O_DEC_BITS] = dec
        out[O_VALVE] = 1 if valve else 0
        out[O_PRESSURE] = 1 if press else 0
        out[O_VALVE_LOW] = 1 if v_low else 0
        out[O_VALVE_SUSP] = 1 if suspended else 0
        # Report a test result when it changes, and otherwise every report_ms: the DTC memory's debouncing works on
        # time, not on the number of reports, and this keeps its cost off most frames; at most one report a frame, none
        # on a frame that resynchronised the detectors (silent above), and none on a frame on which the data-driven
        # detector evaluated a frame (its heaviest) or closed a half-frame (its current half empty after the step): the
        # reports wait for the next frame, decided there (one frame at most: _R_WAIT; with min_half >= 3 that frame
        # never evaluates one).
        due = si[_HREP] == 0 or csem.elapsed_ms(now, si[_LREP]) >= ci[_C_REP]
        changed = valve != (si[_LV] != 0) or press != (si[_LP] != 0) or v_low != (si[_LVL] != 0)
        if not silent and (due or si[_LOST] != 0 or si[_RPEND] != 0 or (changed and not held)):
            if ((lb & lda_detector.ST_FRAME) != 0 or l_si[lda_detector.I_N_CUR] == 0) and (si[_RPEND] & _R_WAIT) == 0:
                si[_RPEND] |= _R_WAIT  # they wait one frame at most (the next frame runs the queue, which clears it)
            else:
                ev |= _reports(si, ci, V, due, held, suspended, valve, v_low, press, now, bool(False))  # noqa: UP018
    return ev


@nb.njit(**_CORE)
def _est_dec(eb):
    """DEC_EST_* of the fault estimator's D_* bits."""
    dec = 0
    if eb & FE.D_VALVE:
        dec |= DEC_EST_VALVE
    if eb & FE.D_PRESS:
        dec |= DEC_EST_PRESSURE
    if eb & FE.D_VALVE_LOW:
        dec |= DEC_EST_VALVE_LOW
    return dec


@nb.njit(**_CORE)
def _decide_est(ci, mb, eb, lda_v, lda_p):
    """(valve, v_low, press, held, suspended) of a frame with the fault estimator enabled: each DTC from its
    source (the estimator's bits for "estimator"); the tests held while a detector that is a source holds; the
    valve test suspended by the enable conditions of its source."""
    src_v = ci[_C_SRCV]
    src_p = ci[_C_SRCP]
    if src_v == SRC_EST:
        valve = (eb & FE.D_VALVE) != 0
        v_low = (eb & FE.D_VALVE_LOW) != 0
        suspended = (eb & FE.D_SUSP) != 0
    else:
        valve = combine(src_v, (mb & model_fdi.D_VALVE) != 0, lda_v)
        v_low = valve_low(src_v, (mb & model_fdi.D_VALVE_LOW) != 0, lda_v)
        suspended = (mb & model_fdi.D_SUSP) != 0 and src_v != SRC_LDA
    if src_p == SRC_EST:
        press = (eb & FE.D_PRESS) != 0
    else:
        press = combine(src_p, (mb & model_fdi.D_PRESS) != 0, lda_p)
    model_held = (mb & (model_fdi.D_HOLD | model_fdi.D_REJECTED)) != 0
    est_held = (eb & (FE.D_HOLD | FE.D_REJECTED)) != 0
    held = ((src_v != SRC_EST or src_p != SRC_EST) and model_held) or (
        (src_v == SRC_EST or src_p == SRC_EST) and est_held)
    return valve, v_low, press, held, suspended


# the periodic reports queued at once every report_ms (MI_REPORT_PENDING: one bit per DTC entry)
_R_VALVE, _R_PRESSURE = 1 << dtc.VALVE, 1 << dtc.PRESSURE
_R_LOST, _R_VALVE_LOW = 1 << dtc.LOST_COMM, 1 << dtc.VALVE_LOW
_R_ALL = _R_VALVE | _R_PRESSURE | _R_LOST | _R_VALVE_LOW
_R_WAIT = 16  # the last frame that wanted a report made none (a data-driven frame evaluation): the next one does


@nb.njit(**_CORE)
def _reports(si, ci, V, due, held, suspended, valve, v_low, press, now, lost):
    """At most one test result of this frame to the DTC memory, so that no frame carries more than one report's
    cost: the first of P0507, P0506 (these two unless the valve test is suspended), P0106 (these three unless the
    tests are held), U0100 passing, that is wanted: its decision changed since its last report, its periodic report
    is pending (every report_ms all four are queued at once, then made one a frame: the four entries' reports are
    a frame apart), or (U0100) it failed since. The others wait for the next frames; a periodic report that
    cannot be made while the tests are held or the valve test suspended is dropped, as it was before the queue.
    One call (compiled once) for the frames that report: most frames do not; ``lost``: U0100's failing report."""
    idx, failed = (dtc.LOST_COMM, lost) if lost else _next_report(si, due, held, suspended, valve, v_low, press, now)
    return _report(si, ci, V, idx, failed, now) if idx >= 0 else 0


@nb.njit(**_CORE)
def _next_report(si, due, held, suspended, valve, v_low, press, now):
    """The report queue of ``_reports`` (shared with the fixed-point monitor): which entry reports on this frame
    (-1: none) and whether its test failed; the queue and the entries' last decisions updated."""
    pend = si[_RPEND] & _R_ALL  # (_R_WAIT cleared: this frame runs the queue)
    if due:
        pend = _R_ALL
        si[_LREP] = now
        si[_HREP] = 1
    if held:
        pend &= _R_LOST
    elif suspended:
        pend &= ~(_R_VALVE | _R_VALVE_LOW)
    valve_go = not held and not suspended
    idx, failed = -1, False
    if valve_go and ((pend & _R_VALVE) != 0 or valve != (si[_LV] != 0)):
        idx, failed = dtc.VALVE, valve
        si[_LV] = 1 if valve else 0
    elif valve_go and ((pend & _R_VALVE_LOW) != 0 or v_low != (si[_LVL] != 0)):
        idx, failed = dtc.VALVE_LOW, v_low
        si[_LVL] = 1 if v_low else 0
    elif not held and ((pend & _R_PRESSURE) != 0 or press != (si[_LP] != 0)):
        idx, failed = dtc.PRESSURE, press
        si[_LP] = 1 if press else 0
    elif (pend & _R_LOST) != 0 or si[_LOST] != 0:
        idx = dtc.LOST_COMM
        si[_LOST] = 0
    if idx >= 0:
        pend &= ~(1 << idx)
    si[_RPEND] = pend
    return idx, failed


@nb.njit(**_CORE)
def _end_cycle(si, ci, V):
    """The operation cycle ends (ignition off, or a new cycle number): DTC life cycle, learned values captured."""
    g = V[V_G]
    gen = g[dtc.G_GEN]
    warm_up = si[_CMAX] - si[_CMIN] >= ci[_C_RISE] and si[_CMAX] >= ci[_C_WMIN]
    if g[dtc.G_IN_CYCLE] != 0:
        dtc._cycle_end_k(V[V_D], g, V[V_C], warm_up, V[V_EV])
    si[_CYC] = 0
    ev = EV_CYCLE_END | (EV_DTC if g[dtc.G_GEN] != gen else 0)
    if ci[_C_KEEP] != 0:
        model_fdi.learned(V[V_MST], V[V_MIST], V[V_MCAL], V[V_MCALI], V[V_LRN])
        lda_detector.learned(V[V_LSF], V[V_LSI], V[V_LCAL], V[V_LCALI], V[V_LLRN])
        if ci[_C_EST] != 0:
            FE.learned(V[V_EST], V[V_EIST], V[V_ECAL], V[V_ELRN])
        si[_LGEN] = csem.sat_add(si[_LGEN], 1)
        ev |= EV_LEARNED
    return ev


@nb.njit(**_CORE)
def _start_cycle(si, ci, V, cycle_id):
    """A cycle starts; the id lets a monitor restarted mid-drive resume the cycle its image was in."""
    g = V[V_G]
    gen = g[dtc.G_GEN]
    dtc.cycle_start_k(V[V_D], g, V[V_C], cycle_id, V[V_EV])
    si[_CYC] = 1
    si[_CMIN] = COOLANT_NONE_MIN
    si[_CMAX] = COOLANT_NONE_MAX
    _reset_detectors(ci, V, True, V[V_LRN], V[V_LLRN])
    _reset_estimator(ci, V)
    si[_FRZ] = 0
    return EV_CYCLE_START | (EV_DTC if g[dtc.G_GEN] != gen else 0)


@nb.njit(**_CORE)
def _status(si, ci, out, V, dlc, data, now):
    """One EngineStatus frame: ignition on starts an operation cycle (restoring the learned values), ignition off or
    a new cycle number ends it; coolant for the warm-up decision. A bad frame is counted and ignored."""
    out[O_KIND] = K_STATUS
    si[_NST] = csem.sat_add(si[_NST], 1)
    if F.e2e_check_k(ci[_C_TID], dlc, data) != F.E2E_OK:
        si[_NSTB] = csem.sat_add(si[_NSTB], 1)
        return 0
    _counter, flags, cyc, c_raw, _t_raw = F.status_raw_k(data)
    ignition = (flags & 1) != 0
    ev = _owed_lost(si, ci, V) if si[_LOST] == 2 else 0  # owed by the frame that ended a silence: in its cycle
    ev |= _poll_clear(si, ci, V)
    si[_NOW] = now
    si[_LSTA] = now
    si[_HSTA] = 1
    si[_COOLR] = c_raw
    si[_RUN] = 1 if flags & 2 else 0
    if ignition:
        if si[_CYC] != 0 and 0 <= si[_OPC] and si[_OPC] != cyc:
            ev |= _end_cycle(si, ci, V)  # a new cycle without the ignition-off frame in between
        if si[_CYC] == 0:
            ev |= _start_cycle(si, ci, V, cyc)
    elif si[_CYC] != 0:
        ev |= _end_cycle(si, ci, V)
    si[_OPC] = cyc
    if si[_CYC] != 0:
        if c_raw < si[_CMIN]:
            si[_CMIN] = c_raw
        if c_raw > si[_CMAX]:
            si[_CMAX] = c_raw
    SV.set_ignition(V[V_SUP], ignition, now)
    return ev


@nb.njit(**_INL)
def _write_live(si, ci, V, lf, li):
    """The live values the OBD handler reads. A value whose source has been silent for longer than the frame
    timeout (key-off with the engine ECU gone, or U0100 failing) is NaN, "not available"."""
    now = si[_NOW]
    stale = ci[_C_STALE]
    sensors_stale = si[_HSEN] == 0 or csem.elapsed_ms(now, si[_LSEN]) > stale or si[_FRZ] != 0
    status_stale = si[_HSTA] == 0 or csem.elapsed_ms(now, si[_LSTA]) > stale
    if sensors_stale:
        lf[live.L_MAP_KPA] = np.nan
        lf[live.L_RPM] = np.nan
        lf[live.L_IAC_PCT] = np.nan
    else:
        lf[live.L_MAP_KPA] = si[_MAPR] * _MAP_F  # the decoded values (double, as the detectors' input)
        lf[live.L_RPM] = si[_RPMR] * _SPEED_F
        lf[live.L_IAC_PCT] = si[_IACR] * _IAC_F
    if status_stale:
        lf[live.L_COOLANT_C] = np.nan
        lf[live.L_SPEED_KPH] = np.nan
        li[live.I_ENGINE_RUNNING] = 0
    else:
        lf[live.L_COOLANT_C] = si[_COOLR] * _COOL_F
        lf[live.L_SPEED_KPH] = 0.0  # the idle monitor's vehicle stands still (no speed signal on this bus)
        li[live.I_ENGINE_RUNNING] = si[_RUN]
    sup = V[V_SUP]
    m_ist = V[V_MIST]
    li[live.I_HAVE_SUPERVISION] = 1
    li[live.I_HAVE_ENABLE] = 1
    li[live.I_FRAMES_RX] = csem.sat_i32(sup[SV.S_N_RX])
    n_rej = sup[SV.S_N_DLC] + sup[SV.S_N_CRC] + sup[SV.S_N_REPEATED] + sup[SV.S_N_RANGE]
    li[live.I_FRAMES_REJECTED] = csem.sat_i32(n_rej)
    li[live.I_FRAME_GAPS] = csem.sat_i32(sup[SV.S_N_TIMEOUTS] + sup[SV.S_N_RESYNC] + sup[SV.S_N_LATE])
    li[live.I_ALARMS] = si[_ALM]
    li[live.I_SUP0] = sup[SV.S_N_RX]
    li[live.I_SUP0 + 1] = sup[SV.S_N_USED]
    li[live.I_SUP0 + 2] = sup[SV.S_N_DLC]
    li[live.I_SUP0 + 3] = sup[SV.S_N_CRC]
    li[live.I_SUP0 + 4] = sup[SV.S_N_REPEATED]
    li[live.I_SUP0 + 5] = sup[SV.S_N_RANGE]
    li[live.I_SUP0 + 6] = sup[SV.S_N_LOST]
    li[live.I_SUP0 + 7] = sup[SV.S_N_LATE]
    li[live.I_SUP0 + 8] = sup[SV.S_N_TIMEOUTS]
    li[live.I_SUP0 + 9] = sup[SV.S_N_RESYNC]
    li[live.I_VALVE_TESTED] = csem.sat_i32(m_ist[model_fdi.I_N_TESTED])
    li[live.I_VALVE_SUSPENDED] = csem.sat_i32(m_ist[model_fdi.I_N_SUSP])


@nb.njit(**_INL)
def _clear_out(out, kind):
    out[O_KIND] = kind
    out[O_VERDICT] = V_NONE
    out[O_TICK] = -1
    out[O_Y1] = np.nan
    out[O_Y2] = np.nan
    out[O_THETA] = np.nan
    out[O_MODEL_BITS] = 0
    out[O_LDA_BITS] = 0
    out[O_DEC_BITS] = 0
    out[O_VALVE] = 0
    out[O_PRESSURE] = 0
    out[O_VALVE_LOW] = 0
    out[O_VALVE_SUSP] = 0
    out[O_EVENTS] = 0
    out[O_EST_BITS] = 0


@nb.njit(**_INL)
def step_v(si, ci, lf, li, out, V, frame_id, dlc, data, now_ms):
    """``step`` with the block views already made (``_views``): what a jitted driver loop calls."""
    now = csem.u32(now_ms)
    _clear_out(out, K_UNKNOWN)
    if frame_id == ci[_C_SID]:
        ev = _sensor(si, ci, out, V, dlc, data, now)
    elif frame_id == ci[_C_TID]:
        ev = _status(si, ci, out, V, dlc, data, now)
    else:
        si[_NUNK] = csem.sat_add(si[_NUNK], 1)
        ev = 0
    out[O_EVENTS] = ev
    _write_live(si, ci, V, lf, li)
    return ev


@nb.njit(**_INL)
def tick_v(si, ci, lf, li, out, V, now_ms):
    now = csem.u32(now_ms)
    _clear_out(out, K_NONE)
    ev = _on_time(si, ci, V, now, True)
    out[O_EVENTS] = ev
    _write_live(si, ci, V, lf, li)
    return ev


@nb.njit(**_CORE)
def step(si, sf, ci, cf, lf, li, out, frame_id, dlc, data, now_ms):
    """One received frame (see the module docstring); returns its EV_* bits (also in out[O_EVENTS])."""
    return step_v(si, ci, lf, li, out, _views(si, sf, ci, cf), frame_id, dlc, data, now_ms)


@nb.njit(**_CORE)
def tick(si, sf, ci, cf, lf, li, out, now_ms):
    """Notice silence at ``now_ms``: U0100 fails and the detectors freeze once the sensor stream is silent for the
    timeout (called periodically and before nothing else). Returns EV_* bits."""
    return tick_v(si, ci, lf, li, out, _views(si, sf, ci, cf), now_ms)


@nb.njit(**_CORE)
def poll_clear(si, sf, ci, cf, lf, li, out):
    """Notice a DTC clear made by the OBD handler since the last call: EV_LEARNED when the learned values went."""
    V = _views(si, sf, ci, cf)
    ev = _poll_clear(si, ci, V)
    _write_live(si, ci, V, lf, li)
    return ev


@nb.njit(**_CORE)
def refresh_live(si, sf, ci, cf, lf, li):
    """Write the live arrays from the state as the last call left it (the calls do this themselves)."""
    _write_live(si, ci, _views(si, sf, ci, cf), lf, li)


@nb.njit(**_CORE)
def run_frames(si, sf, ci, cf, lf, li, out, ids, dlcs, data, now_ms, events):
    """The whole monitor over a recorded frame stream (ids[n], dlcs[n], data[n, 8], now_ms[n]; events[n] gets each
    step's EV_* bits); a negative id is a tick at that time. The batch evaluation and ``idlemon bench monitor``
    drive the monitor this way: the same step, the views made once."""
    V = _views(si, sf, ci, cf)
    for k in range(ids.shape[0]):
        if ids[k] < 0:
            events[k] = tick_v(si, ci, lf, li, out, V, now_ms[k])
        else:
            events[k] = step_v(si, ci, lf, li, out, V, ids[k], dlcs[k], data[k], now_ms[k])
    return 0


# ---- host side: build the arrays, a thin wrapper with the attribute names the host and tests read ----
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


def _mode06_limits() -> tuple[tuple[str, float, float], ...]:
    """(test name, min, max) of each mode 06 test, dtc.MONITOR_TESTS order: the deciding tests fail above 1.00
    (the frame gap above the frame timeout); the estimator's magnitudes outside half their CUSUM's alternative
    (the CUSUM's midpoint: the size the test tells from zero), the valve's on the side of its DTC."""
    gap_limit = float(CAL.value("frames", "sensor_lost_ms"))
    fv_max = float(CAL.value("estimator", "fv_max"))
    v_mid = 0.5 * float(CAL.value("estimator", "v_alt"))
    p_mid = 0.5 * float(CAL.value("estimator", "p_alt"))
    lim = {"valve_cusum": (0.0, 1.0), "pressure_cusum": (0.0, 1.0), "frames_gap": (0.0, gap_limit),
           "valve_low_cusum": (0.0, 1.0), "valve_est": (-fv_max, v_mid), "valve_low_est": (-v_mid, fv_max),
           "pressure_est": (-p_mid, p_mid)}  # fmt: skip
    return tuple((name, *lim[name]) for name, _, _ in dtc.MONITOR_TESTS)


class FrameOut:
    """A copy of what one sensor frame did (convenience for tests and tools; the host reads ``core.out``)."""

    __slots__ = ("verdict", "tick", "y1", "y2", "theta", "model_bits", "lda_bits", "dec_bits", "valve", "pressure",
                 "valve_low", "valve_suspended", "events", "est_bits")  # fmt: skip

    def __init__(self, out: np.ndarray):
        v = int(out[O_VERDICT])
        self.verdict = v if v >= 0 else SV.V_REJ_DLC
        self.tick = int(out[O_TICK])
        self.y1, self.y2, self.theta = float(out[O_Y1]), float(out[O_Y2]), float(out[O_THETA])
        self.model_bits, self.lda_bits = int(out[O_MODEL_BITS]), int(out[O_LDA_BITS])
        self.dec_bits = int(out[O_DEC_BITS])
        self.valve, self.pressure = bool(out[O_VALVE]), bool(out[O_PRESSURE])
        self.valve_low, self.valve_suspended = bool(out[O_VALVE_LOW]), bool(out[O_VALVE_SUSP])
        self.events = int(out[O_EVENTS])
        self.est_bits = int(out[O_EST_BITS])


def _out_prop(off: int, kind):
    return property(lambda self: kind(self.out[off]))


class OutView:
    """The step's output array by name, read when asked (one per core, made once: nothing allocated per frame)."""

    __slots__ = ("out",)

    def __init__(self, out: np.ndarray):
        self.out = out

    verdict = _out_prop(O_VERDICT, int)
    tick = _out_prop(O_TICK, int)
    y1 = _out_prop(O_Y1, float)
    y2 = _out_prop(O_Y2, float)
    theta = _out_prop(O_THETA, float)
    model_bits = _out_prop(O_MODEL_BITS, int)
    lda_bits = _out_prop(O_LDA_BITS, int)
    dec_bits = _out_prop(O_DEC_BITS, int)
    valve = _out_prop(O_VALVE, bool)
    pressure = _out_prop(O_PRESSURE, bool)
    valve_low = _out_prop(O_VALVE_LOW, bool)
    valve_suspended = _out_prop(O_VALVE_SUSP, bool)
    events = _out_prop(O_EVENTS, int)
    est_bits = _out_prop(O_EST_BITS, int)


def _int_prop(off: int, doc: str, as_bool: bool = False, arr: str = "si"):
    def get(self):
        v = int(getattr(self, arr)[off])
        return bool(v) if as_bool else v

    def put(self, value):
        getattr(self, arr)[off] = int(value)

    return property(get, put, doc=doc)


class MonitorCore:
    """The packed arrays of one monitor and thin calls into the jitted step. Time is always an argument (``now_ms``:
    the monitor's clock in ms); the calls return EV_* bits and never raise."""

    def __init__(self, lda_cal: np.ndarray, dtype=np.float64, dtc_state: dtc.DtcState | None = None,
                 learned: np.ndarray | None = None, lda_cal_i: np.ndarray | None = None):  # fmt: skip
        """``lda_cal``: the data-driven detector's float constant array (lda_detector.NCAL values), built by the host
        from the calibration file (firmware_py/host/lda_cal.py ``cal_array``); cast to ``dtype``.
        ``lda_cal_i``: its integer constant array (lda_detector.NCI values, ``lda_cal.cal_int`` of the same file),
        else the calibration table's (``lda_detector.make_cal_i()``, what the shipped file holds).
        ``dtype``: the arithmetic of both detectors (np.float64 or np.float32).
        ``dtc_state``: the DTC memory restored from the host's NVM image (copied in), else a fresh one.
        ``learned``: model_fdi.NL learned values kept from an earlier run (the host's image), else none.
        Raises ConfigError on a bad calibration (never later: the calls report, they do not raise)."""
        lda_cal = np.asarray(lda_cal)
        if lda_cal.shape != (lda_detector.NCAL,):
            raise ConfigError("lda_cal", f"shape {lda_cal.shape}, expected ({lda_detector.NCAL},)")
        lda_cal_i = lda_detector.make_cal_i() if lda_cal_i is None else np.asarray(lda_cal_i)
        if lda_cal_i.shape != (lda_detector.NCI,):
            raise ConfigError("lda_cal_i", f"shape {lda_cal_i.shape}, expected ({lda_detector.NCI},)")
        bad = lda_detector.CALIB.out_of_range(lda_cal.astype(dtype)) + lda_detector.CALIB_I.out_of_range(lda_cal_i)
        if bad:  # refused here: the step never sees a calibration outside its declared ranges
            raise ConfigError("lda_cal", "constants out of range: " + ", ".join(bad[:4])
                              + (f" (and {len(bad) - 4} more)" if len(bad) > 4 else ""))
        self.dtype = dtype
        self.si = np.zeros(NSI, dtype=np.int64)
        self.sf = np.zeros(NSF, dtype=dtype)
        self.ci = np.zeros(NCI, dtype=np.int64)
        self.cf = np.zeros(NCF, dtype=dtype)
        self.lf, self.li = live.make(np.float64)
        self.out = np.zeros(NOUT, dtype=np.float64)
        self.view = OutView(self.out)
        self.args = (self.si, self.sf, self.ci, self.cf, self.lf, self.li, self.out)
        self._buf = np.zeros(8, dtype=np.uint8)  # the received bytes handed to the step (8, whatever arrived)
        self._mv = memoryview(self._buf)
        # views with the block names the host and tests read
        self.sup = SI.view(self.si, "sup")
        self.ic = SI.view(self.si, "ic")
        self.m_ist = SI.view(self.si, "m_ist")
        self.l_si = SI.view(self.si, "l_si")
        self.m_st = SF.view(self.sf, "m_st")
        self.l_sf = SF.view(self.sf, "l_sf")
        self.learned = SF.view(self.sf, "learned")
        self.lda_learned = SF.view(self.sf, "lda_learned")
        self.sup_cal = CI.view(self.ci, "sup_cal")
        self.ic_cal = CF.view(self.cf, "ic_cal")
        self.m_cal = CF.view(self.cf, "m_cal")
        self.l_cal = CF.view(self.cf, "l_cal")
        self.m_cali = CI.view(self.ci, "m_cali")
        self.l_cali = CI.view(self.ci, "l_cali")
        self.e_st = SF.view(self.sf, "e_st")
        self.e_ist = SI.view(self.si, "e_ist")
        self.e_cal = CF.view(self.cf, "e_cal")
        self.e_cali = CI.view(self.ci, "e_cali")
        self.e_learned = SF.view(self.sf, "e_learned")
        # calibration
        self.sup_cal[:] = SV.make_cal()
        self.ic_cal[:] = IC.make_cal(dtype)
        self.m_cal[:] = model_fdi.make_cal(dtype)
        self.l_cal[:] = lda_cal.astype(dtype)
        self.m_cali[:] = model_fdi.make_cal_i()
        self.l_cali[:] = lda_cal_i
        self.e_cal[:] = FE.make_cal(dtype)
        self.e_cali[:] = FE.make_cal_i()
        self.dtc_cal = dtc_state.cal if dtc_state is not None else dtc.make_cal()
        CI.view(self.ci, "dtc_c")[:] = self.dtc_cal.c.reshape(-1)
        CI.view(self.ci, "dtc_mon")[:] = self.dtc_cal.mon.reshape(-1)
        ci, cf = self.ci, self.cf
        ci[_C_SID], ci[_C_TID] = F.SENSOR_ID, F.STATUS_ID
        ci[_C_SRCV] = _source("dtc_source_valve")
        ci[_C_SRCP] = _source("dtc_source_pressure")
        ci[_C_EST] = int(_flag("estimator_enabled"))
        for name in ("dtc_source_valve", "dtc_source_pressure"):
            if _source(name) == SRC_EST and ci[_C_EST] == 0:
                raise ConfigError(f"monitor.{name}", "'estimator' needs monitor.estimator_enabled = 1")
        ci[_C_KEEP] = int(_flag("keep_learned"))
        ci[_C_REP] = int(CAL.value("monitor", "report_every_ms"))
        ci[_C_STALE] = int(CAL.value("frames", "sensor_lost_ms"))
        # the warm-up rule in the coolant's raw unit (0.1 C), rounded to it
        ci[_C_RISE] = csem.round_half_up(float(CAL.value("monitor", "warmup_rise_c")) / _COOL_F)
        ci[_C_WMIN] = csem.round_half_up(float(CAL.value("monitor", "warmup_min_c")) / _COOL_F)
        scales = []
        for i, (name, lo, hi) in enumerate(_mode06_limits()):
            mid, tid = int(CAL.value("dtc", f"mid_{name}")), int(CAL.value("dtc", f"tid_{name}"))
            if not dtc.limits_fit(self.dtc_cal, mid, tid, lo, hi):
                raise ConfigError(f"dtc mode 06 test {mid:02X}/{tid:02X}",
                                  f"limits {lo:g} .. {hi:g} do not fit its unit/scaling ID")  # fmt: skip
            ci[_C_MID + 2 * i], ci[_C_MID + 2 * i + 1] = mid, tid
            j = dtc.mon_index_k(self.dtc_cal.mon, mid, tid)  # >= 0: limits_fit found it
            ci[_C_ROW + i] = j
            sg, scale = bool(self.dtc_cal.mon[j, dtc.MC_SIGNED]), float(self.dtc_cal.mon_scale[j])
            # the limits as the raw values J1979 shows (they encode without clipping: limits_fit)
            ci[_C_LIM + 2 * i] = dtc._signed(dtc._encode(float(lo), scale, sg)[0], sg)
            ci[_C_LIM + 2 * i + 1] = dtc._signed(dtc._encode(float(hi), scale, sg)[0], sg)
            scales.append(scale)
        if scales[dtc.LOST_COMM] != 1.0:
            raise ConfigError("dtc.uasid_frames_gap",
                              "the frame gap test counts whole ms: its unit must be 1 ms per bit")  # fmt: skip
        # the mode 06 gains: a CUSUM statistic to its test's raw unit, 1 / (h scale), in the detectors' type
        m_cal = self.m_cal
        for f, k_cusum, entry in ((_F_GV, model_fdi.K_CV, dtc.VALVE), (_F_GP, model_fdi.K_CP, dtc.PRESSURE),
                                  (_F_GPL, model_fdi.K_CPL, dtc.PRESSURE), (_F_GVL, model_fdi.K_CVL, dtc.VALVE_LOW)):
            cf[f] = 1.0 / (float(m_cal[k_cusum + cusum.C_H]) * scales[entry])
        cf[_F_QLV] = csem.round_half_up(2.0 / scales[dtc.VALVE])  # the latched data-driven alarm, 2.00
        cf[_F_QLP] = csem.round_half_up(2.0 / scales[dtc.PRESSURE])
        # the estimator's: its CUSUMs as above (source 'estimator'), its magnitudes 1 / scale of their tests
        e_cal = self.e_cal
        for f, k_cusum, entry in ((_F_GEV, FE.K_CV, dtc.VALVE), (_F_GEP, FE.K_CP, dtc.PRESSURE),
                                  (_F_GEPL, FE.K_CPL, dtc.PRESSURE), (_F_GEVL, FE.K_CVL, dtc.VALVE_LOW)):
            cf[f] = 1.0 / (float(e_cal[k_cusum + cusum.C_H]) * scales[entry])
        for f, t in ((_F_QEV, _T_VALVE_EST), (_F_QEVL, _T_VALVE_LOW_EST), (_F_QEP, _T_PRESSURE_EST)):
            cf[f] = 1.0 / scales[t]
        # state
        self._dtc = dtc.DtcState(self.dtc_cal)
        self._dtc.d = SI.view(self.si, "dtc_d").reshape(dtc.N_DTC, dtc.D_N)
        self._dtc.g = SI.view(self.si, "dtc_g")
        self._dtc.m = SI.view(self.si, "dtc_m").reshape(dtc.N_MON, dtc.M_N)
        self.dtc = dtc_state if dtc_state is not None else dtc.init(self.dtc_cal)
        self.si[_CLR] = int(self._dtc.g[dtc.G_CLEARS])
        SV.reset(self.sup)
        self.si[_CMIN], self.si[_CMAX] = COOLANT_NONE_MIN, COOLANT_NONE_MAX
        self.si[_OPC] = -1
        if learned is not None:
            self.learned[:] = learned
        IC.reset(self.ic)
        model_fdi.reset(self.m_st, self.m_ist)
        lda_detector.init(self.l_sf, self.l_si, self.l_cal, self.l_cali)
        FE.reset(self.e_st, self.e_ist)
        self.out[:] = 0  # as a call that handed the detectors nothing: no tick, no sample
        self.out[O_VERDICT] = V_NONE
        self.out[O_TICK] = -1
        self.out[O_Y1] = self.out[O_Y2] = self.out[O_THETA] = np.nan
        refresh_live(self.si, self.sf, self.ci, self.cf, self.lf, self.li)

    # ---- the DTC memory: a DtcState whose arrays are views into si ----
    @property
    def dtc(self) -> dtc.DtcState:
        return self._dtc

    @dtc.setter
    def dtc(self, state: dtc.DtcState) -> None:
        """Load a memory (an NVM image's, a test's): copied into the core's arrays."""
        if state is self._dtc:
            return
        self._dtc.d[:] = state.d
        self._dtc.g[:] = state.g
        self._dtc.m[:] = state.m

    # ---- calls ----
    def step(self, frame_id: int, data, now_ms: int) -> int:
        """One received frame (``data`` as received, any length); EV_* bits; what it did is in ``self.out``."""
        n = len(data)
        if n == 8:
            self._mv[:] = data
        elif n < 8:
            self._mv[:n] = data
        else:
            self._mv[:] = data[:8]
        return step(*self.args, frame_id, n, self._buf, now_ms)

    def status_check(self, data) -> int:
        """E2E status | counter << 8 of EngineStatus bytes (the host's simulated clock reads it first)."""
        n = len(data)
        if n == 8:
            self._mv[:] = data
            return F.status_check_k(F.STATUS_ID, 8, self._buf)
        return F.E2E_WRONG_DLC

    def on_sensor(self, now_ms: int, data: bytes) -> FrameOut:
        """One EngineSensors frame; a FrameOut copy of what it did (tests, tools; the host reads ``out``)."""
        self.step(F.SENSOR_ID, data, now_ms)
        return FrameOut(self.out)

    def on_status(self, now_ms: int, data: bytes) -> int:
        """One EngineStatus frame; EV_* bits."""
        return self.step(F.STATUS_ID, data, now_ms)

    def on_time(self, now_ms: int) -> int:
        """Notice silence at ``now_ms``; EV_* bits."""
        return tick(*self.args, now_ms)

    def poll_clear(self) -> int:
        """Notice a DTC clear made since the last call (by the OBD handler): forget the learned values and restart
        the model-based detector cold. The host calls it after an OBD request (every frame does it too)."""
        return poll_clear(*self.args)

    # ---- decisions (the jitted functions, for tests) ----
    src_valve = _int_prop(_C_SRCV, "SRC_* of P0507 / P0506", arr="ci")
    src_pressure = _int_prop(_C_SRCP, "SRC_* of P0106", arr="ci")
    estimator_enabled = _int_prop(_C_EST, "the fault estimator runs", True, arr="ci")
    keep_learned = _int_prop(_C_KEEP, "learned values carry over cycles", True, arr="ci")
    report_ms = _int_prop(_C_REP, "report interval, ms", arr="ci")
    stale_ms = _int_prop(_C_STALE, "live values' age limit, ms", arr="ci")

    @staticmethod
    def _combine(src: int, model_on: bool, lda_on: bool) -> bool:
        return bool(combine(src, bool(model_on), bool(lda_on)))

    def _valve_low(self, model_on: bool, lda_on: bool) -> bool:
        return bool(valve_low(self.src_valve, bool(model_on), bool(lda_on)))

    def _ratio(self, src: int, f_cusum: int, k_cusum: int, lda_alarm: int) -> float:
        return float(ratio(src, self.m_st, self.m_cal, self.l_si, f_cusum, k_cusum, lda_alarm))

    # ---- state by name ----
    cycle_open = _int_prop(_CYC, "an operation cycle is open", True)
    op_cycle = _int_prop(_OPC, "operation cycle counter of the last good status frame (-1 = none)")
    frozen = _int_prop(_FRZ, "detectors frozen (the stream timed out)", True)
    alarms = _int_prop(_ALM, "detector alarms raised")
    n_status = _int_prop(_NST, "status frames received")
    n_status_bad = _int_prop(_NSTB, "status frames ignored (length, CRC)")
    n_unknown = _int_prop(_NUNK, "frames of other IDs handed to the step")
    last_now_ms = _int_prop(_NOW, "the clock at the last call that moved it (32-bit)")
    learned_gen = _int_prop(_LGEN, "learned values captured or forgotten")
    mode06_saturated = _int_prop(_M6S, "mode 06 results clipped")
    mode06_refused = _int_prop(_M6R, "mode 06 results refused")
    coolant_min = property(lambda self: math.inf if self.si[_CMIN] == COOLANT_NONE_MIN and self.si[_CMAX] ==
                           COOLANT_NONE_MAX else float(self.si[_CMIN] * _COOL_F))  # fmt: skip
    coolant_max = property(lambda self: -math.inf if self.si[_CMIN] == COOLANT_NONE_MIN and self.si[_CMAX] ==
                           COOLANT_NONE_MAX else float(self.si[_CMAX] * _COOL_F))  # fmt: skip

    def valve_suspended_pct(self) -> float:
        """Share of this cycle's tested idle time in which the valve test was suspended, % (0 before any)."""
        ns = int(self.m_ist[model_fdi.I_N_SUSP])
        nt = int(self.m_ist[model_fdi.I_N_TESTED])
        return 100.0 * ns / (ns + nt) if ns + nt > 0 else 0.0

    # ---- live values ----
    @property
    def live(self) -> obd_service.Live:
        """The last received values as they are (not aged: what the freeze frames take)."""
        lv = live_from_arrays(self.lf, self.li)
        si, nan = self.si, math.nan
        sensors = si[_HSEN] != 0
        lv.map_kpa = float(si[_MAPR] * _MAP_F) if sensors else nan
        lv.rpm = float(si[_RPMR] * _SPEED_F) if sensors else nan
        lv.iac_pct = float(si[_IACR] * _IAC_F) if sensors else nan
        lv.coolant_c = float(si[_COOLR] * _COOL_F) if si[_HSTA] != 0 else nan
        lv.speed_kph = 0.0
        lv.engine_running = bool(self.si[_RUN])
        return lv

    def live_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The live arrays (float64, int32) the OBD handler's kernels read; every call of the step writes them."""
        return self.lf, self.li

    def live_values(self) -> obd_service.Live:
        """The live values for the OBD handler (the live arrays as a ``Live``): a value whose source has been
        silent for longer than the frame timeout (``frames.sensor_lost_ms``) is NaN, "not available"."""
        refresh_live(self.si, self.sf, self.ci, self.cf, self.lf, self.li)
        return live_from_arrays(self.lf, self.li)


def live_from_arrays(lf: np.ndarray, li: np.ndarray) -> obd_service.Live:
    """The host-side adapter from the live arrays (firmware_py/core/live.py) to the OBD handler's ``Live``."""
    n_sup = len(live.SUPERVISION_NAMES)
    return obd_service.Live(
        map_kpa=float(lf[live.L_MAP_KPA]), rpm=float(lf[live.L_RPM]), speed_kph=float(lf[live.L_SPEED_KPH]),
        coolant_c=float(lf[live.L_COOLANT_C]), iac_pct=float(lf[live.L_IAC_PCT]),
        engine_running=bool(li[live.I_ENGINE_RUNNING]), frames_rx=int(li[live.I_FRAMES_RX]),
        frames_rejected=int(li[live.I_FRAMES_REJECTED]), frame_gaps=int(li[live.I_FRAME_GAPS]),
        alarms=int(li[live.I_ALARMS]),
        supervision=tuple(int(x) for x in li[live.I_SUP0:live.I_SUP0 + n_sup]) if li[live.I_HAVE_SUPERVISION] else (),
        enable=(int(li[live.I_VALVE_TESTED]), int(li[live.I_VALVE_SUSPENDED])) if li[live.I_HAVE_ENABLE] else (),
    )  # fmt: skip


def layouts_markdown() -> str:
    """The monitor step's layouts as docs/porting.md prints them (a test keeps the two in step)."""
    parts = []
    for lay, what in ((MON_I, "integer, in `si`"), (MON_CI, "integer, in `ci`"),
                      (MON_CF, "the detectors' float type, in `cf`"),
                      (OUT, "double, `out`; integers exact")):  # fmt: skip
        nbytes = lay.size_bytes(8) if "double" in what else lay.size_bytes(4)
        parts.append(f"#### {lay.title} (`monitor.{_LAYOUT_NAMES[id(lay)]}`, {lay.size} entries, {nbytes} bytes; "
                     f"{what})\n\n{lay.markdown()}")  # fmt: skip
    for reg, name, eb32 in ((SI, "SI", 4), (SF, "SF", 4), (CI, "CI", 4), (CF, "CF", 4)):
        eb64 = 8 if name in ("SF", "CF") else 4
        size = f"{reg.size_bytes(eb32)} bytes" if eb32 == eb64 else (
            f"{reg.size_bytes(4)} bytes in float32, {reg.size_bytes(8)} in float64")
        parts.append(f"#### {reg.title} (`monitor.{name}`, {reg.size} entries, {size})\n\n{reg.markdown()}")
    return "\n\n".join(parts)


_LAYOUT_NAMES = {id(MON_I): "MON_I", id(MON_CI): "MON_CI", id(MON_CF): "MON_CF", id(OUT): "OUT"}
