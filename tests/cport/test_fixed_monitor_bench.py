"""`idlemon bench monitor --core fixed [--estimator]`: the fixed-point step figures (numba and the C build's loop)
beside the float ones with their agreement line, with the fault estimator as the DTC source too, the clear error
(exit code 2) when the C fixed-point library is not built, the bus and float-core options refused with it; the
agreement check sees one flipped state word, of the estimator's state too."""

from __future__ import annotations

import re

import pytest
from idlemon.firmware.host import c_fixed
from idlemon.simbench import bench_monitor as BM
from idlemon.tools.cli import main


def test_bench_monitor_core_fixed_prints_the_figures_and_agreement(qlib, capsys):
    assert main(["bench", "monitor", "--core", "fixed", "--estimator", "--step-seconds", "4", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for base in ("numba, float64 detectors", "numba, float32 detectors", "numba, fixed point",
                 "C fixed point (C loop)"):  # fmt: skip
        for label in (f"{base}:", f"{base} + estimator (DTC source):"):
            m = re.search(re.escape(label) + r"\s+([0-9.]+) ns", out)
            assert m and float(m.group(1)) > 0, (label, out)
    assert "C and numba fixed-point loops agree" in out
    assert "C and numba fixed-point loops with the estimator agree" in out


def test_bench_monitor_core_fixed_without_the_library_says_make_cport(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(c_fixed, "LIB", tmp_path / "libidq.so")
    assert main(["bench", "monitor", "--core", "fixed", "--step-seconds", "4", "--repeat", "1"]) == 2
    err = capsys.readouterr().err
    assert "is not built" in err and "make cport" in err


@pytest.mark.parametrize(("argv", "field"), [(["--seconds", "5"], "seconds"), (["--float32"], "float32")])
def test_bench_monitor_core_fixed_refuses_the_other_options(argv, field, capsys):
    assert main(["bench", "monitor", "--core", "fixed", *argv]) == 2
    assert f"error: {field}:" in capsys.readouterr().err


def test_the_agreement_check_sees_one_flipped_state_word(qlib, monkeypatch):
    from idlemon.firmware.host import c_qmonitor

    orig = c_qmonitor.CQMonitorCore._sync_out

    def flip(self):  # after the C loop (the second call; the first is the constructor's): one bit of the
        orig(self)  # model-based detector's Q state flipped
        self._n_sync = getattr(self, "_n_sync", 0) + 1
        if self._n_sync == 2:
            self.m_q[3] ^= 1

    monkeypatch.setattr(c_qmonitor.CQMonitorCore, "_sync_out", flip)
    res = BM.fixed_step_figures(4.0, 1)
    assert res["differ"] == ["m_q"]


def test_the_agreement_check_sees_one_flipped_estimator_word(qlib, monkeypatch):
    from idlemon.firmware.host import c_qmonitor

    orig = c_qmonitor.CQMonitorCore._sync_out

    def flip(self):
        orig(self)
        self._n_sync = getattr(self, "_n_sync", 0) + 1
        if self._n_sync == 2:
            self.e_q[1] ^= 1  # the valve bias estimate's last bit

    monkeypatch.setattr(c_qmonitor.CQMonitorCore, "_sync_out", flip)
    res = BM.fixed_step_figures(4.0, 1, estimator=True)
    assert res["estimator"] and res["differ"] == ["e_q"]
