"""The simulator ECU: the plant's samples as DBC frames, operation cycles, the harness frame.

Two layers (architecture.md):

``EcuCore``  -- no I/O, no clock. The frame schedule of the engine ECU in 5 ms slots: for each operation
  cycle, an ignition-on phase (one plant sample per slot: EngineSensors + SimTruth every slot, EngineStatus
  every 20th slot) and an ignition-off phase (EngineStatus only, ignition off). ``step()`` returns the frames
  of the next slot; ``harness(data)`` applies a HarnessCommand frame. simbench/canlog.py drives it offline.
``SimulatorEcu`` -- the host: sends the core's frames on a python-can bus, paced against ``time.monotonic``
  (realtime: deadlines ``t0 + slot * 5 ms``, so no drift accumulates) or as fast as the bus takes them (fast);
  receives harness frames; counts everything that goes wrong (send errors / full buffers, saturated values,
  bad harness frames, late slots) in ``counters``. Runs in the caller's thread (``run``) or its own
  (``start`` / ``stop`` / ``join``); an exception ends the run but is kept in ``error`` and re-raised by
  ``join`` / ``stop``: it never dies silently.

Coolant temperature (not part of the plant): T = 90 - 70 z (1 - w(t)) degC with w = min(t / 60 s, 1), i.e. a
cold start (z = 1) warms linearly from 20 degC to 90 degC over the plant's 60 s warm-up, a warm start (z = 0)
stays at 90 degC. Each cycle starts from its own row's z; while the ignition is off the last value is held.

Harness state (see the DBC comments of HarnessCommand): a forced fault state and the extra load last across
operation cycles until released; each new cycle's plant is built with them from t = 0.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can
import numpy as np
from idlemon.firmware.core import frames as F
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError

_log = logging.getLogger(__name__)

SLOT_S = F.SENSOR_PERIOD_MS / 1000.0  # 5 ms, one plant sample
STATUS_EVERY = F.STATUS_PERIOD_MS // F.SENSOR_PERIOD_MS  # 20 slots
assert abs(SLOT_S - P.TS) < 1e-12, "the sensor frame period must equal the plant's sample time"

COOLANT_WARM_C = 90.0
COOLANT_AMBIENT_C = 20.0
MAX_EVENTS = 1000  # events kept in Counters.events (the counters themselves never stop counting)


@dataclass
class Counters:
    """What the ECU did and what went wrong; every field counts from the start of the run."""

    slots: int = 0  # 5 ms slots processed
    samples: int = 0  # plant samples sent (ignition-on slots)
    cycles_started: int = 0
    cycles_done: int = 0  # ignition-off phases completed
    stalls: int = 0  # operation cycles in which the engine stalled
    sent: dict = field(default_factory=dict)  # frame ID -> frames sent
    send_errors: dict = field(default_factory=dict)  # frame ID -> frames not sent (buffer full, bus error)
    range_events: dict = field(default_factory=dict)  # signal -> frames sent saturated (range flag set)
    harness_ok: int = 0  # harness frames applied
    harness_bad_crc: int = 0
    harness_bad_dlc: int = 0
    harness_bad_cmd: int = 0  # reserved command values (ignored)
    harness_counter_errors: int = 0  # repeated / skipped / out-of-sequence harness counters
    late_slots: int = 0  # realtime: slots sent more than one period after their deadline
    resyncs: int = 0  # realtime: schedule restarted after falling > resync_s behind
    events: list = field(default_factory=list)  # (slot, text) of notable events, first MAX_EVENTS

    @property
    def frames_sent(self) -> int:
        return sum(self.sent.values())

    @property
    def frames_failed(self) -> int:
        return sum(self.send_errors.values())

    def event(self, slot: int, text: str) -> None:
        if len(self.events) < MAX_EVENTS:
            self.events.append((slot, text))

    def as_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "events"}
        d["sent"] = {f"0x{k:03X}": v for k, v in self.sent.items()}
        d["send_errors"] = {f"0x{k:03X}": v for k, v in self.send_errors.items()}
        d["events"] = [f"{s * SLOT_S:.3f}s {t}" for s, t in self.events]
        return d


def _bump(d: dict, key, n: int = 1) -> int:
    d[key] = d.get(key, 0) + n
    return d[key]


def _worth_telling(n: int) -> bool:
    """Repeated events are told the 1st, 10th, 100th, ... time and then every 1000th (all are counted)."""
    return n in (1, 10, 100) or n % 1000 == 0


def coolant_c(z: float, t: float) -> float:
    """Simulated coolant temperature, degC, at time t since ignition on for cold-start level z."""
    w = min(t / P.WARMUP_S, 1.0)
    return COOLANT_WARM_C - (COOLANT_WARM_C - COOLANT_AMBIENT_C) * z * (1.0 - w)


class EcuCore:
    """The engine ECU's frame schedule over operation cycles, without I/O or clock (see module doc).

    State: the cycle index and phase, the slot counters, the current plant Simulator and a buffer of its next
    samples (``block`` at a time: a harness command takes effect at the next block boundary), the harness
    overrides, the rolling counters. Constant: the rows of the cycles, the off time, whether truth is sent.
    """

    def __init__(
        self,
        cycle_rows: Sequence[np.ndarray],
        *,
        off_time_s: float = 1.0,
        truth: bool = True,
        block: int = 1,
        first_cycle: int = 1,
        counters: Counters | None = None,
    ):
        if len(cycle_rows) < 1:
            raise ConfigError("cycles", "at least one operation cycle is needed")
        if not (math.isfinite(off_time_s) and off_time_s >= F.STATUS_PERIOD_MS / 1000.0):
            lo = F.STATUS_PERIOD_MS / 1000.0
            raise ConfigError("off-time", f"must be at least {lo} s, got {off_time_s}")
        if not 1 <= block <= 10_000:
            raise ConfigError("block", f"must be in 1..10000 samples, got {block}")
        self.rows = [np.array(r, dtype=np.float64).reshape(S.NCOL).copy() for r in cycle_rows]
        for r in self.rows:
            S.validate_row(r)
        self.off_slots = int(round(off_time_s / SLOT_S))
        self.truth = truth
        self.block = block
        self.first_cycle = first_cycle
        self.counters = counters if counters is not None else Counters()
        # harness overrides: None = follow the scenario, True/False = forced
        self.force_valve: bool | None = None
        self.force_press: bool | None = None
        self.force_valve_size: float | None = None  # size of a forced-on fault (None = the scenario's)
        self.force_press_size: float | None = None
        self.extra_load_nm = 0.0
        self.harness_prev_counter = -1
        # cycle state
        self.cycle = -1  # index into rows of the current cycle
        self.ignition_on = False
        self.slot = 0  # global slot index (the next slot to produce)
        self.k = 0  # sample index in the ignition-on phase / slot index in the off phase
        self.k_end = 0  # slots in the current phase
        self.sim: plant.Simulator | None = None
        self.base_row: np.ndarray | None = None
        self.sens_counter = 0
        self.stat_counter = 0
        self.coolant = COOLANT_WARM_C
        self.stalled = False
        self.running = False
        self.done = False
        self._buf: dict | None = None
        self._bi = 0
        self._bn = 0
        self._end_cycle_requested = False
        self._start_cycle(0)

    # --- cycle state machine ---
    @property
    def operation_cycle(self) -> int:
        return (self.first_cycle + self.cycle) & 0xFFFF

    def _start_cycle(self, idx: int) -> None:
        self.cycle = idx
        self.base_row = self.rows[idx]
        row = self.base_row.copy()
        self._apply_overrides_to_row(row)
        self.sim = plant.Simulator(row)
        self.ignition_on = True
        self.k = 0
        self.k_end = int(round(row[S.COL_DURATION] / SLOT_S))
        self.sens_counter = 0
        self.stalled = False
        self.running = True
        self._buf = None
        self._bi = self._bn = 0
        self._end_cycle_requested = False
        self.coolant = coolant_c(row[S.COL_Z], 0.0)
        self.counters.cycles_started += 1
        self._refill()  # the first plant call (and, once per process, the kernel load) happens here

    def _apply_overrides_to_row(self, row: np.ndarray) -> None:
        base = self.base_row
        if self.force_valve is not None:
            row[S.COL_T_VALVE] = 0.0 if self.force_valve else math.inf
        if self.force_press is not None:
            row[S.COL_T_PRESS] = 0.0 if self.force_press else math.inf
        row[S.COL_F_VALVE] = base[S.COL_F_VALVE] if self.force_valve_size is None else self.force_valve_size
        row[S.COL_F_PRESS] = base[S.COL_F_PRESS] if self.force_press_size is None else self.force_press_size
        row[S.COL_EXTRA_LOAD] = base[S.COL_EXTRA_LOAD] + self.extra_load_nm

    def _end_cycle(self) -> None:
        if self.stalled:
            self.counters.stalls += 1
        self.ignition_on = False
        self.running = False
        self.k = 0
        self.k_end = self.off_slots
        self.sim = None
        self._buf = None

    # --- harness ---
    def harness(self, data: bytes | bytearray) -> bool:
        """Check and apply one HarnessCommand frame (effective from the next plant block); False: rejected."""
        c = self.counters
        h = F.unpack_harness(data)
        if h.status == F.E2E_WRONG_DLC:
            c.harness_bad_dlc += 1
            c.event(self.slot, f"harness frame with {len(data)} bytes ignored")
            return False
        if h.status == F.E2E_WRONG_CRC:
            c.harness_bad_crc += 1
            c.event(self.slot, "harness frame with a wrong CRC ignored")
            return False
        st, lost = F.counter_check(self.harness_prev_counter, h.counter)
        self.harness_prev_counter = h.counter
        if st in (F.CNT_REPEATED, F.CNT_LOST, F.CNT_WRONG_SEQUENCE):
            c.harness_counter_errors += 1
            c.event(self.slot, f"harness counter {h.counter}: status {st}, {lost} lost (frame applied)")
        if h.load_cmd == F.CMD_RELEASE or h.cycle_cmd > F.CYCLE_END:
            c.harness_bad_cmd += 1
            c.event(self.slot, "harness frame with a reserved command value (that command ignored)")
        changes = []
        for cmd, name, size, unit in ((h.valve_cmd, "valve", h.valve_size, "%"),
                                      (h.pressure_cmd, "pressure", h.pressure_size, "kPa")):  # fmt: skip
            attr = "force_valve" if name == "valve" else "force_press"
            if size != 0.0 and cmd != F.CMD_ON:
                c.harness_bad_cmd += 1
                c.event(self.slot, f"harness {name} fault size {size:g} {unit} without ForceOn ignored")
            if cmd == F.CMD_NO_CHANGE:
                continue
            forced = {F.CMD_OFF: False, F.CMD_ON: True, F.CMD_RELEASE: None}[cmd]
            setattr(self, attr, forced)
            setattr(self, attr + "_size", (size if size != 0.0 else None) if forced else None)
            what = "release" if forced is None else ("on" if forced else "off")
            if forced and size != 0.0:
                what += f" ({size:g} {unit})"
            changes.append(f"{name} fault {what}")
        if h.load_cmd == F.CMD_OFF:
            self.extra_load_nm = 0.0
            changes.append("extra load off")
        elif h.load_cmd == F.CMD_ON:
            self.extra_load_nm = h.load_nm
            changes.append(f"extra load {h.load_nm:.2f} Nm")
        if h.cycle_cmd == F.CYCLE_END:
            if self.ignition_on:
                self._end_cycle_requested = True
                changes.append("end of operation cycle")
            else:
                changes.append("end of operation cycle (ignition already off: ignored)")
        if self.sim is not None:
            self._apply_to_sim()
        c.harness_ok += 1
        c.event(self.slot, "harness: " + (", ".join(changes) or "no change"))
        return True

    def _apply_to_sim(self) -> None:
        sim, base = self.sim, self.base_row
        if self.force_valve is None:
            sim.row[S.COL_T_VALVE] = base[S.COL_T_VALVE]
        elif self.force_valve != (sim.t >= sim.row[S.COL_T_VALVE]):
            sim.set_valve_fault(self.force_valve)
        if self.force_press is None:
            sim.row[S.COL_T_PRESS] = base[S.COL_T_PRESS]
        elif self.force_press != (sim.t >= sim.row[S.COL_T_PRESS]):
            sim.set_pressure_fault(self.force_press)
        fv, fp = self.force_valve_size, self.force_press_size
        sim.row[S.COL_F_VALVE] = base[S.COL_F_VALVE] if fv is None else fv
        sim.row[S.COL_F_PRESS] = base[S.COL_F_PRESS] if fp is None else fp
        sim.set_load(base[S.COL_EXTRA_LOAD] + self.extra_load_nm)

    # --- frames ---
    def _status_frame(self) -> tuple[int, bytes]:
        t_on = self.k * SLOT_S if self.ignition_on else 0.0
        data, flag = F.pack_status(self.stat_counter, self.ignition_on, self.running, self.stalled,
                                   self.operation_cycle, self.coolant, t_on)  # fmt: skip
        self.stat_counter = (self.stat_counter + 1) & 0xF
        if flag:
            n = _bump(self.counters.range_events, "status")
            if _worth_telling(n):
                text = f"status value saturated (coolant {self.coolant:.1f} C, t {t_on:.1f} s) ({n})"
                self.counters.event(self.slot, text)
        return F.STATUS_ID, data

    def _refill(self) -> None:
        n = min(self.block, self.k_end - self.k)
        sim = self.sim
        blk = sim.advance(n)
        t = blk["t"]
        valve = (t >= sim.row[S.COL_T_VALVE]).tolist()
        press = (t >= sim.row[S.COL_T_PRESS]).tolist()
        self._buf = {k: blk[k].tolist() for k in ("y1", "y2", "theta", "tfd", "load", "n")}
        self._buf["valve"] = valve
        self._buf["press"] = press
        self._bi = 0
        self._bn = n

    def step(self) -> list[tuple[int, bytes]] | None:
        """The frames (frame ID, 8 bytes) of the next 5 ms slot, in sending order; None after the run."""
        if self.done:
            return None
        c = self.counters
        out: list[tuple[int, bytes]] = []
        if self.ignition_on and self._end_cycle_requested and self._bi >= self._bn:
            self._end_cycle()
        if self.ignition_on:
            if self._bi >= self._bn:
                self._refill()
            b, i = self._buf, self._bi
            n_true = b["n"][i]
            self.running = n_true >= P.STALL_RPM
            if not self.running and not self.stalled:
                self.stalled = True
                text = f"engine stalled in cycle {self.operation_cycle} at t = {self.k * SLOT_S:.3f} s"
                c.event(self.slot, text)
            self.coolant = coolant_c(self.base_row[S.COL_Z], self.k * SLOT_S)
            if self.k % STATUS_EVERY == 0:
                out.append(self._status_frame())
            data, flags = F.pack_sensors(self.sens_counter, b["y1"][i], b["y2"][i], b["theta"][i])
            self.sens_counter = (self.sens_counter + 1) & 0xF
            if flags:
                for bit, name, key in ((F.SENS_MAP_RANGE, "map", "y1"), (F.SENS_SPEED_RANGE, "speed", "y2"),
                                       (F.SENS_IAC_RANGE, "iac", "theta")):  # fmt: skip
                    if flags & bit:
                        n = _bump(c.range_events, name)
                        if _worth_telling(n):
                            text = f"{name} {b[key][i]!r} outside the DBC range: sent saturated, flagged ({n})"
                            c.event(self.slot, text)
            out.append((F.SENSOR_ID, data))
            if self.truth:
                load = b["load"][i]
                data, flag = F.pack_truth(self.k, b["valve"][i], b["press"][i], load != 0.0, b["tfd"][i],
                                          load)  # fmt: skip
                if flag:
                    n = _bump(c.range_events, "truth")
                    if _worth_telling(n):
                        c.event(self.slot, f"truth value saturated ({n})")
                out.append((F.TRUTH_ID, data))
            self._bi += 1
            self.k += 1
            c.samples += 1
            if self.k >= self.k_end:
                self._end_cycle()
        else:
            if self.k % STATUS_EVERY == 0:
                out.append(self._status_frame())
            self.k += 1
            if self.k >= self.k_end:
                c.cycles_done += 1
                if self.cycle + 1 < len(self.rows):
                    self._start_cycle(self.cycle + 1)
                else:
                    self.done = True
        self.slot += 1
        c.slots += 1
        return out

    @property
    def total_slots(self) -> int:
        """Slots of the whole run if no harness frame ends a cycle early."""
        on = sum(int(round(r[S.COL_DURATION] / SLOT_S)) for r in self.rows)
        return on + self.off_slots * len(self.rows)


@dataclass
class Timing:
    """Realtime pacing figures: per slot, lateness = send instant - deadline (t0 + slot * 5 ms)."""

    lateness: array = field(default_factory=lambda: array("d"))  # s, first MAX_TIMING slots
    intervals: array = field(default_factory=lambda: array("d"))  # s, between consecutive slot sends
    max_lateness: float = 0.0
    period_s: float = SLOT_S  # the paced period (5 ms / speed)
    MAX_TIMING = 2_000_000  # 2.8 h of slots at 16 bytes each

    def summary(self) -> dict:
        """Period jitter (|interval - period|) and lateness: median, p99, max, in microseconds."""
        out = {"n": len(self.intervals), "period_us": self.period_s * 1e6}
        if len(self.intervals):
            dev = np.abs(np.frombuffer(self.intervals, dtype=np.float64) - self.period_s) * 1e6
            out["period_jitter_us"] = {"median": float(np.median(dev)), "p99": float(np.percentile(dev, 99)),
                                       "max": float(dev.max())}  # fmt: skip
            iv = np.frombuffer(self.intervals, dtype=np.float64)
            out["period_mean_us"] = float(iv.mean() * 1e6)
        if len(self.lateness):
            lat = np.frombuffer(self.lateness, dtype=np.float64) * 1e6
            out["lateness_us"] = {"median": float(np.median(lat)), "p99": float(np.percentile(lat, 99)),
                                  "max": float(self.max_lateness * 1e6)}  # fmt: skip
        return out


class SimulatorEcu:
    """The simulator ECU on a python-can bus (see module doc).

    The caller owns (and shuts down) the bus; while the ECU runs it is the only reader of that Bus object
    (it receives the harness frames itself; give it its own Bus, not one that a can.Notifier reads)."""

    def __init__(
        self,
        bus: can.BusABC,
        cycle_rows: Sequence[np.ndarray],
        *,
        realtime: bool = True,
        truth: bool = True,
        off_time_s: float = 1.0,
        block: int | None = None,
        send_timeout_s: float | None = None,
        resync_s: float = 0.25,
        spin_s: float = 0.0,
        speed: float = 1.0,
        max_slots: int | None = None,
        first_cycle: int = 1,
        on_event: Callable[[int, str], None] | None = None,
    ):
        self.bus = bus
        self.realtime = realtime
        self.counters = Counters()
        self.core = EcuCore(cycle_rows, off_time_s=off_time_s, truth=truth,
                            block=block if block is not None else (1 if realtime else 20),
                            first_cycle=first_cycle, counters=self.counters)  # fmt: skip
        # realtime: never block a slot on a full buffer; fast: wait for the bus, but not forever
        self.send_timeout_s = send_timeout_s if send_timeout_s is not None else (0.0 if realtime else 1.0)
        self.resync_s = resync_s
        self.spin_s = spin_s  # realtime: busy-wait this long before each deadline (less wake-up latency)
        if not (math.isfinite(speed) and 0.0 < speed <= 1000.0):
            raise ConfigError("speed", f"must be in (0, 1000], got {speed}")
        self.period_s = SLOT_S / speed  # realtime: wall-clock time per 5 ms slot (speed 1 = real time)
        self.max_slots = max_slots
        self.timing = Timing(period_s=self.period_s)
        self.on_event = on_event
        self.error: BaseException | None = None
        self.wall_s = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._events_seen = 0

    # --- thread control ---
    def start(self) -> SimulatorEcu:
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("the ECU is running already")
        self._thread = threading.Thread(target=self._thread_main, name="idlemon-sim-ecu", daemon=True)
        self._thread.start()
        return self

    def _thread_main(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # kept and re-raised by join()/stop(), and logged: never silent
            self.error = exc
            _log.exception("simulator ECU stopped at slot %d by %s", self.core.slot, type(exc).__name__)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the run to end; True if it has. Re-raises the exception that ended it, if any."""
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                return False
        if self.error is not None:
            raise self.error
        return True

    def request_stop(self) -> None:
        """Ask the run to end after the current slot (safe from signal handlers and other threads)."""
        self._stop.set()

    def resume(self) -> None:
        """Forget an earlier stop request, so that ``run`` (or ``start``, a new thread) sends on from this slot."""
        self._stop.clear()

    def receive_harness(self, applied: int, timeout: float) -> bool:
        """Receive (sending nothing) until ``counters.harness_ok`` reaches ``applied`` or ``timeout`` s pass.

        For a caller that drives a fast ECU in its own thread with ``run`` and ``max_slots``: between two runs it
        sends a harness frame and waits here until the ECU has applied it, so the command takes effect at a known
        slot whatever the bus's delivery delay (a hub). Not while the ECU runs in its own thread. True if applied.
        """
        deadline = time.monotonic() + timeout
        while self.counters.harness_ok < applied:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._drain(min(left, 0.05))
        return True

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the run to end after the current slot and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise RuntimeError(f"the simulator ECU thread did not stop within {timeout} s")
        if self.error is not None:
            raise self.error

    def __enter__(self) -> SimulatorEcu:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def done(self) -> bool:
        return self.core.done

    # --- the loop ---
    def _send(self, fid: int, data: bytes, timestamp: float) -> None:
        msg = can.Message(arbitration_id=fid, data=data, is_extended_id=False, timestamp=timestamp)
        try:
            self.bus.send(msg, timeout=self.send_timeout_s)
        except can.CanOperationError as exc:  # buffer full, bus error: counted, frame dropped
            n = _bump(self.counters.send_errors, fid)
            if _worth_telling(n):
                self.counters.event(self.core.slot, f"send of 0x{fid:03X} failed ({n} so far): {exc}")
            return
        _bump(self.counters.sent, fid)

    def _drain(self, timeout: float) -> None:
        """Receive until the bus is quiet (timeout 0) or until `timeout` has passed; apply harness frames."""
        bus = self.bus
        deadline = time.monotonic() + timeout
        while True:
            msg = bus.recv(timeout=max(timeout, 0.0))
            if msg is None:
                return
            if msg.arbitration_id == F.HARNESS_ID and not msg.is_extended_id and not msg.is_error_frame:
                self.core.harness(msg.data)
            if timeout > 0.0:
                timeout = deadline - time.monotonic()
                if timeout <= 0.0:
                    return

    def _report_events(self) -> None:
        ev = self.counters.events
        if self.on_event is not None:
            while self._events_seen < len(ev):
                slot, text = ev[self._events_seen]
                self._events_seen += 1
                self.on_event(slot, text)

    def run(self) -> Counters:
        """Send the whole run (or until stop()/max_slots) in the calling thread; returns the counters."""
        core = self.core
        send = self._send
        stop = self._stop
        tm = self.timing
        realtime = self.realtime
        max_slots = self.max_slots
        wall0 = time.monotonic()
        t0 = wall0
        sim_t0 = time.time()  # timestamps of the frames: wall clock at start + slot time (fast mode too)
        prev_send = None
        slot0 = core.slot
        try:
            self._loop(core, send, stop, tm, realtime, max_slots, wall0, t0, sim_t0, prev_send, slot0)
        finally:
            self.wall_s = time.monotonic() - wall0
            self._report_events()
        return self.counters

    def _loop(self, core, send, stop, tm, realtime, max_slots, wall0, t0, sim_t0, prev_send, slot0) -> None:
        period = self.period_s
        while not stop.is_set() and not core.done:
            if max_slots is not None and core.slot - slot0 >= max_slots:
                break
            rel = core.slot - slot0
            if realtime:
                deadline = t0 + rel * period
                now = time.monotonic()
                if now < deadline - self.spin_s:
                    self._drain(deadline - self.spin_s - now)
                else:
                    self._drain(0.0)  # late: still read what has come in
                while (now := time.monotonic()) < deadline:  # spin the rest (recv may also wake early)
                    pass
                late = now - deadline
                if late > period:
                    self.counters.late_slots += 1
                if late > self.resync_s:  # this slot counts as late; the following ones against the new t0
                    self.counters.resyncs += 1
                    self.counters.event(core.slot, f"{late * 1e3:.1f} ms behind schedule: schedule restarted")
                    t0 += late
                if len(tm.lateness) < Timing.MAX_TIMING:
                    tm.lateness.append(late)
                    if prev_send is not None:
                        tm.intervals.append(now - prev_send)
                if late > tm.max_lateness:
                    tm.max_lateness = late
                prev_send = now
                ts = sim_t0 + (now - wall0)
            else:
                if rel % 20 == 0:
                    self._drain(0.0)
                ts = sim_t0 + rel * SLOT_S
            out = core.step()
            if out is None:
                break
            for fid, data in out:
                send(fid, data, ts)
            if self.on_event is not None and self._events_seen < len(self.counters.events):
                self._report_events()

    def summary(self) -> dict:
        d = {"mode": "realtime" if self.realtime else "fast", "wall_s": self.wall_s}
        d.update(self.counters.as_dict())
        if self.realtime:
            d["timing"] = self.timing.summary()
        elif self.wall_s > 0:
            d["frames_per_s"] = self.counters.frames_sent / self.wall_s
        d["done"] = self.core.done
        return d


def send_harness(
    bus: can.BusABC,
    counter: int,
    *,
    valve: int = F.CMD_NO_CHANGE,
    pressure: int = F.CMD_NO_CHANGE,
    load: int = F.CMD_NO_CHANGE,
    load_nm: float = 0.0,
    cycle: int = F.CMD_NO_CHANGE,
    valve_size: float | None = None,
    pressure_size: float | None = None,
    timeout: float = 1.0,
) -> None:
    """Send one HarnessCommand (for HIL tests and tools). ConfigError if a value does not fit the frame.

    ``valve_size`` (% opening) / ``pressure_size`` (kPa): the signed size of a fault forced on with the command
    (None = the scenario's size)."""
    sizes = {}
    for name, size, cmd, sc, unit in (("valve-fault-size", valve_size, valve, F.VALVE_SIZE, "%"),
                                      ("pressure-fault-size", pressure_size, pressure, F.PRESSURE_SIZE, "kPa")):
        if size is None:
            sizes[name] = 0.0
            continue
        if cmd != F.CMD_ON:
            raise ConfigError(name, "goes with forcing the fault on (on)")
        if not (math.isfinite(size) and sc.minimum <= size <= sc.maximum):
            raise ConfigError(name, f"{size} {unit} does not fit the harness frame [{sc.minimum:g}, {sc.maximum:g}]")
        if F.to_raw(size, sc)[0] == 0:
            raise ConfigError(name, f"{size} {unit} rounds to 0 in the frame (resolution {sc.factor:g} {unit}), "
                              "which means the scenario's size")  # fmt: skip
        sizes[name] = size
    data, flags = F.pack_harness(counter, valve, pressure, load, cycle, load_nm, sizes["valve-fault-size"],
                                 sizes["pressure-fault-size"])  # fmt: skip
    if flags & F.HARN_BAD_CMD:
        raise ConfigError("harness", "commands are 0 (no change), 1 (off), 2 (on), 3 (release)")
    if flags & F.HARN_RANGE:
        lo, hi = F.LOAD_CMD.minimum, F.LOAD_CMD.maximum
        raise ConfigError("load", f"{load_nm} Nm does not fit the harness frame [{lo:g}, {hi:g}] Nm")
    bus.send(can.Message(arbitration_id=F.HARNESS_ID, data=data, is_extended_id=False), timeout=timeout)
