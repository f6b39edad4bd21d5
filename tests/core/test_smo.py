"""SMO on the paper's linear model: estimates converge, static gain of r_N, bounded injection, no chattering."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import smo, uio

sys.path.insert(0, str(Path(__file__).parent))
import linear_plant  # noqa: E402


def _run(p_meas, p_true, n, u):
    cu, cs = uio.make_cal(manifold_model="linear"), smo.make_cal(manifold_model="linear")
    su, ss = np.zeros(uio.NS), np.zeros(smo.NS)
    uio.init(su, cu, p_meas[0], n[0])
    smo.init(ss, cs, p_true[0], n[0])
    rn, v, pm = (np.zeros(n.size) for _ in range(3))
    for k in range(1, n.size):
        pm[k] = ss[smo.S_PM]
        w = uio.step(su, cu, p_meas[k], n[k], u[k])  # the unexplained speed change over the frame
        rn[k] = smo.step(ss, cs, n[k], u[k], w)
        v[k] = ss[smo.S_V]
    return rn, v, pm


def _scenario(k=4000):
    t = np.arange(k) * 0.005
    load = np.where((t > 5) & (t < 12), 10.0, 0.0)
    u = 0.2 * np.sin(2 * np.pi * 0.3 * t)
    p, n = linear_plant.simulate(u, load)
    return t, u, load, p, n


def test_healthy_estimates_converge():
    t, u, load, p, n = _scenario()
    rn, v, pm = _run(p, p, n, u)
    late = t > 1
    assert np.abs(pm[late] - p[late]).max() < 0.05  # ZOH of the speed input during the load steps
    assert np.abs(rn[late]).max() < 0.5


def test_pressure_offset_gives_static_gain():
    t, u, load, p, n = _scenario()
    rn, v, pm = _run(p + 0.5, p, n, u)
    g = smo.static_gain()  # rpm per kPa of measured-pressure offset
    assert 25 < g < 40
    assert abs(rn[t > 3].mean() - 0.5 * g) < 0.02 * 0.5 * g


def test_injection_bounded_and_smooth():
    t, u, load, p, n = _scenario()
    rho_ts = float(CAL.TABLE["smo"]["rho"].value) * float(CAL.TABLE["uio"]["ts"].value)  # rpm per frame
    rn, v, pm = _run(p + 12.0, p, n, u)  # a21 * 12 kPa > rho: the estimate leaves the layer
    assert np.abs(v).max() <= rho_ts * (1 + 1e-12)
    assert np.abs(v[t > 1]).min() == pytest.approx(rho_ts, rel=1e-12)  # saturated
    rn, v, pm = _run(p + 0.3, p, n, u)
    sign_changes = np.count_nonzero(np.diff(np.sign(v[t > 1])))
    assert sign_changes == 0  # no chattering inside the boundary layer


def test_speed_error_saturates_at_rn_max():
    """A measured pressure 40 kPa off the model drives r_N far outside the layer; it stops at rn_max, and n_hat
    stays n - r_N (the state is consistent, the speed channel recovers from there)."""
    t, u, load, p, n = _scenario(2000)
    rmax = float(CAL.TABLE["smo"]["rn_max"].value)
    rn, v, pm = _run(p + 40.0, p, n, u)
    assert rn.max() == rmax
    assert np.abs(rn).max() <= rmax
