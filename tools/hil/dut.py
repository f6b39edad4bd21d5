"""The device under test: the project's monitor ECU started by the kit, or an ECU already on the bus.

``MonitorDut`` runs ``idlemon.firmware.monitor.MonitorEcu`` (the Python core, or the C port's) in this process on
its own bus handle, with its DTC memory image in the test's temporary directory; ``power_cycle`` stops it (the
memory is persisted), drops its bus handle (frames sent while it is off are never seen) and starts it again from
the image.
``ExternalDut`` stands for the user's own ECU: the kit starts nothing, and ``power_cycle`` calls the function the
user gave (the ``hil_power_cycle`` fixture: a relay, a lab supply, a debugger reset ...). ``ProcessDut`` starts an
ECU program per test (a PC build of the user's ECU software, ``idlemon monitor``) and power-cycles it by restarting.
"""

from __future__ import annotations

import shlex
import subprocess
import time
from collections.abc import Callable
from pathlib import Path


class MonitorDut:
    """The project's monitor ECU as the device under test (see the module doc)."""

    def __init__(self, bench, nvm_path: str | Path, *, clock: str = "sim", core: str = "python"):
        self.bench = bench
        self.nvm_path = Path(nvm_path)
        self.clock = clock
        self.core = core
        self.name = f"idlemon monitor ECU ({'C' if core == 'c' else 'Python'} core, in this process, clock {clock})"
        self.bus = None
        self.ecu = None
        self.power_cycles = 0
        self._open()

    def _open(self) -> None:
        from idlemon.firmware.host.monitor_ecu import MonitorEcu

        self.bus = self.bench.open()
        try:
            self.ecu = MonitorEcu(self.bus, nvm_path=self.nvm_path, clock=self.clock, core=self.core).start()
        except BaseException:
            self.bus.shutdown()
            raise

    def close(self) -> None:
        if self.ecu is not None:
            self.ecu.stop()
            self.ecu = None
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    def power_cycle(self) -> None:
        """Supply off (memory persisted), then on again: the ECU restarts from its DTC and learned-value images."""
        self.close()
        self.power_cycles += 1
        self._open()

    def status(self) -> dict:
        """The monitor's own counters and DTC status bytes (not what the tester reads: for messages)."""
        return self.ecu.status() if self.ecu is not None else {}


class ExternalDut:
    """The user's ECU on the bus: nothing is started; ``power_cycle`` calls the user's function."""

    def __init__(self, power_cycle: Callable[[], None] | None = None):
        self._power_cycle = power_cycle
        self.name = "the ECU on the bus (not started by the kit)"
        self.power_cycles = 0

    def close(self) -> None:
        pass

    def power_cycle(self) -> None:
        if self._power_cycle is None:
            raise AssertionError("power cycle of the ECU under test: the kit cannot switch your ECU's supply. "
                                 "Define a fixture `hil_power_cycle` in your conftest.py returning a function "
                                 "that does (a relay, a lab supply, a reset line)")  # fmt: skip
        self._power_cycle()
        self.power_cycles += 1

    def status(self) -> dict:
        return {}


class ProcessDut:
    """An ECU program the kit starts per test in its own process (a PC build of your ECU's software, or
    ``idlemon monitor``), on the bench bus; ``power_cycle`` stops it (SIGTERM) and starts it again.

    Args:
        command: the command line; ``{bus}`` becomes the bus in idlemon's arguments (``-i remote -c ws://...``),
            ``{nvm}`` a file path in the test's directory for its non-volatile memory.
        bench: the ``BusConfig`` (not ``virtual``: that bus does not cross processes).
        nvm_path: what ``{nvm}`` becomes.
        start_timeout: seconds to wait, at every start, for its first OBD answer.
    """

    def __init__(self, command: str, bench, nvm_path: str | Path, *, start_timeout: float = 60.0):
        if bench.in_process:
            raise AssertionError("--hil-dut-cmd needs a bus that crosses processes: --can-hub, socketcan, hardware")
        try:
            line = command.format(bus=shlex.join(bench.cli_args()), nvm=shlex.quote(str(nvm_path)))
        except (KeyError, IndexError, ValueError) as exc:
            raise AssertionError(f"--hil-dut-cmd {command!r}: only {{bus}} and {{nvm}} are replaced ({exc})") from None
        self.argv = shlex.split(line)
        self.name = f"the ECU program {shlex.join(self.argv)} (started by the kit)"
        self.start_timeout = start_timeout
        self.power_cycles = 0
        self.proc: subprocess.Popen | None = None
        self._log = Path(nvm_path).with_name(Path(nvm_path).name + ".stderr")
        self._tester = None

    def start(self, tester) -> None:
        """Start the program and wait until it answers the tester (service 01 PID 00), bounded."""
        self._tester = tester
        self._err = open(self._log, "ab")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(self.argv, stdout=subprocess.DEVNULL, stderr=self._err)
        deadline = time.monotonic() + self.start_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.name} exited with {self.proc.returncode} at start: {self._stderr()}")
            if tester.client.request(b"\x01\x00", tester.functional, timeout=0.5) is not None:
                return
        raise AssertionError(f"{self.name} did not answer the tester within {self.start_timeout:g} s: "
                             f"{self._stderr()}")  # fmt: skip

    def _stderr(self) -> str:
        try:
            return self._log.read_text(errors="replace")[-1500:] or "(no output)"
        except OSError:
            return "(no output)"

    def close(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(15)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(5)
            self.proc = None
            self._err.close()

    def power_cycle(self) -> None:
        self.close()
        self.power_cycles += 1
        self.start(self._tester)

    def status(self) -> dict:
        return {}
