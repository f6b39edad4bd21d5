"""Fixtures of the host tests: the OBD server, a scan tool and a sniffer on one virtual channel per test."""

import pytest

from .obd_rig import Ecu, ScanTool, Sniffer, three_confirmed


@pytest.fixture
def virtual_bus(request):
    channel = f"obd-{request.node.name}"
    kwargs = dict(interface="virtual", channel=channel)
    ecu = Ecu(kwargs, three_confirmed())
    tester = ScanTool(kwargs, timeout=0.5)
    sniff = Sniffer(kwargs)
    yield ecu, tester, sniff, channel
    sniff.close()
    tester.close()
    ecu.close()
