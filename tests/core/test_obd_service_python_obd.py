"""Interop: python-OBD's own decoders (package `obd`) read our answers as we mean them.

python-OBD strips the mode and count bytes of a CAN mode 03 answer (`data[2:]`): an answer without the count
byte would decode wrongly, so this also guards the count byte.
"""

import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE

obd = pytest.importorskip("obd")
from obd.protocols.protocol import Message  # noqa: E402

LIVE = obd_service.Live(map_kpa=22.4, rpm=800.5, coolant_c=85.0, iac_pct=4.9)


def msg(data: bytes) -> Message:
    m = Message([])
    m.data = bytearray(data)
    return m


@pytest.fixture(scope="module")
def state():
    st = dtc.init(dtc.make_cal(TABLE))
    for cycle in range(2):
        dtc.operation_cycle_start(st)
        for t in (10_000 * cycle, 10_000 * cycle + 20):  # held for the pressure test's 20 ms fail debounce
            dtc.report(st, dtc.PRESSURE, True, t, 24.3, 801.0, 0.0, 4.9, 60.0)
        dtc.report(st, dtc.VALVE, True, 10_000 * cycle + 5, 22.5, 846.0, 0.0, 4.7, 61.0)
        dtc.report(st, dtc.LOST_COMM, True, 10_000 * cycle + 10)
        dtc.report(st, dtc.LOST_COMM, True, 10_000 * cycle + 1010)
    assert dtc.set_monitor_result(st, 0xE1, 0x80, 1.23, 0.0, 1.0) == dtc.MON_OK  # P0507 failed: published
    return st


def decode(cmd, req, st):
    return cmd.decode([msg(obd_service.handle(req, True, st, LIVE))])


def test_dtc_lists(state):
    codes = [c for c, _ in decode(obd.commands.GET_DTC, b"\x03", state)]
    assert codes == ["P0507", "P0106", "U0100"]
    assert [c for c, _ in decode(obd.commands.GET_CURRENT_DTC, b"\x07", state)] == codes
    assert decode(obd.commands.FREEZE_DTC, b"\x02\x02", state)[0] == "P0106"


def test_status_and_values(state):
    status = decode(obd.commands.STATUS, b"\x01\x01", state)
    assert status.MIL is True and status.DTC_count == 3
    assert status.ignition_type == "spark"
    assert decode(obd.commands.RPM, b"\x01\x0c", state).magnitude == 800.5
    assert decode(obd.commands.COOLANT_TEMP, b"\x01\x05", state).magnitude == 85
    assert decode(obd.commands.INTAKE_PRESSURE, b"\x01\x0b", state).magnitude == 22
    assert decode(obd.commands.OBD_COMPLIANCE, b"\x01\x1c", state) == "OBD-II as defined by the CARB"


def test_mode06_and_vin(state):
    mon = obd.decoders.monitor([msg(obd_service.handle(b"\x06\xe1", True, state, LIVE))])
    tests = mon.tests
    assert [t.tid for t in tests] == [0x80, 0x81, 0x84, 0x85]  # P0507, P0506, the fault estimator's two
    assert tests[0].value.magnitude == pytest.approx(1.23) and tests[0].max.magnitude == pytest.approx(1.0)
    assert not tests[0].passed  # P0507 testFailed: its deciding test fails
    assert decode(obd.commands.VIN, b"\x09\x02", state) == b"5DLMNTRS7S7000063"
