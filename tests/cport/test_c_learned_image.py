"""The C image of the learned values (the model-based detector's and the fault estimator's) against
firmware_py/core/learned_image.py: the same 60 bytes for any float32 values and captures counter; valid,
corrupted, truncated, foreign (layout, count, either calibration fingerprint), layout 2 and out-of-range images
load to the same status and values; the generated fingerprints are the calibrations'."""

from __future__ import annotations

import ctypes as C
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import dtc, model_fdi
from idlemon.firmware.core import learned_image as LI

from .cbind import bytes_in, ptr, u8buf

FP = LI.cal_fingerprint()
EFP = LI.est_fingerprint()
VAL = st.floats(width=32, allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, 1.0, -0.0, 145.0, 20.0, 0.5, 15.0, 100.0, -15.5])
VALS = st.lists(VAL, min_size=LI.NV, max_size=LI.NV).map(lambda v: np.array(v, dtype=np.float32))
GOOD = np.array([12.5, -0.3, 1.8, 1.0, 0.04, -0.01, 0.27, 1.75, 1.0], dtype=np.float32)


def c_image(clib, vals, captures, fp=FP, efp=EFP) -> bytes:
    out = u8buf(LI.SIZE)
    clib.learned_to_image(ptr(vals), captures, fp, efp, out)
    return bytes(out)


def c_load(clib, data: bytes, fp=FP, efp=EFP):
    vals = np.zeros(LI.NV, dtype=np.float32)
    status = clib.learned_from_image(bytes_in(data), len(data), fp, efp, ptr(vals))
    return vals, status


def test_fingerprints_are_generated(clib):
    assert C.c_uint32.in_dll(clib.dll, "idm_learned_fingerprint_default").value == FP
    assert C.c_uint32.in_dll(clib.dll, "idm_fe_fingerprint_default").value == EFP


@settings(max_examples=200, deadline=None)
@given(vals=VALS, captures=st.integers(0, 2**32 - 1))
def test_images_match_and_load_the_same(clib, vals, captures):
    img = c_image(clib, vals, captures)
    assert img == LI.to_image(vals, captures)
    want_v, want_s = LI.from_image(img)
    got_v, got_s = c_load(clib, img)
    assert got_s == want_s
    assert got_v.view(np.uint32).tolist() == want_v.astype(np.float32).view(np.uint32).tolist()
    assert clib.learned_captures(bytes_in(img), len(img)) == LI.captures(img)


def _v2(vals, fp=FP, version=2, n=model_fdi.NL) -> bytes:
    """A layout 2 image (the model-based values only), as the earlier layout wrote it."""
    body = struct.pack(">4sBBHII", b"ILRN", version, n, 0, fp, 3) + struct.pack(">5f", *vals[:5])
    return body + struct.pack(">I", dtc.crc32(body))


def _variants() -> list[bytes]:
    good = LI.to_image(GOOD, 7)
    out = [good, b"", good[:3], good[:-1], good + b"\0", b"XLRN" + good[4:], bytes([good[0]]) + good[1:20] + b"\x01"
           + good[21:], _v2(GOOD), _v2(GOOD, version=1), _v2(GOOD, n=4), _v2(GOOD, fp=FP ^ 1),
           _v2(np.array([146.0, 0, 0, 1, 0], dtype=np.float32))]  # fmt: skip
    for off, byte in ((4, 1), (5, 4), (8, 0), (16, 0)):  # another layout, value count, either calibration
        b = bytearray(good)
        b[off] ^= byte if off not in (8, 16) else 0xFF
        b[-4:] = struct.pack(">I", dtc.crc32(bytes(b[:-4])))
        out.append(bytes(b))
    return out


def test_bad_images_load_the_same(clib):
    statuses = set()
    for data in _variants():
        want_v, want_s = LI.from_image(data)
        got_v, got_s = c_load(clib, data)
        assert (got_s, got_v.tolist()) == (want_s, want_v.astype(np.float32).tolist()), data
        assert clib.learned_captures(bytes_in(data), len(data)) == LI.captures(data)
        statuses.add(got_s)
    assert statuses == {LI.IMG_OK, LI.IMG_EMPTY, LI.IMG_BAD_MAGIC, LI.IMG_BAD_SIZE, LI.IMG_BAD_CRC, LI.IMG_FOREIGN,
                        LI.IMG_BAD_VALUE, LI.IMG_NO_ESTIMATOR, LI.IMG_ESTIMATOR_FOREIGN}


def test_out_of_range_values_are_refused_alike(clib):
    for bad in ([146.0, 0, 0, 1, 0, 0, 0, 0, 0], [0, 0, 0, 0.5, 0, 0, 0, 0, 0], [0, 0, 0, 1, -0.6, 0, 0, 0, 0],
                [0, np.nan, 0, 1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0.6, 0, 0, 1], [0, 0, 0, 1, 0, 0, 15.5, 0, 1],
                [0, 0, 0, 1, 0, 0, 0, -101, 1], [0, 0, 0, 1, 0, 0, 0, 0, 0.5]):
        img = LI.to_image(np.array(bad, dtype=np.float32), 0)
        got_v, got_s = c_load(clib, img)
        want_v, want_s = LI.from_image(img)
        assert got_s == want_s == LI.IMG_BAD_VALUE and not got_v.any() and not want_v.any()
