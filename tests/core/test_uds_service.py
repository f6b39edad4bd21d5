"""OBD on UDS (SAE J1979-2 / ISO 14229-1) byte-exact, per service and sub-function, against hand-checked answers.

The memory (tests/dtc_states.py): P0106, P0507, U0100 confirmed, status AF, freeze frames stored in that order.
P0507's frame (refreshed at confirmation): 22.5 kPa -> 17 (floor(x + 0.5)), 846.25 rpm -> 0D 39, 3 km/h -> 03,
61 C -> 65, IAC 4.72 % -> 4.72 * 255 / 100 = 12.04 -> 0C.
"""

import dataclasses

import pytest
from idlemon.firmware.core import dtc, obd_service, uds_service
from idlemon.firmware.core.calibration import TABLE

from .. import dtc_states

LIVE = obd_service.Live(map_kpa=22.46, rpm=800.5, speed_kph=0, coolant_c=85, iac_pct=4.93, engine_running=True,
                frames_rx=23600, frames_rejected=3, frame_gaps=1, alarms=2)  # fmt: skip
UCAL = uds_service.make_cal(TABLE)


@pytest.fixture(scope="module")
def cal():
    return dtc.make_cal(TABLE)


@pytest.fixture
def fresh(cal):
    st = dtc.init(cal)
    dtc.operation_cycle_start(st)
    return st


@pytest.fixture
def confirmed(cal):
    return dtc_states.confirmed(cal)


def ask(hexreq, st, functional=False, live=LIVE, ucal=UCAL, ocal=None):
    ans = uds_service.handle(bytes.fromhex(hexreq), functional, st, live, ocal, ucal)
    return None if ans is None else ans.hex(" ").upper()


# --- 19 ReadDTCInformation ----------------------------------------------------------------------------------
def test_19_42_wwh_obd_confirmed_and_pending(confirmed, fresh):
    recs = "40 05 07 00 AF 40 01 06 00 AF 40 C1 00 00 AF"  # severity 40, 3-byte DTC (FTB 00), status AF
    assert ask("19 42 33 08 FF", confirmed) == "59 42 33 FF E0 04 " + recs
    assert ask("19 42 33 04 FF", confirmed) == "59 42 33 FF E0 04 " + recs
    assert ask("19 42 33 08 FF", fresh) == "59 42 33 FF E0 04"  # none confirmed: header only
    assert ask("19 42 33 08 20", confirmed) == "59 42 33 FF E0 04"  # severity mask misses 40
    assert ask("19 42 33 10 FF", fresh) == ("59 42 33 FF E0 04 40 05 07 00 50 40 01 06 00 50 40 C1 00 00 50"
                                             " 40 05 06 00 50")  # P0506 too: not completed


def test_19_42_other_group_and_length(confirmed):
    assert ask("19 42 D0 08 FF", confirmed) == "7F 19 31"
    assert ask("19 42 D0 08 FF", confirmed, functional=True) is None
    assert ask("19 42 33 08", confirmed) == "7F 19 13"
    assert ask("19 42 33 08", confirmed, functional=True) == "7F 19 13"  # 13 is sent to functional requests


def test_19_55_permanent_survives_a_clear(confirmed):
    perm = "59 55 33 FF 04 05 07 00 AF 01 06 00 AF C1 00 00 AF"
    assert ask("19 55 33", confirmed) == perm
    assert ask("14 FF FF 33", confirmed) == "54"
    assert ask("19 55 33", confirmed) == "59 55 33 FF 04 05 07 00 50 01 06 00 50 C1 00 00 50"
    assert ask("19 42 33 08 FF", confirmed) == "59 42 33 FF E0 04"
    assert ask("19 55 34", confirmed) == "7F 19 31"


def test_19_01_02_0a(confirmed, fresh):
    assert ask("19 01 08", confirmed) == "59 01 FF 04 00 03"
    assert ask("19 01 01", fresh) == "59 01 FF 04 00 00"
    assert ask("19 01 50", fresh) == "59 01 FF 04 00 04"  # four DTCs not completed
    assert ask("19 02 08", confirmed) == "59 02 FF 05 07 00 AF 01 06 00 AF C1 00 00 AF"
    assert ask("19 02 08", fresh) == "59 02 FF"
    assert ask("19 02 00", confirmed) == "59 02 FF"  # mask 0 matches nothing
    assert ask("19 0A", fresh) == "59 0A FF 05 07 00 50 01 06 00 50 C1 00 00 50 05 06 00 50"


def test_19_03_04_snapshot_is_the_freeze_frame(confirmed, fresh):
    assert ask("19 03", confirmed) == "59 03 01 06 00 00 05 07 00 00 C1 00 00 00"  # storage order
    assert ask("19 03", fresh) == "59 03"
    dids = "00 05 F4 05 65 F4 0B 17 F4 0C 0D 39 F4 0D 03 F4 4C 0C"
    assert ask("19 04 05 07 00 00", confirmed) == "59 04 05 07 00 AF " + dids
    assert ask("19 04 05 07 00 FF", confirmed) == "59 04 05 07 00 AF " + dids
    # the same values as service 02 of frame 1 (P0507's)
    assert ask("02 0B 01 0C 01 05 01", confirmed) == "42 0B 01 17 0C 01 0D 39 05 01 65"
    assert ask("19 04 05 07 00 00", fresh) == "59 04 05 07 00 50"  # no frame stored: DTC and status only
    assert ask("19 04 05 07 00 01", confirmed) == "7F 19 31"  # no such record
    assert ask("19 04 05 07 29 00", confirmed) == "7F 19 31"  # no such DTC (other FTB)
    assert ask("19 04 05 07 00", confirmed) == "7F 19 13"


def test_19_06_extended_data(confirmed):
    assert ask("19 06 05 07 00 FF", confirmed) == "59 06 05 07 00 AF 01 01 02 00 03 00 04 01"
    assert ask("19 06 05 07 00 04", confirmed) == "59 06 05 07 00 AF 04 01"
    assert ask("19 06 05 07 00 FE", confirmed) == "7F 19 31"  # no regulated OBD records
    assert ask("19 06 05 07 00 05", confirmed) == "7F 19 31"


def test_19_unsupported_subfunction_and_suppress_bit(confirmed):
    assert ask("19 14", confirmed) == "7F 19 12"
    assert ask("19 14", confirmed, functional=True) is None
    assert ask("19", confirmed) == "7F 19 13"
    assert ask("19 81 08", confirmed) is None  # suppressPosRspMsgIndicationBit
    assert ask("19 81", confirmed) == "7F 19 13"  # negative answers are never suppressed


def test_ftb_is_a_calibration(confirmed):
    ucal = dataclasses.replace(UCAL, ftb=(0x00, 0x29, 0x00, 0x00))  # one per DTC entry
    assert ask("19 02 08", confirmed, ucal=ucal) == "59 02 FF 05 07 00 AF 01 06 29 AF C1 00 00 AF"
    assert ask("19 06 01 06 29 04", confirmed, ucal=ucal) == "59 06 01 06 29 AF 04 01"


# --- 14 ClearDiagnosticInformation -----------------------------------------------------------------------------
def test_14_groups(confirmed):
    assert ask("14 05 07 00", confirmed) == "7F 14 31"  # one DTC: emissions data is cleared together
    assert ask("14 FF FF 34", confirmed) == "7F 14 31"
    assert ask("14 FF FF", confirmed) == "7F 14 13"
    assert ask("14 FF FF 33 00", confirmed) == "7F 14 13"  # no memory selection
    assert ask("19 01 08", confirmed) == "59 01 FF 04 00 03"  # nothing cleared so far
    assert ask("14 FF FF FF", confirmed, functional=True) == "54"
    assert ask("03", confirmed) == "43 00"


def test_14_refused_while_running(confirmed):
    refusing = dataclasses.replace(obd_service.make_cal(TABLE), refuse_clear_running=True)
    assert ask("14 FF FF 33", confirmed, ocal=refusing) == "7F 14 22"
    assert ask("14 FF FF 33", confirmed, functional=True, ocal=refusing) == "7F 14 22"
    assert ask("19 01 08", confirmed) == "59 01 FF 04 00 03"
    stopped = dataclasses.replace(LIVE, engine_running=False)
    assert ask("14 FF FF 33", confirmed, live=stopped, ocal=refusing) == "54"


# --- 22 ReadDataByIdentifier -----------------------------------------------------------------------------------
def test_22_pid_dids_are_service_01(fresh, confirmed):
    assert ask("22 F4 0C F4 0B F4 05", fresh) == "62 F4 0C 0C 82 F4 0B 16 F4 05 7D"
    assert ask("01 0C 0B 05", fresh) == "41 0C 0C 82 0B 16 05 7D"
    assert ask("22 F4 00", fresh) == "62 F4 00 88 38 00 11"
    assert ask("22 F4 01", confirmed) == "62 F4 01 83 44 00 00"  # the P0506 test has not run: CCM not ready
    assert ask("22 F4 0C F4 02 F4 0D", fresh) == "62 F4 0C 0C 82 F4 0D 00"  # unsupported DID left out
    no_map = dataclasses.replace(LIVE, map_kpa=float("nan"))
    assert ask("22 F4 0B", fresh, live=no_map) == "7F 22 31"
    assert ask("22 F4 0B", fresh, functional=True, live=no_map) is None


def test_22_monitor_dids(fresh):
    assert ask("22 F6 00", fresh) == "62 F6 00 00 00 00 01"
    assert ask("22 F6 E0", fresh) == "62 F6 E0 E0 00 00 00"
    assert dtc.set_monitor_result(fresh, 0xE1, 0x80, 0.35, 0.0, 1.0) == dtc.MON_OK  # passing, P0507 not failed
    assert ask("22 F6 E1", fresh) == ("62 F6 E1 80 03 00 23 00 00 00 64 81 03 00 00 00 00 00 00"  # 35 = 00 23
                                      " 84 AF 00 00 00 00 00 00 85 AF 00 00 00 00 00 00")  # the fault estimator's
    assert ask("22 F6 E4", fresh) == "7F 22 31"


def test_22_infotype_dids(fresh):
    vin = " ".join(f"{c:02X}" for c in b"5DLMNTRS7S7000063")
    assert ask("22 F8 02", fresh) == "62 F8 02 " + vin
    assert ask("22 F8 00", fresh) == "62 F8 00 54 40 00 00"
    assert ask("22 F8 06", fresh) == "62 F8 06 " + obd_service.table_cvn(TABLE).hex(" ").upper()
    assert len(bytes.fromhex(ask("22 F8 04 F8 0A", fresh))) == 1 + 2 + 16 + 2 + 20


def test_22_manufacturer_dids_and_lists(fresh):
    counters = "00 00 5C 30 00 00 00 03 00 00 00 01 00 00 00 02"
    assert ask("22 FD 00", fresh) == "62 FD 00 " + counters
    assert ask("22 F4 0D FD 00", fresh) == "62 F4 0D 00 FD 00 " + counters
    assert ask("22 F4 0C F4 0C F4 0C F4 0C F4 0C F4 0C", fresh) == "62" + " F4 0C 0C 82" * 6
    assert ask("22 F4 0C F4 0C F4 0C F4 0C F4 0C F4 0C F4 0C", fresh) == "7F 22 13"  # 7 > max_dids
    assert ask("22 F4", fresh) == "7F 22 13"
    assert ask("22", fresh, functional=True) == "7F 22 13"
    assert ask("22 F1 90", fresh) == "7F 22 31"


# --- 10, 3E ---------------------------------------------------------------------------------------------------
def test_10_default_session(fresh):
    assert ask("10 01", fresh) == "50 01 00 32 01 F4"  # P2 50 ms, P2* 500 x 10 ms
    assert ask("10 81", fresh) is None
    assert ask("10 03", fresh) == "7F 10 12"
    assert ask("10 03", fresh, functional=True) is None
    assert ask("10", fresh) == "7F 10 13"
    assert ask("10 01 00", fresh) == "7F 10 13"


def test_3e_tester_present(fresh):
    assert ask("3E 00", fresh) == "7E 00"
    assert ask("3E 00", fresh, functional=True) == "7E 00"
    assert ask("3E 80", fresh) is None
    assert ask("3E 80", fresh, functional=True) is None
    assert ask("3E 01", fresh) == "7F 3E 12"
    assert ask("3E", fresh) == "7F 3E 13"
    assert ask("3E 00 00", fresh) == "7F 3E 13"


# --- protocol selection and dispatch ----------------------------------------------------------------------------
def test_protocol_selection(confirmed):
    only_j1979 = dataclasses.replace(UCAL, protocol="j1979")
    only_uds = dataclasses.replace(UCAL, protocol="j1979-2")
    assert ask("19 42 33 08 FF", confirmed, ucal=only_j1979) == "7F 19 11"
    assert ask("19 42 33 08 FF", confirmed, functional=True, ucal=only_j1979) is None
    assert ask("22 F4 0C", confirmed, ucal=only_j1979) == "7F 22 31"
    assert ask("03", confirmed, ucal=only_j1979) == "43 03 05 07 01 06 C1 00"
    assert ask("03", confirmed, ucal=only_uds) == "7F 03 11"
    assert ask("01 00", confirmed, functional=True, ucal=only_uds) is None
    assert ask("22 F4 01", confirmed, ucal=only_uds) == "62 F4 01 83 44 00 00"
    assert ask("22 FD 01", confirmed, ucal=only_uds)[:11] == "62 FD 01 04"
    assert ask("03", confirmed) == "43 03 05 07 01 06 C1 00"  # both (default)


def test_answers_and_unknown_services(fresh):
    for echo in ("59 42 33", "62 F4 0C 0C 82", "54", "7E 00", "50 01", "7F 19 31", "43 00"):
        assert ask(echo, fresh) is None
    assert ask("27 01", fresh) == "7F 27 11"
    assert ask("27 01", fresh, functional=True) is None
    assert uds_service.handle(b"", False, fresh) is None


def test_bad_calibration_is_named():
    from idlemon.errors import ConfigError

    table = {s: dict(v) for s, v in TABLE.items()}
    table["uds"]["protocol"] = dataclasses.replace(TABLE["uds"]["protocol"], value="uds")
    with pytest.raises(ConfigError, match="uds.protocol"):
        uds_service.make_cal(table)


def test_server_persists_a_uds_clear(confirmed):
    from idlemon.firmware.host.obd_isotp import ObdServer

    written = []
    server = ObdServer(None, None, lambda: confirmed, lambda: LIVE, on_change=lambda st: written.append(st.generation))
    assert server.answer(bytes.fromhex("19 42 33 08 FF"), True)[:2] == b"\x59\x42" and written == []
    assert server.answer(bytes.fromhex("14 FF FF 33"), True) == b"\x54" and written == [confirmed.generation]
