"""Robustness harness: healthy frame streams, bad-frame mutators, and the checks the tests and the soak share.

Used by tests/e2e/test_robust_*.py (small, bounded runs) and by ``idlemon bench robustness`` (the soak,
simbench/bench_robustness.py). Nothing here is part of the monitor; it drives the monitor's own code paths:

- ``stream(row)``: the frames the simulator ECU sends for one operation cycle, from ``EcuCore`` (no bus):
  a list of ``(t_ms, frame_id, data)``, one 5 ms slot after the other (status every 100 ms, sensors and truth
  every 5 ms, then the ignition-off phase).
- ``Fuzzer``: mixes bad frames into such a stream. Each bad frame has a kind (``KINDS``) and the verdict the
  frame supervision must give it, so a run can check every frame, not only totals:
    dlc          EngineSensors cut or padded to DLC 0..7 (classic CAN)           -> wrong_dlc
    crc          one to three bytes changed, CRC not recomputed                  -> wrong_crc
    repeat       the previous sensor frame again (valid CRC, same counter)       -> repeated
    replay       an older sensor frame again (valid CRC, wrong counter)          -> used after loss / resync,
                                                                                    counted as lost / wrong sequence
    range        a sensor frame replaced by one with a range flag (saturated)   -> out_of_range
    implausible  a sensor frame replaced by valid-CRC, next-counter values outside the input check's range (MAP
                 up to 655 kPa, speed up to 8000 rpm, IAC up to 65 %)           -> used by supervision, rejected
                                                                                    by both detectors' input checks
    status_bad   EngineStatus with a wrong CRC or DLC                            -> counted, ignored
    status_rep   the previous EngineStatus again                                 -> harmless (same content)
    foreign      random standard IDs (not ours), random DLC 0..8 and bytes      -> other frames
    extended     extended IDs, including 0x100 / 0x200 as 29-bit IDs            -> other frames
    remote       remote frames, also on 0x100 / 0x200                           -> other frames
    error        error frames                                                   -> other frames
  ``range`` and ``implausible`` replace a genuine frame (the sender's counter still advances); every other
  kind is inserted between genuine frames.
- ``HostRunner``: a ``MonitorEcu`` (not started: no threads, no bus) fed ``can.Message`` objects through its
  real receive path (``on_message_received``) with bus-clock timestamps; ``verdict_of`` tells each frame's
  verdict. ``CoreRunner``: the same on ``MonitorCore`` directly (bytes and explicit ``now_ms``).
- ``false_dtcs(dtc_state)``, ``dtc_flags``: what counts as a false DTC (testFailed, pending, confirmed or
  failed-this-cycle set on a healthy run).
"""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass, field

import can
import numpy as np
from idlemon.firmware.core import dtc, model_fdi
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.core.monitor import FrameOut
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import EcuCore

KINDS = ("dlc", "crc", "repeat", "replay", "range", "implausible", "status_bad", "status_rep", "foreign",
         "extended", "remote", "error")  # fmt: skip
SENSOR_KINDS = ("dlc", "crc", "repeat", "replay", "range", "implausible")
HOST_ONLY_KINDS = ("foreign", "extended", "remote", "error")  # filtered by the host before the core
REPLACING = ("range", "implausible")
OUR_IDS = (F.SENSOR_ID, F.STATUS_ID, F.HARNESS_ID, F.TRUTH_ID, F.OBD_FUNCTIONAL_ID, F.OBD_REQUEST_ID,
           F.OBD_RESPONSE_ID)  # fmt: skip
EXPECTED_VERDICT = {
    "dlc": (SV.V_REJ_DLC,),
    "crc": (SV.V_REJ_CRC,),
    "repeat": (SV.V_REJ_REPEATED,),
    "replay": (SV.V_USE_LOST, SV.V_RESYNC),
    "range": (SV.V_REJ_RANGE,),
    "implausible": (SV.V_USE, SV.V_USE_LOST, SV.V_RESYNC),
}
FAULT_BITS = dtc.TF | dtc.TFTOC | dtc.PENDING | dtc.CONFIRMED


def row(seed: int = 0, duration: float = 20.0, cold: float = 0.3, valve_at: float | None = None,
        pressure_at: float | None = None, load_pulses=()) -> np.ndarray:  # fmt: skip
    return S.from_args(seed=seed, cold=cold, duration=duration, valve_fault_at=valve_at,
                       pressure_fault_at=pressure_at, load_pulses=list(load_pulses)).table[0]  # fmt: skip


@functools.lru_cache(maxsize=8)
def _stream_cached(key: tuple, first_cycle: int, off_time_s: float, truth: bool) -> tuple:
    core = EcuCore([np.array(key)], off_time_s=off_time_s, truth=truth, block=200, first_cycle=first_cycle)
    out = []
    t = 0
    while (slot := core.step()) is not None:
        for fid, data in slot:
            out.append((t, fid, data))
        t += F.SENSOR_PERIOD_MS
    return tuple(out)


def stream(r: np.ndarray, first_cycle: int = 1, off_time_s: float = 0.5, truth: bool = False) -> list:
    """The simulator ECU's frames of one operation cycle: [(t_ms, frame_id, data)], offline (EcuCore)."""
    return list(_stream_cached(tuple(float(x) for x in r), first_cycle, off_time_s, truth))


def ign_on_end_ms(frames_: list) -> int:
    """Time of the last sensor frame of a stream (the ignition-off phase follows)."""
    return max(t for t, fid, _ in frames_ if fid == F.SENSOR_ID)


# --- bad frames -------------------------------------------------------------------------------------------
@dataclass
class Frame:
    """One frame of a fuzzed stream. kind = "" for a genuine frame."""

    t_ms: int
    fid: int
    data: bytes
    kind: str = ""
    extended: bool = False
    remote: bool = False
    error: bool = False

    def message(self) -> can.Message:
        return can.Message(timestamp=self.t_ms / 1000.0, arbitration_id=self.fid, data=self.data,
                           is_extended_id=self.extended, is_remote_frame=self.remote,
                           is_error_frame=self.error, check=False)  # fmt: skip


def _bad_crc(rng: random.Random, fid: int, data: bytes) -> bytes:
    b = bytearray(data)
    while True:
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(8)] ^= rng.randint(1, 255)
        if b[0] != F.e2e_crc(fid, b):
            return bytes(b)


def _resign(fid: int, b: bytearray) -> bytes:
    b[0] = F.e2e_crc(fid, b)
    return bytes(b)


def _implausible(rng: random.Random, data: bytes) -> bytes:
    """Valid CRC, same counter, no range flag, values the input check refuses (DBC range or beyond)."""
    _, counter, _, m, s, i = F.unpack_sensors_raw(data)
    which = rng.randrange(3)
    if which == 0:
        m = rng.choice((rng.randint(10_001, 65535), rng.randint(0, 999)))  # > 100 kPa or < 10 kPa
    elif which == 1:
        s = rng.choice((rng.randint(8001, 32767), rng.randint(-32768, 1199)))  # > 2000 rpm or < 300 rpm
    else:
        i = rng.randint(15_001, 65535)  # > 15 %
    return F.pack_sensors_raw(counter, 0, m, s, i)


def _ranged(rng: random.Random, data: bytes) -> bytes:
    """The same frame as a sender that saturated a value: range flag(s) set, CRC valid, counter unchanged."""
    _, counter, _, m, s, i = F.unpack_sensors_raw(data)
    flags = rng.randint(1, 7)
    if flags & F.SENS_MAP_RANGE:
        m = rng.choice((F.MAP.raw_min, F.MAP.raw_max))
    if flags & F.SENS_SPEED_RANGE:
        s = rng.choice((F.SPEED.raw_min, F.SPEED.raw_max))
    if flags & F.SENS_IAC_RANGE:
        i = rng.choice((F.IAC.raw_min, F.IAC.raw_max))
    return F.pack_sensors_raw(counter, flags, m, s, i)


def _foreign_id(rng: random.Random) -> int:
    while True:
        fid = rng.randrange(0x800)
        if fid not in OUR_IDS:
            return fid


class Fuzzer:
    """Mixes bad frames into a genuine stream (see the module doc). rate = bad frames per genuine frame
    (inserted kinds; a replacing kind replaces instead). kinds: the kinds to draw from (uniformly)."""

    def __init__(self, seed: int, rate: float = 0.5, kinds=KINDS):
        self.rng = random.Random(seed)
        self.rate = rate
        self.kinds = tuple(kinds)
        self.tried: dict[str, int] = {k: 0 for k in KINDS}

    def mix(self, frames_: list, t_from_ms: int = 0, t_to_ms: int | None = None) -> list[Frame]:
        """Frames of the stream with bad ones mixed in where t_from_ms <= t < t_to_ms."""
        rng = self.rng
        out: list[Frame] = []
        # sensor frames with a valid CRC sent so far (genuine, replayed, ranged, implausible): what the
        # monitor's counter check has seen; a repeat repeats the last of them, a replay avoids the counters
        # that would make it (or the next genuine frame) a repeat
        self._sent: list[bytes] = []
        self._genuine: list[bytes] = []  # genuine sensor frames (what a replay replays)
        self._next_counter = -1  # counter of the next genuine sensor frame (unknown before the first)
        last_status: bytes | None = None
        for t, fid, data in frames_:
            active = t >= t_from_ms and (t_to_ms is None or t < t_to_ms)
            n_bad = 0
            if active:
                n_bad = int(self.rate) + (1 if rng.random() < self.rate - int(self.rate) else 0)
            if fid == F.SENSOR_ID:
                self._next_counter = data[1] & 0xF
            replaced = None
            for _ in range(n_bad):
                kind = rng.choice(self.kinds)
                if kind in REPLACING and replaced is not None:
                    continue
                f = self._bad(kind, t, fid, data, last_status)
                if f is None:
                    continue
                self.tried[kind] += 1
                if kind in REPLACING:
                    replaced = f  # sent in place of the genuine frame, after the inserted ones
                else:
                    out.append(f)
                    if kind in ("repeat", "replay"):
                        self._sent.append(f.data)
            final = replaced if replaced is not None else Frame(t, fid, data)
            out.append(final)
            if fid == F.SENSOR_ID:
                self._sent.append(final.data)
                self._genuine.append(data)
                if len(self._sent) > 64:
                    del self._sent[:32]
                if len(self._genuine) > 64:
                    del self._genuine[:32]
            elif fid == F.STATUS_ID:
                last_status = data
        return out

    def _bad(self, kind, t, fid, data, last_status) -> Frame | None:
        rng = self.rng
        sent = self._sent
        if kind in REPLACING:
            if fid != F.SENSOR_ID:
                return None
            return Frame(t, fid, _ranged(rng, data) if kind == "range" else _implausible(rng, data), kind)
        base = sent[-1] if sent else F.pack_sensors_raw(0, 0, 2246, 3200, 4935)
        if kind == "dlc":
            n = rng.randint(0, 7)
            return Frame(t, F.SENSOR_ID, base[:n] if rng.random() < 0.5 else bytes(rng.randbytes(n)), kind)
        if kind == "crc":
            return Frame(t, F.SENSOR_ID, _bad_crc(rng, F.SENSOR_ID, base), kind)
        if kind == "repeat":
            return Frame(t, F.SENSOR_ID, sent[-1], kind) if sent else None
        if kind == "replay":
            if len(sent) < 3:
                return None
            last = sent[-1][1] & 0xF
            avoid = {last, (last + 1) & 0xF}
            if fid == F.SENSOR_ID:  # the genuine frame of this slot follows: it must not look repeated
                avoid.add(self._next_counter)
            elif self._next_counter >= 0:
                avoid.add((self._next_counter + 1) & 0xF)
            cands = [h for h in self._genuine[:-1] if (h[1] & 0xF) not in avoid]
            return Frame(t, F.SENSOR_ID, rng.choice(cands), kind) if cands else None
        if kind == "status_bad":
            if last_status is None:
                return None
            if rng.random() < 0.5:
                return Frame(t, F.STATUS_ID, last_status[: rng.randint(0, 7)], kind)
            return Frame(t, F.STATUS_ID, _bad_crc(rng, F.STATUS_ID, last_status), kind)
        if kind == "status_rep":
            if last_status is None:
                return None
            return Frame(t, F.STATUS_ID, last_status, kind)
        if kind == "foreign":
            return Frame(t, _foreign_id(rng), rng.randbytes(rng.randint(0, 8)), kind)
        if kind == "extended":
            fid = rng.choice((F.SENSOR_ID, F.STATUS_ID, rng.randrange(1 << 29)))
            return Frame(t, fid, base if rng.random() < 0.5 else rng.randbytes(8), kind, extended=True)
        if kind == "remote":
            fid = rng.choice((F.SENSOR_ID, F.STATUS_ID, _foreign_id(rng)))
            return Frame(t, fid, b"", kind, remote=True)
        if kind == "error":
            return Frame(t, 0, b"", kind, error=True)
        raise ValueError(kind)


# --- runners ----------------------------------------------------------------------------------------------
@dataclass
class RunResult:
    """What one fuzzed run did: verdict mismatches, first alarm/DTC times, counters."""

    frames: int = 0
    genuine_sensor: int = 0
    mismatches: list = field(default_factory=list)  # (index, kind, verdict) of frames with an unexpected verdict
    first_valve_ms: int | None = None  # first sensor frame with the valve decision on
    first_pressure_ms: int | None = None
    crashes: int = 0
    supervision: dict = field(default_factory=dict)
    other_frames: int = 0
    status_bad: int = 0
    input_rejects: int = 0  # frames the model-based detector's input check refused
    dtcs: dict = field(default_factory=dict)


class HostRunner:
    """A MonitorEcu that is never started (no threads, no bus): frames go through its real receive path
    (``on_message_received``: host filter, dispatch, core, events, persistence) with bus-clock timestamps."""

    def __init__(self, nvm_path=None):
        from idlemon.firmware.host.monitor_ecu import MonitorEcu

        self.ecu = MonitorEcu(_NullBus(), clock="bus", serve_obd=False, nvm_path=nvm_path)
        self.ecu.timeline_limit = 0  # the timeline is for people; a soak does not keep it
        self.last_out = None
        core = self.ecu.core
        step = core.step

        def spy(frame_id, data, now_ms):  # instrumentation only: remember what the core said about a sensor frame
            ev = step(frame_id, data, now_ms)
            if frame_id == F.SENSOR_ID:
                self.last_out = FrameOut(core.out)
            return ev

        core.step = spy

    @property
    def core(self):
        return self.ecu.core

    def feed(self, fr: Frame):
        """Deliver one frame; the core's FrameOut when it was a sensor frame that reached the core, else None."""
        self.last_out = None
        self.ecu.on_message_received(fr.message())
        return self.last_out

    def tick(self, now_ms: int) -> None:
        """What the host's watchdog does during silence (bus clock)."""
        with self.ecu.lock:
            self.ecu._after(self.ecu.core.on_time(now_ms), now_ms)


class CoreRunner:
    """MonitorCore directly, with the host's frame filter (only standard data frames reach the core)."""

    def __init__(self, core=None):
        from idlemon.firmware.core.monitor import MonitorCore
        from idlemon.firmware.host import lda_cal

        self.core = core if core is not None else MonitorCore(lda_cal.load_array())
        self.other = 0

    def feed(self, fr: Frame):
        if fr.error or fr.remote or fr.extended:
            self.other += 1
            return None
        if fr.fid == F.SENSOR_ID:
            return self.core.on_sensor(fr.t_ms, fr.data)
        if fr.fid == F.STATUS_ID:
            self.core.on_status(fr.t_ms, fr.data)
        else:
            self.other += 1
        return None

    def tick(self, now_ms: int) -> None:
        self.core.on_time(now_ms)


def run(runner, frames_: list[Frame], watchdog_ms: int = 50) -> RunResult:
    """Feed a fuzzed stream; check every sensor frame's verdict against its kind; note the first decisions.

    Between two frames further apart than ``watchdog_ms`` the runner's watchdog tick is called every
    ``watchdog_ms`` (the host's timer), so silence is noticed as it would be on a bus."""
    res = RunResult()
    prev_t = None
    for idx, fr in enumerate(frames_):
        if prev_t is not None and fr.t_ms - prev_t > watchdog_ms:
            for t in range(prev_t + watchdog_ms, fr.t_ms, watchdog_ms):
                runner.tick(t)
        prev_t = fr.t_ms if prev_t is None else max(prev_t, fr.t_ms)
        res.frames += 1
        try:
            out = runner.feed(fr)
        except Exception as exc:  # a crash is a result, not the end of the soak
            res.crashes += 1
            res.mismatches.append((idx, fr.kind, f"exception {exc!r}"))
            continue
        if fr.fid != F.SENSOR_ID or fr.kind in HOST_ONLY_KINDS:
            if out is not None:
                res.mismatches.append((idx, fr.kind, "reached the core"))
            continue
        if out is None:
            res.mismatches.append((idx, fr.kind, "did not reach the core"))
            continue
        v = out.verdict
        if fr.kind == "":
            res.genuine_sensor += 1
            ok = v < SV.V_REJ_DLC
        else:
            ok = v in EXPECTED_VERDICT[fr.kind]
        if not ok:
            res.mismatches.append((idx, fr.kind or "genuine", SV.VERDICT_NAMES[v]))
        if out.model_bits & model_fdi.D_REJECTED:
            res.input_rejects += 1
        if out.valve and res.first_valve_ms is None:
            res.first_valve_ms = fr.t_ms
        if out.pressure and res.first_pressure_ms is None:
            res.first_pressure_ms = fr.t_ms
    core = runner.core
    res.supervision = SV.counters(core.sup)
    res.status_bad = core.n_status_bad
    res.other_frames = runner.ecu.frames_other if hasattr(runner, "ecu") else runner.other
    res.dtcs = dtc_flags(core.dtc)
    return res


def counter_problems(res: RunResult, tried: dict[str, int]) -> list[str]:
    """Where the supervision counters do not add up, or do not match what was injected."""
    c = res.supervision
    bad = []
    rejected = c["wrong_dlc"] + c["wrong_crc"] + c["repeated"] + c["out_of_range"]
    if c["rx"] != c["used"] + rejected:
        bad.append(f"rx {c['rx']} != used {c['used']} + rejected {rejected}")
    for kind, name in (("dlc", "wrong_dlc"), ("crc", "wrong_crc"), ("repeat", "repeated"), ("range", "out_of_range")):
        if c[name] != tried.get(kind, 0):
            bad.append(f"{name} {c[name]} != injected {tried.get(kind, 0)}")
    n_sensor_bad = sum(tried.get(k, 0) for k in SENSOR_KINDS)
    if c["rx"] != res.genuine_sensor + n_sensor_bad:
        bad.append(f"rx {c['rx']} != genuine {res.genuine_sensor} + bad {n_sensor_bad}")
    if c["used"] != res.genuine_sensor + tried.get("replay", 0) + tried.get("implausible", 0):
        bad.append(f"used {c['used']} != genuine + replayed + implausible")
    if tried.get("replay", 0) and c["lost_frames"] + c["wrong_sequence"] == 0:
        bad.append("replayed frames left no trace in lost_frames / wrong_sequence")
    if res.input_rejects != tried.get("implausible", 0):
        bad.append(f"input check rejected {res.input_rejects} != implausible {tried.get('implausible', 0)}")
    if res.status_bad != tried.get("status_bad", 0):
        bad.append(f"bad status frames {res.status_bad} != injected {tried.get('status_bad', 0)}")
    n_other = sum(tried.get(k, 0) for k in HOST_ONLY_KINDS)
    if res.other_frames != n_other:
        bad.append(f"other frames {res.other_frames} != injected {n_other}")
    return bad


class _NullBus:
    """Enough of a bus for a MonitorEcu that is never started."""

    def send(self, msg, timeout=None):
        pass

    def shutdown(self):
        pass


def false_dtcs(st: dtc.DtcState, codes=("P0106", "P0507", "P0506", "U0100")) -> list[str]:
    """The DTCs among ``codes`` with any of testFailed, failed this cycle, pending or confirmed set."""
    out = []
    for i in range(dtc.N_DTC):
        code = dtc.dtc_to_str(st.code(i))
        if code in codes and st.status(i) & FAULT_BITS:
            out.append(code)
    return out


def dtc_flags(st: dtc.DtcState) -> dict[str, int]:
    return {dtc.dtc_to_str(st.code(i)): st.status(i) for i in range(dtc.N_DTC)}


# --- OBD answers ------------------------------------------------------------------------------------------
_NRCS_UDS = (0x11, 0x13, 0x14, 0x22, 0x31)  # service 22 (ISO 14229-1) and unsupported services
_PID01_LEN = {0x00: 4, 0x20: 4, 0x40: 4, 0x01: 4, 0x41: 4, 0x05: 1, 0x0B: 1, 0x0C: 2, 0x0D: 1, 0x1C: 1, 0x30: 1,
              0x4C: 1}  # fmt: skip
_PID02_LEN = {0x00: 4, 0x20: 4, 0x40: 4, 0x02: 2, 0x05: 1, 0x0B: 1, 0x0C: 2, 0x0D: 1, 0x4C: 1}
_INFO_LEN = {0x02: 17, 0x04: 16, 0x06: 4, 0x0A: 20}
_DID_LEN = {0xFD00: lambda b: 16, 0xFD01: lambda b: 1 + 7 * b[0] if b else -1,
            0xFD02: lambda b: 1 + 14 * b[0] if b else -1, 0xFD03: lambda b: 40}  # record length from its start



def confirmed_state(cal=None) -> dtc.DtcState:
    """P0106, P0507 and U0100 confirmed (MIL on) over two failing operation cycles, the second still open."""
    st = dtc.init(cal if cal is not None else dtc.make_cal())
    for cycle in range(2):
        dtc.operation_cycle_start(st)
        for i, t in ((dtc.PRESSURE, 100), (dtc.PRESSURE, 120), (dtc.VALVE, 200), (dtc.LOST_COMM, 300),
                     (dtc.LOST_COMM, 1300)):  # fmt: skip
            dtc.report(st, i, True, 10_000 * cycle + t, 22.5, 800.0, 0.0, 4.9, 85.0)
        if cycle == 0:
            dtc.operation_cycle_end(st, True)
    return st


def random_dtc_state(seed: int, cal=None) -> dtc.DtcState:
    """A DTC memory after a random history (reports, cycle ends and starts, mode 06 results): the memories the
    OBD fuzzing runs its requests against."""
    rng = random.Random(seed)
    st = dtc.init(cal if cal is not None else dtc.make_cal())
    for t in range(rng.randint(0, 40)):
        k = rng.randrange(4)
        if k == 0:
            dtc.report(st, rng.randrange(3), rng.random() < 0.7, 1000 * t, 22.0, 800.0, 0.0, 4.9, 80.0)
        elif k == 1:
            dtc.operation_cycle_end(st, rng.random() < 0.5)
        elif k == 2:
            dtc.operation_cycle_start(st)
        else:
            dtc.set_monitor_result(st, 0xE1, 0x80, rng.uniform(-1e4, 1e4), 0.0, 10.0)
    return st

def j1979_problem(req: bytes, functional: bool, ans: bytes | None) -> str | None:
    """Why ``ans`` is not a valid answer to ``req`` (None = valid): a positive J1979 answer of the right
    layout, a negative answer 7F SID NRC (physical requests only, or 7F 04 22), or silence where allowed."""
    from idlemon.firmware.core import obd_service

    if ans is None:
        if not req or functional:
            return None
        if req[0] == 0x7F or (req[0] >= 0x40 and req[0] - 0x40 in obd_service.SERVICES):
            return None  # an answer is never answered
        if req[0] in (0x01, 0x02, 0x06, 0x09) and len(req) >= 2:
            return None  # J1979: a request for only unsupported PIDs / MIDs / InfoTypes is not answered
        return "physical request left unanswered"
    if not isinstance(ans, bytes) or not 1 <= len(ans) <= 4095:
        return f"answer of {type(ans).__name__} length {len(ans) if isinstance(ans, bytes) else '?'}"
    sid = req[0]
    if ans[0] == 0x7F:
        allowed = obd_service.NRCS_15031 if sid in obd_service.SERVICES and sid <= 0x0A else _NRCS_UDS
        if len(ans) != 3 or ans[1] != sid or ans[2] not in allowed:
            return f"malformed negative answer {ans.hex()}"
        if functional and ans[2] not in (0x13, 0x14, 0x22):
            return "negative answer to a functional request"
        if (ans[2] == 0x11) != (sid not in obd_service.SERVICES):
            return "NRC 11 iff the service is not supported"
        return None
    if ans[0] != sid + 0x40 or sid not in obd_service.SERVICES:
        return f"positive answer {ans[0]:02X} to service {sid:02X}"
    body = ans[1:]
    if sid == 0x01:
        pids, pos = [], 0
        while pos < len(body):
            n = _PID01_LEN.get(body[pos])
            if n is None:
                return f"41: unknown PID {body[pos]:02X}"
            pids.append(body[pos])
            pos += 1 + n
        if pos != len(body) or not pids or [p for p in req[1:] if p in pids] != pids:
            return f"41: bad layout {ans.hex()} for {req.hex()}"
    elif sid == 0x02:
        with_frame = len(req) != 2
        pos = 0
        while pos < len(body):
            n = _PID02_LEN.get(body[pos])
            if n is None:
                return f"42: unknown PID {body[pos]:02X}"
            pos += 1 + with_frame + n
        if pos != len(body) or not body:
            return f"42: bad layout {ans.hex()}"
    elif sid in (0x03, 0x07, 0x0A):
        if len(body) < 1 or len(body) != 1 + 2 * body[0]:
            return f"{ans[0]:02X}: count byte and length disagree"
    elif sid == 0x04:
        if body:
            return "44 carries data"
    elif sid == 0x06:
        if len(body) % 9 == 0 and body and all(body[i] == req[1] for i in range(0, len(body), 9)):
            return None  # test results of one MID
        pos = 0
        while pos < len(body):
            if body[pos] % 0x20 or body[pos] not in req[1:]:
                return f"46: unexpected MID {body[pos]:02X}"
            pos += 5
        if pos != len(body) or not body:
            return f"46: bad layout {ans.hex()}"
    elif sid == 0x09:
        if len(req) != 2 or body[:1] != req[1:2]:
            return "49: wrong InfoType"
        n = _INFO_LEN.get(req[1])
        if req[1] == 0x00:
            if len(body) != 5:
                return "49 00: bitmap length"
        elif n is None or len(body) != 2 + n or body[1] != 1:
            return f"49 {req[1]:02X}: bad layout"
    elif sid == 0x22:
        asked = [req[k : k + 2] for k in range(1, len(req) - 1, 2)]
        pos, seen = 0, []
        while pos < len(body):
            did = int.from_bytes(body[pos : pos + 2], "big") if len(body) >= pos + 2 else -1
            if did not in _DID_LEN:
                return f"62: unexpected DID in {ans.hex()}"
            seen.append(body[pos : pos + 2])
            n = _DID_LEN[did](body[pos + 2 :])
            if n < 0 or pos + 2 + n > len(body):
                return f"62: bad record length in {ans.hex()}"
            pos += 2 + n
        if not seen or [a for a in asked if a in seen] != seen:
            return f"62: bad layout {ans.hex()} for {req.hex()}"
    return None


def _uds_did_len(did: int, data: bytes, tests_per_mid: dict) -> int | None:
    """Length of one DID's data at the start of ``data`` (None: not a DID this ECU serves)."""
    hi, lo = did >> 8, did & 0xFF
    if hi == 0xF4:
        return _PID01_LEN.get(lo)
    if hi == 0xF6:
        return 4 if lo % 0x20 == 0 else (8 * tests_per_mid[lo] if lo in tests_per_mid else None)
    if hi == 0xF8:
        return {0x00: 4, **_INFO_LEN}.get(lo)
    if did == 0xFD00:
        return 16
    if did == 0xFD03:
        return 40
    if did in (0xFD01, 0xFD02) and data:
        return 1 + (7 if did == 0xFD01 else 14) * data[0]
    return None


_UDS_NRCS = {0x10: (0x12, 0x13), 0x14: (0x13, 0x22, 0x31), 0x19: (0x12, 0x13, 0x31), 0x22: (0x13, 0x14, 0x31),
             0x3E: (0x12, 0x13)}  # fmt: skip
_REPORT_LEN = {0x01: 3, 0x02: 3, 0x03: 2, 0x04: 6, 0x06: 6, 0x0A: 2, 0x42: 5, 0x55: 3}


def uds_problem(req: bytes, functional: bool, ans: bytes | None, tests_per_mid: dict | None = None) -> str | None:
    """Why ``ans`` is not a valid answer of the diagnostic dispatcher (J1979 and OBD on UDS, protocol "both")
    to ``req`` (None = valid): J1979 services as ``j1979_problem`` says; UDS services 10 14 19 22 3E a positive
    answer of the ISO 14229-1 layout, an allowed NRC (never 11/12/31 to a functional request), or silence
    for functional requests and suppressPosRsp sub-functions."""
    from idlemon.firmware.core import uds_service

    if tests_per_mid is None:
        cal = dtc.make_cal()
        tests_per_mid = {}
        for mid in cal.mon[:, 0]:
            tests_per_mid[int(mid)] = tests_per_mid.get(int(mid), 0) + 1
    if not req or req[0] not in uds_service.SERVICES:
        if req and req[0] >= 0x40 and req[0] - 0x40 in uds_service.SERVICES:
            return None if ans is None else "an answer was answered"
        return j1979_problem(req, functional, ans)
    sid = req[0]
    if ans is None:
        if functional or (sid in (0x10, 0x19, 0x3E) and len(req) >= 2 and req[1] & 0x80):
            return None
        return "physical request left unanswered"
    if ans[0] == 0x7F:
        if len(ans) != 3 or ans[1] != sid or ans[2] not in _UDS_NRCS[sid]:
            return f"malformed or unexpected negative answer {ans.hex()}"
        if functional and ans[2] in uds_service.FUNCTIONAL_SILENT_NRCS:
            return f"NRC {ans[2]:02X} to a functional request"
        return None
    if ans[0] != sid + 0x40:
        return f"positive answer {ans[0]:02X} to service {sid:02X}"
    if len(req) >= 2 and sid in (0x10, 0x19, 0x3E) and req[1] & 0x80:
        return "positive answer despite suppressPosRsp"
    if sid == 0x10:
        return None if len(req) == 2 and req[1] == 1 and len(ans) == 6 and ans[1] == 1 else f"50: {ans.hex()}"
    if sid == 0x3E:
        return None if req == b"\x3e\x00" and ans == b"\x7e\x00" else f"7E: {ans.hex()}"
    if sid == 0x14:
        ok = len(req) == 4 and int.from_bytes(req[1:], "big") in (0xFFFF33, 0xFFFFFF) and ans == b"\x54"
        return None if ok else f"54 to {req.hex()}"
    if sid == 0x19:
        rt = req[1] & 0x7F if len(req) > 1 else -1
        if len(req) != _REPORT_LEN.get(rt, -1) or ans[1:2] != bytes((rt,)):
            return f"59: report {ans[1:2].hex()} for {req.hex()}"
        n = len(ans)
        if rt == 0x01:
            ok = n == 6 and ans[2:4] == b"\xff\x04"
        elif rt in (0x02, 0x0A):
            recs = [ans[k : k + 4] for k in range(3, n, 4)]
            ok = (n - 3) % 4 == 0 and ans[2] == 0xFF and (rt == 0x0A or all(r[3] & req[2] for r in recs))
        elif rt == 0x03:
            ok = (n - 2) % 4 == 0 and all(ans[k + 3] == 0 for k in range(2, n, 4))
        elif rt == 0x04:
            ok = ans[2:5] == req[2:5] and (n == 6 or (n == 24 and ans[6:8] == b"\x00\x05"))
        elif rt == 0x06:
            recs = ans[6:]
            ok = ans[2:5] == req[2:5] and len(recs) % 2 == 0 and recs and all(
                recs[k] in (1, 2, 3, 4) and (req[5] in (0xFF, recs[k])) for k in range(0, len(recs), 2))
        elif rt == 0x42:
            ok = n >= 6 and (n - 6) % 5 == 0 and ans[2:6] == b"\x33\xff\xe0\x04" and req[2] == 0x33
        else:
            ok = n >= 5 and (n - 5) % 4 == 0 and ans[2:5] == b"\x33\xff\x04" and req[2] == 0x33
        return None if ok else f"59 {rt:02X}: bad layout {ans.hex()}"
    # 22: the DIDs of the answer, in request order, each with its data length
    asked = [int.from_bytes(req[k : k + 2], "big") for k in range(1, len(req) - 1, 2)]
    pos, got = 1, []
    while pos < len(ans):
        if pos + 2 > len(ans):
            return f"62: truncated {ans.hex()}"
        did = int.from_bytes(ans[pos : pos + 2], "big")
        n = _uds_did_len(did, ans[pos + 2 :], tests_per_mid)
        if n is None or pos + 2 + n > len(ans):
            return f"62: DID {did:04X} of unknown length in {ans.hex()}"
        got.append(did)
        pos += 2 + n
    it = iter(asked)
    if not got or len(req) % 2 == 0 or not all(d in it for d in got):
        return f"62: DIDs {[f'{d:04X}' for d in got]} for {req.hex()}"
    return None


# --- power loss: SIGKILL at random points ------------------------------------------------------------------
def _cycle_frames(seed: int, cycle_id: int) -> list[Frame]:
    """One faulty operation cycle (both faults) as the simulator sends it, with the given cycle number."""
    r = row(seed=seed, duration=7.0, cold=0.0, valve_at=3.0, pressure_at=5.0)
    return [Frame(t, fid, d) for t, fid, d in stream(r, first_cycle=cycle_id, off_time_s=0.2)]


def _kill_child(path: str, wfd: int, first_cycle: int, seed: int) -> None:
    """In the forked child: the monitor host (never started) on the NVM image, fed faulty cycles forever;
    after every completed write it reports 'generation confirmed-mask' on wfd."""
    import os

    runner = HostRunner(nvm_path=path)
    nvm = runner.ecu.nvm
    learn = getattr(runner.ecu, "learn_nvm", None)  # the detector's learned values, where the host keeps them
    learn_status = learn.load_status if learn is not None and learn.load_status is not None else -1
    os.write(wfd, f"load {nvm.load_status} {runner.core.dtc.generation} {learn_status}\n".encode())
    writes = nvm.writes
    cyc = first_cycle
    t_base = 0
    while True:
        for fr in _cycle_frames(seed, cyc & 0xFFFF):
            fr.t_ms += t_base
            runner.feed(fr)
            if nvm.writes != writes:
                writes = nvm.writes
                st = runner.core.dtc
                mask = sum(1 << i for i in range(dtc.N_DTC) if st.status(i) & dtc.CONFIRMED)
                os.write(wfd, f"ack {nvm.written_generation} {mask}\n".encode())
        t_base += 8000
        cyc += 1


def kill_soak(path, kills: int, seed: int = 0, max_delay_s: float = 0.25) -> dict:
    """SIGKILL a monitor that keeps storing DTCs at random points, ``kills`` times, restarting it on the image
    each time. POSIX only (fork). Call it in a process without threads (see ``python -m ...robustness``).

    After each kill: the image must load (IMG_OK once anything was written), its generation must be at least
    the last acknowledged write's, and every DTC acknowledged as confirmed must still be confirmed."""
    import os
    import select
    import signal
    import time

    rng = random.Random(seed)
    cal = dtc.make_cal()
    path = str(path)
    _cycle_frames(seed, 1)  # compile / cache before the first fork
    HostRunner()
    last_gen, last_mask = -1, 0
    out = {"kills": 0, "acked_writes": 0, "lost_dtcs": 0, "bad_images": 0, "crashes": 0, "hangs": 0,
           "load_statuses": {}, "learned_load_statuses": {}, "problems": []}  # fmt: skip
    for k in range(kills):
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # child
            os.close(r)
            try:
                _kill_child(path, w, 1 + 1000 * k, seed)
            finally:
                os._exit(3)
        os.close(w)
        chunks = []  # the random window opens once the child has loaded its image, whatever the machine's speed
        while b"\n" not in b"".join(chunks) and select.select([r], [], [], 60.0)[0]:
            b = os.read(r, 65536)
            if not b:
                break
            chunks.append(b)
        if b"\n" not in b"".join(chunks):
            out["hangs"] += 1
            out["problems"].append(f"kill {k}: the monitor did not load its image within 60 s")
        time.sleep(rng.uniform(0.0, max_delay_s))
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        while True:
            b = os.read(r, 65536)
            if not b:
                break
            chunks.append(b)
        os.close(r)
        lines = b"".join(chunks).decode(errors="replace").split("\n")[:-1]  # a cut last line is not acked
        out["kills"] += 1
        if not (os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL):
            out["crashes"] += 1
            out["problems"].append(f"kill {k}: child ended by itself ({status})")
        for line in lines:
            parts = line.split()
            if parts[:1] == ["load"] and len(parts) == 4:
                name = dtc.IMG_STATUS_NAMES[int(parts[1])]
                out["load_statuses"][name] = out["load_statuses"].get(name, 0) + 1
                if int(parts[3]) >= 0:
                    from idlemon.firmware.core import learned_image

                    lname = learned_image.IMG_STATUS_NAMES[int(parts[3])]
                    out["learned_load_statuses"][lname] = out["learned_load_statuses"].get(lname, 0) + 1
                if last_gen >= 0 and int(parts[1]) != dtc.IMG_OK:
                    out["bad_images"] += 1
                    out["problems"].append(f"kill {k}: start found the image {name}")
            elif parts[:1] == ["ack"] and len(parts) == 3:
                out["acked_writes"] += 1
                last_gen, last_mask = int(parts[1]), int(parts[2])
        if last_gen < 0:
            continue
        try:
            data = open(path, "rb").read()
        except OSError as exc:
            out["bad_images"] += 1
            out["problems"].append(f"kill {k}: {exc}")
            continue
        st, img = dtc.from_image(data, cal)
        if img != dtc.IMG_OK:
            out["bad_images"] += 1
            out["lost_dtcs"] += bin(last_mask).count("1")
            out["problems"].append(f"kill {k}: image {dtc.IMG_STATUS_NAMES[img]}")
            continue
        mask = sum(1 << i for i in range(dtc.N_DTC) if st.status(i) & dtc.CONFIRMED)
        if st.generation < last_gen or mask & last_mask != last_mask:
            out["lost_dtcs"] += bin(last_mask & ~mask).count("1")
            out["problems"].append(f"kill {k}: generation {st.generation} < {last_gen} or mask {mask} < {last_mask}")
    out["last_confirmed_mask"] = last_mask
    return out


def _main(argv=None) -> int:
    import argparse
    import json

    p = argparse.ArgumentParser(prog="python -m idlemon.simbench.robustness")
    sub = p.add_subparsers(dest="cmd", required=True)
    k = sub.add_parser("kills", help="SIGKILL soak of the monitor's DTC persistence (prints JSON)")
    k.add_argument("path")
    k.add_argument("--kills", type=int, default=20)
    k.add_argument("--seed", type=int, default=0)
    k.add_argument("--max-delay", type=float, default=0.25)
    a = p.parse_args(argv)
    print(json.dumps(kill_soak(a.path, a.kills, a.seed, a.max_delay)))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())


# --- flood: foreign traffic at the highest rate the virtual bus takes -------------------------------------
def _flood_frame(rng: random.Random) -> can.Message:
    k = rng.randrange(4)
    if k == 0:
        return can.Message(arbitration_id=rng.randrange(1 << 29), data=rng.randbytes(rng.randint(0, 8)),
                           is_extended_id=True)  # fmt: skip
    if k == 1:
        return can.Message(arbitration_id=_foreign_id(rng), is_remote_frame=True, is_extended_id=False, dlc=8)
    if k == 2:
        return can.Message(is_error_frame=True, is_extended_id=False)
    return can.Message(arbitration_id=_foreign_id(rng), data=rng.randbytes(rng.randint(0, 8)), is_extended_id=False)


def flood_run(r: np.ndarray, *, flooders: int = 2, monitor_queue: int = 0, seed: int = 0, stalls: bool = False,
              timeout_s: float = 120.0) -> dict:  # fmt: skip
    """The simulator ECU (fast) and the monitor ECU on one virtual channel while ``flooders`` threads send foreign
    frames (unknown/extended IDs, remote and error frames) as fast as the bus takes them, until the ECU is done.

    The ECU's frames keep their simulated timestamps (``preserve_timestamps``) and the monitor runs on the bus
    clock, so lost frames show as gaps. ``monitor_queue`` > 0 bounds the monitor's receive queue (a controller's
    FIFO): a full queue makes the sender's frame fail (counted by the sender). ``stalls``: the monitor is held
    busy (its lock taken) 20 ms of every 100 ms while the ECU sends, so a bounded queue surely overflows whatever
    the machine's speed (a slow NVM write would do the same). Returns the counts; the key figure
    is ``uncounted_lost_frames`` = sensor frames the ECU tried to send that the monitor neither received nor
    counted as missing (from its counter and gap checks)."""
    import threading
    import time
    import uuid

    from idlemon.firmware.host.monitor_ecu import MonitorEcu
    from idlemon.simbench.ecu import SimulatorEcu

    ch = f"flood-{uuid.uuid4().hex[:8]}"
    ecu_bus = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
    mon_bus = can.Bus(interface="virtual", channel=ch, rx_queue_size=monitor_queue)
    fl_buses = [can.Bus(interface="virtual", channel=ch) for _ in range(flooders)]
    tap = can.Bus(interface="virtual", channel=ch)  # sees every frame anyone tried to send
    stop = threading.Event()
    fl_sent = [0] * flooders
    fl_failed = [0] * flooders

    def flood(i: int) -> None:
        rng = random.Random(seed * 100 + i)
        msgs = [_flood_frame(rng) for _ in range(512)]
        bus = fl_buses[i]
        n = 0
        while not stop.is_set():
            try:
                bus.send(msgs[n & 511], timeout=0)
                fl_sent[i] += 1
            except can.CanOperationError:
                fl_failed[i] += 1
            n += 1
            if n & 63 == 0:
                while bus.recv(timeout=0) is not None:  # nobody reads this bus: keep its own queue empty
                    pass

    # No wall-clock watchdog: the ECU runs faster than real time, so a pause of the sender thread (a loaded
    # machine deschedules it for more than the 20 ms sensor timeout while the monitor drains its queue) is not a
    # bus silence; a watchdog would take it for one, freeze the detectors and shift the alarms it compares.
    mon = MonitorEcu(mon_bus, clock="bus", serve_obd=True, tick_s=None)
    mon.timeline_limit = 10_000

    def stall() -> None:
        while not stop.is_set():
            with mon.lock:
                time.sleep(0.02)
            time.sleep(0.08)

    rx_first, rx_last = [float("inf")], [-1.0]
    receive = mon.on_message_received

    def spy(msg):  # instrumentation: the first and newest sensor frames that reached the monitor
        if msg.arbitration_id == F.SENSOR_ID and not msg.is_extended_id and not msg.is_remote_frame:
            rx_first[0] = min(rx_first[0], msg.timestamp)
            rx_last[0] = max(rx_last[0], msg.timestamp)
        receive(msg)

    mon.on_message_received = spy
    threads = [threading.Thread(target=flood, args=(i,), name=f"flood-{i}", daemon=True) for i in range(flooders)]
    if stalls:
        threads.append(threading.Thread(target=stall, name="flood-stall", daemon=True))
    ecu = SimulatorEcu(ecu_bus, [r], realtime=False, truth=False, off_time_s=0.5,
                       send_timeout_s=0.0 if monitor_queue else 1.0)  # fmt: skip
    t0 = time.monotonic()
    try:
        mon.start()
        for th in threads:
            th.start()
        counters = ecu.run()
        stop.set()
        for th in threads:
            th.join(5)
        attempts = counters.sent.get(F.SENSOR_ID, 0) + counters.send_errors.get(F.SENSOR_ID, 0)
        deadline = time.monotonic() + timeout_s
        n_rx = -1
        while time.monotonic() < deadline:  # until the monitor has drained its queue
            time.sleep(0.05)
            now_rx = int(mon.core.sup[SV.S_N_RX])
            if now_rx == n_rx and mon_bus.queue.empty():
                break
            n_rx = now_rx
        wall = time.monotonic() - t0
        sent_ts = []  # every sensor frame the ECU tried to send (the tap's queue is unbounded)
        while (m := tap.recv(timeout=0)) is not None:
            if m.arbitration_id == F.SENSOR_ID and not (m.is_extended_id or m.is_remote_frame or m.is_error_frame):
                sent_ts.append(m.timestamp)
        st = mon.status()
        tick = int(mon.core.sup[SV.S_TICK])
        events = list(mon.events)
    finally:
        stop.set()
        mon.stop()
        for b in (ecu_bus, mon_bus, tap, *fl_buses):
            b.shutdown()
    sup = st["supervision"]
    # frames lost before the first / after the last one the monitor received: no receiver can see these from the
    # sensor stream (nothing before or after them to compare with); the sender counts them. Reported apart.
    trailing = sum(1 for t in sent_ts if t > rx_last[0])
    leading = sum(1 for t in sent_ts if t < rx_first[0])
    counted_missing = tick + 1 - sup["used"] - sup["out_of_range"] if sup["rx"] else 0
    first = {}
    for t, text in events:
        for key in ("model-based valve alarm raised", "model-based pressure alarm raised"):
            if text == key and key not in first:
                first[key] = round(t * 1000)
    return {
        "wall_s": wall,
        "flood_frames": sum(fl_sent),
        "flood_failed": sum(fl_failed),
        "flood_frames_per_s": sum(fl_sent) / max(wall, 1e-9),
        "sensor_attempts": attempts,
        "sensor_send_errors": counters.send_errors.get(F.SENSOR_ID, 0),
        "sensor_received": sup["rx"],
        "sensor_missing": attempts - sup["rx"],
        "counted_missing": counted_missing,
        "lost_frames_counter": sup["lost_frames"],
        "lost_before_first_received": leading,
        "lost_after_last_received": trailing,
        "tap_sensor_frames": len(sent_ts),
        "uncounted_lost_frames": max(0, attempts - sup["rx"] - counted_missing - trailing - leading),
        "supervision": sup,
        "other_frames": st["other_frames"],
        "host_errors": st["host_errors"],
        "dtcs": st["dtcs"],
        "first_valve_ms": first.get("model-based valve alarm raised"),
        "first_pressure_ms": first.get("model-based pressure alarm raised"),
    }
