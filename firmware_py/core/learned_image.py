"""The learned values' persistent image: the model-based detector's keep-alive memory as fixed-layout bytes.

Portable core (no I/O): ``to_image(values, captures) -> bytes`` and ``from_image(data) -> (values, IMG_*)``;
the host (firmware_py/host/nvm.py ``LearnedNvm``) keeps the bytes in ``<DTC image>.learn``, next to the DTC image,
written atomically. ``values`` is model_fdi's learned-value array (``model_fdi.NL`` entries, ``L_*``).

Image (big-endian, 40 bytes):
offset 0: magic b"ILRN", u8 layout version (2), u8 number of values (model_fdi.NL = 5), u16 0,
u32 calibration fingerprint (CRC-32 of the model-based detector's constant array ``model_fdi.make_cal()`` as
float64 big-endian: values learned under another calibration are not restored), u32 captures (times the
file was written with new values since it was created, information only); then NL x f32: L_BASE rpm, L_RPOFF kPa,
L_BHAT kPa, L_VALID (0 or 1), L_GDEV (valve-flow factor - 1); last: u32 CRC-32 (IEEE 802.3, dtc.crc32) of every
byte before it.

``from_image`` reports IMG_EMPTY (no bytes), IMG_BAD_SIZE, IMG_BAD_MAGIC, IMG_BAD_CRC, IMG_FOREIGN (another
layout version, value count or calibration) or IMG_BAD_VALUE (NaN/inf, or outside the detector's ranges:
|L_BASE| <= 145 rpm, |L_RPOFF| <= 20 kPa, |L_BHAT| <= 20 kPa, L_VALID 0/1) and then returns no values
(zeros: nothing learned, the detector starts cold and re-learns). It never raises on bad bytes.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from idlemon.firmware.core import dtc, model_fdi

MAGIC = b"ILRN"
LAYOUT_VERSION = 2
_HEAD = struct.Struct(">4sBBHII")  # 16 bytes
_VALS = struct.Struct(">" + "f" * model_fdi.NL)
_CRC = struct.Struct(">I")
SIZE = _HEAD.size + _VALS.size + _CRC.size

IMG_OK, IMG_EMPTY, IMG_BAD_SIZE, IMG_BAD_MAGIC, IMG_BAD_CRC, IMG_FOREIGN = (
    dtc.IMG_OK, dtc.IMG_EMPTY, dtc.IMG_BAD_SIZE, dtc.IMG_BAD_MAGIC, dtc.IMG_BAD_CRC, dtc.IMG_FOREIGN)  # fmt: skip
IMG_BAD_VALUE = 6
IMG_STATUS_NAMES = (*dtc.IMG_STATUS_NAMES, "value out of range")

# |value| limits per entry (the detector's documented ranges, docs/model-based.md)
_LIMITS = {model_fdi.L_BASE: 145.0, model_fdi.L_RPOFF: 20.0, model_fdi.L_BHAT: 20.0, model_fdi.L_GDEV: 0.5}


def cal_fingerprint() -> int:
    """CRC-32 of the model-based detector's constants: the float ones (float64, big-endian), then the integer ones
    (int32, big-endian)."""
    return dtc.crc32(model_fdi.make_cal(np.float64).astype(">f8").tobytes()
                     + model_fdi.make_cal_i().astype(">i4").tobytes())


def to_image(values, captures: int = 0, fingerprint: int | None = None) -> bytes:
    fp = cal_fingerprint() if fingerprint is None else fingerprint
    head = _HEAD.pack(MAGIC, LAYOUT_VERSION, model_fdi.NL, 0, fp & 0xFFFFFFFF, int(captures) & 0xFFFFFFFF)
    body = head + _VALS.pack(*(float(v) for v in values))
    return body + _CRC.pack(dtc.crc32(body))


def check_values(values) -> bool:
    for i, v in enumerate(values):
        v = float(v)
        if not math.isfinite(v):
            return False
        if i == model_fdi.L_VALID:
            if v not in (0.0, 1.0):
                return False
        elif abs(v) > _LIMITS[i]:
            return False
    return True


def from_image(data: bytes, fingerprint: int | None = None) -> tuple[np.ndarray, int]:
    """(values, IMG_OK) or (zeros, IMG_* reason). Never raises on bad bytes."""
    data = bytes(data or b"")
    none = np.zeros(model_fdi.NL)
    if not data:
        return none, IMG_EMPTY
    if data[:4] != MAGIC:
        return none, IMG_BAD_MAGIC
    if len(data) != SIZE:
        return none, IMG_BAD_SIZE
    if dtc.crc32(data[:-4]) != _CRC.unpack_from(data, SIZE - 4)[0]:
        return none, IMG_BAD_CRC
    _, version, n, _, fp, _ = _HEAD.unpack_from(data, 0)
    if version != LAYOUT_VERSION or n != model_fdi.NL:
        return none, IMG_FOREIGN
    if fp != (cal_fingerprint() if fingerprint is None else fingerprint):
        return none, IMG_FOREIGN
    vals = np.array(_VALS.unpack_from(data, _HEAD.size), dtype=np.float64)
    if not check_values(vals):
        return none, IMG_BAD_VALUE
    return vals, IMG_OK


def captures(data: bytes) -> int:
    """The captures counter of a valid image (0 otherwise)."""
    if len(data) != SIZE or data[:4] != MAGIC:
        return 0
    return _HEAD.unpack_from(data, 0)[5]
