"""The decision-to-DTC mapping of the monitor core: the calibration's source per DTC, parsed once into an integer
enum (monitor.SRC_*), and a clear error for an unknown source."""

from __future__ import annotations

import dataclasses
import itertools

import pytest
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import cusum, lda_detector, model_fdi, monitor
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.host import lda_cal

TRUTH = {"model": lambda m, l: m, "lda": lambda m, l: l, "either": lambda m, l: m or l, "both": lambda m, l: m and l}
LOW = {"model": lambda m, l: m, "lda": lambda m, l: False, "either": lambda m, l: m, "both": lambda m, l: m and l}


PAPER_SOURCES = [s for s in monitor.SOURCES if s != "estimator"]


def _core(monkeypatch, name, value, **more):
    sec = CAL.TABLE["monitor"]
    for k, v in {name: value, **more}.items():
        monkeypatch.setitem(sec, k, dataclasses.replace(sec[k], value=v))
    return monitor.MonitorCore(lda_cal.load_array())


@pytest.mark.parametrize("src", PAPER_SOURCES)
def test_each_source_maps_the_two_detectors_decisions(monkeypatch, src):
    core = _core(monkeypatch, "dtc_source_valve", src)
    assert core.src_valve == monitor.SOURCES.index(src) and isinstance(core.src_valve, int)
    for m, l in itertools.product((False, True), repeat=2):
        assert core._combine(core.src_valve, m, l) == TRUTH[src](m, l), (m, l)
        assert core._valve_low(m, l) == LOW[src](m, l), (m, l)  # P0506: the LDA cannot name the lower side


def test_unknown_source_is_a_config_error(monkeypatch):
    with pytest.raises(ConfigError, match="dtc_source_pressure"):
        _core(monkeypatch, "dtc_source_pressure", "lda_or_model")


def test_estimator_source_needs_the_estimator_enabled(monkeypatch):
    with pytest.raises(ConfigError, match="dtc_source_pressure.*estimator_enabled"):
        _core(monkeypatch, "dtc_source_pressure", "estimator")
    core = _core(monkeypatch, "dtc_source_pressure", "estimator", estimator_enabled=1)
    assert core.src_pressure == monitor.SRC_EST and core.estimator_enabled and core.src_valve == monitor.SRC_MODEL


RATIO = {"model": lambda m, l: m, "lda": lambda m, l: l, "either": max, "both": min}


@pytest.mark.parametrize("src", PAPER_SOURCES)
def test_mode06_ratio_follows_the_source(monkeypatch, src):
    """The mode 06 value of the valve test combines the two detectors' parts as the enum says."""
    core = _core(monkeypatch, "dtc_source_valve", src)
    core.m_st[model_fdi.F_CV + cusum.S_S] = 0.5 * core.m_cal[model_fdi.K_CV + cusum.C_H]  # model part 0.5
    for latched, lda_part in ((False, 0.0), (True, 2.0)):
        core.l_si[lda_detector.I_ALARM_V] = 0 if latched else -1
        got = core._ratio(core.src_valve, model_fdi.F_CV, model_fdi.K_CV, lda_detector.I_ALARM_V)
        assert got == pytest.approx(RATIO[src](0.5, lda_part)), latched
