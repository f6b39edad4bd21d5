"""Tuning runs without thresholds (the CUSUMs' "no threshold" h) work in the float32 core as in the float64 one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from idlemon.firmware.core import cusum, model_fdi
from idlemon.firmware.core import fault_estimator as FE
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S
from idlemon.simbench.fdi_model import ModelMethod

NONE = {"valve": math.inf, "pressure": math.inf}


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_no_threshold_is_one_number_inside_the_declared_range(dtype):
    assert float(np.float32(cusum.NO_THRESHOLD)) == cusum.NO_THRESHOLD <= cusum.CALIB.entries[cusum.C_H].hi
    cal = model_fdi.make_cal(dtype, thresholds=NONE)  # raised ConfigError in float32 with 1e30
    for k in (model_fdi.K_CV, model_fdi.K_CVL, model_fdi.K_CP, model_fdi.K_CPL):
        assert float(cal[k + cusum.C_H]) == cusum.NO_THRESHOLD
        assert float(cal[k + cusum.C_SMAX]) == cusum.NO_THRESHOLD
    assert not model_fdi.CALIB.out_of_range(cal)
    fe = FE.make_cal(dtype, thresholds=NONE)
    assert float(fe[FE.K_CV + cusum.C_H]) == cusum.NO_THRESHOLD
    assert not FE.CALIB.out_of_range(fe)


def test_model_method_float32_statistics_without_thresholds():
    table = S.validation_test_set(seed=0, n_runs=2000).table[:2]
    b = plant.simulate_batch(table)
    chunk = E.Chunk(b.t, b.y1, b.y2, b.theta, E.onset_frames(table, b.t[0]), table)
    s64 = ModelMethod(np.float64).statistics(chunk, None)
    s32 = ModelMethod(np.float32).statistics(chunk, None)
    assert (s64.first == -1).all() and (s32.first == -1).all()  # no threshold: no alarm
    has = chunk.onset_k >= 0
    assert has.any() and (s64.win[has] > 1.0).all()  # the faults' statistics rose
    for a, b_ in ((s64.pre, s32.pre), (s64.win, s32.win), (s64.env, s32.env)):
        np.testing.assert_allclose(b_, a, rtol=1e-3, atol=1e-3)
