"""The learned values' image (firmware_py/core/learned_image.py: the model-based detector's and the fault estimator's)
and its file next to the DTC image (nvm.LearnedNvm); a layout 2 image (the model-based values only) still loads."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from idlemon.firmware.core import dtc, learned_image, model_fdi
from idlemon.firmware.host.nvm import LearnedNvm

VALUES = np.array([14.25, 0.5, 1.796875, 1.0, -0.03125, -0.0078125, 0.25, 1.75, 1.0])  # exact in float32


def _v2(vals, fp=None) -> bytes:
    """A layout 2 image (40 bytes, the model-based values only), as the earlier layout wrote it."""
    fp = learned_image.cal_fingerprint() if fp is None else fp
    body = struct.pack(">4sBBHII", b"ILRN", 2, model_fdi.NL, 0, fp, 5) + struct.pack(">5f", *vals[:5])
    return body + struct.pack(">I", dtc.crc32(body))


def test_round_trip_and_layout():
    img = learned_image.to_image(VALUES, captures=7)
    assert len(img) == learned_image.SIZE == 60
    assert img[:4] == b"ILRN" and img[4] == learned_image.LAYOUT_VERSION == 3 and img[5] == learned_image.NV == 9
    assert struct.unpack(">I", img[16:20])[0] == learned_image.est_fingerprint()
    assert struct.unpack(">I", img[-4:])[0] == dtc.crc32(img[:-4])
    vals, status = learned_image.from_image(img)
    assert status == learned_image.IMG_OK and np.array_equal(vals, VALUES)
    assert learned_image.captures(img) == 7


def _recrc(body: bytes) -> bytes:
    return body[:-4] + struct.pack(">I", dtc.crc32(body[:-4]))


@pytest.mark.parametrize(
    ("mutate", "status"),
    [
        (lambda b: b"", learned_image.IMG_EMPTY),
        (lambda b: b[:-1], learned_image.IMG_BAD_SIZE),
        (lambda b: b"IDTC" + b[4:], learned_image.IMG_BAD_MAGIC),
        (lambda b: b[:20] + bytes([b[20] ^ 0x01]) + b[21:], learned_image.IMG_BAD_CRC),
        (lambda b: _recrc(b[:4] + b"\x01" + b[5:]), learned_image.IMG_FOREIGN),  # another layout version
        (lambda b: _recrc(b[:8] + struct.pack(">I", learned_image.cal_fingerprint() ^ 1) + b[12:]),
         learned_image.IMG_FOREIGN),
        (lambda b: _v2(VALUES, learned_image.cal_fingerprint() ^ 1), learned_image.IMG_FOREIGN),
        (lambda b: _v2(VALUES)[:-1], learned_image.IMG_BAD_SIZE),
        (lambda b: learned_image.to_image([np.nan, 0, 0, 1, 0, 0, 0, 0, 0]), learned_image.IMG_BAD_VALUE),
        (lambda b: learned_image.to_image([0, 0, 25.0, 1, 0, 0, 0, 0, 0]), learned_image.IMG_BAD_VALUE),
        (lambda b: learned_image.to_image([0, 0, 0, 0.5, 0, 0, 0, 0, 0]), learned_image.IMG_BAD_VALUE),
        (lambda b: learned_image.to_image([0, 0, 0, 1, 0.75, 0, 0, 0, 0]), learned_image.IMG_BAD_VALUE),  # +75 %
        (lambda b: learned_image.to_image([0, 0, 0, 1, 0, 0, 16.0, 0, 1]), learned_image.IMG_BAD_VALUE),  # valve
        (lambda b: learned_image.to_image([0, 0, 0, 1, 0, 0, 0, 0, 2.0]), learned_image.IMG_BAD_VALUE),
    ],
)
def test_bad_images_are_reported_and_give_nothing(mutate, status):
    vals, got = learned_image.from_image(mutate(learned_image.to_image(VALUES)))
    assert got == status
    assert not vals.any()  # nothing learned: the detector starts cold


def test_layout_2_loads_the_model_values_with_a_status():
    vals, status = learned_image.from_image(_v2(VALUES))
    assert status == learned_image.IMG_NO_ESTIMATOR and "layout 2" in learned_image.IMG_STATUS_NAMES[status]
    assert np.array_equal(vals[: learned_image.E0], VALUES[:5]) and not vals[learned_image.E0 :].any()
    assert learned_image.captures(_v2(VALUES)) == 5


def test_estimator_values_of_another_calibration_are_dropped_alone():
    img = learned_image.to_image(VALUES, e_fingerprint=learned_image.est_fingerprint() ^ 1)
    vals, status = learned_image.from_image(img)
    assert status == learned_image.IMG_ESTIMATOR_FOREIGN
    assert np.array_equal(vals[: learned_image.E0], VALUES[:5]) and not vals[learned_image.E0 :].any()


def test_old_file_loads_and_is_rewritten_in_the_new_layout(tmp_path):
    path = tmp_path / "dtc.bin.learn"
    path.write_bytes(_v2(VALUES))
    nv = LearnedNvm(path)
    vals, status = nv.load()
    assert status == learned_image.IMG_NO_ESTIMATOR and "layout 2" in nv.load_message
    assert np.array_equal(vals[:5], VALUES[:5]) and path.exists() and not (tmp_path / "dtc.bin.learn.bad").exists()
    assert nv.save(VALUES) and learned_image.from_image(path.read_bytes())[1] == learned_image.IMG_OK
    assert nv.captures == 6


def test_file_round_trip_and_writes_only_changes(tmp_path):
    path = tmp_path / "dtc.bin.learn"
    nv = LearnedNvm(path)
    assert nv.load() == (None, learned_image.IMG_EMPTY) and "learns from scratch" in nv.load_message
    assert nv.save(VALUES) and not nv.save(VALUES)  # unchanged: not written again
    other = np.array([-10.5, -0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert nv.save(other) and nv.writes == 2
    assert not (tmp_path / "dtc.bin.learn.tmp").exists()
    again = LearnedNvm(path)
    vals, status = again.load()
    assert status == learned_image.IMG_OK and np.array_equal(vals, other) and again.captures == 2


def test_corrupt_file_is_moved_aside_and_ignored(tmp_path):
    path = tmp_path / "dtc.bin.learn"
    path.write_bytes(learned_image.to_image(VALUES)[:-2] + b"xx")
    (tmp_path / "dtc.bin.learn.tmp").write_bytes(b"half")  # a write cut short
    nv = LearnedNvm(path)
    vals, status = nv.load()
    assert vals is None and status == learned_image.IMG_BAD_CRC
    assert "rejected (bad CRC" in nv.load_message
    assert (tmp_path / "dtc.bin.learn.bad").exists() and not path.exists()
    assert not (tmp_path / "dtc.bin.learn.tmp").exists()


def test_write_error_is_counted_not_raised(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    nv = LearnedNvm(blocker / "dtc.bin.learn")  # its directory is a file
    assert nv.load()[1] in (learned_image.IMG_EMPTY,)
    assert nv.save(VALUES) is False and nv.write_errors == 1 and nv.last_error is not None
