"""The one table of calibrations of the monitor.

Every gain, threshold, frame ID, DTC code and cycle count of the monitor lives here, with its unit and whether
it is a raw (bus / integer) or scaled (engineering-unit) value. Blocks turn their section into the constant
arrays their step functions take, once, at init; nothing here changes while the monitor runs.

Sections: "frames" (bus IDs, periods, supervision), "uio", "smo", "cusum_model" (model-based detector),
"lda" (data-driven detector), "dtc" (DTC memory and life cycle), "obd" (service handler, identification).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Cal:
    name: str
    value: float | int | str
    unit: str
    kind: str  # "raw" (bus/integer encoding) or "scaled" (engineering units)
    doc: str


def _section(*cals: Cal) -> dict[str, Cal]:
    return {c.name: c for c in cals}


TABLE: dict[str, dict[str, Cal]] = {
    # Each section is filled by the block that owns it; see that block's module for how it is used.
    "frames": _section(
        # Owned by firmware_py/frames.py and the bus hosts; must match dbc/idlemon.dbc (tests check it).
        Cal("sensor_id", 0x100, "-", "raw", "EngineSensors frame ID (11-bit): MAP, speed, IAC command, E2E"),
        Cal("sensor_period_ms", 5, "ms", "scaled", "EngineSensors cycle time, one plant sample"),
        Cal("sensor_timeout_ms", 20, "ms", "scaled",
            "gap between EngineSensors frames above which the receiver counts a deadline miss (4 periods)"),
        Cal("sensor_lost_ms", 1250, "ms", "scaled",
            "EngineSensors silence (ignition on) counted as lost communication (U0100 input)"),
        Cal("status_id", 0x200, "-", "raw", "EngineStatus frame ID: ignition, operation cycle, coolant"),
        Cal("status_period_ms", 100, "ms", "scaled", "EngineStatus cycle time (GenMsgCycleTime)"),
        Cal("status_timeout_ms", 500, "ms", "scaled", "EngineStatus silence counted as lost (5 periods)"),
        Cal("harness_id", 0x6F0, "-", "raw", "HarnessCommand frame ID (test harness -> simulator, event)"),
        Cal("truth_id", 0x6F8, "-", "raw", "SimTruth frame ID (ground truth, 5 ms; not for the monitor)"),
        Cal("obd_functional_id", 0x7DF, "-", "raw", "OBD-II functional request ID (ISO 15765-4)"),
        Cal("obd_request_id", 0x7E0, "-", "raw", "OBD-II physical request ID of the monitor ECU"),
        Cal("obd_response_id", 0x7E8, "-", "raw", "OBD-II answer ID of the monitor ECU (request + 8)"),
        Cal("frame_dlc", 8, "byte", "raw", "data length of every idlemon frame"),
        Cal("e2e_crc_poly", 0x1D, "-", "raw", "CRC-8 SAE J1850 polynomial x^8+x^4+x^3+x^2+1"),
        Cal("e2e_crc_init", 0xFF, "-", "raw", "CRC-8 SAE J1850 initial value"),
        Cal("e2e_crc_xorout", 0xFF, "-", "raw", "CRC-8 SAE J1850 final XOR"),
        Cal("e2e_counter_modulo", 16, "-", "raw", "rolling counter counts 0..15 and wraps"),
        Cal("e2e_max_delta_counter", 3, "-", "raw",
            "largest counter step accepted (2..3 = frames lost, counted); larger = wrong sequence"),
    ),
    "uio": _section(),
    "smo": _section(),
    "cusum_model": _section(),
    "lda": _section(),
    "dtc": _section(),
    "obd": _section(),
}


def value(section: str, name: str):
    """The value of one calibration; KeyError names what is missing."""
    return TABLE[section][name].value
