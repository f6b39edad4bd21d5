"""The live values the OBD handler answers from, as two flat arrays the monitor step writes and the handler reads.

This is the interface between the monitor step (the writer, once per frame and per status frame) and the OBD
service handler (the reader, per request): a port keeps them in two small structs. Float values are in scaled
units, NaN = "not available" (its PID is left out of an answer); integers are counters and flags.
"""

from __future__ import annotations

import numpy as np
from idlemon.firmware.core import csem
from idlemon.firmware.core.layout import Layout

_cnt = "saturating at 2**31 - 1"

# float values (the detectors' float type); NaN = not available
LIVE_F = Layout("live values (float)")
L_MAP_KPA = LIVE_F.add("map_kpa", "f", "kPa", 0.0, 200.0, "manifold pressure of the last accepted frame (NaN: stale)")
L_RPM = LIVE_F.add("rpm", "f", "rpm", 0.0, 16383.75, "engine speed of the last accepted frame (NaN: stale)")
L_SPEED_KPH = LIVE_F.add("speed_kph", "f", "km/h", 0.0, 255.0, "vehicle speed (0: the idle monitor's vehicle stands)")
L_COOLANT_C = LIVE_F.add("coolant_c", "f", "C", -40.0, 215.0, "coolant temperature of the last good status frame")
L_IAC_PCT = LIVE_F.add("iac_pct", "f", "%", 0.0, 100.0, "IAC command of the last accepted frame (NaN: stale)")
NLF = LIVE_F.size

# integer values; the supervision counters in obd_service.SUPERVISION_FIELDS order, then the enable statistics
LIVE_I = Layout("live values (integer)")
I_ENGINE_RUNNING = LIVE_I.add("engine_running", "i32", "-", 0, 1, "engine running (status frame)")
I_HAVE_SUPERVISION = LIVE_I.add("have_supervision", "i32", "-", 0, 1, "1: the supervision counters below are valid")
I_HAVE_ENABLE = LIVE_I.add("have_enable", "i32", "-", 0, 1, "1: the enable statistics below are valid")
I_FRAMES_RX = LIVE_I.add("frames_rx", "i32", "frame", 0, csem.I32_MAX, "sensor frames received; " + _cnt)
I_FRAMES_REJECTED = LIVE_I.add("frames_rejected", "i32", "frame", 0, csem.I32_MAX,
                               "frames rejected (DLC, CRC, repeat, range); " + _cnt)
I_FRAME_GAPS = LIVE_I.add("frame_gaps", "i32", "-", 0, csem.I32_MAX, "timeouts + resyncs + late frames; " + _cnt)
I_ALARMS = LIVE_I.add("alarms", "i32", "-", 0, csem.I32_MAX, "detector alarms raised; " + _cnt)
_SUP = ("rx", "used", "wrong_dlc", "wrong_crc", "repeated", "out_of_range", "lost_frames", "late", "timeouts",
        "resyncs")  # fmt: skip
I_SUP0 = LIVE_I.size  # first of the supervision counters (DID FD03), in this order
for _name in _SUP:
    LIVE_I.add("sup_" + _name, "i32", "frame", 0, csem.I32_MAX, f"supervision counter {_name}; " + _cnt)
I_VALVE_TESTED = LIVE_I.add("valve_frames_tested", "i32", "frame", 0, csem.I32_MAX,
                            "valve test frames tested this cycle (DID FD04)")
I_VALVE_SUSPENDED = LIVE_I.add("valve_frames_suspended", "i32", "frame", 0, csem.I32_MAX,
                               "valve test frames suspended this cycle (DID FD04)")
NLI = LIVE_I.size
SUPERVISION_NAMES = _SUP


def make(dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Fresh live arrays: every float value not available (speed 0), every counter 0."""
    lf = np.full(NLF, np.nan, dtype=dtype)
    lf[L_SPEED_KPH] = 0.0
    li = np.zeros(NLI, dtype=np.int32)
    return lf, li
