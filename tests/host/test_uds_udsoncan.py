"""udsoncan (an independent ISO 14229-1 client) over can-isotp against the real ObdServer on a virtual bus:
ReadDTCInformation, ReadDataByIdentifier with DID codecs, ClearDiagnosticInformation, TesterPresent,
DiagnosticSessionControl. Its own request encoders and response decoders check our layouts."""

import struct
import time

import can
import isotp
import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.host.obd_isotp import ObdServer, isotp_params

from .. import dtc_states
from ..buses import unique_channel

udsoncan = pytest.importorskip("udsoncan", reason="udsoncan is not installed (pip install idlemon[test])")
from udsoncan.client import Client  # noqa: E402
from udsoncan.connections import PythonIsoTpConnection  # noqa: E402
from udsoncan.exceptions import NegativeResponseException  # noqa: E402
from udsoncan.services import ReadDTCInformation  # noqa: E402

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks")]
LIVE = obd_service.Live(map_kpa=22.46, rpm=800.5, speed_kph=0.0, coolant_c=85.0, iac_pct=4.93)


class Scaled(udsoncan.DidCodec):
    """One struct field, raw * scale + offset (what a J1979 PID formula is)."""

    def __init__(self, fmt, scale=1.0, offset=0.0):
        self.fmt, self.scale, self.offset = fmt, scale, offset

    def encode(self, value):
        return struct.pack(self.fmt, int(round((value - self.offset) / self.scale)))

    def decode(self, payload):
        return struct.unpack(self.fmt, payload)[0] * self.scale + self.offset

    def __len__(self):
        return struct.calcsize(self.fmt)


DIDS = {
    0xF401: "BBBB",
    0xF405: Scaled(">B", 1.0, -40.0),
    0xF40B: Scaled(">B"),
    0xF40C: Scaled(">H", 0.25),
    0xF40D: Scaled(">B"),
    0xF44C: Scaled(">B", 100 / 255),
    0xF802: udsoncan.AsciiCodec(17),
    0xF806: ">L",
    0xF6E1: ">BBHHHBBHHHBBhhhBBhhh",  # P0507's, P0506's tests and the fault estimator's two: TID UASID value min max
    0xF190: udsoncan.AsciiCodec(17),  # ISO 14229-1's VIN DID: not served here (J1979-2 reads F802)
}


@pytest.fixture
def rig():
    channel = unique_channel("uds")
    ecu_bus = can.Bus(interface="virtual", channel=channel)
    ecu_notifier = can.Notifier(ecu_bus, [], timeout=0.02)
    holder = {"st": dtc_states.confirmed()}
    server = ObdServer(ecu_bus, ecu_notifier, lambda: holder["st"], lambda: LIVE)
    server.start()
    t_bus = can.Bus(interface="virtual", channel=channel)
    t_notifier = can.Notifier(t_bus, [], timeout=0.02)
    addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=0x7E0, rxid=0x7E8)
    stack = isotp.NotifierBasedCanStack(t_bus, t_notifier, address=addr, params=isotp_params())
    conn = PythonIsoTpConnection(stack)
    config = dict(udsoncan.configs.default_client_config, data_identifiers=DIDS, request_timeout=2.0,
                  p2_timeout=1.0, use_server_timing=False)  # fmt: skip
    try:
        with Client(conn, config=config) as client:
            yield client, server, holder
    finally:
        server.stop()
        t_notifier.stop()
        ecu_notifier.stop()
        t_bus.shutdown()
        ecu_bus.shutdown()


def test_read_dtc_information(rig):
    client, server, holder = rig
    r = client.read_dtc_information(ReadDTCInformation.Subfunction.reportWWHOBDDTCByMaskRecord, status_mask=0x08,
                                    severity_mask=0xFF, functional_group_id=0x33)  # fmt: skip
    req = ReadDTCInformation.make_request(ReadDTCInformation.Subfunction.reportWWHOBDDTCByMaskRecord, status_mask=0x08,
                                          severity_mask=0xFF, functional_group_id=0x33)  # fmt: skip
    assert req.get_payload().hex() == "19423308ff"  # udsoncan's order: group, status mask, severity mask
    d = r.service_data
    assert (d.functional_group_id, d.dtc_format, d.status_availability.get_byte_as_int()) == (0x33, 4, 0xFF)
    assert [(x.id, x.status.get_byte_as_int(), x.severity.check_at_next_exit) for x in d.dtcs] == [
        (0x050700, 0xAF, True), (0x010600, 0xAF, True), (0xC10000, 0xAF, True)]  # fmt: skip
    assert [x.id for x in client.get_dtc_by_status_mask(0x04).service_data.dtcs] == [0x050700, 0x010600, 0xC10000]
    assert client.get_number_of_dtc_by_status_mask(0x08).service_data.dtc_count == 3
    assert [x.id for x in client.get_supported_dtc().service_data.dtcs] == [0x050700, 0x010600, 0xC10000, 0x050600]

    ids = client.get_dtc_snapshot_identification().service_data.dtcs
    assert [(x.id, x.snapshots) for x in ids] == [(0x010600, [0]), (0x050700, [0]), (0xC10000, [0])]
    snap = client.get_dtc_snapshot_by_dtc_number(0x050700, record_number=0).service_data.dtcs[0]
    assert {s.did: s.data for s in snap.snapshots} == pytest.approx(
        {0xF405: 61.0, 0xF40B: 23.0, 0xF40C: 846.25, 0xF40D: 3.0, 0xF44C: 12 * 100 / 255}
    )  # MAP 22.5 kPa rounded half up
    assert {s.record_number for s in snap.snapshots} == {0}

    ext = client.get_dtc_extended_data_by_dtc_number(0x050700, record_number=0xFF, data_size=1).service_data.dtcs[0]
    assert [(e.record_number, e.raw_data) for e in ext.extended_data] == [(1, b"\x01"), (2, b"\0"), (3, b"\0"),
                                                                         (4, b"\x01")]  # fmt: skip
    with pytest.raises(NegativeResponseException) as nrc:
        client.get_dtc_snapshot_by_dtc_number(0x050701, record_number=0)  # no such DTC (FTB 01)
    assert nrc.value.response.code == 0x31


def test_permanent_dtcs_layout(rig):
    """19 55: udsoncan 1.26 encodes the request; its decoder expects a severity byte in each record, which
    ISO 14229-1 does not have for 0x55 (DTC + status, 4 bytes): the raw answer is checked instead."""
    client, server, holder = rig
    req = ReadDTCInformation.make_request(ReadDTCInformation.Subfunction.reportWWHOBDDTCWithPermanentStatus,
                                          functional_group_id=0x33)  # fmt: skip
    assert req.get_payload().hex() == "195533"
    resp = client.send_request(req)
    assert resp.positive and resp.get_payload().hex(" ") == "59 55 33 ff 04 05 07 00 af 01 06 00 af c1 00 00 af"


def test_read_data_by_identifier_with_codecs(rig):
    client, server, holder = rig
    values = client.read_data_by_identifier([0xF40C, 0xF40B, 0xF405]).service_data.values
    assert values == pytest.approx({0xF40C: 800.5, 0xF40B: 22.0, 0xF405: 85.0})
    assert client.read_data_by_identifier(0xF802).service_data.values[0xF802] == "5DLMNTRS7S7000063"
    # 44: CCM supported and not complete (the P0506 test has not run in this memory)
    assert client.read_data_by_identifier(0xF401).service_data.values[0xF401] == (0x83, 0x44, 0, 0)
    assert dtc.set_monitor_result(holder["st"], 0xE1, 0x80, 3.5, 0.0, 1.0) == dtc.MON_OK  # P0507 failed: shown
    mon = client.read_data_by_identifier(0xF6E1).service_data.values[0xF6E1]
    assert mon == (0x80, 0x03, 350, 0, 100, 0x81, 0x03, 0, 0, 0, 0x84, 0xAF, 0, 0, 0, 0x85, 0xAF, 0, 0, 0)
    with pytest.raises(NegativeResponseException) as nrc:
        client.read_data_by_identifier(0xF190)
    assert nrc.value.response.code == 0x31


def test_clear_tester_present_session(rig):
    client, server, holder = rig
    s = client.change_session(1).service_data
    assert (s.session_echo, s.p2_server_max, s.p2_star_server_max) == (1, 0.05, 5.0)
    assert client.tester_present().positive
    answers = server.answers
    with client.suppress_positive_response:
        client.tester_present()
    time.sleep(0.2)
    assert server.answers == answers  # 3E 80: no answer sent
    assert client.clear_dtc(0xFFFF33).positive
    assert client.get_number_of_dtc_by_status_mask(0x08).service_data.dtc_count == 0
    assert dtc.permanent_codes(holder["st"]) == [0x0507, 0x0106, 0xC100]
    with pytest.raises(NegativeResponseException) as nrc:
        client.clear_dtc(0x050700)  # one DTC: refused, emissions data is cleared together
    assert nrc.value.response.code == 0x31
