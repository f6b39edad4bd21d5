"""The model-based detector outside the paper's population: one block-level test per cause of the false valve
alarm at large loads (the linearised manifold model, a per-engine flow offset that grows with the load, a load
step inside the warm-up), the enable conditions, and faults of either sign and other sizes."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.core import model_fdi, smo, uio
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

TS = 0.005
CAL = model_fdi.make_cal()


def _sim(seed=1, cold=0.5, kv0=1.0, noise=1.0, load_nm=10.0, pulses=(), duration=60.0, fv=None, fp=None,
         truth=False, **faults):  # fmt: skip
    row = S.from_args(seed=seed, cold=cold, kv0=kv0, noise=noise, load_nm=load_nm, load_pulses=list(pulses),
                      duration=duration, **faults).table[0]  # fmt: skip
    if fv is not None:
        row[S.COL_F_VALVE] = fv
    if fp is not None:
        row[S.COL_F_PRESS] = fp
    return plant.simulate_batch(row[None, :], keep_truth=truth)


def _trace(b, cal=CAL):
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state()
    k = b.y1.shape[1]
    dec = np.empty(k, np.int64)
    out = np.empty((k, model_fdi.NF))
    model_fdi.run_trace(st, ist, cal, cal_i, b.y1[0], b.y2[0], b.theta[0], np.arange(k, dtype=np.int64), dec, out)
    return dec, out, st, ist


def _smo_pressure_error(b, kind):
    """The SMO's manifold model alone, driven by the true command and speed: its error against the true Pm."""
    cs = smo.make_cal(manifold_model=kind)
    ss = np.zeros(smo.NS)
    p0, n0, th0 = (float(uio.model_coefficients()[k]) for k in ("p0", "n0", "th0"))
    p, n, u = b.pm[0] - p0, b.n[0] - n0, b.theta[0] - th0
    smo.init(ss, cs, p[0], n[0])
    err = np.empty(p.size)
    for k in range(p.size):
        err[k] = p[k] - ss[smo.S_PM]
        smo.step(ss, cs, n[k], u[k], 0.0)
    return err


def test_cause_linearised_manifold_model_at_a_large_load_step():
    """The paper's isothermal linearisation is off by kappa in the transient and misses N*Pm: at a 20 Nm step
    (speed -300 rpm) its pressure estimate errs by kPa, the nonlinear filling-and-emptying model by little."""
    b = _sim(cold=0.0, kv0=1.0, noise=0.0, load_nm=20.0, pulses=[(10.0, 20.0)], duration=25.0, truth=True)
    lin = np.abs(_smo_pressure_error(b, "linear")[100:]).max()
    nl = np.abs(_smo_pressure_error(b, "nonlinear")[100:]).max()
    assert lin > 2.0  # ~ +3.4 kPa of r_p, 80 rpm of r_v: the old false P0507
    assert nl < 0.2  # what is left: the speed held over each 5 ms frame


@pytest.mark.parametrize("kv0", [0.95, 1.05])
def test_cause_engine_flow_offset_taken_by_the_flow_factor(kv0):
    """Volumetric efficiency (and ambient) scale the flows: an additive baseline is right at one load only. The
    flow factor learned at key-on makes the model steady, so a 25 Nm load leaves r_v small."""
    b = _sim(cold=0.0, kv0=kv0, noise=0.0, load_nm=25.0, pulses=[(10.0, 60.0)], duration=40.0)
    dec, out, st, ist = _trace(b)
    pm, p_port = 22.462, 3.2167  # steady state: (1 + g) (thr + c N p_port) = c N Pm with thr = kv c N (Pm - p_port)
    assert st[model_fdi.F_GDEV] == pytest.approx(pm / (kv0 * (pm - p_port) + p_port) - 1.0, abs=0.004)
    loaded = slice(int(20 / TS), None)  # 8 s after the step: transient over, test enabled again
    assert not (dec[loaded] & model_fdi.D_SUSP).any()
    assert np.abs(out[loaded, model_fdi.F_RV]).max() < 3.0  # the valve test's alternative is ~18 rpm
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW | model_fdi.D_PRESS)).any()


def test_cause_load_step_inside_the_warm_up_restarts_it():
    """A load switched on 0.1 s after key-on: the warm-up (flow factor, baseline) waits for a quiet engine."""
    b = _sim(seed=3, cold=0.05, kv0=1.008, load_nm=10.0, pulses=[(2.12, 20.6)], duration=30.0)
    dec, out, st, ist = _trace(b)
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW | model_fdi.D_PRESS)).any()
    held = np.nonzero(dec & model_fdi.D_HOLD)[0]
    assert held[-1] > 200  # warm-up (100 frames) started again after the step
    assert abs(st[model_fdi.F_GDEV] - (22.462 / (1.008 * 19.245 + 3.217) - 1.0)) < 0.01


def test_enable_conditions_suspend_the_valve_test_at_a_load_step_and_count_it():
    b = _sim(cold=0.5, load_nm=20.0, pulses=[(20.0, 35.0)], duration=50.0)
    dec, out, st, ist = _trace(b)
    k_on, k_off = int(18 / TS), int(33 / TS)  # frame index = (t - 2 s) / Ts
    susp = (dec & model_fdi.D_SUSP) != 0
    assert not susp[: k_on - 10].any()
    assert susp[k_on + 60]  # within 0.3 s of the step
    first_free = k_on + np.argmin(susp[k_on + 60:]) + 60
    assert (first_free - k_on) * TS < 8.0  # enabled again within 8 s
    cv = out[:, model_fdi.F_CV]
    assert np.all(cv[susp] == cv[np.maximum(np.nonzero(susp)[0] - 1, 0)])  # the statistic stands while suspended
    assert ist[model_fdi.I_N_SUSP] == susp.sum() and ist[model_fdi.I_N_SUSP] + ist[model_fdi.I_N_TESTED] > 0
    assert 0.05 < ist[model_fdi.I_N_SUSP] / (ist[model_fdi.I_N_SUSP] + ist[model_fdi.I_N_TESTED]) < 0.4
    assert susp[k_off + 60]  # the load drop suspends it too
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW | model_fdi.D_PRESS)).any()


@pytest.mark.parametrize(
    ("fault", "size", "bit"),
    [
        ("valve", -0.219, model_fdi.D_VALVE_LOW),  # passes less air: the lower test, P0506
        ("valve", 0.11, model_fdi.D_VALVE),  # half the paper's size
        ("valve", 0.657, model_fdi.D_VALVE),  # three times
        ("pressure", 0.9, model_fdi.D_PRESS),  # half: once named as the valve
        ("pressure", -1.797, model_fdi.D_PRESS),  # reads low: once missed
        ("pressure", 0.6, model_fdi.D_PRESS),  # a third
    ],
)
def test_both_signs_and_sizes_named_right(fault, size, bit):
    kw = dict(valve_fault_at=30.0, fv=size) if fault == "valve" else dict(pressure_fault_at=30.0, fp=size)
    b = _sim(seed=5, cold=0.5, load_nm=10.0, pulses=[(50.0, 58.0)], duration=60.0, **kw)
    dec, out, st, ist = _trace(b)
    onset = int(28 / TS)
    assert not (dec[:onset] & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW | model_fdi.D_PRESS)).any()
    hit = np.nonzero(dec & bit)[0]
    assert hit.size and (hit[0] - onset) * TS < 10.0
    others = (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW | model_fdi.D_PRESS) & ~bit
    assert not (dec & others).any()
    assert ist[model_fdi.I_N_ACCOM] == (1 if fault == "pressure" else 0)  # a valve ramp is never taken for a jump


@pytest.mark.parametrize(("size", "accom"), [(0.15, 0), (-0.15, 0), (0.45, 1), (-0.45, 1)])
def test_small_pressure_bias_is_never_named_as_the_valve(size, accom):
    """0.15 kPa (a twelfth of the paper's) is below the jump gate: it leaks ~25 rpm/kPa into r_v, far under the
    valve test's alternative, and the flow factor absorbs it. 0.45 kPa (a quarter) is taken as a jump; its
    residual sits at the pressure test's midpoint (detected or not). Never the valve."""
    b = _sim(seed=6, cold=0.5, pressure_fault_at=20.0, fp=size, duration=80.0)
    dec, out, st, ist = _trace(b)
    assert not (dec & (model_fdi.D_VALVE | model_fdi.D_VALVE_LOW)).any()
    assert ist[model_fdi.I_N_ACCOM] == accom
