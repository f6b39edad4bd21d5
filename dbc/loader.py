"""Load dbc/idlemon.dbc (or another DBC) with cantools, strictly, and check it against the frame codec.

The hosts and tests load the DBC rather than repeating IDs and scalings; the portable codec
(firmware_py/core/frames.py) carries its own constants, and ``check_against_codec`` says where a DBC disagrees with
them (frame IDs, lengths, cycle times, the layout and scaling of every signal the codec packs).
"""

from __future__ import annotations

from pathlib import Path

from idlemon.firmware.core import frames as F

from idlemon.errors import ConfigError

DEFAULT_PATH = Path(__file__).with_name("idlemon.dbc")

# message -> (frame ID, cycle time ms or None, {signal: (start, length, signed, scale, minimum, maximum)})
EXPECTED = {
    "EngineSensors": (F.SENSOR_ID, F.SENSOR_PERIOD_MS, {
        "SensCrc": (0, 8, False, 1, 0, 255), "SensCounter": (8, 4, False, 1, 0, 15),
        "MapRangeFlag": (12, 1, False, 1, 0, 1), "SpeedRangeFlag": (13, 1, False, 1, 0, 1),
        "IacRangeFlag": (14, 1, False, 1, 0, 1),
        "ManifoldPressure": (16, 16, False, F.MAP.factor, F.MAP.minimum, F.MAP.maximum),
        "EngineSpeed": (32, 16, True, F.SPEED.factor, F.SPEED.minimum, F.SPEED.maximum),
        "IacCommand": (48, 16, False, F.IAC.factor, F.IAC.minimum, F.IAC.maximum),
    }),
    "EngineStatus": (F.STATUS_ID, F.STATUS_PERIOD_MS, {
        "StatCrc": (0, 8, False, 1, 0, 255), "StatCounter": (8, 4, False, 1, 0, 15),
        "IgnitionOn": (12, 1, False, 1, 0, 1), "EngineRunning": (13, 1, False, 1, 0, 1),
        "EngineStalled": (14, 1, False, 1, 0, 1), "StatRangeFlag": (15, 1, False, 1, 0, 1),
        "OperationCycle": (16, 16, False, 1, 0, 65535),
        "CoolantTemp": (32, 16, True, F.COOLANT.factor, F.COOLANT.minimum, F.COOLANT.maximum),
        "TimeSinceStart": (48, 16, False, F.TIME_SINCE_START.factor, F.TIME_SINCE_START.minimum,
                           F.TIME_SINCE_START.maximum),
    }),
    "HarnessCommand": (F.HARNESS_ID, None, {
        "HarnCrc": (0, 8, False, 1, 0, 255), "HarnCounter": (8, 4, False, 1, 0, 15),
        "ValveFaultCmd": (16, 2, False, 1, 0, 3), "PressureFaultCmd": (18, 2, False, 1, 0, 3),
        "LoadCmd": (20, 2, False, 1, 0, 3), "CycleCmd": (22, 2, False, 1, 0, 3),
        "LoadTorqueCmd": (24, 16, True, F.LOAD_CMD.factor, F.LOAD_CMD.minimum, F.LOAD_CMD.maximum),
        "ValveFaultSize": (40, 12, True, F.VALVE_SIZE.factor, F.VALVE_SIZE.minimum, F.VALVE_SIZE.maximum),
        "PressureFaultSize": (52, 12, True, F.PRESSURE_SIZE.factor, F.PRESSURE_SIZE.minimum,
                              F.PRESSURE_SIZE.maximum),
    }),
    "SimTruth": (F.TRUTH_ID, F.SENSOR_PERIOD_MS, {
        "SampleIndex": (0, 24, False, 1, 0, F.SAMPLE_INDEX_MAX),
        "ValveFaultActive": (24, 1, False, 1, 0, 1), "PressureFaultActive": (25, 1, False, 1, 0, 1),
        "LoadActive": (26, 1, False, 1, 0, 1), "TruthRangeFlag": (27, 1, False, 1, 0, 1),
        "TfdTrue": (32, 16, True, F.TORQUE.factor, F.TORQUE.minimum, F.TORQUE.maximum),
        "LoadTorque": (48, 16, True, F.TORQUE.factor, F.TORQUE.minimum, F.TORQUE.maximum),
    }),
    "ObdFunctionalRequest": (F.OBD_FUNCTIONAL_ID, None, {}),
    "ObdPhysicalRequest": (F.OBD_REQUEST_ID, None, {}),
    "ObdResponse": (F.OBD_RESPONSE_ID, None, {}),
}  # fmt: skip


def load_database(path: str | Path | None = None):
    """The cantools database of ``path`` (default: the packaged idlemon.dbc), loaded with strict=True.

    ConfigError("dbc", ...) names the file and what is wrong when it cannot be read or parsed.
    """
    import cantools

    p = Path(path) if path is not None else DEFAULT_PATH
    try:
        return cantools.database.load_file(str(p), database_format="dbc", strict=True)
    except OSError as exc:
        raise ConfigError("dbc", f"cannot read {str(p)!r}: {exc.strerror}") from None
    except Exception as exc:  # cantools raises ParseError, Error, UnsupportedDatabaseFormatError ...
        text = " ".join(str(exc).split())
        if len(text) > 300:
            text = text[:300] + " ..."
        raise ConfigError("dbc", f"{str(p)!r} does not load as a DBC: {type(exc).__name__}: {text}") from None


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def check_against_codec(db) -> list[str]:
    """Where the database disagrees with firmware_py/core/frames.py; empty if it matches."""
    problems = []
    for name, (fid, cycle, signals) in EXPECTED.items():
        try:
            m = db.get_message_by_name(name)
        except KeyError:
            problems.append(f"message {name} is missing")
            continue
        if m.frame_id != fid or m.is_extended_frame:
            problems.append(f"{name}: frame ID 0x{m.frame_id:X}, the codec uses 0x{fid:X} (11-bit)")
        if m.length != F.DLC:
            problems.append(f"{name}: length {m.length}, the codec uses {F.DLC}")
        if cycle is not None and m.cycle_time != cycle:
            problems.append(f"{name}: GenMsgCycleTime {m.cycle_time}, the codec uses {cycle} ms")
        for sname, (start, length, signed, scale, lo, hi) in signals.items():
            where = f"{name}.{sname}"
            try:
                s = m.get_signal_by_name(sname)
            except KeyError:
                problems.append(f"{where} is missing")
                continue
            got = (s.start, s.length, s.is_signed, s.byte_order)
            if got != (start, length, signed, "little_endian"):
                problems.append(f"{where}: layout {got}, the codec uses {(start, length, signed)} Intel")
            if not _close(s.scale, scale) or s.offset != 0:
                problems.append(f"{where}: scale {s.scale} offset {s.offset}, the codec uses {scale}, 0")
            lo_ok = s.minimum is not None and _close(s.minimum, lo)
            if not (lo_ok and s.maximum is not None and _close(s.maximum, hi)):
                problems.append(f"{where}: range [{s.minimum}, {s.maximum}], the codec uses [{lo}, {hi}]")
    return problems


def load_checked(path: str | Path | None = None):
    """load_database, then ConfigError if the database does not match the codec."""
    db = load_database(path)
    problems = check_against_codec(db)
    if problems:
        more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
        raise ConfigError("dbc", f"{path or DEFAULT_PATH} does not match the frame codec: "
                          + "; ".join(problems[:3]) + more)  # fmt: skip
    return db
