"""A recorded frame stream for the whole monitor step: a faulty two-cycle drive as the simulator ECU encodes it, with
bad frames, foreign IDs and a sensor silence mixed in, and the host's watchdog ticks, as flat arrays.

``run_frames`` of firmware_py/core/monitor.py takes these arrays (ids[n], dlcs[n], data[n, 8], now_ms[n]; an id
of -1 is a watchdog tick): ``idlemon bench monitor`` times it, the allocation test counts what it allocates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from idlemon.firmware.core import frames as F
from idlemon.simbench import robustness as R

TICK = -1  # ids[k] == TICK: monitor.tick at now_ms[k]
FOREIGN_ID = 0x321  # a frame of another ECU on the same bus


@dataclass
class Stream:
    ids: np.ndarray  # int64[n]
    dlcs: np.ndarray  # int64[n]
    data: np.ndarray  # uint8[n, 8] (zero-padded after dlc bytes)
    now_ms: np.ndarray  # int64[n]

    @property
    def n(self) -> int:
        return int(self.ids.size)

    def count(self, fid: int) -> int:
        return int(np.count_nonzero(self.ids == fid))


def faulty_two_cycles(seconds: float = 260.0, seed: int = 3, bad: bool = True, gap_s: float = 3.0,
                      t0_ms: int = 0, watchdog_ms: int = 50) -> Stream:  # fmt: skip
    """Two operation cycles of ``seconds`` each (ignition on, the drive, ignition off): the IAC valve fault from
    40 % and the MAP sensor bias from 70 % of cycle 1, both from 10 % of cycle 2 (so both DTCs confirm in cycle
    2). With ``bad``: every 97th frame is followed by a copy with a flipped CRC bit, every 151st by a 5-byte copy,
    every 211th by a foreign-ID frame, every 307th sensor frame is repeated (same counter); cycle 2 has a sensor
    silence of ``gap_s`` at half time (U0100's test fails, the detectors resync). A watchdog tick follows every
    20th frame, and during silences every ``watchdog_ms``."""
    rows = (R.row(seed=seed, duration=seconds, cold=0.3, valve_at=0.4 * seconds, pressure_at=0.7 * seconds),
            R.row(seed=seed + 1, duration=seconds, cold=0.3, valve_at=0.1 * seconds, pressure_at=0.1 * seconds))
    ids: list[int] = []
    dlcs: list[int] = []
    data: list[bytes] = []
    now: list[int] = []

    def add(fid: int, d: bytes, t: int) -> None:
        ids.append(fid)
        dlcs.append(len(d))
        data.append(bytes(d[:8]).ljust(8, b"\0"))
        now.append(t)

    base = t0_ms
    k = 0
    prev_t = None
    for cyc, r in enumerate(rows, start=1):
        frames = R.stream(r, first_cycle=cyc)
        gap = (int(500 * seconds), int(500 * seconds + 1000 * gap_s)) if bad and cyc == 2 else None
        last = 0
        for t, fid, d in frames:
            if gap and fid == F.SENSOR_ID and gap[0] <= t < gap[1]:
                continue
            t_abs = base + t
            if prev_t is not None and t_abs - prev_t > watchdog_ms:
                for tt in range(prev_t + watchdog_ms, t_abs, watchdog_ms):
                    add(TICK, b"", tt)
            prev_t = t_abs
            add(fid, d, t_abs)
            k += 1
            if bad:
                if k % 97 == 0:
                    add(fid, bytes([d[0] ^ 0x01]) + d[1:], t_abs)
                if k % 151 == 0:
                    add(fid, d[:5], t_abs)
                if k % 211 == 0:
                    add(FOREIGN_ID, d, t_abs)
                if k % 307 == 0 and fid == F.SENSOR_ID:
                    add(fid, d, t_abs)
            if k % 20 == 0:
                add(TICK, b"", t_abs)
            last = t
        base += last + 1000
    n = len(ids)
    buf = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(n, 8).copy()
    return Stream(np.array(ids, np.int64), np.array(dlcs, np.int64), buf, np.array(now, np.int64))
