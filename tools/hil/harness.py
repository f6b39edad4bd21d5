"""The test harness node: fault and load injection through the HarnessCommand frame (0x6F0).

Every command is one frame (``idlemon.simbench.ecu.send_harness``, rolling counter kept here) and the kit waits
until the simulator ECU has applied it, so the command takes effect at a known simulated instant: in fast mode at
the next 100 ms plant block, which is exactly the current instant when the test drove to a multiple of 0.1 s.
A forced fault and an extra load last across operation cycles until released.
"""

from __future__ import annotations

import can
from idlemon.firmware.core import frames as F
from idlemon.simbench.ecu import send_harness

_FAULT = {True: F.CMD_ON, False: F.CMD_OFF, None: F.CMD_RELEASE}


class Harness:
    """Sends harness commands on the bench bus to the simulator ECU (``sim``) and waits until it applied them.

    Args:
        bus: the harness node's ``can.Bus`` handle (the caller shuts it down).
        sim: the ``Simulator`` that receives the commands.
        on_command: called with a text for every command sent (the bench's log).
    """

    def __init__(self, bus: can.BusABC, sim, on_command=None):
        self.bus = bus
        self.sim = sim
        self.counter = 0
        self.on_command = on_command or (lambda text: None)

    def send(self, *, valve=..., pressure=..., load_nm=..., end_cycle: bool = False, text: str = "") -> None:
        """One command. ``valve`` / ``pressure``: True = force the fault on, False = force it off, None = release
        to the scenario, ``...`` = no change. ``load_nm``: extra load torque in Nm (-100..100), None = off."""
        valve_cmd = F.CMD_NO_CHANGE if valve is ... else _FAULT[valve]
        press_cmd = F.CMD_NO_CHANGE if pressure is ... else _FAULT[pressure]
        if load_nm is ...:
            load_cmd, nm = F.CMD_NO_CHANGE, 0.0
        elif load_nm is None:
            load_cmd, nm = F.CMD_OFF, 0.0
        else:
            load_cmd, nm = F.CMD_ON, float(load_nm)
        applied = self.sim.ecu.counters.harness_ok + 1
        send_harness(self.bus, self.counter, valve=valve_cmd, pressure=press_cmd, load=load_cmd, load_nm=nm,
                     cycle=F.CYCLE_END if end_cycle else F.CMD_NO_CHANGE)  # fmt: skip
        self.counter = (self.counter + 1) & 0xF
        at = self.sim.where()
        if not self.sim.wait_applied(applied):
            raise AssertionError(f"the simulator ECU did not apply the harness command ({text or 'command'}) "
                                 f"within 5 s ({at}); its counters: {self.sim.ecu.counters.as_dict()}")  # fmt: skip
        self.on_command(text or "harness command")

    def valve_fault(self, on: bool | None = True) -> None:
        """IAC valve bias fault: True forced on, False forced off, None released to the scenario."""
        self.send(valve=on, text=f"valve fault {_word(on)}")

    def pressure_fault(self, on: bool | None = True) -> None:
        """MAP sensor bias fault: True forced on, False forced off, None released to the scenario."""
        self.send(pressure=on, text=f"pressure fault {_word(on)}")

    def load(self, nm: float | None) -> None:
        """Extra load torque in Nm on the engine (an accessory switched on), None = off."""
        self.send(load_nm=nm, text=f"extra load {'off' if nm is None else f'{nm:g} Nm'}")

    def end_cycle(self) -> None:
        """End the operation cycle now (ignition off); the ECU then runs its ignition-off phase."""
        self.send(end_cycle=True, text="end of operation cycle")


def _word(on: bool | None) -> str:
    return "released" if on is None else ("on" if on else "off")
