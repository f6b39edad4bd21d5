"""dbc/idlemon.dbc: strict loading, every signal documented, the plant covered, codec and table agree."""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest
from idlemon.dbc import loader
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import frames as F
from idlemon.simbench import params as P

from idlemon.errors import ConfigError

DBC = Path(__file__).parent.parent.parent / "dbc" / "idlemon.dbc"
TEXT = DBC.read_text()


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC), strict=True)


def test_packaged_dbc_is_the_repository_file():
    assert loader.DEFAULT_PATH.resolve() == DBC.resolve()


def test_loads_strict_and_matches_the_codec(db):
    assert loader.check_against_codec(db) == []
    assert loader.load_checked() is not None


def test_every_message_and_signal_is_documented(db):
    for m in db.messages:
        assert m.comment, m.name
        assert m.senders, m.name
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name} has no comment"
            assert s.minimum is not None and s.maximum is not None, f"{m.name}.{s.name} has no range"
            if s.scale != 1:
                assert s.unit, f"{m.name}.{s.name} is scaled but has no unit"


def test_units(db):
    units = {s.name: s.unit for m in db.messages for s in m.signals if s.unit}
    assert units == {
        "ManifoldPressure": "kPa",
        "EngineSpeed": "rpm",
        "IacCommand": "%",
        "CoolantTemp": "degC",
        "TimeSinceStart": "s",
        "LoadTorqueCmd": "Nm",
        "ValveFaultSize": "%",
        "PressureFaultSize": "kPa",
        "TfdTrue": "Nm",
        "LoadTorque": "Nm",
    }


def test_ids_and_cycle_times_match_the_calibration_table(db):
    fr = CAL.TABLE["frames"]
    expect = {
        "EngineSensors": (fr["sensor_id"].value, fr["sensor_period_ms"].value),
        "EngineStatus": (fr["status_id"].value, fr["status_period_ms"].value),
        "SimTruth": (fr["truth_id"].value, fr["sensor_period_ms"].value),
        "HarnessCommand": (fr["harness_id"].value, None),
        "ObdFunctionalRequest": (0x7DF, None),
        "ObdPhysicalRequest": (0x7E0, None),
        "ObdResponse": (0x7E8, None),
    }
    got = {m.name: (m.frame_id, m.cycle_time) for m in db.messages}
    assert got == expect
    assert fr["obd_functional_id"].value == 0x7DF
    assert fr["obd_request_id"].value == 0x7E0
    assert fr["obd_response_id"].value == 0x7E8
    send_type = {m.name: m.dbc.attributes["GenMsgSendType"].value for m in db.messages}
    assert send_type == {
        "EngineSensors": 0,
        "EngineStatus": 0,
        "SimTruth": 0,
        "HarnessCommand": 1,
        "ObdFunctionalRequest": 1,
        "ObdPhysicalRequest": 1,
        "ObdResponse": 1,
    }


def test_resolution_well_below_the_noise_and_ranges_cover_the_plant(db):
    m = db.get_message_by_name("EngineSensors")
    pm, n, th = (m.get_signal_by_name(x) for x in ("ManifoldPressure", "EngineSpeed", "IacCommand"))
    assert pm.scale <= 0.01 and n.scale <= 0.25 and th.scale <= 0.001
    assert pm.scale < P.SIGMA_P * 1e-3 and n.scale < P.SIGMA_N
    # MAP: 0 .. ambient (engine stopped) + the largest bias a scenario allows (20 kPa) + 5 sigma of noise
    assert pm.minimum <= 0.0 and pm.maximum >= P.P0 * 1e-3 + 20.0 + 5 * P.SIGMA_P * 1e-3
    # speed: stopped engine with noise (slightly negative) .. far above the 1500 rpm the plant can reach
    assert n.minimum <= -5 * P.SIGMA_N and n.maximum >= 1500.0
    assert th.minimum <= P.U_MIN and th.maximum >= P.U_MAX
    st = db.get_message_by_name("EngineStatus").get_signal_by_name("CoolantTemp")
    assert st.minimum <= -40.0 and st.maximum >= 130.0
    for sig in ("TfdTrue", "LoadTorque"):
        s = db.get_message_by_name("SimTruth").get_signal_by_name(sig)
        assert (
            s.minimum <= -60.0 and s.maximum >= 60.0
        )  # loads are validated to +-30 Nm, friction excess < 11 Nm


def test_the_checksum_algorithm_is_named_in_the_comments(db):
    db_comment = next(line for line in TEXT.splitlines() if line.startswith('CM_ "'))
    assert "CRC-8 SAE J1850" in db_comment and "polynomial 0x1D" in db_comment and "0x4B" in db_comment
    for name in ("EngineSensors", "EngineStatus", "HarnessCommand"):
        m = db.get_message_by_name(name)
        crc = m.signals[0]
        assert crc.start == 0 and crc.length == 8
        assert "CRC-8 SAE J1850" in crc.comment and "0x1D" in crc.comment and "0xFF" in crc.comment
        assert f"0x{m.frame_id:03X}" in crc.comment
        ctr = m.signals[1]
        assert ctr.start == 8 and ctr.length == 4 and "counter" in ctr.comment.lower()


def test_harness_and_status_choices(db):
    h = db.get_message_by_name("HarnessCommand")
    assert {int(k): str(v) for k, v in h.get_signal_by_name("ValveFaultCmd").choices.items()} == {
        0: "NoChange",
        1: "ForceOff",
        2: "ForceOn",
        3: "Release",
    }
    assert {int(k): str(v) for k, v in h.get_signal_by_name("CycleCmd").choices.items()}[1] == "EndCycle"
    s = db.get_message_by_name("EngineStatus")
    assert {int(k): str(v) for k, v in s.get_signal_by_name("IgnitionOn").choices.items()} == {
        0: "Off",
        1: "On",
    }


def test_obd_messages_decode_an_isotp_single_frame(db):
    dec = db.decode_message(0x7E8, bytes.fromhex("06 41 0C 0C 80 55 55 55"))
    assert dec["RespPciType"] == 0 and dec["RespPciLow"] == 6
    assert dec["RespData"] == int.from_bytes(bytes.fromhex("41 0C 0C 80 55 55 55"), "big")


# --- bad DBC files give one clear ConfigError ---


def _mutated(tmp_path, old, new):
    assert old in TEXT
    p = tmp_path / "bad.dbc"
    p.write_text(TEXT.replace(old, new))
    return p


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="dbc: cannot read .*No such file"):
        loader.load_database(tmp_path / "none.dbc")


def test_syntax_error(tmp_path):
    p = _mutated(tmp_path, "BO_ 256 EngineSensors: 8 SIM_ECU", "BO_ 256 EngineSensors 8 SIM_ECU {")
    with pytest.raises(ConfigError, match=r"dbc: .*bad.dbc.* does not load as a DBC"):
        loader.load_database(p)


def test_overlapping_signals_fail_strict_loading(tmp_path):
    p = _mutated(tmp_path, " SG_ SensCounter : 8|4@1+", " SG_ SensCounter : 8|6@1+")
    with pytest.raises(ConfigError, match="does not load as a DBC.*overlap|does not load as a DBC"):
        loader.load_database(p)


@pytest.mark.parametrize(
    ("old", "new", "what"),
    [
        (" 256 ", " 257 ", "frame ID"),
        ('BA_ "GenMsgCycleTime" BO_ 256 5;', 'BA_ "GenMsgCycleTime" BO_ 256 10;', "GenMsgCycleTime"),
        ("SG_ ManifoldPressure : 16|16@1+ (0.01,0)", "SG_ ManifoldPressure : 16|16@1+ (0.1,0)", "scale"),
        ("SG_ EngineSpeed : 32|16@1- (0.25,0)", "SG_ EngineSpeed : 32|16@1+ (0.25,0)", "layout"),
        ("[-500|8000]", "[0|8000]", "range"),
        ("SG_ IacCommand :", "SG_ IacCmd :", "missing"),
    ],
)
def test_a_dbc_that_disagrees_with_the_codec_is_refused(tmp_path, old, new, what):
    p = _mutated(tmp_path, old, new)
    problems = loader.check_against_codec(loader.load_database(p))
    assert problems and any(what in x for x in problems), problems
    with pytest.raises(ConfigError, match="does not match the frame codec"):
        loader.load_checked(p)


def test_cli_refuses_a_bad_dbc(tmp_path, capsys):
    from idlemon.tools import cli

    p = _mutated(tmp_path, "BO_ 256 EngineSensors: 8", "BO_ 256 EngineSensors: 8 (")
    assert cli.main(["ecu", "--fast", "--dbc", str(p)]) == 2
    assert "does not load as a DBC" in capsys.readouterr().err


def test_frame_ids_do_not_collide_with_the_obd_range():
    for fid in (F.SENSOR_ID, F.STATUS_ID, F.HARNESS_ID, F.TRUTH_ID):
        assert not 0x7DF <= fid <= 0x7EF
