"""Test-plan steps: drive, inject, wait for a DTC, check the MIL, clear, power-cycle.

``Hil`` ties the bench together (the simulator ECU, the harness, the tester, the device under test) and offers
the steps of a test plan. Every wait is bounded: in simulated seconds while the simulator drives (the test never
sleeps a guessed time; it drives short steps and asks the tester between them), in wall seconds only while the
connector is pulled (then the device under test lives on its own clock). A failure says where the simulation
was, what the tester read over the wait (every change, with its simulated time) and the bench's recent log.
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

from idlemon.hil import checks
from idlemon.hil.tester import status_bits

STATES = ("pending", "confirmed", "permanent")
LOG_LINES = 12  # bench log lines a failure message shows


@dataclass(frozen=True)
class Detection:
    """When the tester first read a DTC in a state: the simulated time and the delay after the last injection.

    ``delay_s`` is an upper bound with the resolution of the wait's ``step_s`` (the tester asks between steps)."""

    code: str
    state: str
    cycle: int
    t_s: float  # simulated seconds since ignition on in that cycle
    elapsed_s: float  # simulated seconds since the start of the run
    delay_s: float | None  # simulated seconds since the last injection (None: nothing injected)


class Hil:
    """The bench as a test plan (see the module doc). Built by the ``hil`` fixture; usable on its own.

    Args:
        sim: the ``Simulator``; harness: the ``Harness``; tester: the ``ObdTester``; dut: the device under test
        (``MonitorDut`` or ``ExternalDut``); bench: the ``BusConfig`` (for messages).
    """

    def __init__(self, sim, harness, tester, dut, bench=None):
        self.sim, self.harness, self.tester, self.dut, self.bench = sim, harness, tester, dut, bench
        self.log: list[str] = []
        self.injected_at: float | None = None  # elapsed simulated seconds of the last fault injection
        self._pause = threading.Event()  # never set: its wait() paces the wall-clock polls

    # --- log ---
    def note(self, text: str) -> None:
        self.log.append(f"[{self.sim.where()}] {text}")

    def _tail(self) -> str:
        lines = self.log[-LOG_LINES:]
        more = len(self.log) - len(lines)
        head = f"bench log (last {len(lines)} of {len(self.log)}):" if more else "bench log:"
        return head + "".join(f"\n    {x}" for x in lines) if lines else "bench log: empty"

    def describe(self) -> str:
        bus = self.bench.describe() if self.bench is not None else "?"
        pace = "fast" if self.sim.fast else f"paced x{self.sim.speed:g}"
        proto = getattr(self.tester, "protocol", "j1979")
        return f"bus {bus}, simulator {pace}, tester {proto}, ECU under test: {self.dut.name}"

    # --- driving ---
    def drive(self, seconds: float, *, no_dtc: bool = False, step_s: float = 1.0) -> None:
        """Drive ``seconds`` of simulated time. ``no_dtc``: ask the tester every ``step_s`` and fail at the first
        pending or confirmed DTC (a healthy drive that must stay clean)."""
        if not no_dtc:
            self.sim.drive(seconds)
            return
        end = self.sim.elapsed_s + seconds
        while True:
            seen = {"pending": self.tester.pending(), "confirmed": self.tester.confirmed()}
            if seen["pending"] or seen["confirmed"]:
                raise AssertionError(f"a DTC was set during a drive that must stay clean, at {self.sim.where()}: "
                                     f"{seen}\n{self.describe()}\n{self._tail()}")  # fmt: skip
            left = end - self.sim.elapsed_s
            if left <= 1e-9:
                return
            self.sim.drive(min(step_s, left))

    def drive_to(self, t: float, cycle: int | None = None) -> None:
        """Drive to time ``t`` (s after ignition on) of ``cycle`` (default: the current operation cycle)."""
        self.sim.drive_to(t, cycle)

    def finish_cycle(self) -> None:
        """Drive through the rest of the operation cycle and its ignition-off phase, to the next ignition on."""
        self.sim.finish_cycle()
        self.note("operation cycle finished")

    def key_off(self) -> None:
        """End the drive as a driver does: ignition off and the whole ignition-off phase, then the simulator stops
        before the next key-on. The ECU under test sees a key-off, not a lost engine ECU (no U0100 for the next
        test); the kit does this after every test when the ECU under test is yours (``dut="none"``)."""
        sim = self.sim
        if sim.done or not sim.connected:
            return
        if sim.ignition_on:
            self.harness.end_cycle()
            if not sim.advance_until(lambda: not sim.core.ignition_on or sim.done, 1.0, "switch the ignition off"):
                raise AssertionError(f"the simulator's ignition did not go off within 1 s ({sim.where()})")
        sim.finish_off_phase()
        self.note("key off: the simulator stopped after the ignition-off phase")

    def end_cycle(self) -> None:
        """End the operation cycle now (harness: ignition off) and drive through the ignition-off phase."""
        self.harness.end_cycle()
        self.sim.finish_cycle()

    # --- injection ---
    def inject(self, *, valve=..., pressure=..., load_nm=..., at: float | None = None) -> None:
        """Send a harness command, at time ``at`` of this cycle if given (driving there first). ``valve`` /
        ``pressure``: True on, False off, None released; ``load_nm``: extra load in Nm, None off."""
        if at is not None:
            self.sim.drive_to(at)
        parts = []
        if valve is not ...:
            parts.append(f"valve fault {_word(valve)}")
        if pressure is not ...:
            parts.append(f"pressure fault {_word(pressure)}")
        if load_nm is not ...:
            parts.append("extra load off" if load_nm is None else f"extra load {load_nm:g} Nm")
        self.harness.send(valve=valve, pressure=pressure, load_nm=load_nm, text=", ".join(parts) or "no change")
        if valve is True or pressure is True:
            self.injected_at = self.sim.elapsed_s

    def release(self, *, valve: bool = False, pressure: bool = False, load: bool = False) -> None:
        """Release forced faults to the scenario (and switch an extra load off)."""
        self.inject(valve=None if valve else ..., pressure=None if pressure else ..., load_nm=None if load else ...)

    def load_pulse(self, nm: float, on_s: float, off_s: float) -> None:
        """An accessory load of ``nm`` Nm from ``on_s`` to ``off_s`` of this cycle (drives through it)."""
        self.inject(load_nm=nm, at=on_s)
        self.inject(load_nm=None, at=off_s)

    def pull_connector(self) -> None:
        """The simulator ECU goes silent (the frames stop mid-cycle, the ignition on as far as the bus knew)."""
        self.sim.pull()
        self.note("connector pulled: the simulator ECU is silent")

    def plug_connector(self) -> None:
        """The simulator ECU sends again from where it stopped."""
        self.sim.plug()
        self.note("connector plugged back")

    # --- waiting ---
    def _reader(self, state: str):
        if state not in STATES:
            raise ValueError(f"state must be one of {STATES}, got {state!r}")
        return getattr(self.tester, state)

    def wait_for(self, code: str, state: str = "confirmed", *, within_s: float = 30.0, step_s: float = 0.25,
                 present: bool = True) -> Detection:  # fmt: skip
        """Drive (``step_s`` at a time) until the tester reads ``code`` in ``state`` ('pending', 'confirmed',
        'permanent'), at most ``within_s`` simulated seconds (wall seconds while the connector is pulled).
        ``present=False`` waits until it is no longer read. Returns when and how long after the last injection."""
        read = self._reader(state)
        want = "read" if present else "gone"
        start_where, start_elapsed = self.sim.where(), self.sim.elapsed_s
        wall_end = time.monotonic() + within_s
        seen: list[str] = []
        last = None
        while True:
            codes = sorted(read())
            if codes != last:
                seen.append(f"[{self.sim.where()}] {state}: {codes or 'none'}")
                last = codes
            if (code in codes) == present:
                det = Detection(code, state, self.sim.cycle, self.sim.t, self.sim.elapsed_s,
                                None if self.injected_at is None else self.sim.elapsed_s - self.injected_at)
                self.note(f"{code} {state} {want}")
                return det
            if self.sim.connected:
                left = start_elapsed + within_s - self.sim.elapsed_s
                if left > 1e-9 and not self.sim.done:
                    self.sim.drive(min(step_s, left))
                    continue
            elif time.monotonic() < wall_end:
                self._pause.wait(step_s)
                continue
            break
        clock = "simulated" if self.sim.connected else "wall-clock (connector pulled)"
        over = " (the scenario's last cycle is over)" if self.sim.done else ""
        try:
            snap = self.tester.snapshot()
        except AssertionError as exc:
            snap = f"no full read: {exc}"
        raise AssertionError(
            f"{code} not {want} as {state} within {within_s:g} s of {clock} time, from {start_where} to "
            f"{self.sim.where()}{over}\nthe tester read {state} DTCs:" + "".join(f"\n    {s}" for s in seen)
            + f"\nlast full read: {snap}\n{self.describe()}\n{self._tail()}"
        )  # fmt: skip

    # --- checks ---
    def expect(self, *, confirmed=None, pending=None, permanent=None, mil: bool | None = None) -> dict:
        """Read and compare: each given DTC set must equal what the tester reads now, ``mil`` the lamp.
        Returns everything read (``{confirmed, pending, permanent, mil}``)."""
        snap = self.tester.snapshot()
        ctx = f"at {self.sim.where()}; read {snap}"
        for name, want in (("confirmed", confirmed), ("pending", pending), ("permanent", permanent)):
            if want is not None:
                checks.assert_dtcs(snap[name], want, f"{name} DTCs", ctx)
        if mil is not None and snap["mil"] != mil:
            raise AssertionError(f"MIL {'on' if snap['mil'] else 'off'}, expected {'on' if mil else 'off'} ({ctx})")
        return snap

    def expect_status(self, code: str, set=(), clear=()) -> int:  # noqa: A002
        """The UDS status byte of ``code`` (tester ``dtc_status``) has the named bits set / cleared."""
        statuses = self.tester.dtc_status()
        if code not in statuses and getattr(self.tester, "protocol", "j1979") == "uds":
            statuses[code] = 0  # 19 02 FF lists only DTCs with some status bit set
        if code not in statuses:
            raise AssertionError(f"{code} has no status record; records: "
                                 f"{ {c: status_bits(s) for c, s in statuses.items()} }")  # fmt: skip
        checks.assert_status(code, statuses[code], set, clear)
        return statuses[code]

    def clear_dtcs(self) -> None:
        """Service 04 from the tester."""
        self.tester.clear()
        self.note("DTCs cleared (service 04)")

    def power_cycle(self) -> None:
        """Switch the ECU under test off and on again (its memory must survive)."""
        self.dut.power_cycle()
        self.note("ECU under test power-cycled")


def _word(on) -> str:
    return "released" if on is None else ("on" if on else "off")


@contextmanager
def open_hil(bus=None, *, rows=None, speed: float | None = None, dut: str = "monitor", nvm_path=None,
             power_cycle=None, timeout: float = 2.0, off_time_s: float = 0.5, truth: bool = True,
             dut_cmd: str | None = None, protocol: str = "j1979", core: str = "python") -> Iterator[Hil]:  # fmt: skip
    """The whole bench for one test, closed (every handle, thread and the ECU under test) on exit.

    Args:
        bus: a ``BusConfig`` (``bench.resolve``); default: a fresh in-process virtual bus.
        rows: the simulator's scenario rows (``sim.scenario_rows``); default: its default scenario.
        speed: None = fast, else paced at that factor of real time.
        dut: "monitor" (the project's monitor ECU in this process) or "none" (an ECU already on the bus).
        dut_cmd: instead, an ECU program to start per test (``ProcessDut``: ``{bus}`` and ``{nvm}`` replaced).
        core: for dut="monitor", the monitor's core ("python" or "c": the C port).
        nvm_path: the ECU under test's memory image (default: a temporary directory's).
        power_cycle: for dut="none", the function that power-cycles that ECU.
        timeout: seconds the tester waits for each answer.
        protocol: the tester's protocol, "j1979" (OBD-II) or "uds" (OBD on UDS, SAE J1979-2).
    """
    from idlemon.hil.bench import SIM_FILTERS, TESTER_FILTERS, Nodes, resolve
    from idlemon.hil.dut import ExternalDut, MonitorDut, ProcessDut
    from idlemon.hil.harness import Harness
    from idlemon.hil.sim import Simulator, scenario_rows
    from idlemon.hil.tester import ObdTester

    if dut not in ("monitor", "none"):
        raise ValueError(f"dut must be 'monitor' or 'none', got {dut!r}")
    cfg = (bus or resolve(None, None, None)).for_test()
    rows = scenario_rows() if rows is None else rows
    with ExitStack() as stack:
        if nvm_path is None and (dut_cmd is not None or dut == "monitor"):
            nvm_path = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="idlemon-hil-"))) / "dtc.bin"
        if dut_cmd is not None:
            the_dut = ProcessDut(dut_cmd, cfg, nvm_path)
        elif dut == "none":
            the_dut = ExternalDut(power_cycle)
        else:
            the_dut = MonitorDut(cfg, nvm_path, clock="bus" if speed == 1.0 else "sim", core=core)
        stack.callback(the_dut.close)
        nodes = Nodes(cfg)
        stack.callback(nodes.close)
        sim_bus = nodes.open(SIM_FILTERS)
        stack.callback(sim_bus.shutdown)
        bench_bus = nodes.open(TESTER_FILTERS)  # the test PC's node: the tester and the harness
        stack.callback(bench_bus.shutdown)
        log: list[str] = []  # the bench log, shared with the Hil below: the simulator's own events go in too

        def sim_event(t: float, text: str) -> None:  # stalls, saturated values, send failures (not the harness)
            if not text.startswith("harness"):
                log.append(f"[simulator at {t:.3f} s] {text}")

        sim = Simulator(sim_bus, rows, speed=speed, off_time_s=off_time_s, truth=truth, on_event=sim_event)
        stack.callback(sim.close)
        tester = ObdTester(bench_bus, timeout=timeout, where=sim.where, describe=cfg.describe(), protocol=protocol)
        stack.callback(tester.close)
        hil = Hil(sim, None, tester, the_dut, cfg)
        hil.log = log
        hil.harness = Harness(bench_bus, sim, on_command=hil.note)
        if dut_cmd is not None:
            the_dut.start(tester)
        hil.note(f"start: {hil.describe()}; {len(sim.core.rows)} operation cycles")
        sim.start()  # paced: sends from now on, the ECU under test already listening
        try:
            yield hil
        except BaseException:
            if dut == "none" and sim.ecu.error is None:
                try:  # still leave your ECU keyed off, but never hide the test's own failure
                    hil.key_off()
                except Exception as exc:  # noqa: BLE001
                    hil.note(f"key off after the failure did not complete: {exc}")
            raise
        else:
            if dut == "none":
                hil.key_off()
