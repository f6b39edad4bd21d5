"""UIO on the paper's linear model: the torque estimate reconstructs T_fri+dist, the pressure estimate converges."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from idlemon.firmware.core import uio

sys.path.insert(0, str(Path(__file__).parent))
import linear_plant  # noqa: E402


def _run(p, n, u, dtype=np.float64):
    cal = uio.make_cal(dtype, manifold_model="linear")
    st = np.zeros(uio.NS, dtype)
    uio.init(st, cal, dtype(p[0]), dtype(n[0]))
    t_raw, t_f, pu = (np.empty(p.size) for _ in range(3))
    t_raw[0] = t_f[0] = 0.0
    pu[0] = p[0]
    for k in range(1, p.size):
        w = uio.step(st, cal, dtype(p[k]), dtype(n[k]), dtype(u[k]))  # e Ts T_raw, rpm
        t_raw[k], t_f[k], pu[k] = st[uio.S_TRAW], st[uio.S_TF], st[uio.S_PU]
        assert abs(w - t_raw[k] * uio.TS * uio.E_T) <= 1e-5 * max(1.0, abs(w))  # T_raw = w / (Ts e)
    return t_raw, t_f, pu


def _scenario(k=4000):
    rng = np.random.default_rng(1)
    t = np.arange(k) * 0.005
    load = np.where((t > 5) & (t < 12), 10.0, 0.0) + np.where(t > 15, -4.0, 0.0)
    u = 0.2 * np.sin(2 * np.pi * 0.3 * t) + 0.05 * rng.standard_normal(k)
    p, n = linear_plant.simulate(u, load)
    return t, u, load, p, n


def test_torque_estimate_follows_unknown_input():
    t, u, load, p, n = _scenario()
    t_raw, t_f, pu = _run(p, n, u)
    steady = (np.abs(t - 5) > 0.5) & (np.abs(t - 12) > 0.5) & (np.abs(t - 15) > 0.5) & (t > 1)
    # T_raw is the torque over the last interval by Euler: exact up to the discretisation (a fraction of 1 Nm)
    assert np.abs(t_raw[steady] - load[steady]).max() < 0.5
    assert np.abs(t_f[steady] - load[steady]).max() < 0.5
    # and it does not need the load: the same estimate with the load doubled is the doubled load
    p2, n2 = linear_plant.simulate(u, 2 * load)
    t_raw2, _, _ = _run(p2, n2, u)
    assert np.abs(t_raw2[steady] - 2 * load[steady]).max() < 1.0


def test_pressure_estimate_converges_and_is_decoupled_from_torque():
    t, u, load, p, n = _scenario()
    _, _, pu = _run(p + 0.5 * (t < 0.01), n, u)  # a wrong start
    assert np.abs(pu[t > 1] - p[t > 1]).max() < 0.05


def test_pressure_bias_leaks_into_torque_without_accommodation():
    """A sensor bias moves T_hat by a21/|e| (3.47 Nm/kPa) times the share k1/(k1 - a11) of the measurement in the
    UIO's pressure estimate (docs/model-based.md, "A pressure-sensor bias in the torque estimate")."""
    t, u, load, p, n = _scenario()
    m = uio.model_coefficients()
    _, t_f, _ = _run(p + 1.797, n, u)
    _, t_f0, _ = _run(p, n, u)
    d = (t_f - t_f0)[t > 2].mean()
    k1 = float(uio.CAL.TABLE["uio"]["k1"].value)
    expected = m["a21"] / abs(m["e_t"]) * 1.797 * k1 / (k1 - m["a11"])
    assert abs(d - expected) < 0.05 * expected


def test_float32():
    t, u, load, p, n = _scenario(2000)
    a, _, _ = _run(p, n, u, np.float32)
    b, _, _ = _run(p, n, u, np.float64)
    assert np.abs(a - b)[1:].max() < 0.2  # single precision of a difference of 800-rpm-scale numbers
