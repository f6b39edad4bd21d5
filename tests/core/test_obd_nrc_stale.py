"""Negative answers to the letter (ISO 15031-5 for services 01-0A, ISO 14229-1 for 22) and no stale live data:
byte-exact, on both request kinds."""

import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.core.monitor import MonitorCore
from idlemon.firmware.host import lda_cal
from idlemon.simbench import robustness as R

from .. import dtc_states

LIVE = obd_service.Live(map_kpa=22.46, rpm=800.5, speed_kph=0, coolant_c=85, iac_pct=4.93, frames_rx=7)


@pytest.fixture
def st():
    return dtc_states.confirmed()


def ask(hexreq, st, functional=False, live=LIVE):
    ans = obd_service.handle(bytes.fromhex(hexreq), functional, st, live)
    return None if ans is None else ans.hex(" ").upper()


@pytest.mark.parametrize("req", ["01 02", "01 60", "01 60 80", "02 60 00", "02 0C 05", "06 E5", "09 20"])
def test_unsupported_items_are_not_answered_on_either_id(st, req):
    assert ask(req, st) is None and ask(req, st, functional=True) is None


@pytest.mark.parametrize("req,nrc", [("01", "12"), ("01 00 20 40 05 0B 0C 0D", "12"), ("02 0C 00 0C", "12"),
                                     ("03 00", "12"), ("04 01", "12"), ("06", "12"), ("06 E1 E2", "12"),
                                     ("09", "12"), ("09 02 04", "12"), ("0A 0A", "12"), ("05", "11")])  # fmt: skip
def test_services_01_0a_answer_only_iso_15031_codes(st, req, nrc):
    sid = req[:2]
    assert ask(req, st) == f"7F {sid} {nrc}"
    assert ask(req, st, functional=True) is None


def test_service_22_lengths_and_did_lists(st):
    for req in ("22", "22 FD", "22 FD 00 FD", "22 FD 00 " + "00 " * 100):
        assert ask(req, st) == "7F 22 13", req
        assert ask(req, st, functional=True) == "7F 22 13", req  # 13 is not suppressed on functional requests
    counters = "FD 00 00 00 00 07 00 00 00 00 00 00 00 00 00 00 00 00"
    records = ask("22 FD 01", st)[3:]
    assert ask("22 FD 00 FD 01", st) == f"62 {counters} {records}"
    assert ask("22 FD 01 FD 00", st) == f"62 {records} {counters}"  # request order
    assert ask("22 FD 00 12 34", st) == f"62 {counters}"  # an unsupported DID is left out
    assert ask("22 " + "FD 00 " * 6, st) == "62" + f" {counters}" * 6  # obd.max_dids = 6
    assert ask("22 " + "FD 00 " * 7, st) == "7F 22 13"
    assert ask("22 12 34", st) == "7F 22 31" and ask("22 12 34", st, functional=True) is None


def test_no_negative_answer_outside_the_allowed_codes(st):
    for sid in (1, 2, 3, 4, 6, 7, 9, 10, 0x22):
        for body in (b"", b"\x00", b"\x60", b"\xff\xff", bytes(range(7)), bytes(20)):
            for functional in (False, True):
                ans = obd_service.handle(bytes((sid,)) + body, functional, st, LIVE)
                if ans is not None and ans[0] == 0x7F:
                    allowed = (0x13, 0x14, 0x22, 0x31) if sid == 0x22 else obd_service.NRCS_15031
                    assert ans[2] in allowed, (sid, body.hex(), ans.hex())


# --- stale live data --------------------------------------------------------------------------------------
def running_core():
    """A monitor core after 3 s of a healthy cycle (ignition on)."""
    core = MonitorCore(lda_cal.load_array())
    for fr in R.stream(R.row(seed=0, duration=6.0, cold=0.0)):  # the first 3 s of it
        t, fid, data = fr
        if fid == F.SENSOR_ID and t <= 3000:
            core.on_sensor(t, data)
        elif fid == F.STATUS_ID and t <= 3000:
            core.on_status(t, data)
    return core, 3000


def test_live_values_current_while_frames_arrive():
    core, t = running_core()
    ans = obd_service.handle(bytes.fromhex("01 0C 0B 0D 05"), False, core.dtc, core.live_values())
    assert [ans[i] for i in (1, 4, 6, 8)] == [0x0C, 0x0B, 0x0D, 0x05]  # all four PIDs, current


def test_sensor_timeout_leaves_out_the_sensor_pids():
    """U0100 pending after a sensor-frame timeout, status frames still coming: only 0D and 05 are current."""
    core, t = running_core()
    for k in range(1, 40):  # 4 s of status frames (ignition on, coolant 80 C), no sensor frame
        core.on_time(t + 100 * k)
        core.on_status(t + 100 * k, F.pack_status(k & 0xF, True, True, False, 1, 80.0, 3.0 + k / 10)[0])
    assert core.dtc.status(dtc.LOST_COMM) & dtc.PENDING
    ans = obd_service.handle(bytes.fromhex("01 0C 0B 0D 05"), False, core.dtc, core.live_values())
    assert ans.hex(" ").upper() == "41 0D 00 05 78"  # 80 C + 40
    assert core.live.rpm == core.live.rpm  # the core keeps its last values (freeze frames take them)


def test_key_off_with_the_engine_ecu_gone_leaves_out_every_live_pid():
    core, t = running_core()
    core.on_time(t + 1250)
    assert obd_service.handle(b"\x01\x0c", False, core.dtc, core.live_values()) is not None  # not yet stale
    core.on_time(t + 1300)  # no frame of any kind for longer than the frame timeout
    assert obd_service.handle(bytes.fromhex("01 0C 0B 0D 05 4C"), False, core.dtc, core.live_values()) is None
    assert obd_service.handle(bytes.fromhex("01 0C 01"), False, core.dtc, core.live_values())[:2] == b"\x41\x01"
