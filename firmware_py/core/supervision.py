"""Frame supervision of the sensor stream: length, checksum, counter, range and timing, portable.

The host decodes a frame (firmware_py/core/frames.py gives its E2E status, counter and range flags) and asks
`step_frame` what to do with it; it calls `step_time` periodically (every received frame of any kind and on a
timer) so that silence is noticed even when nothing arrives. Time is an argument (`now_ms`), so the same logic
runs on bus timestamps (real time) and on a simulated clock (fast-forwarded runs).

A verdict per sensor frame:
  V_USE       use the values; `st[S_TICK]` is the frame's sample tick for the detectors
  V_USE_LOST  use them; 1..2 frames were lost before it (counted; the tick jumps, the detectors see the gap)
  V_RESYNC    use them, but re-initialise the detectors first: the stream came back after a timeout or a
              counter jump too long to bridge, so no detector memory may reach across the gap
  V_REJ_DLC, V_REJ_CRC, V_REJ_REPEATED, V_REJ_RANGE   reject (counted by reason); nothing downstream sees it
Silence longer than `lost_ms` while the ignition is on sets `S_TIMED_OUT` (the host reports U0100 failing and
freezes the detectors) until a good frame arrives. With the ignition off, silence is expected and not a fault.

State (``STATE``, NS entries) and integer calibration (``CALIB``, NC entries) are ``layout.Layout`` declarations:
name, C type, unit, range each (docs/porting.md prints them). The arrays are int64 in Python; every value stays in
its declared 32-bit range: the clock is a wrapping 32-bit ms counter compared wrap-safe (``csem.elapsed_ms``), the
counters and the tick saturate at 2**31 - 1. A clock that goes backwards gives a negative gap: no lost frames, no
late count, no tick advance beyond the counter step. Never raises.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.layout import Layout

# verdicts
V_USE, V_USE_LOST, V_RESYNC, V_REJ_DLC, V_REJ_CRC, V_REJ_REPEATED, V_REJ_RANGE = range(7)
VERDICT_NAMES = ("use", "use_after_loss", "resync", "wrong_dlc", "wrong_crc", "repeated", "out_of_range")

# state layout (declared once: docs/porting.md prints it; offsets are the declaration order)
STATE = Layout("supervision state")
_cnt = "event count, saturating at 2**31 - 1"
S_LAST_COUNTER = STATE.add("last_counter", "i32", "-", -1, 15, "rolling counter of the last frame (-1 = none yet)")
S_LAST_RX_MS = STATE.add("last_rx_ms", "u32", "ms", 0, csem.U32_MASK, "time of the last frame (32-bit clock)")
S_TICK = STATE.add(
    "tick",
    "i32",
    "frame",
    0,
    csem.I32_MAX,
    "detectors' sample tick since power-up, saturating (2**31 frames = 124 days at 200 /s)",
)
S_TIMED_OUT = STATE.add("timed_out", "i32", "-", 0, 1, "1 while the stream is lost (U0100 failing)")
S_IGNITION = STATE.add("ignition", "i32", "-", 0, 1, "ignition state from the status frame")
S_N_RX = STATE.add("n_rx", "i32", "frame", 0, csem.I32_MAX, "sensor frames received; " + _cnt)
S_N_USED = STATE.add("n_used", "i32", "frame", 0, csem.I32_MAX, "frames used; " + _cnt)
S_N_DLC = STATE.add("n_dlc", "i32", "frame", 0, csem.I32_MAX, "rejected: wrong DLC; " + _cnt)
S_N_CRC = STATE.add("n_crc", "i32", "frame", 0, csem.I32_MAX, "rejected: wrong CRC; " + _cnt)
S_N_REPEATED = STATE.add("n_repeated", "i32", "frame", 0, csem.I32_MAX, "rejected: counter repeated; " + _cnt)
S_N_RANGE = STATE.add("n_range", "i32", "frame", 0, csem.I32_MAX, "rejected: value saturated by the sender; " + _cnt)
S_N_LOST = STATE.add("n_lost", "i32", "frame", 0, csem.I32_MAX, "frames lost (counter steps); " + _cnt)
S_N_WRONG_SEQ = STATE.add("n_wrong_seq", "i32", "frame", 0, csem.I32_MAX, "counter jumps too long; " + _cnt)
S_N_LATE = STATE.add("n_late", "i32", "frame", 0, csem.I32_MAX, "frames after a late gap; " + _cnt)
S_N_TIMEOUTS = STATE.add("n_timeouts", "i32", "event", 0, csem.I32_MAX, "silences; " + _cnt)
S_N_RESYNC = STATE.add("n_resync", "i32", "event", 0, csem.I32_MAX, "detector resynchronisations; " + _cnt)
S_MAX_GAP_MS = STATE.add("max_gap_ms", "i32", "ms", 0, csem.I32_MAX, "longest gap between used frames")
NS = STATE.size
COUNTER_NAMES = ("rx", "used", "wrong_dlc", "wrong_crc", "repeated", "out_of_range", "lost_frames",
                 "wrong_sequence", "late", "timeouts", "resyncs", "max_gap_ms")  # fmt: skip
_COUNTER_SLOTS = (S_N_RX, S_N_USED, S_N_DLC, S_N_CRC, S_N_REPEATED, S_N_RANGE, S_N_LOST, S_N_WRONG_SEQ,
                  S_N_LATE, S_N_TIMEOUTS, S_N_RESYNC, S_MAX_GAP_MS)  # fmt: skip

# calibration layout (integers; from the "frames" section of the calibration table)
CALIB = Layout("supervision calibration")
C_PERIOD_MS = CALIB.add("period_ms", "i32", "ms", 1, 1000, "sensor frame period (sensor_period_ms)")
C_LATE_MS = CALIB.add("late_ms", "i32", "ms", 1, 60000, "gap counted as late (sensor_timeout_ms)")
C_LOST_MS = CALIB.add("lost_ms", "i32", "ms", 1, 600000, "silence that loses the stream (sensor_lost_ms)")
C_MAX_DELTA = CALIB.add("max_delta", "i32", "frame", 1, 14, "largest counter step bridged (e2e_max_delta_counter)")
C_MODULO = CALIB.add("modulo", "i32", "-", 2, 256, "rolling counter modulo (e2e_counter_modulo)")
NC = CALIB.size
_CAL_SOURCE = (("sensor_period_ms", C_PERIOD_MS), ("sensor_timeout_ms", C_LATE_MS), ("sensor_lost_ms", C_LOST_MS),
               ("e2e_max_delta_counter", C_MAX_DELTA), ("e2e_counter_modulo", C_MODULO))  # fmt: skip

# E2E statuses of frames.py (kept numeric here so the core does not import the host codec)
E2E_OK, E2E_WRONG_DLC, E2E_WRONG_CRC = 0, 1, 2


def make_cal() -> np.ndarray:
    """The integer calibration array (CALIB layout); ConfigError naming the entry when a value is outside its range."""
    cal = np.empty(NC, dtype=np.int64)
    for name, i in _CAL_SOURCE:
        v = CAL.value("frames", name)
        e = CALIB.entries[i]
        if int(v) != v or not e.lo <= v <= e.hi:
            raise ConfigError(f"frames.{name}", f"{v!r} must be an integer in [{e.lo}, {e.hi}]")
        cal[i] = int(v)
    return cal


def init() -> np.ndarray:
    st = np.zeros(NS, dtype=np.int64)
    reset(st)
    return st


@nb.njit(cache=True)
def reset(st):
    """Forget the stream (power-up): counters to zero, no previous frame, ignition assumed on."""
    st[:] = 0
    st[S_LAST_COUNTER] = -1
    st[S_IGNITION] = 1


@nb.njit(cache=True, inline="always")
def _inc(st, i, n):
    st[i] = csem.sat_add(st[i], n)


@nb.njit(cache=True)
def step_frame(st, cal, now_ms, e2e_status, counter, range_flags):
    """The verdict on one received sensor frame (see the module docstring)."""
    _inc(st, S_N_RX, 1)
    if e2e_status == E2E_WRONG_DLC:
        _inc(st, S_N_DLC, 1)
        return V_REJ_DLC
    if e2e_status != E2E_OK:
        _inc(st, S_N_CRC, 1)
        return V_REJ_CRC
    last = st[S_LAST_COUNTER]
    now = csem.u32(now_ms)
    # "no previous frame" is S_LAST_COUNTER < 0. The clock is 32-bit and wraps: gaps are wrap-safe differences
    # (negative = the clock went backwards); divisions below only see gap_pos >= 0.
    gap_ms = csem.elapsed_ms(now, st[S_LAST_RX_MS]) if last >= 0 else 0
    gap_pos = gap_ms if gap_ms > 0 else 0
    if last >= 0:
        delta = csem.mod_nonneg(counter - last, cal[C_MODULO])
        if delta == 0:
            _inc(st, S_N_REPEATED, 1)
            return V_REJ_REPEATED
        if gap_pos > 0:
            # The 4-bit counter wraps every 16 frames. When the gap is at least one whole wrap longer than the
            # counter step, the wraps are lost frames too (periods rounded, wraps floored: jitter never adds
            # one; the sim clock's 5 ms per frame never triggers this): 17 lost frames are not "1 lost" and 16
            # are not "in sequence". A sender that stalls >= 80 ms and then goes on in sequence is counted as
            # 16 lost frames per wrap (the monitor cannot tell the two apart; the detectors resynchronise).
            # A same-counter frame stays "repeated" whatever the gap: a replay is never taken for new data.
            periods = (gap_pos + cal[C_PERIOD_MS] // 2) // cal[C_PERIOD_MS]
            if periods - delta >= cal[C_MODULO]:
                delta += (periods - delta) // cal[C_MODULO] * cal[C_MODULO]
    else:
        delta = 1
    if range_flags != 0:
        # the sender saturated a value: the counter still advances, the values are not usable
        st[S_LAST_COUNTER] = counter
        st[S_LAST_RX_MS] = now
        _inc(st, S_TICK, delta)
        if delta > 1:
            _inc(st, S_N_LOST, delta - 1)  # frames lost before this one are lost all the same
        _inc(st, S_N_RANGE, 1)
        return V_REJ_RANGE
    if gap_ms > st[S_MAX_GAP_MS]:
        st[S_MAX_GAP_MS] = gap_ms
    if gap_ms > cal[C_LATE_MS]:
        _inc(st, S_N_LATE, 1)
    verdict = V_USE
    if st[S_TIMED_OUT] != 0 or last < 0:
        verdict = V_RESYNC if st[S_TIMED_OUT] != 0 else V_USE
        st[S_TIMED_OUT] = 0
        # the tick follows the clock across the gap: no detector may pretend frames were consecutive
        _inc(st, S_TICK, max(1, gap_pos // cal[C_PERIOD_MS]) if last >= 0 else 0)
    elif delta == 1:
        _inc(st, S_TICK, 1)
    elif delta <= cal[C_MAX_DELTA]:
        _inc(st, S_N_LOST, delta - 1)
        _inc(st, S_TICK, delta)
        verdict = V_USE_LOST
    else:
        _inc(st, S_N_WRONG_SEQ, 1)
        _inc(st, S_N_LOST, delta - 1)
        _inc(st, S_TICK, max(delta, gap_pos // cal[C_PERIOD_MS]))
        verdict = V_RESYNC
    if verdict == V_RESYNC:
        _inc(st, S_N_RESYNC, 1)
    st[S_LAST_COUNTER] = counter
    st[S_LAST_RX_MS] = now
    _inc(st, S_N_USED, 1)
    return verdict


@nb.njit(cache=True)
def step_time(st, cal, now_ms):
    """Notice silence; returns 1 while the stream is timed out (U0100 failing), else 0."""
    if st[S_IGNITION] == 0 or st[S_LAST_COUNTER] < 0:
        return 0
    if st[S_TIMED_OUT] == 0 and csem.elapsed_ms(csem.u32(now_ms), st[S_LAST_RX_MS]) > cal[C_LOST_MS]:
        st[S_TIMED_OUT] = 1
        _inc(st, S_N_TIMEOUTS, 1)
    return st[S_TIMED_OUT]


@nb.njit(cache=True)
def set_ignition(st, on, now_ms):
    """Ignition from the status frame. Switching on restarts the stream's timing without counting a gap."""
    if on and st[S_IGNITION] == 0:
        st[S_LAST_COUNTER] = -1
        st[S_LAST_RX_MS] = 0
        st[S_TIMED_OUT] = 0
    st[S_IGNITION] = 1 if on else 0


TELEMETRY = ("rx", "used", "rejected", "lost_frames", "late", "timeouts", "resyncs")


@nb.njit(cache=True)
def telemetry(out, i0, st):
    """Write len(TELEMETRY) counters into out[i0:]: frames received, used, rejected (DLC, CRC, repeated, range),
    lost, late, timeouts, re-synchronisations."""
    out[i0] = st[S_N_RX]
    out[i0 + 1] = st[S_N_USED]
    out[i0 + 2] = st[S_N_DLC] + st[S_N_CRC] + st[S_N_REPEATED] + st[S_N_RANGE]
    out[i0 + 3] = st[S_N_LOST]
    out[i0 + 4] = st[S_N_LATE]
    out[i0 + 5] = st[S_N_TIMEOUTS]
    out[i0 + 6] = st[S_N_RESYNC]
    return 0


def received(st: np.ndarray) -> int:
    """Sensor frames received so far (host side)."""
    return int(st[S_N_RX])


def started(st: np.ndarray) -> bool:
    """Whether a sensor frame has been accepted yet (before it, silence is not a timeout)."""
    return bool(st[S_LAST_COUNTER] >= 0)


def timeout_ms(cal: np.ndarray) -> int:
    """The silence after which the stream counts as lost, in ms (calibration)."""
    return int(cal[C_LOST_MS])


def counters(st: np.ndarray) -> dict[str, int]:
    """The supervision counters by name (host side: for the tester, the recording, the logs)."""
    out = {name: int(st[i]) for name, i in zip(COUNTER_NAMES, _COUNTER_SLOTS, strict=True)}
    out["timed_out"] = int(st[S_TIMED_OUT])
    return out
