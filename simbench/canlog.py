"""The simulator ECU's frames offline, through python-can's log writers (.blf, .asc, .log, .trc).

``write_can_log(row, path)`` runs the same ``EcuCore`` as ``idlemon ecu`` (ecu.py) and writes every frame with
its scheduled time stamp (slot * 5 ms from ``start_time``), so ``python -m can.player FILE`` replays it at the
ECU's pace and ``python -m cantools decode dbc/idlemon.dbc < FILE.log`` decodes the candump-format log.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import can
import numpy as np
from idlemon.simbench.ecu import SLOT_S, Counters, EcuCore

from idlemon.errors import ConfigError

SUFFIXES = (".blf", ".asc", ".log", ".trc")


def write_can_log(
    scenario_row: np.ndarray | Sequence[np.ndarray],
    path: str | Path,
    *,
    cycles: int = 1,
    truth: bool = True,
    off_time_s: float = 1.0,
    start_time: float = 0.0,
    channel: str = "vcan0",
) -> Counters:
    """Write the frames of a scenario row (or one row per operation cycle) to a CAN log; returns counters.

    ``cycles`` repeats a single row (each repetition with seed + i, as ``idlemon ecu --cycles``). ``channel``
    is the channel name written into the log (candump's interface column).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ConfigError("out", f"CAN logs are {', '.join(SUFFIXES)}; got {path.name!r}")
    rows = [np.asarray(scenario_row, dtype=np.float64)] if np.ndim(scenario_row) == 1 else list(scenario_row)
    if np.ndim(scenario_row) == 1 and cycles > 1:
        from idlemon.simbench import scenarios as S

        base = rows[0]
        rows = []
        for i in range(cycles):
            r = base.copy()
            r[S.COL_SEED] += i
            rows.append(r)
    core = EcuCore(rows, off_time_s=off_time_s, truth=truth, block=200)
    try:
        writer = can.Logger(path)
    except OSError as exc:
        raise ConfigError("out", f"cannot write {str(path)!r}: {exc.strerror}") from None
    sent = core.counters.sent
    try:
        while (out := core.step()) is not None:
            ts = start_time + (core.slot - 1) * SLOT_S
            for fid, data in out:
                msg = can.Message(timestamp=ts, arbitration_id=fid, data=data, is_extended_id=False,
                                  channel=channel, is_rx=False)  # fmt: skip
                writer.on_message_received(msg)
                sent[fid] = sent.get(fid, 0) + 1
    finally:
        writer.stop()
    return core.counters
