"""The learned values' persistent image: the model-based detector's and the fault estimator's keep-alive memory as
fixed-layout bytes.

Portable core (no I/O): ``to_image(values, captures) -> bytes`` and ``from_image(data) -> (values, IMG_*)``;
the host (firmware_py/host/nvm.py ``LearnedNvm``) keeps the bytes in ``<DTC image>.learn``, next to the DTC image,
written atomically. ``values`` holds ``NV`` entries: model_fdi's learned-value array (``model_fdi.NL`` entries,
``L_*``) then the fault estimator's (``fault_estimator.NL``, from ``E0``).

Image (big-endian, 60 bytes, layout version 3):
offset 0: magic b"ILRN", u8 layout version (3), u8 number of values (NV = 9), u16 0,
u32 calibration fingerprint (CRC-32 of the model-based detector's constants, ``cal_fingerprint``: values learned
under another calibration are not restored), u32 captures (times the file was written with new values since it
was created, information only), u32 the fault estimator's calibration fingerprint (``est_fingerprint``); then
NV x f32: L_BASE rpm, L_RPOFF kPa, L_BHAT kPa, L_VALID (0 or 1), L_GDEV (valve-flow factor - 1), then the
estimator's L_G (flow factor - 1), L_FV %, L_FP kPa, L_VALID (0 or 1); last: u32 CRC-32 (IEEE 802.3, dtc.crc32)
of every byte before it.

Layout version 2 (40 bytes: the same header without the estimator's fingerprint, the model-based detector's five
values, the CRC) is still read: its values with the estimator's as zeros (nothing learned) and the status
IMG_NO_ESTIMATOR; an image of this layout whose estimator fingerprint is not this calibration's gives its
model-based values and IMG_ESTIMATOR_FOREIGN. Otherwise ``from_image`` reports IMG_EMPTY (no bytes),
IMG_BAD_SIZE, IMG_BAD_MAGIC, IMG_BAD_CRC, IMG_FOREIGN (another layout version, value count or model-based
calibration) or IMG_BAD_VALUE (NaN/inf, or outside the blocks' ranges: |L_BASE| <= 145 rpm, |L_RPOFF| <= 20 kPa,
|L_BHAT| <= 20 kPa, |L_GDEV| <= 0.5, the estimator's |L_G| <= 0.5, |L_FV| <= 15 %, |L_FP| <= 100 kPa, L_VALID
0/1) and then returns no values (zeros: nothing learned, the detectors start cold and re-learn). It never
raises on bad bytes.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from idlemon.firmware.core import dtc, model_fdi
from idlemon.firmware.core import fault_estimator as FE

MAGIC = b"ILRN"
LAYOUT_VERSION = 3
E0 = model_fdi.NL  # the fault estimator's values start here
NV = model_fdi.NL + FE.NL
_HEAD = struct.Struct(">4sBBHIII")  # 20 bytes
_VALS = struct.Struct(">" + "f" * NV)
_CRC = struct.Struct(">I")
SIZE = _HEAD.size + _VALS.size + _CRC.size
V2_VERSION = 2
_HEAD2 = struct.Struct(">4sBBHII")  # 16 bytes
_VALS2 = struct.Struct(">" + "f" * model_fdi.NL)
V2_SIZE = _HEAD2.size + _VALS2.size + _CRC.size

IMG_OK, IMG_EMPTY, IMG_BAD_SIZE, IMG_BAD_MAGIC, IMG_BAD_CRC, IMG_FOREIGN = (
    dtc.IMG_OK, dtc.IMG_EMPTY, dtc.IMG_BAD_SIZE, dtc.IMG_BAD_MAGIC, dtc.IMG_BAD_CRC, dtc.IMG_FOREIGN)  # fmt: skip
IMG_BAD_VALUE = 6
IMG_NO_ESTIMATOR = 7  # layout 2: the model-based detector's values, none of the estimator's
IMG_ESTIMATOR_FOREIGN = 8  # the estimator's values were learned under another calibration: dropped
IMG_STATUS_NAMES = (*dtc.IMG_STATUS_NAMES, "value out of range", "layout 2: no fault estimator values",
                    "fault estimator values of another calibration")  # fmt: skip
LOADED = (IMG_OK, IMG_NO_ESTIMATOR, IMG_ESTIMATOR_FOREIGN)  # statuses with values (the model-based ones at least)

# |value| limits per entry (the blocks' documented ranges: docs/model-based.md, the estimator's state layout)
_LIMITS = {model_fdi.L_BASE: 145.0, model_fdi.L_RPOFF: 20.0, model_fdi.L_BHAT: 20.0, model_fdi.L_GDEV: 0.5,
           E0 + FE.L_G: FE.STATE.entries[FE.F_G].hi, E0 + FE.L_FV: FE.STATE.entries[FE.F_FV].hi,
           E0 + FE.L_FP: FE.STATE.entries[FE.F_FP].hi}  # fmt: skip
_VALID = (model_fdi.L_VALID, E0 + FE.L_VALID)


def cal_fingerprint() -> int:
    """CRC-32 of the model-based detector's constants: the float ones (float64, big-endian), then the integer ones
    (int32, big-endian)."""
    return dtc.crc32(model_fdi.make_cal(np.float64).astype(">f8").tobytes()
                     + model_fdi.make_cal_i().astype(">i4").tobytes())


def est_fingerprint() -> int:
    """CRC-32 of the fault estimator's constants, as cal_fingerprint's."""
    return dtc.crc32(FE.make_cal(np.float64).astype(">f8").tobytes() + FE.make_cal_i().astype(">i4").tobytes())


def to_image(values, captures: int = 0, fingerprint: int | None = None, e_fingerprint: int | None = None) -> bytes:
    """The image of NV values (the model-based detector's, then the estimator's)."""
    if len(values) != NV:
        raise ValueError(f"{len(values)} learned values, expected {NV}")
    fp = cal_fingerprint() if fingerprint is None else fingerprint
    efp = est_fingerprint() if e_fingerprint is None else e_fingerprint
    head = _HEAD.pack(MAGIC, LAYOUT_VERSION, NV, 0, fp & 0xFFFFFFFF, int(captures) & 0xFFFFFFFF, efp & 0xFFFFFFFF)
    body = head + _VALS.pack(*(float(v) for v in values))
    return body + _CRC.pack(dtc.crc32(body))


def check_values(values) -> bool:
    for i, v in enumerate(values):
        v = float(v)
        if not math.isfinite(v):
            return False
        if i in _VALID:
            if v not in (0.0, 1.0):
                return False
        elif abs(v) > _LIMITS[i]:
            return False
    return True


def from_image(data: bytes, fingerprint: int | None = None, e_fingerprint: int | None = None
               ) -> tuple[np.ndarray, int]:  # fmt: skip
    """(values, IMG_OK / IMG_NO_ESTIMATOR / IMG_ESTIMATOR_FOREIGN) or (zeros, IMG_* reason). Never raises on bad
    bytes."""
    data = bytes(data or b"")
    none = np.zeros(NV)
    if not data:
        return none, IMG_EMPTY
    if data[:4] != MAGIC:
        return none, IMG_BAD_MAGIC
    v2 = len(data) == V2_SIZE and data[4] == V2_VERSION
    if len(data) != SIZE and not v2:
        return none, IMG_BAD_SIZE
    if dtc.crc32(data[:-4]) != _CRC.unpack_from(data, len(data) - 4)[0]:
        return none, IMG_BAD_CRC
    if v2:
        _, version, n, _, fp, _ = _HEAD2.unpack_from(data, 0)
        efp = None
        if n != model_fdi.NL:
            return none, IMG_FOREIGN
        vals = none.copy()
        vals[:E0] = _VALS2.unpack_from(data, _HEAD2.size)
    else:
        _, version, n, _, fp, _, efp = _HEAD.unpack_from(data, 0)
        if version != LAYOUT_VERSION or n != NV:
            return none, IMG_FOREIGN
        vals = np.array(_VALS.unpack_from(data, _HEAD.size), dtype=np.float64)
    if fp != (cal_fingerprint() if fingerprint is None else fingerprint):
        return none, IMG_FOREIGN
    if not check_values(vals):
        return none, IMG_BAD_VALUE
    if v2:
        return vals, IMG_NO_ESTIMATOR
    if efp != (est_fingerprint() if e_fingerprint is None else e_fingerprint):
        vals[E0:] = 0.0
        return vals, IMG_ESTIMATOR_FOREIGN
    return vals, IMG_OK


def captures(data: bytes) -> int:
    """The captures counter of an image of either layout's size and magic (0 otherwise)."""
    if len(data) not in (SIZE, V2_SIZE) or data[:4] != MAGIC:
        return 0
    return _HEAD2.unpack_from(data, 0)[5]
