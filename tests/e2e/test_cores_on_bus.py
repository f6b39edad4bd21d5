"""The monitor cores on one bus: the C port (`--core c`), the Python core in float32 (the C port's reference) and
in float64 (the default), the fixed-point core (`--core fixed`) and its C build (`--core c-fixed`) receive the same
frames of two operation cycles with both faults, then a silence; the C and float32 cores answer every kind of OBD
request (J1979 and OBD on UDS, clears included) with the same bytes, and so do the two fixed-point cores (and, on
this drive, the fixed-point core as the float32 one, its mode 06 values included); all five
report the same DTCs (what `idlemon obd dtc` shows) with the MIL on and U0100 pending."""

from __future__ import annotations

import time

import can
import numpy as np
import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core import frames as F
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.firmware.host.obd_isotp import WARM_UP_REQUESTS
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu
from idlemon.tools.tester import obd_client as oc

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

# one short operation cycle: the valve fault from 6 s, the pressure fault from 10 s
ROW = S.from_args(seed=5, cold=0.3, valve_fault_at=6.0, pressure_fault_at=10.0, duration=14.0).table[0]
CORES = {"c": dict(core="c"), "float32": dict(dtype=np.float32), "float64": {}, "fixed": dict(core="fixed"),
         "c-fixed": dict(core="c-fixed")}
READS = tuple(r for r in WARM_UP_REQUESTS if r[0] not in (0x04, 0x14))  # every kind but the clears


def _codes(ans: bytes) -> list[str]:
    return sorted(d["code"] for d in oc.decode_dtc_list(ans))


def _bus(ch):
    return can.Bus(interface="virtual", channel=ch, receive_own_messages=False)


@pytest.fixture(scope="module")
def answers(c_library, c_fixed_library):
    """The three cores after the same drive: their OBD answers to the read-only requests, their own status, the
    answer to a clear (04) and the reads again."""
    ch = unique_channel("cores")
    buses = {name: _bus(ch) for name in CORES}
    mons = {name: MonitorEcu(buses[name], clock="sim", tick_s=0.02, **kw).start() for name, kw in CORES.items()}
    ecu_bus = _bus(ch)
    try:
        ecu = SimulatorEcu(ecu_bus, [ROW, ROW], realtime=False, off_time_s=0.5)
        ecu.run()
        # cycle 3 starts and the engine ECU falls silent mid-cycle: U0100 through the watchdog's ticks
        silent = SimulatorEcu(ecu_bus, [ROW], realtime=False, first_cycle=3, max_slots=400)
        silent.run()
        n = ecu.counters.sent[F.SENSOR_ID] + silent.counters.sent[F.SENSOR_ID]
        for m in mons.values():
            assert m.wait_received(n, 30.0)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and not all(m.status()["dtcs"]["U0100"] & dtc.PENDING
                                                      for m in mons.values()):  # fmt: skip
            time.sleep(0.05)
        out = {}
        for name, m in mons.items():
            with m.lock:  # the watchdog ticks no more (a silence of seconds), the reads see one memory
                before = [m.obd.answer(r, True) for r in READS]
                status = m.status()
                cleared = m.obd.answer(b"\x04", True)
                after = [m.obd.answer(r, True) for r in READS]
            out[name] = (before, cleared, after, status)
        return out
    finally:
        for m in mons.values():
            m.stop()
        for b in (*buses.values(), ecu_bus):
            b.shutdown()


def _same_answers(got, ref, got_name, ref_name):
    """Every read answered byte for byte alike before and after the clear, the clear acknowledged by both."""
    for req, a, b in zip(READS, got[0], ref[0], strict=True):
        assert a == b, f"request {req.hex()}: {got_name} {a and a.hex()}, {ref_name} {b and b.hex()}"
    assert got[1] == ref[1] == b"\x44"
    for req, a, b in zip(READS, got[2], ref[2], strict=True):
        assert a == b, f"after the clear, request {req.hex()}: {got_name} {a and a.hex()}, {ref_name} {b and b.hex()}"


def test_c_core_answers_every_request_as_the_float32_core(answers):
    c, ref = answers["c"], answers["float32"]
    _same_answers(c, ref, "C", "Python float32")
    assert c[3]["core"] == "c" and ref[3]["core"] == "python"


def test_all_cores_report_the_same_dtcs(answers):
    i03, i07, i0a = (READS.index(bytes([s])) for s in (0x03, 0x07, 0x0A))
    for name, (before, _, after, status) in answers.items():
        assert _codes(before[i03]) == ["P0106", "P0507"], name  # `idlemon obd dtc`
        assert "U0100" in _codes(before[i07]), name
        assert _codes(before[i0a]) == ["P0106", "P0507"], name
        assert _codes(after[i03]) == [] and _codes(after[i0a]) == ["P0106", "P0507"], name
        assert status["mil"] and status["supervision"]["timeouts"] == 1, name
    assert len({tuple(sorted(s[3]["dtcs"].items())) for s in answers.values()}) == 1


def test_c_fixed_core_answers_every_request_as_the_python_fixed_core(answers):
    c, ref = answers["c-fixed"], answers["fixed"]
    _same_answers(c, ref, "C fixed", "Python fixed")
    assert c[3]["core"] == "c-fixed" and ref[3]["core"] == "fixed"


def test_fixed_core_answers_every_request_as_the_float32_core(answers):
    """On this drive the fixed-point core's mode 06 values round to the float32 core's too: every answer the same."""
    q, ref = answers["fixed"], answers["float32"]
    for req, a, b in zip(READS + READS, q[0] + q[2], ref[0] + ref[2], strict=True):
        assert a == b, f"request {req.hex()}: fixed {a and a.hex()}, float32 {b and b.hex()}"
