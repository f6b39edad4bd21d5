"""Service handler byte-exact against hand-checked answers (SAE J1979 on CAN, see docs/obd.md).

Bitmaps worked by hand: PIDs 01 05 0B 0C 0D 1C 20 -> 88 38 00 11; 30 40 -> 00 01 00 01; 41 4C -> 80 10 00 00.
"""

import struct

import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE

from .. import dtc_states

LIVE = obd_service.Live(
    map_kpa=22.46,
    rpm=800.5,
    speed_kph=0,
    coolant_c=85,
    iac_pct=4.93,
    engine_running=True,
    frames_rx=23600,
    frames_rejected=3,
    frame_gaps=1,
    alarms=2,
)


# the fault estimator's magnitude tests of MID E1 (signed 0.01 %): not completed while it does not run
E1_EST = " E1 84 AF 00 00 00 00 00 00 E1 85 AF 00 00 00 00 00 00"


@pytest.fixture(scope="module")
def cal():
    return dtc.make_cal(TABLE)


@pytest.fixture
def fresh(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    return st


@pytest.fixture
def three_confirmed(cal):
    """P0507, P0106 and U0100 confirmed over two failing cycles, P0106 failing first."""
    return dtc_states.confirmed(cal)


def ask(hexreq, st, functional=False, live=LIVE):
    ans = obd_service.handle(bytes.fromhex(hexreq), functional, st, live)
    return None if ans is None else ans.hex(" ").upper()


# --- service 01 ---------------------------------------------------------------------------------------------
def test_01_support_bitmaps(fresh):
    assert ask("01 00", fresh) == "41 00 88 38 00 11"
    assert ask("01 20", fresh) == "41 20 00 01 00 01"
    assert ask("01 40", fresh) == "41 40 80 10 00 00"
    assert ask("01 00 20 40", fresh) == "41 00 88 38 00 11 20 00 01 00 01 40 80 10 00 00"


def test_01_monitor_status_fresh_and_with_dtcs(fresh, three_confirmed):
    # fresh: MIL off, 0 DTCs; CCM supported (04) and not complete since clear (40)
    assert ask("01 01", fresh) == "41 01 00 44 00 00"
    assert ask("01 41", fresh) == "41 41 00 44 00 00"
    # three confirmed with MIL: A = 80 | 3; the P0506 test has not completed (40): the CCM is not ready
    assert ask("01 01", three_confirmed) == "41 01 83 44 00 00"
    assert ask("01 41", three_confirmed) == "41 41 00 44 00 00"


def test_01_values(fresh):
    # coolant 85 C -> 7D; MAP 22.46 -> 16; 800.5 rpm * 4 = 3202 = 0C 82; speed 00; OBD standard 01;
    # warm-ups since clear 00; IAC 4.93 % * 255 / 100 = 12.57 -> 0D
    assert ask("01 05 0B 0C 0D 1C 30", fresh) == "41 05 7D 0B 16 0C 0C 82 0D 00 1C 01 30 00"
    assert ask("01 4C", fresh) == "41 4C 0D"


def test_01_pid_count_and_unsupported(fresh):
    assert ask("01 05 05 05 05 05 05", fresh) == "41" + " 05 7D" * 6
    assert ask("01 05 05 05 05 05 05 05", fresh) == "7F 01 12"  # 7 PIDs
    assert ask("01 05 05 05 05 05 05 05", fresh, functional=True) is None
    assert ask("01", fresh) == "7F 01 12"
    assert ask("01 02", fresh) is None  # nothing supported: no answer on either ID (J1979)
    assert ask("01 02", fresh, functional=True) is None
    assert ask("01 02 0C", fresh) == "41 0C 0C 82"  # unsupported PID left out
    assert ask("01 0B", fresh, live=obd_service.Live()) is None  # MAP not available (NaN)


def test_01_saturation():
    st = dtc.init(dtc.make_cal(TABLE))
    live = obd_service.Live(map_kpa=300.0, rpm=20000.0, speed_kph=-3, coolant_c=-60.0, iac_pct=120.0)
    assert ask("01 0B 0C 0D 05 4C", st, live=live) == "41 0B FF 0C FF FF 0D 00 05 00 4C FF"


# --- service 02 ---------------------------------------------------------------------------------------------
def test_02_without_frame(fresh):
    assert ask("02 02 00", fresh) == "42 02 00 00 00"
    assert ask("02 02", fresh) == "42 02 00 00"
    assert ask("02 0C 00", fresh) is None  # no frame stored: nothing to answer
    assert ask("02 0C", fresh, functional=True) is None
    assert ask("02 00 00", fresh) == "42 00 00 48 38 00 01"


def test_02_freeze_frames(three_confirmed):
    # frame 0 = P0106 (stored first), refreshed at confirmation: MAP 24.26 -> 18, 801 rpm -> 0C 84,
    # coolant 60 -> 64, IAC 4.9 % -> 12.495 -> 0C, speed 0
    st = three_confirmed
    assert ask("02 02 00", st) == "42 02 00 01 06"
    assert ask("02 02", st) == "42 02 01 06"
    assert ask("02 0B 00 0C 00 05 00", st) == "42 0B 00 18 0C 00 0C 84 05 00 64"
    assert ask("02 0C", st) == "42 0C 0C 84"
    # frame 1 = P0507: 846.25 rpm -> 3385 = 0D 39, speed 3, IAC 4.72 % -> 12.04 -> 0C, MAP 22.5 -> 23 = 17
    # (the core's one rounding rule, floor(x + 0.5): a tie goes up, not to the even neighbour)
    assert (
        ask("02 02 01 0C 01 0D 01 4C 01 0B 01", st) == "42 02 01 05 07 0C 01 0D 39 0D 01 03 4C 01 0C 0B 01 17"
    )
    # frame 2 = U0100, snapshot taken when the 1000 ms debounce ran out (coolant 62 -> 66)
    assert ask("02 02 02 05 02", st) == "42 02 02 C1 00 05 02 66"
    assert ask("02 02 03", st) is None  # no frame 3
    assert ask("02 0C 00 0C", st) == "7F 02 12"  # odd length > 1


# --- services 03 07 0A 04 ----------------------------------------------------------------------------------
def test_dtc_lists_empty(fresh):
    assert ask("03", fresh) == "43 00"
    assert ask("07", fresh) == "47 00"
    assert ask("0A", fresh) == "4A 00"
    assert ask("03 00", fresh) == "7F 03 12"


def test_dtc_lists_three_codes(three_confirmed):
    st = three_confirmed
    assert ask("03", st) == "43 03 05 07 01 06 C1 00"
    assert ask("07", st) == "47 03 05 07 01 06 C1 00"
    assert ask("0A", st) == "4A 03 05 07 01 06 C1 00"
    assert len(obd_service.handle(b"\x03", True, st, LIVE)) == 8  # > 7 bytes: a multi-frame ISO-TP answer


def test_clear(three_confirmed):
    st = three_confirmed
    assert dtc.set_monitor_result(st, 0xE1, 0x80, 3.5, 0.0, 1.0) == dtc.MON_OK  # P0507 failed: published
    # 81: P0506's test, not completed
    assert ask("06 E1", st) == "46 E1 80 03 01 5E 00 00 00 64" + " E1 81 03 00 00 00 00 00 00" + E1_EST
    assert ask("04", st, functional=True) == "44"
    assert ask("03", st) == "43 00"
    assert ask("07", st) == "47 00"
    assert ask("0A", st) == "4A 03 05 07 01 06 C1 00"  # permanent DTCs survive
    assert ask("01 01", st) == "41 01 00 44 00 00"
    assert ask("02 02 00", st) == "42 02 00 00 00"
    assert ask("06 E1", st) == "46 E1 80 03 00 00 00 00 00 00 E1 81 03 00 00 00 00 00 00" + E1_EST
    assert ask("04 00", st) == "7F 04 12"


def test_clear_refused_while_running_when_calibrated(three_confirmed):
    cal = obd_service.make_cal(TABLE)
    refusing = obd_service.ObdCal(**{**cal.__dict__, "refuse_clear_running": True})
    assert obd_service.handle(b"\x04", False, three_confirmed, LIVE, refusing).hex() == "7f0422"
    assert obd_service.handle(b"\x03", False, three_confirmed, LIVE, refusing).hex() == "430305070106c100"
    stopped = obd_service.Live(engine_running=False)
    assert obd_service.handle(b"\x04", False, three_confirmed, stopped, refusing).hex() == "44"


# --- service 06 ---------------------------------------------------------------------------------------------
def test_06_bitmaps(fresh):
    assert ask("06 00", fresh) == "46 00 00 00 00 01"
    assert ask("06 C0", fresh) == "46 C0 00 00 00 01"
    assert ask("06 E0", fresh) == "46 E0 E0 00 00 00"
    assert ask("06 00 20 E0", fresh) == "46 00 00 00 00 01 20 00 00 00 01 E0 E0 00 00 00"


def test_06_results(fresh):
    st = fresh
    dtc.set_monitor_result(st, 0xE1, 0x80, 0.35, 0.0, 1.0)  # 35 = 00 23, 100 = 00 64
    assert ask("06 E1", st) == "46 E1 80 03 00 23 00 00 00 64" + " E1 81 03 00 00 00 00 00 00" + E1_EST
    dtc.set_monitor_result(st, 0xE3, 0x80, 12.0, 0.0, 1250.0)  # 1250 = 04 E2
    assert ask("06 E3", st) == "46 E3 80 10 00 0C 00 00 04 E2"
    assert ask("06 E2", st) == "46 E2 80 03 00 00 00 00 00 00 E2 81 FC 00 00 00 00 00 00"
    assert ask("06 E4", st) is None  # not a supported MID
    assert ask("06 E4", st, functional=True) is None
    assert ask("06 E1 E2", st) == "7F 06 12"
    assert ask("06", st) == "7F 06 12"


# --- service 09 ---------------------------------------------------------------------------------------------
def test_09(fresh):
    assert ask("09 00", fresh) == "49 00 54 40 00 00"  # 02 04 06 0A
    assert ask("09 02", fresh) == "49 02 01 " + b"5DLMNTRS7S7000063".hex(" ").upper()
    assert ask("09 04", fresh) == "49 04 01 " + b"IDLEMON-CAL-0001".hex(" ").upper()
    assert ask("09 0A", fresh) == "49 0A 01 " + (b"ECM-IdleMonitor" + b"\0" * 5).hex(" ").upper()
    cvn = obd_service.handle(b"\x09\x06", False, fresh, LIVE)
    assert cvn[:3] == b"\x49\x06\x01" and cvn[3:] == obd_service.table_cvn(TABLE) and len(cvn) == 7
    assert ask("09 08", fresh) is None  # not a supported InfoType
    assert ask("09 08", fresh, functional=True) is None
    assert ask("09 02 04", fresh) == "7F 09 12"


def test_cvn_follows_the_calibration():
    import dataclasses

    table = {s: dict(v) for s, v in TABLE.items()}
    table["dtc"]["confirm_cycles"] = dataclasses.replace(table["dtc"]["confirm_cycles"], value=3)
    assert obd_service.table_cvn(table) != obd_service.table_cvn(TABLE)


# --- service 22 and others ----------------------------------------------------------------------------------
def test_22_records(three_confirmed):
    st = three_confirmed
    assert ask("22 FD 00", st) == "62 FD 00 " + struct.pack(">IIII", 23600, 3, 1, 2).hex(" ").upper()
    # per DTC: code, status AF (confirmed, MIL), 1 failing cycle ended, 0 passing, 0 warm-ups, permanent 1
    assert ask("22 FD 01", st) == ("62 FD 01 04 05 07 AF 01 00 00 01 01 06 AF 01 00 00 01 C1 00 AF 01 00 00 01"
                                   " 05 06 50 00 00 00 00")  # P0506: not completed, nothing stored
    assert ask("22 FD 03", st) == "7F 22 31"
    assert ask("22 FD", st) == "7F 22 13"


def test_unsupported_services(fresh):
    assert ask("05", fresh) == "7F 05 11"
    assert ask("3E 00", fresh) == "7F 3E 11"
    assert ask("3E 00", fresh, functional=True) is None
    assert ask("43 00", fresh) is None  # an answer is never answered
    assert ask("7F 01 12", fresh) is None
    assert obd_service.handle(b"", False, fresh, LIVE) is None


def test_22_freeze_frames_full_resolution(three_confirmed, fresh):
    assert ask("22 FD 02", fresh) == "62 FD 02 00"
    # P0106: 2426 = 09 7A, 801 rpm * 4 = 3204 = 0C 84, speed 0, 60 C -> 64, 490 = 01 EA, tick 10100 = 27 74
    # P0507: 2250 = 08 CA, 3385 = 0D 39, 3 km/h, 61 C -> 65, 472 = 01 D8, tick 10200 = 27 D8
    # U0100: 2300 = 08 FC, 3200 = 0C 80, 0, 62 C -> 66, 500 = 01 F4, tick 11300 = 2C 24
    assert ask("22 FD 02", three_confirmed) == (
        "62 FD 02 03 "
        "01 06 09 7A 0C 84 00 64 01 EA 00 00 27 74 "
        "05 07 08 CA 0D 39 03 65 01 D8 00 00 27 D8 "
        "C1 00 08 FC 0C 80 00 66 01 F4 00 00 2C 24"
    )
