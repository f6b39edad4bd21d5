"""Persistent image of the DTC memory: fixed layout, CRC-32, corrupt/foreign images detected, no raising."""

import dataclasses
import struct
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE


@pytest.fixture(scope="module")
def cal():
    return dtc.make_cal(TABLE)


def busy_state(cal):
    st = dtc.init(cal)
    for _ in range(2):
        dtc.operation_cycle_start(st)
        dtc.report(st, dtc.VALVE, True, 1234, 22.46, 800.0, 0.0, 4.93, 85.0)
        dtc.report(st, dtc.LOST_COMM, True, 1234)
        dtc.report(st, dtc.LOST_COMM, True, 99999)
        dtc.operation_cycle_end(st, True)
    dtc.operation_cycle_start(st)
    dtc.set_monitor_result(st, 0xE1, 0x80, 1.22, 0.0, 1.0)
    return st


def test_crc32_matches_zlib():
    for data in (b"", b"123456789", bytes(range(256)) * 3):
        assert dtc.crc32(data) == zlib.crc32(data)
    assert dtc.crc32(b"123456789") == 0xCBF43926  # the CRC-32 check value


def test_layout_of_a_fresh_image(cal):
    img = dtc.to_image(dtc.init(cal))
    assert len(img) == dtc.image_size(cal) == 28 + 4 * 28 + 7 * 10 + 4
    # magic, version 4, 4 DTCs, 7 tests, 0 | generation 0 | next FF sequence 1 | warm-ups 0, not in a cycle, 0 |
    # 0 cycles | no cycle id
    head = "494454430404070000000000000000010000000000000000ffffffff"
    assert img[:28].hex() == head
    # first entry: code 0507, status 50, all counters and the freeze frame zero (coolant stored as C+40; the
    # estimates 0: no frame)
    assert img[28:56].hex() == "050750" + "00" * 14 + "28" + "00" * 6 + "00" * 4
    assert img[140:150].hex() == "e1800300000000000000"
    assert img[180:190].hex() == "e184af00000000000000"  # the fault estimator's valve test (signed 0.01 %)
    assert struct.unpack(">I", img[-4:])[0] == zlib.crc32(img[:-4])


def test_roundtrip_restores_everything_but_debounce(cal):
    st = busy_state(cal)
    img = dtc.to_image(st)
    back, status = dtc.from_image(img, cal)
    assert status == dtc.IMG_OK
    published = [dtc.M_VALUE, dtc.M_MIN, dtc.M_MAX, dtc.M_VALID]  # the candidates are not persisted
    assert (back.g == st.g).all() and (back.m[:, published] == st.m[:, published]).all()
    assert st.m[0, dtc.M_VALID] == 1  # the failing result of the failed P0507 test was published
    persistent = [f for f in range(dtc.D_N) if f not in (dtc.D_DEB, dtc.D_DEB_T0)]
    assert (back.d[:, persistent] == st.d[:, persistent]).all()
    assert dtc.to_image(back) == img
    assert back.status(dtc.VALVE) == 0xED and back.status(dtc.LOST_COMM) == 0xED


def test_every_single_byte_corruption_is_detected(cal):
    img = dtc.to_image(busy_state(cal))
    for pos in range(len(img)):
        bad = bytearray(img)
        bad[pos] ^= 0x5A
        st, status = dtc.from_image(bytes(bad), cal)
        assert status in (dtc.IMG_BAD_CRC, dtc.IMG_BAD_MAGIC), pos
        assert [st.status(i) for i in range(3)] == [0x50] * 3  # a fresh memory, not half-decoded


def test_empty_truncated_and_foreign_images(cal):
    img = dtc.to_image(busy_state(cal))
    assert dtc.from_image(b"", cal)[1] == dtc.IMG_EMPTY
    assert dtc.from_image(img[:-1], cal)[1] == dtc.IMG_BAD_SIZE
    assert dtc.from_image(img + b"\0", cal)[1] == dtc.IMG_BAD_SIZE
    assert dtc.from_image(b"junk" * 10, cal)[1] == dtc.IMG_BAD_MAGIC
    # a valid image written under another calibration (another code for the valve entry)
    other_table = dict(TABLE)
    other_table["dtc"] = dict(TABLE["dtc"])
    other_table["dtc"]["code_valve"] = dataclasses.replace(TABLE["dtc"]["code_valve"], value="P0505")
    other = dtc.make_cal(other_table)
    st, status = dtc.from_image(img, other)
    assert status == dtc.IMG_FOREIGN and dtc.codes_with(st, dtc.CONFIRMED) == []
    # another layout version with a correct CRC
    body = bytearray(img[:-4])
    body[4] = 1
    assert dtc.from_image(bytes(body) + struct.pack(">I", zlib.crc32(body)), cal)[1] == dtc.IMG_FOREIGN


@settings(max_examples=200, deadline=None)
@given(hst.binary(max_size=200))
def test_random_bytes_never_raise(data):
    cal = dtc.make_cal(TABLE)
    st, status = dtc.from_image(data, cal)
    assert status in range(6)
    if status != dtc.IMG_OK:
        assert dtc.to_image(st) == dtc.to_image(dtc.init(cal))


@settings(max_examples=100, deadline=None)
@given(hst.data())
def test_image_of_valid_length_with_random_body_and_correct_crc_never_raises(data):
    cal = dtc.make_cal(TABLE)
    img = bytearray(dtc.to_image(dtc.init(cal)))
    n = len(img) - 4
    for pos in data.draw(hst.lists(hst.integers(4, n - 1), max_size=20)):
        img[pos] = data.draw(hst.integers(0, 255))
    img[-4:] = struct.pack(">I", zlib.crc32(img[:-4]))
    st, status = dtc.from_image(bytes(img), cal)
    assert status in (dtc.IMG_OK, dtc.IMG_FOREIGN)
    dtc.to_image(st)  # whatever was decoded can be written again


def test_bad_calibration_is_a_config_error():
    from idlemon.errors import ConfigError

    table = dict(TABLE)
    table["dtc"] = dict(TABLE["dtc"])
    table["dtc"]["uasid_valve_cusum"] = dataclasses.replace(TABLE["dtc"]["uasid_valve_cusum"], value=0x77)
    with pytest.raises(ConfigError, match="uasid_valve_cusum"):
        dtc.make_cal(table)
