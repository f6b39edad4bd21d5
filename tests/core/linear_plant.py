"""The paper's linear model in scaled deviation units, simulated exactly (ZOH) for the observer unit tests."""

from __future__ import annotations

import numpy as np
from idlemon.firmware.core import uio
from scipy.linalg import expm


def simulate(u: np.ndarray, t_fd: np.ndarray, ts: float = 0.005, x0=(0.0, 0.0)):
    """x = (p kPa, n rpm) deviations; u % deviation; t_fd Nm. Returns p[k], n[k] (state at the start of k)."""
    m = uio.model_coefficients()
    a = np.array([[m["a11"], m["a12"]], [m["a21"], m["a22"]]])
    b = np.array([[m["b11"], 0.0], [0.0, m["e_t"]]])
    big = np.zeros((4, 4))
    big[:2, :2] = a
    big[:2, 2:] = b
    e = expm(big * ts)
    ad, bd = e[:2, :2], e[:2, 2:]
    x = np.array(x0, dtype=float)
    out = np.empty((u.size, 2))
    for k in range(u.size):
        out[k] = x
        x = ad @ x + bd @ np.array([u[k], t_fd[k]])
    return out[:, 0], out[:, 1]
