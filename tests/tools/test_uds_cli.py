"""`idlemon obd --protocol uds`: every action reads over OBD on UDS what the J1979 tester reads over services
01-0A, from an ECU that serves J1979-2 only; the sniffed requests carry no J1979 service."""

import dataclasses
import json

import can
import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.obd_isotp import ObdServer
from idlemon.tools import cli

from .. import dtc_states
from ..buses import unique_channel

pytestmark = [pytest.mark.bus, pytest.mark.usefixtures("no_bus_leaks")]
LIVE = obd_service.Live(map_kpa=22.46, rpm=800.5, speed_kph=0.0, coolant_c=85.0, iac_pct=4.93, frames_rx=9)


def _table(protocol):
    table = {s: dict(v) for s, v in TABLE.items()}
    table["uds"]["protocol"] = dataclasses.replace(TABLE["uds"]["protocol"], value=protocol)
    return table


def _state():
    st = dtc_states.confirmed()
    assert dtc.set_monitor_result(st, 0xE1, 0x80, 3.5, 0.0, 1.0) == dtc.MON_OK  # P0507 failed: shown
    assert dtc.set_monitor_result(st, 0xE2, 0x80, 1.79, 0.0, 1.0) == dtc.MON_OK  # P0106 failed: shown
    return st


class Rig(can.Listener):
    def __init__(self, protocol):
        self.channel = unique_channel("udscli")
        self.bus = can.Bus(interface="virtual", channel=self.channel)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.02)
        self.st = _state()
        self.server = ObdServer(self.bus, self.notifier, lambda: self.st, lambda: LIVE, table=_table(protocol))
        self.server.start()
        self.sids = []

    def on_message_received(self, msg):
        d = bytes(msg.data)
        if msg.arbitration_id in (0x7DF, 0x7E0) and d and d[0] >> 4 in (0, 1):
            self.sids.append(d[1] if d[0] >> 4 == 0 else d[2])

    def run(self, *args):
        return cli.main(["obd", "-i", "virtual", "-c", self.channel, *args, "--json"])

    def close(self):
        self.server.stop()
        self.notifier.stop()
        self.bus.shutdown()


ACTIONS = (["dtc"], ["pending"], ["permanent"], ["status"], ["freeze"], ["mode6"], ["pid", "0C", "0B", "05", "4C",
           "01", "0D"], ["vin"], ["clear"], ["dtc"], ["permanent"])  # fmt: skip


@pytest.mark.parametrize("physical", [False, True])
def test_every_action_reads_the_same_over_uds(capsys, physical):
    j1979, uds_rig = Rig("both"), Rig("j1979-2")
    try:
        extra = ["--physical"] if physical else []
        for action in ACTIONS:
            assert j1979.run(*action, *extra) == 0, action
            want = json.loads(capsys.readouterr().out)
            assert uds_rig.run(*action, *extra, "--protocol", "uds") == 0, action
            got = json.loads(capsys.readouterr().out)
            if action == ["vin"]:  # the CVN covers the calibration table, and the two ECUs' protocols differ
                assert got.pop("cvn") == obd_service.table_cvn(_table("j1979-2")).hex().upper()
                assert want.pop("cvn") == obd_service.table_cvn(_table("both")).hex().upper()
            assert got == want, action
        assert len(want["dtcs"]) == 3  # the permanent DTCs stay after the clear
        assert set(uds_rig.sids) <= {0x14, 0x19, 0x22} and not set(j1979.sids) & {0x14, 0x19}
    finally:
        uds_rig.close()
        j1979.close()


def test_uds_on_a_j1979_only_ecu_is_a_negative_answer(capsys):
    rig = Rig("j1979")
    try:
        assert rig.run("dtc", "--physical", "--protocol", "uds") == 1
        assert "NRC 11" in capsys.readouterr().err
    finally:
        rig.close()


class Broken(can.Listener):
    """An ECU whose 19 42 answer is shorter than its header."""

    def __init__(self):
        self.channel = unique_channel("udsbad")
        self.bus = can.Bus(interface="virtual", channel=self.channel)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.02)

    def on_message_received(self, msg):
        if msg.arbitration_id == 0x7E0 and bytes(msg.data[:3]) == b"\x05\x19\x42":
            data = b"\x03\x59\x42\x33\x55\x55\x55\x55"
            self.bus.send(can.Message(arbitration_id=0x7E8, data=data, is_extended_id=False))

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


def test_malformed_answer_is_reported_not_raised(capsys):
    ecu = Broken()
    try:
        code = cli.main(["obd", "-i", "virtual", "-c", ecu.channel, "pending", "--physical", "--protocol", "uds"])
        assert code == 1 and "malformed answer" in capsys.readouterr().err
    finally:
        ecu.close()
