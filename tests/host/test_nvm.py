"""NVM file of the DTC memory: atomic replace, read back, corrupt/foreign images reported, never raising."""

import os

import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core.calibration import TABLE
from idlemon.firmware.host.nvm import Nvm


@pytest.fixture(scope="module")
def cal():
    return dtc.make_cal(TABLE)


def confirmed_state(cal):
    st = dtc.init(cal)
    for _ in range(2):
        dtc.operation_cycle_start(st)
        for t in (80, 100):  # held for the pressure test's 20 ms fail debounce
            dtc.report(st, dtc.PRESSURE, True, t, 24.3, 800.0, 0.0, 4.9, 85.0)
    return st


def test_first_start_then_roundtrip(tmp_path, cal):
    nvm = Nvm(tmp_path / "dtc.img", cal)
    st, status = nvm.load()
    assert status == dtc.IMG_EMPTY and "starting empty" in nvm.load_message
    st = confirmed_state(cal)
    assert nvm.save_if_changed(st) and not nvm.save_if_changed(st)
    assert (tmp_path / "dtc.img").read_bytes() == dtc.to_image(st)
    assert sorted(os.listdir(tmp_path)) == ["dtc.img"]  # no temporary file left
    back, status = Nvm(tmp_path / "dtc.img", cal).load()
    assert status == dtc.IMG_OK and dtc.codes_with(back, dtc.CONFIRMED) == [0x0106]


def test_close_writes_mode06_results(tmp_path, cal):
    nvm = Nvm(tmp_path / "dtc.img", cal)
    st, _ = nvm.load()
    nvm.save(st)
    dtc.set_monitor_result(st, 0xE2, 0x80, 0.3, 0.0, 1.0)
    assert not nvm.save_if_changed(st)  # mode 06 does not bump the generation
    assert nvm.close(st) and not nvm.close(st)
    back, _ = Nvm(tmp_path / "dtc.img", cal).load()
    assert dtc.monitor_results(back)[1] == (0xE2, 0x80, 0x03, 30, 0, 100)


def test_replace_is_atomic_old_image_survives_a_leftover_tmp(tmp_path, cal):
    path = tmp_path / "dtc.img"
    nvm = Nvm(path, cal)
    st = confirmed_state(cal)
    nvm.save(st)
    (tmp_path / "dtc.img.tmp").write_bytes(b"half a wri")  # a write cut short by a crash
    back, status = Nvm(path, cal).load()
    assert status == dtc.IMG_OK and dtc.codes_with(back, dtc.CONFIRMED) == [0x0106]
    assert not (tmp_path / "dtc.img.tmp").exists()


def test_save_goes_through_tmp_fsync_and_rename(tmp_path, cal, monkeypatch):
    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(("fsync", fd)), real_fsync(fd))[1])
    monkeypatch.setattr(
        os, "replace", lambda a, b: (calls.append(("replace", str(a), str(b))), real_replace(a, b))[1]
    )
    Nvm(tmp_path / "dtc.img", cal).save(dtc.init(cal))
    kinds = [c[0] for c in calls]
    assert kinds == ["fsync", "replace", "fsync"]  # file data, rename, directory entry
    assert calls[1][1:] == (str(tmp_path / "dtc.img.tmp"), str(tmp_path / "dtc.img"))


@pytest.mark.parametrize(
    "content, status",
    [
        (b"garbage", dtc.IMG_BAD_MAGIC),
        ("flip", dtc.IMG_BAD_CRC),
        ("truncate", dtc.IMG_BAD_SIZE),
    ],
)
def test_corrupt_image_is_reported_and_moved_aside(tmp_path, cal, content, status):
    path = tmp_path / "dtc.img"
    img = dtc.to_image(confirmed_state(cal))
    if content == "flip":
        content = img[:40] + bytes([img[40] ^ 1]) + img[41:]
    elif content == "truncate":
        content = img[:-3]
    path.write_bytes(content)
    nvm = Nvm(path, cal)
    st, got = nvm.load()
    assert got == status and nvm.load_status == status
    assert "rejected" in nvm.load_message and dtc.IMG_STATUS_NAMES[status] in nvm.load_message
    assert dtc.codes_with(st, dtc.CONFIRMED) == [] and st.status(0) == 0x50
    assert (tmp_path / "dtc.img.bad").read_bytes() == content and not path.exists()


def test_unwritable_location_is_counted_not_raised(tmp_path, cal):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    nvm = Nvm(blocker / "sub" / "dtc.img", cal)  # parent is a file: mkdir/open fail
    st, status = nvm.load()
    assert status == dtc.IMG_EMPTY
    assert nvm.save(st) is False and nvm.write_errors == 1 and nvm.last_error is not None
