"""DID FD04: the IAC valve monitor's enable statistics (frames tested / suspended this cycle), byte-exact and from
the core: speed held far off the set point suspends the valve test, and the tester reads it."""

from idlemon.firmware.core import frames as F
from idlemon.firmware.core import obd_service
from idlemon.firmware.core.monitor import MonitorCore
from idlemon.firmware.host import lda_cal
from idlemon.tools.tester import obd_client as oc

from .. import dtc_states


def test_fd04_byte_exact():
    live = obd_service.Live(enable=(0x01020304, 7))
    ans = obd_service.handle(bytes.fromhex("22FD04"), False, dtc_states.confirmed(), live)
    assert ans.hex(" ").upper() == "62 FD 04 01 02 03 04 00 00 00 07"
    got = oc.decode_enable(ans)
    assert got["valve_frames_tested"] == 0x01020304 and got["valve_frames_suspended"] == 7


def test_fd04_without_statistics_is_out_of_range_or_silent():
    st = dtc_states.confirmed()
    assert obd_service.handle(bytes.fromhex("22FD04"), False, st, obd_service.Live()) == bytes.fromhex("7F2231")
    assert obd_service.handle(bytes.fromhex("22FD04"), True, st, obd_service.Live()) is None


def read(core):
    return oc.decode_enable(obd_service.handle(bytes.fromhex("22FD04"), False, core.dtc, core.live_values()))


def test_speed_off_the_set_point_is_counted_as_suspended():
    core = MonitorCore(lda_cal.load_array())
    core.on_status(0, F.pack_status(0, True, True, False, 1, 85.0, 0.0)[0])
    k = 0
    for rpm, n in ((800.0, 4000), (950.0, 400)):  # steady idle, then 150 rpm above the set point for 2 s
        for _ in range(n):
            core.on_sensor(5 * k, F.pack_sensors(k % 16, 22.46, rpm, 4.935)[0])
            k += 1
        if rpm == 800.0:
            steady = read(core)
    end = read(core)
    assert steady["valve_frames_tested"] > 0
    assert end["valve_frames_suspended"] - steady["valve_frames_suspended"] >= 300
    assert abs(end["valve_suspended_pct"] - core.valve_suspended_pct()) < 0.01
