"""`idlemon bench monitor --core c`: the C loop's figure beside the numba ones and their agreement line, the clear
error (exit code 2) when the C port's host library is not built, and the bus-only options refused with it."""

from __future__ import annotations

import re

import pytest
from idlemon.firmware.host import c_core
from idlemon.tools.cli import main


def test_bench_monitor_core_c_prints_both_figures_and_agreement(clib, capsys):
    assert main(["bench", "monitor", "--core", "c", "--step-seconds", "4", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for label in ("numba, float64 detectors:", "numba, float32 detectors:", "C (float32, C loop):"):
        m = re.search(re.escape(label) + r"\s+([0-9.]+) ns", out)
        assert m and float(m.group(1)) > 0, (label, out)
    assert re.search(r"C and numba float32 loops agree: identical state words \(\d+ words", out), out


def test_bench_monitor_core_c_without_the_library_says_make_cport(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(c_core, "LIB", tmp_path / "libidm.so")
    assert main(["bench", "monitor", "--core", "c", "--step-seconds", "4", "--repeat", "1"]) == 2
    err = capsys.readouterr().err
    assert "is not built" in err and "make cport" in err and str(tmp_path / "libidm.so") in err
    with pytest.raises(c_core.CLibraryMissing, match="make cport"):
        c_core.load()


@pytest.mark.parametrize(("argv", "field"), [(["--seconds", "5"], "seconds"), (["--float32"], "float32")])
def test_bench_monitor_core_c_refuses_the_bus_options(argv, field, capsys):
    assert main(["bench", "monitor", "--core", "c", *argv]) == 2
    assert f"error: {field}:" in capsys.readouterr().err


def test_the_agreement_check_sees_one_flipped_state_bit(clib):
    import numpy as np
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.host import lda_cal
    from idlemon.simbench import monitor_stream as MS

    s = MS.faulty_two_cycles(seconds=4)
    core = M.MonitorCore(lda_cal.load_array(dtype=np.float32), dtype=np.float32)
    M.run_frames(*core.args, s.ids, s.dlcs, s.data, s.now_ms, np.zeros(s.n, np.int64))
    cm = c_core.CMonitor(clib.dll, core)
    cm.run_frames(s.ids, s.dlcs, s.data, s.now_ms, np.zeros(s.n, np.uint32))
    assert c_core.differences(cm.st, core) == []
    cm.st.l_si[0] ^= 1
    assert c_core.differences(cm.st, core) == ["l_si"]
