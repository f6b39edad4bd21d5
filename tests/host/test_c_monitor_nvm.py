"""The C core's NVM images in the host (MonitorEcu(core="c"), never started: no bus): an image the Python core
wrote loads into the C memory with the same DTCs, the C code's image is what the file gets, a corrupt image is
reported by the C check and moved aside, and a DTC clear through the C handler forgets the learned values."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import dtc, learned_image, model_fdi
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.host import lda_cal
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.firmware.host.nvm import LearnedNvm


def _confirmed(cal):
    st = dtc.init(cal)
    for cycle in (1, 2):
        dtc.operation_cycle_start(st, cycle)
        for t in (80, 100):  # held for the pressure test's 20 ms fail debounce
            dtc.report(st, dtc.PRESSURE, True, cycle * 1000 + t, 24.3, 800.0, 0.0, 4.9, 85.0)
        dtc.operation_cycle_end(st, True)
    return st


def test_python_image_loads_into_the_c_memory_and_round_trips(c_library, tmp_path):
    cal = dtc.make_cal()
    py = _confirmed(cal)
    img = tmp_path / "dtc.bin"
    img.write_bytes(dtc.to_image(py))
    learned = np.array([3.5, 0.25, 1.0, 1.0, 0.01, -0.005, 0.25, 1.5, 1.0], dtype=np.float32)
    LearnedNvm(tmp_path / "dtc.bin.learn").save(learned)
    mon = MonitorEcu(None, nvm_path=img, serve_obd=False, core="c", estimator=True)
    assert mon.nvm_status == dtc.IMG_OK and mon.core_name == "c"
    assert mon.status()["dtcs"] == {dtc.dtc_to_str(py.code(i)): py.status(i) for i in range(dtc.N_DTC)}
    assert mon.status()["mil"] and np.array_equal(mon.core.learned, learned[: learned_image.E0])
    assert np.array_equal(mon.core.e_learned, learned[learned_image.E0 :])  # the fault estimator's, in its state
    assert mon.core.dtc_image() == dtc.to_image(py)  # the C code writes the same bytes
    ans, changed = mon.core.obd_request(b"\x04", True)  # a clear through the C handler
    assert ans == b"\x44" and changed
    mon._persist(mon.core.dtc)  # what the OBD server's on_change does
    mon.stop()
    after, status = dtc.from_image(img.read_bytes(), cal)
    assert status == dtc.IMG_OK and not dtc.mil_on(after) and dtc.permanent_codes(after) == [0x0106]
    vals, _ = LearnedNvm(tmp_path / "dtc.bin.learn").load()
    assert not vals[model_fdi.L_VALID] and not vals[learned_image.E0:].any()  # the clear forgot the learned values


def test_corrupt_image_is_reported_by_the_c_check_and_moved_aside(c_library, tmp_path):
    img = tmp_path / "dtc.bin"
    data = bytearray(dtc.to_image(_confirmed(dtc.make_cal())))
    data[40] ^= 0x01
    img.write_bytes(bytes(data))
    mon = MonitorEcu(None, nvm_path=img, serve_obd=False, core="c")
    assert mon.nvm_status == dtc.IMG_BAD_CRC and "rejected" in mon.nvm.load_message
    assert (tmp_path / "dtc.bin.bad").read_bytes() == bytes(data)
    fresh = dtc.init(dtc.make_cal())
    assert mon.status()["dtcs"] == {dtc.dtc_to_str(fresh.code(i)): fresh.status(i) for i in range(dtc.N_DTC)}
    mon.stop()


def test_c_core_refuses_another_lda_calibration(c_library):
    other = lda_cal.load()
    other = {**other, "detector": {**other["detector"], "h2": other["detector"]["h2"] + 1.0}}
    with pytest.raises(ConfigError, match="cal_default.c"):
        MonitorEcu(None, serve_obd=False, core="c", lda_calibration=other)
