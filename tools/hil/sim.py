"""The simulator ECU as the test drives it: scenario rows, pacing, simulated time, operation cycles.

``Simulator`` wraps ``idlemon.simbench.ecu.SimulatorEcu`` (which sends the DBC frames) and gives a test its clock:

- ``fast``: the test's own thread runs the ECU slot by slot, as fast as the bus takes the frames, and only when
  the test drives it (``drive``, ``drive_to``, ``finish_cycle``). Simulated time stands still between two steps,
  so a harness command lands at an exact slot and a wait polls the tester between short drives: every bound is in
  simulated seconds.
- paced (``speed`` X > 0: X times real time, 1 = real time): the ECU runs in its own thread on its deadline
  schedule from ``start()``; a drive waits (bounded) until the ECU's slot counter has moved on.

The connector can be pulled (``pull``: the ECU stops sending; only the wall clock runs for the device under test)
and plugged back (``plug``: it goes on from the same simulated instant).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence

import can
import numpy as np
from idlemon.simbench import scenario_file
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SLOT_S, SimulatorEcu

from idlemon.errors import ConfigError

CHUNK_SLOTS = 20  # fast mode runs in 100 ms chunks: the plant's block size, so injections land on a block edge
DEFAULT_CYCLES = 3
DEFAULT_SETTINGS = {"cold": 0.3, "duration": 30.0}  # healthy, a short cold start, 30 s per operation cycle


class SimulatorDone(AssertionError):
    """A step asked for simulated time after the scenario's last operation cycle."""


def scenario_rows(scenario=None, *, file=None, cycles: int | None = None, seed: int | None = None,
                  **settings) -> list[np.ndarray]:  # fmt: skip
    """One scenario row per operation cycle, from a name, a TOML file, explicit settings, or rows.

    Args:
        scenario: a named scenario (``fig3-healthy``, ``fig3-faulty``, ``load-step``), a scenario row or a list of
            rows; None: the settings (default ``cold=0.3, duration=30``: a healthy 30 s cycle).
        file: a scenario TOML file (the keys of ``idlemon ecu --scenario-file``, ``[[cycle]]`` tables too).
        cycles: operation cycles (default 3, or the file's ``[[cycle]]`` count); they take the rows in turn,
            cycle i with the row's seed + i.
        seed: noise seed of a named scenario or of the settings.
        settings: the keys of a scenario file (``valve_fault_at``, ``pressure_fault_at``, ``load_pulses``,
            ``cold`` / ``warm``, ``kv0``, ``duration``, ``noise``, ``load_nm``).
    Returns:
        the validated rows; ``ConfigError`` names a bad field.
    """
    given = sum(x is not None for x in (scenario, file)) + bool(settings)
    if given > 1:
        raise ConfigError("scenario", "give a scenario name, a file, or settings, not several")
    if file is not None:
        rows = scenario_file.load(file)
        if seed is not None:
            raise ConfigError("seed", "a scenario file sets its own seed")
    elif isinstance(scenario, str):
        rows = [S.named(scenario, seed or 0).table[0].copy()]
    elif scenario is not None:
        arr = np.asarray(scenario, dtype=np.float64)
        rows = [r for r in arr.reshape(-1, S.NCOL)]
    else:
        kw = dict(DEFAULT_SETTINGS) if not settings else dict(settings)
        if seed is not None:
            kw["seed"] = seed
        rows = [scenario_file.row_from_settings(kw)]
    if cycles is None:  # a file or explicit rows say their cycles; a name or settings get the default count
        own_rows = file is not None or not (scenario is None or isinstance(scenario, str))
        cycles = len(rows) if own_rows else DEFAULT_CYCLES
    return scenario_file.cycle_rows(rows, cycles)


class Simulator:
    """The simulator ECU on its own bus handle, driven by a test (see the module doc).

    Args:
        bus: the ECU's own ``can.Bus`` (the caller shuts it down; the ECU is its only reader).
        rows: one scenario row per operation cycle (``scenario_rows``).
        speed: None = fast; X > 0 = paced at X times real time (1 = real time).
        off_time_s: seconds of ignition off between two cycles (status frames only).
        truth: also send the SimTruth frame (0x6F8) after every sensor frame.
        on_event: called with (simulated seconds, text) for what the ECU reports (harness commands, stalls ...).
    """

    def __init__(self, bus: can.BusABC, rows: Sequence[np.ndarray], *, speed: float | None = None,
                 off_time_s: float = 0.5, truth: bool = True,
                 on_event: Callable[[float, str], None] | None = None):  # fmt: skip
        if speed is not None and not (math.isfinite(speed) and 0 < speed <= 1000):
            raise ConfigError("speed", f"must be in (0, 1000] times real time, got {speed}")
        self.speed = speed
        self.fast = speed is None
        cb = None if on_event is None else (lambda slot, text: on_event(slot * SLOT_S, text))
        self.ecu = SimulatorEcu(bus, rows, realtime=not self.fast, speed=speed or 1.0, off_time_s=off_time_s,
                                truth=truth, max_slots=0 if self.fast else None, on_event=cb)  # fmt: skip
        self.connected = True
        self._started = False
        self._poll = threading.Event()  # never set: its wait() is the bounded pause of the polling loops

    # --- where the simulation is ---
    @property
    def core(self):
        return self.ecu.core

    @property
    def elapsed_s(self) -> float:
        """Simulated seconds since the start of the run (all cycles and ignition-off phases)."""
        return self.core.slot * SLOT_S

    @property
    def cycle(self) -> int:
        """The operation cycle number on the bus (``EngineStatus.OperationCycle``, from 1)."""
        return self.core.operation_cycle

    @property
    def ignition_on(self) -> bool:
        return self.core.ignition_on and not self.core.done

    @property
    def t(self) -> float:
        """Simulated seconds since this cycle's ignition on (the scenario's time); during the ignition-off phase
        the cycle's length plus the seconds since ignition off."""
        c = self.core
        if c.ignition_on:
            return c.k * SLOT_S
        return float(c.rows[c.cycle][S.COL_DURATION]) + c.k * SLOT_S

    @property
    def done(self) -> bool:
        return self.core.done

    def where(self) -> str:
        """'cycle 2, t = 3.25 s' (or 'cycle 2, ignition off' / 'run over'), for messages."""
        if self.done:
            return f"after the last operation cycle ({self.core.cycle + 1})"
        if self.ignition_on:
            return f"cycle {self.cycle}, t = {self.t:.2f} s"
        return f"cycle {self.cycle}, ignition off"

    # --- life cycle ---
    def start(self) -> Simulator:
        """Paced: start sending on the ECU's thread. Fast: nothing to do (the drives send)."""
        if not self.fast and not self._started:
            self.ecu.start()
        self._started = True
        return self

    def close(self) -> None:
        """Stop the ECU (paced: its thread). Re-raises the exception that ended its run, if any."""
        if not self.fast and self.ecu.running:
            self.ecu.stop()
        elif not self.fast and self._started:
            self.ecu.join(0)

    # --- driving ---
    def _check(self) -> None:
        if self.ecu.error is not None:
            raise self.ecu.error

    def _run_slots(self, n: int) -> None:
        """Fast: send the next n slots in this thread."""
        self.ecu.max_slots = n
        self.ecu.run()
        self.ecu.max_slots = 0

    def advance_until(self, stop: Callable[[], bool], max_s: float, what: str) -> bool:
        """Drive until ``stop()`` is true (True) or ``max_s`` simulated seconds have passed (False); SimulatorDone
        when the run is over first."""
        end_slot = self.core.slot + int(round(max_s / SLOT_S))
        if not self.connected:
            raise AssertionError(f"cannot {what}: the simulator's connector is pulled (plug it back first)")
        if self.fast:
            while not stop():
                if self.done:
                    raise SimulatorDone(f"cannot {what}: the scenario's {len(self.core.rows)} operation cycles "
                                        "are over (ask for more with hil_scenario(cycles=N))")  # fmt: skip
                left = end_slot - self.core.slot
                if left <= 0:
                    return False
                self._run_slots(min(CHUNK_SLOTS - self.core.slot % CHUNK_SLOTS, left))
            return True
        # paced: the ECU's thread sends; wait for it, bounded by the wall time those slots take plus a margin
        period = SLOT_S / self.speed
        deadline = time.monotonic() + (end_slot - self.core.slot) * period * 1.5 + 5.0
        while not stop():
            self._check()
            if self.done:
                raise SimulatorDone(f"cannot {what}: the scenario's operation cycles are over")
            if self.core.slot >= end_slot:
                return False
            if time.monotonic() > deadline:
                raise AssertionError(f"cannot {what}: the paced simulator is behind its schedule "
                                     f"({self.where()}, slot {self.core.slot} of {end_slot})")  # fmt: skip
            self._poll.wait(min(period * 4, 0.01))  # a bounded poll of the slot counter
        return True

    def drive(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass (the frames of that time are sent)."""
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ConfigError("seconds", f"must be a finite time >= 0, got {seconds}")
        end = self.core.slot + int(round(seconds / SLOT_S))
        self.advance_until(lambda: self.core.slot >= end, seconds + SLOT_S, f"drive {seconds:g} s")

    def drive_to(self, t: float, cycle: int | None = None) -> None:
        """Drive until time ``t`` of operation cycle ``cycle`` (default: the current cycle) after ignition on."""
        want = self.cycle if cycle is None else cycle
        behind = want < self.cycle or (want == self.cycle and (not self.ignition_on or self.t > t + 1e-9))
        if behind or self.done:
            raise AssertionError(f"cannot drive back to cycle {want}, t = {t:g} s: the simulator is at "
                                 f"{self.where()}")  # fmt: skip
        idx = want - self.core.first_cycle
        if not 0 <= idx < len(self.core.rows):
            raise AssertionError(f"cannot drive to cycle {want}: the scenario has cycles {self.core.first_cycle}.."
                                 f"{self.core.first_cycle + len(self.core.rows) - 1}")  # fmt: skip
        if t >= float(self.core.rows[idx][S.COL_DURATION]):
            raise AssertionError(f"cannot drive to t = {t:g} s: the ignition of cycle {want} goes off at "
                                 f"{float(self.core.rows[idx][S.COL_DURATION]):g} s")  # fmt: skip
        total = sum(float(r[S.COL_DURATION]) for r in self.core.rows) + 60.0 * len(self.core.rows)
        what = f"drive to cycle {want}, t = {t:g} s"
        if not self.advance_until(lambda: self.cycle == want and self.ignition_on and self.t >= t - 1e-9, total, what):
            raise AssertionError(f"cannot {what}: not reached after {total:g} s of simulated time ({self.where()})")

    def finish_cycle(self) -> None:
        """Drive through the rest of this cycle and its ignition-off phase, up to the next ignition on (or the
        end of the run after the last cycle)."""
        idx = self.core.cycle
        total = float(self.core.rows[idx][S.COL_DURATION]) + 60.0
        if not self.advance_until(lambda: self.done or (self.core.cycle != idx and self.core.ignition_on), total,
                                  "finish the operation cycle"):  # fmt: skip
            raise AssertionError(f"the operation cycle did not end within {total:g} s of simulated time")

    def finish_off_phase(self) -> None:
        """With the ignition off: drive to the end of the ignition-off phase and stop there, before the next
        key-on (fast: exactly; paced: within a few slots of it). Then the simulator is unplugged."""
        c = self.core
        if c.done or c.ignition_on or not self.connected:
            return
        if self.fast:
            self._run_slots(c.k_end - c.k)
        else:
            self.advance_until(lambda: c.done or c.ignition_on or c.k >= c.k_end - 3, (c.k_end - c.k) * SLOT_S,
                               "finish the ignition-off phase")  # fmt: skip
        self.pull()

    # --- the harness: wait until the ECU applied a command ---
    def wait_applied(self, applied: int, timeout: float = 5.0) -> bool:
        """True once ``counters.harness_ok`` reached ``applied`` (fast: received here, between two drives)."""
        if self.fast or not self.ecu.running:  # paced with the connector pulled: its thread is stopped too
            return self.ecu.receive_harness(applied, timeout)
        deadline = time.monotonic() + timeout
        while self.ecu.counters.harness_ok < applied:
            self._check()
            if time.monotonic() > deadline or not self.ecu.running:
                return False
            self._poll.wait(0.002)
        return True

    # --- the connector ---
    def pull(self) -> None:
        """Pull the connector: the ECU stops sending (mid-cycle, ignition on as far as the bus knew)."""
        if not self.connected:
            return
        if not self.fast and self.ecu.running:
            self.ecu.stop()  # a new thread sends on from the same slot at plug()
        self.connected = False

    def plug(self) -> None:
        """Plug the connector back: the ECU sends on from the slot where it stopped."""
        if self.connected:
            return
        self.connected = True
        if not self.fast and self._started:
            self.ecu.resume()
            self.ecu.start()
