"""The fixed-point monitor step (core/fixed/monitor_q.py): over a faulty two-cycle drive with bad frames, foreign IDs,
a silence and ticks it allocates nothing, raises the float32 core's events, DTCs, mode 06 results and NVM image;
its host wrapper drives the same step; its frame path has no float operation in its source; its mode 06
multiply-shift rounds as the float formula does wherever the float's own rounding does not decide; learned values
survive the engineering-unit round trip; the calibrations it cannot run (the fault estimator) are refused."""

from __future__ import annotations

import ast
import inspect

import numba as nb
import numpy as np
import pytest
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import cusum, dtc, model_fdi, monitor
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import live as LV
from idlemon.firmware.core.errors import ConfigError
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.core.fixed import monitor_q as Q
from idlemon.firmware.host import lda_cal
from idlemon.simbench import monitor_stream as MS

from ..nrt import allocs, counting


@pytest.fixture(scope="module")
def stream():
    return MS.faulty_two_cycles(seconds=200.0)


@pytest.fixture(scope="module")
def runs(stream):
    """(fixed core, its events, float32 core, its events) after the whole stream."""
    s = stream
    warm = Q.MonitorQCore()
    Q.run_frames(*warm.args, s.ids[:50], s.dlcs[:50], s.data[:50], s.now_ms[:50], np.zeros(50, np.int64))
    q = Q.MonitorQCore()
    ev_q = np.zeros(s.n, np.int64)
    with counting():
        a0 = allocs()
        Q.run_frames(*q.args, s.ids, s.dlcs, s.data, s.now_ms, ev_q)
        n_alloc = allocs() - a0
    f = monitor.MonitorCore(lda_cal.load_array(), dtype=np.float32)
    ev_f = np.zeros(s.n, np.int64)
    monitor.run_frames(*f.args, s.ids, s.dlcs, s.data, s.now_ms, ev_f)
    return q, ev_q, f, ev_f, n_alloc


def test_the_jitted_loop_allocates_nothing(runs):
    assert runs[4] == 0


def test_same_events_dtcs_mode06_and_nvm_image_as_float32(stream, runs):
    q, ev_q, f, ev_f, _ = runs
    assert np.count_nonzero(stream.ids >= 0) > 70_000
    assert dtc.codes_with(q.dtc, dtc.CONFIRMED) == [0x0507, 0x0106]
    assert q.dtc.status(dtc.LOST_COMM) & dtc.PENDING
    assert np.array_equal(ev_q, ev_f), f"{np.count_nonzero(ev_q != ev_f)} calls differ"
    assert np.array_equal(q.dtc.m, f.dtc.m)  # the mode 06 table, raw results and limits
    assert dtc.to_image(q.dtc) == dtc.to_image(f.dtc)
    assert q.alarms == f.alarms > 0 and q.n_unknown == f.n_unknown > 0 and q.n_status_bad == f.n_status_bad
    assert np.array_equal(q.li, f.li)  # the integer live values
    lf_q, _ = q.live_arrays()
    assert np.array_equal(lf_q, f.lf, equal_nan=True)  # made on request from the raw values: the same doubles


def test_the_host_wrapper_drives_the_same_step(stream):
    s = stream
    n = 30_000
    ref = Q.MonitorQCore()
    ev = np.zeros(n, np.int64)
    Q.run_frames(*ref.args, s.ids[:n], s.dlcs[:n], s.data[:n], s.now_ms[:n], ev)
    core = Q.MonitorQCore()
    got = np.array([core.on_time(int(t)) if fid < 0 else core.step(int(fid), bytes(d[:k]), int(t))
                    for fid, k, d, t in zip(s.ids[:n], s.dlcs[:n], s.data[:n], s.now_ms[:n], strict=True)])
    assert np.array_equal(got, ev)
    assert np.array_equal(core.si, ref.si)


def test_out_is_integer_in_the_core_and_decoded_for_the_host():
    core = Q.MonitorQCore()
    core.step(F.STATUS_ID, F.pack_status(0, True, True, False, 1, 80.0, 0.0)[0], 0)
    data = F.pack_sensors(0, 22.46, 800.0, 4.935)[0]
    core.step(F.SENSOR_ID, data, 5)
    assert core.qout.dtype == np.int64
    _c, _f, m_raw, s_raw, i_raw = F.sensors_raw_k(np.frombuffer(data, np.uint8))
    assert (core.qout[monitor.O_Y1], core.qout[monitor.O_Y2], core.qout[monitor.O_THETA]) == (m_raw, s_raw, i_raw)
    assert core.view.y1 == m_raw * F.MAP.factor and core.view.y2 == s_raw * F.SPEED.factor
    core.step(F.SENSOR_ID, data[:5], 10)  # rejected: no sample
    assert core.view.tick == -1 and np.isnan(core.view.y1)


def _float32_raw(s_q: int, m_cal: np.ndarray, scale: float) -> float:
    """The float32 core's candidate of a CUSUM statistic in S: s * (1 / (h scale)), both float32."""
    g = np.float32(1.0 / (float(m_cal[model_fdi.K_CV + cusum.C_H]) * scale))
    return float(np.float32(np.float32(s_q * 2.0**-16) * g))


def test_mode06_multiply_shift_rounds_as_the_float_formula():
    core = Q.MonitorQCore()
    g = Q.CI.view(core.ci, "mon_q")
    sh, gm = int(g[Q.MQ_SH]), int(g[Q.MQ_GM_VALVE])
    h = int(core.m_qc[MQ.C_CV_H])
    scale = float(core.dtc_cal.mon_scale[int(core.ci[monitor._C_ROW + dtc.VALVE])])
    assert 2**30 <= gm < 2**31 and h > 0
    s = np.random.default_rng(1).integers(0, int(core.m_qc[MQ.C_CV_SMAX]) + 1, 20_000)
    exact = s / (h * scale)  # the ratio in raw units, float64 (exact to 1e-16)
    raw_q = (s * gm + (1 << (sh - 1))) >> sh
    near_half = np.abs(exact - np.floor(exact) - 0.5) < 1e-6 * np.maximum(exact, 1.0)
    assert np.array_equal(raw_q[~near_half], np.floor(exact[~near_half] + 0.5).astype(np.int64))
    # the float32 core's value (its threshold rounded to float32, its product in float32) agrees but where its
    # own rounding moves the value across a half
    f32 = np.array([np.floor(_float32_raw(int(x), core.m_cal, scale) + 0.5) for x in s[:2000]])
    f32_near = np.abs(exact[:2000] - np.floor(exact[:2000]) - 0.5) < 1e-4 * np.maximum(exact[:2000], 1.0)
    assert np.array_equal(raw_q[:2000][~f32_near], f32[~f32_near])


def test_learned_values_round_trip_through_engineering_units():
    core = Q.MonitorQCore()
    q = np.array([12345, -678, 91011, 1, -1213], dtype=np.int64)
    core.learned_q[:] = q
    assert np.array_equal(Q.learned_to_q(core.learned), q)
    core2 = Q.MonitorQCore(learned=core.learned)
    assert np.array_equal(core2.learned_q, q)


def test_takes_the_fault_estimator_from_the_calibration(monkeypatch):
    """monitor.estimator_enabled = 1 switches the fixed-point estimator on (it ran refused before it had one); a DTC
    source "estimator" without it stays refused, as in the float core."""
    orig = CAL.value

    def with_estimator(section, name):
        return 1 if (section, name) == ("monitor", "estimator_enabled") else orig(section, name)

    monkeypatch.setattr(CAL, "value", with_estimator)
    assert Q.MonitorQCore().estimator_enabled

    def source_only(section, name):
        return "estimator" if (section, name) == ("monitor", "dtc_source_valve") else orig(section, name)

    monkeypatch.setattr(CAL, "value", source_only)
    with pytest.raises(ConfigError, match="estimator_enabled"):
        Q.MonitorQCore()


def test_live_values_go_stale_as_in_the_float_core():
    qc = Q.MonitorQCore()
    fc = monitor.MonitorCore(lda_cal.load_array())
    st = F.pack_status(0, True, True, False, 1, 80.0, 0.0)[0]
    for c in (qc, fc):
        c.step(F.STATUS_ID, st, 0)
        c.step(F.SENSOR_ID, F.pack_sensors(0, 22.46, 800.0, 4.935)[0], 5)
    assert repr(qc.live_values()) == repr(fc.live_values())
    for c in (qc, fc):
        c.on_time(5 + 10 * c.stale_ms)
    lv = qc.live_values()
    assert np.isnan(lv.map_kpa) and repr(lv) == repr(fc.live_values())
    assert qc.li[LV.I_ENGINE_RUNNING] == fc.li[LV.I_ENGINE_RUNNING] == 0


_HOST_SIDE = ("live_floats", "out_floats", "_to_units")  # the host's conversions, outside the frame path


def test_no_float_operation_in_the_frame_path_source():
    jitted = [getattr(Q, n) for n in dir(Q) if isinstance(getattr(Q, n), nb.core.registry.CPUDispatcher)
              and getattr(Q, n).py_func.__module__ == Q.__name__ and n not in _HOST_SIDE]  # fmt: skip
    assert len(jitted) > 15
    for d in jitted:
        for node in ast.walk(ast.parse(inspect.getsource(d.py_func).lstrip())):
            where = f"{d.py_func.__name__}: line {getattr(node, 'lineno', '?')}"
            assert not (isinstance(node, ast.Constant) and isinstance(node.value, float)), where
            assert not (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div)), where
            if isinstance(node, ast.Attribute):
                assert "float" not in node.attr and node.attr not in ("nan", "_MAP_F", "_SPEED_F", "_IAC_F",
                                                                      "_COOL_F"), where  # fmt: skip
            if isinstance(node, ast.Name):
                assert node.id not in ("float", "math"), where


def test_the_host_wrapper_allocates_nothing_in_numba(stream):
    s = stream
    core = Q.MonitorQCore()
    frames = [(int(i), bytes(d[:n]), int(t)) for i, n, d, t in zip(s.ids[:3000], s.dlcs[:3000], s.data[:3000],
                                                                     s.now_ms[:3000], strict=True)]  # fmt: skip
    core.step(*frames[0])
    core.on_time(frames[0][2])
    core.live_arrays()
    with counting():
        a0 = allocs()
        for fid, data, t in frames[1:]:
            if fid < 0:
                core.on_time(t)
            else:
                core.step(fid, data, t)
        core.live_arrays()
        assert allocs() - a0 == 0
