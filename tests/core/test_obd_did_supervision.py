"""DID FD03: the monitor's frame supervision counters by reason, read by a tester (byte-exact, and from the core)."""

import struct

from idlemon.firmware.core import frames as F
from idlemon.firmware.core import obd_service
from idlemon.firmware.core.monitor import MonitorCore
from idlemon.firmware.host import lda_cal
from idlemon.tools.tester import obd_client as oc

from .. import dtc_states


def test_fd03_byte_exact():
    live = obd_service.Live(supervision=(7, 3, 1, 2, 1, 0, 5, 4, 1, 2))
    ans = obd_service.handle(bytes.fromhex("22FD03"), False, dtc_states.confirmed(), live)
    assert ans.hex(" ").upper() == (
        "62 FD 03 00 00 00 07 00 00 00 03 00 00 00 01 00 00 00 02 00 00 00 01 00 00 00 00 "
        "00 00 00 05 00 00 00 04 00 00 00 01 00 00 00 02"
    )
    assert oc.decode_supervision(ans) == dict(zip(obd_service.SUPERVISION_FIELDS, live.supervision, strict=True))


def test_fd03_without_supervision_is_out_of_range_or_silent():
    st = dtc_states.confirmed()
    assert obd_service.handle(bytes.fromhex("22FD03"), False, st, obd_service.Live()) == bytes.fromhex("7F2231")
    assert obd_service.handle(bytes.fromhex("22FD03"), True, st, obd_service.Live()) is None


def test_monitor_counts_reach_the_tester():
    core = MonitorCore(lda_cal.load_array())
    core.on_status(0, F.pack_status(0, True, True, False, 1, 80.0, 0.0)[0])
    good = [F.pack_sensors(k % 16, 22.46, 800.0, 4.935)[0] for k in range(6)]
    bad_crc = bytes([good[2][0] ^ 0xFF]) + good[2][1:]
    frames = [good[0], good[1], good[1], bad_crc, good[2][:7], good[2], good[5]]  # repeat, CRC, DLC, 2 lost
    for i, data in enumerate(frames):
        core.on_sensor(5 * i, data)
    ans = obd_service.handle(bytes.fromhex("22FD03"), False, core.dtc, core.live_values())
    got = dict(zip(obd_service.SUPERVISION_FIELDS, struct.unpack(">10I", ans[3:]), strict=True))
    assert got["rx"] == 7 and got["used"] == 4
    assert (got["repeated"], got["wrong_crc"], got["wrong_dlc"], got["lost_frames"]) == (1, 1, 1, 2)
