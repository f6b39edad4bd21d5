"""The device under test: the project's monitor ECU started by the kit, or an ECU already on the bus.

``MonitorDut`` runs ``idlemon.firmware.monitor.MonitorEcu`` (the Python core) in this process on its own bus
handle, with its DTC memory image in the test's temporary directory; ``power_cycle`` stops it (the memory is
persisted), drops its bus handle (frames sent while it is off are never seen) and starts it again from the image.
``ExternalDut`` stands for the user's own ECU: the kit starts nothing, and ``power_cycle`` calls the function the
user gave (the ``hil_power_cycle`` fixture: a relay, a lab supply, a debugger reset ...).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path


class MonitorDut:
    """The project's monitor ECU as the device under test (see the module doc)."""

    def __init__(self, bench, nvm_path: str | Path, *, clock: str = "sim"):
        self.bench = bench
        self.nvm_path = Path(nvm_path)
        self.clock = clock
        self.name = f"idlemon monitor ECU (Python core, in this process, clock {clock})"
        self.bus = None
        self.ecu = None
        self.power_cycles = 0
        self._open()

    def _open(self) -> None:
        from idlemon.firmware.monitor import MonitorEcu

        self.bus = self.bench.open()
        try:
            self.ecu = MonitorEcu(self.bus, nvm_path=self.nvm_path, clock=self.clock).start()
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
