"""Unmodified python-OBD (package ``obd`` 0.7.3) through the bridge's pty against the ECU on a virtual bus.

The ECU (``ecu_on_bus``, see elm327_fixtures.py: the monitor ECU after two operation cycles of the
simulator ECU with the valve and MAP faults) holds P0106 and P0507 confirmed with MIL on; the expected
values come from the ECU itself (its live values, freeze frames and mode 06 results). The two python-OBD
connections are session fixtures (python-OBD sleeps about 1 s while connecting with protocol "6", about 3 s
in automatic mode).
"""

import logging
import time

import obd
import pytest
from idlemon.firmware.core import dtc
from obd import OBDCommand, OBDStatus
from obd.protocols import ECU

from . import elm327_fixtures as fx

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks", "no_fd_leaks")]
VIN = fx.VIN
logging.getLogger("obd").setLevel(logging.CRITICAL)

IAC_MONITOR = OBDCommand("MONITOR_IAC", "IAC valve monitor (MID E1)", b"06E1", 0, obd.decoders.monitor,
                         ECU.ALL, False)
MAP_MONITOR = OBDCommand("MONITOR_MAP", "MAP rationality monitor (MID E2)", b"06E2", 0, obd.decoders.monitor,
                         ECU.ALL, False)


def _connect(ecu, **kw):
    rb = fx.RunningBridge(ecu.channel)
    conn = obd.OBD(rb.path, **kw)
    return rb, conn


@pytest.fixture(scope="session")
def scan_tool(ecu_on_bus):
    """python-OBD connected with protocol "6" (ATTP6, then 0100 and the PID/MID bitmaps)."""
    rb, conn = _connect(ecu_on_bus, protocol="6")
    try:
        yield conn, rb
    finally:
        conn.close()
        rb.stop()


@pytest.fixture(scope="session")
def scan_tool_auto(server_on_bus):
    """python-OBD in automatic mode (ATSP0, 0100 searching, ATDPN), against the server only: the search is
    the bridge's business, and python-OBD sleeps 3 s in this mode."""
    rb, conn = _connect(server_on_bus)
    try:
        yield conn, rb
    finally:
        conn.close()
        rb.stop()


@pytest.fixture
def tool(scan_tool, ecu_on_bus):
    ecu_on_bus.restore_faults()  # CLEAR_DTC in one test must not change the next
    return scan_tool[0]


def test_connect_with_protocol_6(scan_tool):
    conn, rb = scan_tool
    assert conn.status() == OBDStatus.CAR_CONNECTED
    assert conn.protocol_id() == "6"
    assert conn.protocol_name() == "ISO 15765-4 (CAN 11/500)"
    assert rb.engine.settings.headers  # python-OBD turned headers on (ATH1)


def test_connect_automatic_protocol(scan_tool_auto, server_on_bus):
    server_on_bus.restore_faults()
    conn, rb = scan_tool_auto
    assert conn.status() == OBDStatus.CAR_CONNECTED
    assert conn.protocol_id() == "6"
    assert rb.engine.execute("ATDPN") == ["A6"]
    assert sorted(c for c, _ in conn.query(obd.commands.GET_DTC).value) == ["P0106", "P0507"]


def test_supported_commands_from_the_bitmaps(tool):
    for cmd in ("STATUS", "COOLANT_TEMP", "INTAKE_PRESSURE", "RPM", "SPEED", "MIDS_A", "VIN"):
        assert tool.supports(obd.commands[cmd]), cmd
    assert not tool.supports(obd.commands.MAF)


def test_get_dtc_decodes_p0106_and_p0507(tool):
    codes = tool.query(obd.commands.GET_DTC).value
    assert sorted(code for code, _text in codes) == ["P0106", "P0507"]


def test_status_mil_on_two_dtcs(tool):
    status = tool.query(obd.commands.STATUS).value
    assert status.MIL is True
    assert status.DTC_count == 2
    assert status.ignition_type == "spark"


def test_freeze_frame_dtc(tool, ecu_on_bus):
    # python-OBD's FREEZE_DTC is 01 02, which J1979 defines for service 02 only: the ECU does not answer it
    # (no data). The service 02 form DTC_FREEZE_DTC (02 02) gives the DTC that stored freeze frame 0.
    frame0 = dtc.freeze_frames(ecu_on_bus.memory)[0]
    r = tool.query(obd.commands.DTC_FREEZE_DTC, force=True)
    assert r.value[0] == dtc.dtc_to_str(frame0["code"])
    assert r.value[0] in ("P0106", "P0507")
    rpm = tool.query(obd.commands.DTC_RPM, force=True)
    assert rpm.value.magnitude == pytest.approx(frame0["rpm"], abs=0.25)


def test_live_values(tool, ecu_on_bus):
    if ecu_on_bus.kind == "monitor":
        # The simulator has stopped: once its frames are older than the frame timeout the monitor's live values
        # are stale and their PIDs get no answer (never the last values as current ones).
        deadline = time.monotonic() + 10.0
        while ecu_on_bus.live().rpm == ecu_on_bus.live().rpm and time.monotonic() < deadline:
            time.sleep(0.1)
        for cmd in (obd.commands.RPM, obd.commands.INTAKE_PRESSURE, obd.commands.COOLANT_TEMP):
            assert tool.query(cmd).is_null(), cmd
    else:
        live = ecu_on_bus.live()
        assert tool.query(obd.commands.RPM).value.magnitude == pytest.approx(live.rpm, abs=0.25)
        assert tool.query(obd.commands.INTAKE_PRESSURE).value.magnitude == pytest.approx(live.map_kpa, abs=0.5)
        assert tool.query(obd.commands.COOLANT_TEMP).value.magnitude == pytest.approx(live.coolant_c, abs=0.5)
    assert tool.query(obd.commands.ELM_VOLTAGE).value.magnitude == pytest.approx(12.6)


def test_fast_mode_count_and_repeat(tool, scan_tool, ecu_on_bus):
    rb = scan_tool[1]
    count = len(dtc.codes_with(ecu_on_bus.memory, dtc.CONFIRMED))
    for _ in range(3):  # python-OBD sends 01011 the second time, then an empty line (repeat)
        assert tool.query(obd.commands.STATUS).value.DTC_count == count
    assert rb.engine.last_command == "01011"


def _scaled(uasid: int, raw: int) -> float:
    signed, scale, _unit = dtc.UASID[uasid]
    return (raw - 0x10000 if signed and raw >= 0x8000 else raw) * scale


def test_mode_06_monitor_results(tool, ecu_on_bus):
    assert tool.query(obd.commands.MIDS_A).value is not None
    results = dtc.monitor_results(ecu_on_bus.memory)
    for cmd, mid in ((IAC_MONITOR, 0xE1), (MAP_MONITOR, 0xE2)):
        got = {t.tid: t for t in tool.query(cmd, force=True).value.tests}
        want = {r[1]: r for r in results if r[0] == mid}
        # E1 81: P0506; E1 84, E1 85, E2 81: the fault estimator's magnitudes (signed UASIDs AF, FC)
        assert sorted(got) == sorted(want) == ([0x80, 0x81, 0x84, 0x85] if mid == 0xE1 else [0x80, 0x81])
        for tid, (_mid, _tid, uasid, value, vmin, vmax) in want.items():
            assert got[tid].value.magnitude == pytest.approx(_scaled(uasid, value))
            assert got[tid].min.magnitude == pytest.approx(_scaled(uasid, vmin))
            assert got[tid].max.magnitude == pytest.approx(_scaled(uasid, vmax))
    assert any(r[3] or r[5] for r in results if r[0] in (0xE1, 0xE2))  # the tests have completed: not all 0


def test_vin_multi_frame(tool):
    r = tool.query(obd.commands.VIN)
    assert len(r.messages[0].frames) == 3  # first frame + 2 consecutive frames, raw with headers
    assert bytes(r.messages[0].data[:20]) == b"\x49\x02\x01" + VIN.encode()  # python-OBD pads to 22
    # python-OBD 0.7.3 strips the characters \ x 0 1 2 from both ends of a decoded string
    assert r.value.decode() == VIN.strip("\\x012")


def test_clear_dtc(tool):
    assert tool.query(obd.commands.CLEAR_DTC).messages  # 44 came back
    assert tool.query(obd.commands.GET_DTC).value == []
    status = tool.query(obd.commands.STATUS).value
    assert status.MIL is False and status.DTC_count == 0


def test_python_obd_over_tcp_like_a_wifi_adapter(ecu_on_bus, bridge_on):
    ecu_on_bus.restore_faults()
    rb = bridge_on(ecu_on_bus.channel, "tcp")
    conn = obd.OBD(rb.path, protocol="6")  # socket://127.0.0.1:PORT: python-OBD probes the "baud rate" first
    try:
        assert conn.status() == OBDStatus.CAR_CONNECTED
        assert sorted(c for c, _ in conn.query(obd.commands.GET_DTC).value) == ["P0106", "P0507"]
        assert conn.query(obd.commands.STATUS).value.MIL is True
    finally:
        conn.close()
