"""DTC memories the protocol tests start from (one builder, so every suite means the same by "confirmed")."""

from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE


def confirmed(cal=None, lost_comm: bool = True) -> dtc.DtcState:
    """Two failing operation cycles of the MAP monitor (first), the valve monitor and, with lost_comm, U0100:
    each DTC confirmed with the MIL on; the first cycle ended as a warm-up cycle, the second still open."""
    st = dtc.init(cal if cal is not None else dtc.make_cal(TABLE))
    for cycle in range(2):
        dtc.operation_cycle_start(st)
        base = 10_000 * cycle
        for t in (base + 80, base + 100):  # held for the pressure test's 20 ms fail debounce
            dtc.report(st, dtc.PRESSURE, True, t, 24.26, 801.0, 0.0, 4.9, 60.0)
        dtc.report(st, dtc.VALVE, True, base + 200, 22.5, 846.25, 3.0, 4.72, 61.0)
        if lost_comm:
            dtc.report(st, dtc.LOST_COMM, True, base + 300)  # U0100 qualifies after 1 s of failing reports
            dtc.report(st, dtc.LOST_COMM, True, base + 1300, 23.0, 800.0, 0.0, 5.0, 62.0)
        if cycle == 0:
            dtc.operation_cycle_end(st, True)
    return st
