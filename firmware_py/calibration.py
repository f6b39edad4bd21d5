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
    "dtc": _section(
        # DTC memory (firmware_py/dtc.py). Codes in J2012 text form; the doc string is the description.
        Cal("code_valve", "P0507", "DTC", "raw", "Idle Control System RPM Higher Than Expected"),
        Cal("code_pressure", "P0106", "DTC", "raw", "MAP/Barometric Pressure Circuit Range/Performance"),
        Cal("code_lost_comm", "U0100", "DTC", "raw", "Lost Communication With ECM/PCM A"),
        Cal("tick_ms", 1.0, "ms", "scaled", "length of one tick of the time argument of dtc.report"),
        Cal("fail_ms_valve", 0.0, "ms", "scaled", "valve alarm held this long before a qualified failure"),
        Cal("pass_ms_valve", 500.0, "ms", "scaled", "no valve alarm for this long = test completed, passed"),
        Cal("fail_ms_pressure", 0.0, "ms", "scaled", "pressure alarm held this long before a qualified failure"),
        Cal("pass_ms_pressure", 500.0, "ms", "scaled", "no pressure alarm for this long = test passed"),
        Cal("fail_ms_lost_comm", 1000.0, "ms", "scaled",
            "frame-timeout reports held this long before U0100 (after the host's own frame timeout)"),
        Cal("pass_ms_lost_comm", 1000.0, "ms", "scaled", "frames arriving this long = communication test passed"),
        Cal("confirm_cycles", 2, "cycles", "raw", "consecutive failing operation cycles to confirm (MIL on)"),
        Cal("mil_off_cycles", 3, "cycles", "raw", "consecutive passing operation cycles to switch the MIL off"),
        Cal("erase_warmups", 40, "cycles", "raw", "warm-up cycles without failure (MIL off) to erase a DTC"),
        # Mode 06 tests: manufacturer OBDMIDs E1-E3, TIDs >= 0x80, unit/scaling IDs of J1979 Appendix E.
        Cal("mid_valve_cusum", 0xE1, "OBDMID", "raw", "IAC valve monitor"),
        Cal("tid_valve_cusum", 0x80, "TID", "raw", "CUSUM statistic vs threshold"),
        Cal("uasid_valve_cusum", 0x03, "UASID", "raw", "unsigned, 0.01 per bit"),
        Cal("mid_valve_theta", 0xE1, "OBDMID", "raw", "IAC valve monitor"),
        Cal("tid_valve_theta", 0x81, "TID", "raw", "IAC command offset vs model"),
        Cal("uasid_valve_theta", 0xAF, "UASID", "raw", "signed, 0.01 % per bit"),
        Cal("mid_pressure_cusum", 0xE2, "OBDMID", "raw", "MAP rationality monitor"),
        Cal("tid_pressure_cusum", 0x80, "TID", "raw", "CUSUM statistic vs threshold"),
        Cal("uasid_pressure_cusum", 0x03, "UASID", "raw", "unsigned, 0.01 per bit"),
        Cal("mid_pressure_resid", 0xE2, "OBDMID", "raw", "MAP rationality monitor"),
        Cal("tid_pressure_resid", 0x81, "TID", "raw", "MAP residual vs limits"),
        Cal("uasid_pressure_resid", 0xFC, "UASID", "raw", "signed, 0.01 kPa per bit"),
        Cal("mid_frames_gap", 0xE3, "OBDMID", "raw", "sensor frame supervision"),
        Cal("tid_frames_gap", 0x80, "TID", "raw", "longest sensor frame gap vs timeout"),
        Cal("uasid_frames_gap", 0x10, "UASID", "raw", "unsigned, 1 ms per bit"),
    ),
    "obd": _section(
        # OBD service handler (firmware_py/obd_service.py) and its ISO-TP server (firmware_py/obd_server.py).
        Cal("functional_id", 0x7DF, "CAN ID", "raw", "functional (broadcast) request ID"),
        Cal("physical_rx_id", 0x7E0, "CAN ID", "raw", "physical request ID of this ECU"),
        Cal("physical_tx_id", 0x7E8, "CAN ID", "raw", "answer ID of this ECU"),
        Cal("tx_padding", 0x55, "byte", "raw", "ISO-TP padding byte (frames padded to 8 bytes)"),
        Cal("stmin_ms", 0, "ms", "raw", "STmin this ECU asks for in its flow control frames"),
        Cal("blocksize", 0, "frames", "raw", "block size in this ECU's flow control frames (0 = no limit)"),
        Cal("max_pids", 6, "PIDs", "raw", "most PIDs in one service 01/02 request (J1979 on CAN: 6)"),
        Cal("obd_standard", 1, "enum", "raw", "PID 1C value (1 = OBD-II as defined by CARB)"),
        Cal("refuse_clear_running", 0, "bool", "raw", "1 = answer 7F 04 22 to a clear while the engine runs"),
        Cal("vin", "1IDLEMON0SIM00001", "ASCII", "raw", "VIN, 17 characters (service 09 InfoType 02)"),
        Cal("calid", "IDLEMON-CAL-0001", "ASCII", "raw", "calibration ID, up to 16 characters (InfoType 04)"),
        Cal("ecu_name", "ECM-IdleMonitor", "ASCII", "raw", "ECU name, up to 20 characters (InfoType 0A)"),
    ),
}


def value(section: str, name: str):
    """The value of one calibration; KeyError names what is missing."""
    return TABLE[section][name].value
