"""The C handler's service 01 value PIDs (coolant 05, MAP 0B, rpm 0C, speed 0D, IAC 4C) from the float live values
without a double: the same bytes as the reference's double encoding (obd_service._sat_round of f + 40, f, 4 f, f,
f 255 / 100) for every float32 value near each rounding boundary and each saturation limit, the special values and
a large random sample of float32 bit patterns."""

from __future__ import annotations

import ctypes as C

import numpy as np
from idlemon.firmware.core import live, obd_service

from .cbind import ptr
from .obd_bind import Obd

# pid -> (live entry, the reference's double value of f, the saturation limit)
PIDS = {0x05: (live.L_COOLANT_C, lambda f: f + 40.0, 255), 0x0B: (live.L_MAP_KPA, lambda f: f, 255),
        0x0C: (live.L_RPM, lambda f: f * 4.0, 65535), 0x0D: (live.L_SPEED_KPH, lambda f: f, 255),
        0x4C: (live.L_IAC_PCT, lambda f: f * 255.0 / 100.0, 255)}  # fmt: skip


def _reference(x: np.ndarray, hi: int) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.where(x >= hi, hi, np.where(x <= 0.0, 0, np.floor(x + 0.5))).astype(np.int64)


def _values(pid: int, rng: np.random.Generator) -> np.ndarray:
    """float32 values: each boundary of the reference's rounding (k + 1/2 of the double value) and of its
    saturation, with 3 neighbours each side, the special values, and random bit patterns (in range and anywhere)."""
    hi = PIDS[pid][2]
    k = np.arange(-2, min(hi, 1000) + 2, dtype=np.float64) + 0.5
    if hi > 1000:  # rpm: the low thousand, the top and a random sample of the 65,536 boundaries between
        k = np.concatenate([k, rng.integers(1000, hi, 1000) + 0.5, np.arange(hi - 3, hi + 2) + 0.5])
    if pid == 0x05:
        edges = np.concatenate([k - 40.0, [-40.0, 215.0]])
    elif pid == 0x0C:
        edges = np.concatenate([k / 4.0, [hi / 4.0]])
    elif pid == 0x4C:
        edges = np.concatenate([k * 100.0 / 255.0, [100.0, 10.0, 30.0, 50.0, 70.0, 90.0]])
    else:
        edges = np.concatenate([k, [float(hi)]])
    e32 = edges.astype(np.float32)
    near = [e32]
    up, down = e32.copy(), e32.copy()
    for _ in range(3):
        up, down = np.nextafter(up, np.float32(np.inf)), np.nextafter(down, np.float32(-np.inf))
        near += [up, down]
    special = np.array([0.0, -0.0, 1e-45, -1e-45, 1e-30, -1e-30, 2.0**-24, 0.125, 0.1875, 0.19607843, 0.5, -0.5,
                        np.inf, -np.inf, 3.4e38, -3.4e38, 1e9, -1e9], dtype=np.float32)  # fmt: skip
    lo = -60.0 if pid == 0x05 else -20.0
    span = rng.uniform(lo, 1.1 * (hi if pid != 0x0C else hi / 4.0) + 1.0, 4_000).astype(np.float32)
    bits = rng.integers(0, 2**32, 2_000, dtype=np.uint64).astype(np.uint32).view(np.float32)
    out = np.concatenate([*near, special, span, bits])
    return out[~np.isnan(out)]


def test_c_live_value_pids_match_the_double_reference_for_float_values(clib):
    obd = Obd(clib)
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(), None)
    cal = obd.cal(ci, cb)
    words = np.zeros(clib.size("dtc_state") // 4, dtype=np.uint32)
    clib.dtc_init(ptr(words))
    lf, li = live.make(np.float32)
    li = np.ascontiguousarray(li, dtype=np.int32)
    out = (C.c_uint8 * obd_service.MAX_ANSWER)()
    rng = np.random.default_rng(7)
    checked = 0
    for pid, (entry, value, hi) in PIDS.items():
        vals = _values(pid, rng)
        want = _reference(value(vals.astype(np.float64)), hi)
        req = (C.c_uint8 * 2)(0x01, pid)
        for f, w in zip(vals.tolist(), want.tolist(), strict=True):
            lf[:] = np.float32(0.0)
            lf[entry] = f
            k = obd.j1979(req, 2, False, ptr(words), clib.dtc_cal_default, ptr(lf), ptr(li), ptr(cal), out,
                          obd_service.MAX_ANSWER, False)  # fmt: skip
            got = out[2] if k == 3 else (out[2] << 8) | out[3]
            assert k == (4 if pid == 0x0C else 3) and out[1] == pid and got == w, (hex(pid), f, got, w)
            checked += 1
    assert checked > 50_000
