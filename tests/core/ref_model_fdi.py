"""A slow, obvious reference of the model-based FDI step, written from the equations in the module docs.

Plain Python floats, one attribute per state variable, constants derived here again from the calibration table
(not from the jitted code's cal arrays). tests/core/test_model_fdi.py checks the jitted core against it.
"""

from __future__ import annotations

import math

from idlemon.firmware.core import calibration as CAL


def _v(section, name):
    return float(CAL.TABLE[section][name].value)


class RefModelFdi:
    def __init__(self, thresholds=None):
        u, s, c = "uio", "smo", "cusum_model"
        self.a11, self.a12, self.b11 = _v(u, "a11"), _v(u, "a12"), _v(u, "b11")
        self.a21, self.a22, self.e = _v(u, "a21"), _v(u, "a22"), _v(u, "e_t")
        self.p0, self.n0, self.th0, self.ts = _v(u, "p0"), _v(u, "n0"), _v(u, "th0"), _v(u, "ts")
        self.k1, self.tau_t = _v(u, "k1"), _v(u, "tau_t")
        self.lim = [(_v(u, "in_y1_min"), _v(u, "in_y1_max")), (_v(u, "in_y2_min"), _v(u, "in_y2_max")),
                    (_v(u, "in_th_min"), _v(u, "in_th_max"))]  # fmt: skip
        self.rho, self.phi = _v(s, "rho"), _v(s, "phi")
        self.gate, self.tau_base = _v(c, "jump_gate"), _v(c, "tau_base")
        self.n_warm, self.n_hold, self.gap_reset = int(_v(c, "n_warm")), int(_v(c, "n_hold")), int(_v(c, "gap_reset"))
        self.cus = {}
        for f, tag in (("valve", "v"), ("pressure", "p")):
            mu0, mu1, sg = _v(c, f"{tag}_mu0"), _v(c, f"{tag}_mu1"), _v(c, f"{tag}_sigma")
            h = _v(c, f"{tag}_h") if thresholds is None else thresholds[f]
            self.cus[f] = dict(gain=(mu1 - mu0) / sg**2, mid=(mu0 + mu1) / 2, h=h, smax=max(_v(c, f"{tag}_smax"), h))
        # UIO pressure channel and SMO manifold model, exact zero-order hold of a first-order system
        fu = self.a11 - self.k1
        self.phi_u = math.exp(fu * self.ts)
        self.gu_ = (self.phi_u - 1) / fu
        self.phi_p = math.exp(self.a11 * self.ts)
        self.gp_ = (self.phi_p - 1) / self.a11
        self.g = self.a21 / (self.rho / self.phi - self.a22)
        self.alpha_t = 1 - math.exp(-self.ts / self.tau_t)
        self.alpha_b = 1 - math.exp(-self.ts / self.tau_base)
        self.last_tick = None
        self.started = False
        self.bhat = 0.0
        self.base = 0.0
        self.s = {"valve": 0.0, "pressure": 0.0}
        self.first = {"valve": -1, "pressure": -1}
        self.counts = dict(ok=0, nonfinite=0, range=0, tick=0, skipped=0, accom=0)
        self.rp = self.rn = self.rpb = self.rv = 0.0

    def _alarms(self):
        return {f: self.s[f] >= self.cus[f]["h"] for f in self.s}

    def step(self, y1, y2, th, tick):
        """Returns (alarms dict, status string)."""
        if not all(math.isfinite(x) for x in (y1, y2, th)):
            self.counts["nonfinite"] += 1
            return self._alarms(), "rejected"
        if not all(lo <= x <= hi for x, (lo, hi) in zip((y1, y2, th), self.lim, strict=False)):
            self.counts["range"] += 1
            return self._alarms(), "rejected"
        if self.last_tick is not None and tick <= self.last_tick:
            self.counts["tick"] += 1
            return self._alarms(), "rejected"
        gap = 1 if self.last_tick is None else tick - self.last_tick
        self.last_tick = tick
        self.counts["ok"] += 1
        if gap > 1:
            self.counts["skipped"] += gap - 1
        p, n, u = y1 - self.p0, y2 - self.n0, th - self.th0
        if not self.started or gap > self.gap_reset:
            self.started = True
            pc = p - self.bhat
            self.z = self.pu_prev = pc  # UIO pressure prediction and its last value
            self.n_prev = n
            self.t_f = 0.0
            self.t_raw = 0.0
            self.pm = self.pm_prev = pc  # SMO pressure estimate for this tick and the last
            self.nh = n
            self.v = 0.0
            self.rn = 0.0
            self.rp = self.bhat
            self.warm, self.hold = self.n_warm, 0
            return self._alarms(), "hold"
        if gap > 1:
            self.rp = p - self.pm
            pu = self.z
            self.pu_prev = pu
            self.n_prev = n
            self.z = self.phi_u * pu + self.gu_ * (self.a12 * n + self.b11 * u + self.k1 * (p - self.bhat))
            self.nh = n - self.rn
            self.pm_prev = self.pm
            self.pm = self.phi_p * self.pm + self.gp_ * (self.a12 * n + self.b11 * u)
            self.hold = self.n_hold
            return self._alarms(), "hold"
        # residual and the one-frame jump test
        rp = p - self.pm
        rj = rp - self.rp
        if abs(rj) > self.gate:
            self.bhat += rj
            self.counts["accom"] += 1
            rj = 0.0
        pc = p - self.bhat
        # UIO: torque over the last interval from the backward speed difference, then the pressure channel
        t_raw = ((n - self.n_prev) / self.ts - self.a21 * self.pu_prev - self.a22 * self.n_prev) / self.e
        self.t_f += self.alpha_t * (t_raw - self.t_f)
        pu = self.z
        self.pu_prev = pu
        self.n_prev = n
        self.z = self.phi_u * pu + self.gu_ * (self.a12 * n + self.b11 * u + self.k1 * pc)
        # SMO
        self.nh = self.nh + self.ts * (self.a21 * self.pm_prev + self.a22 * self.nh + self.e * t_raw + self.v)
        rn = n - self.nh
        self.v = self.rho * max(-1.0, min(1.0, rn / self.phi))
        pm = self.pm
        self.pm_prev = pm
        self.pm = self.phi_p * pm + self.gp_ * (self.a12 * n + self.b11 * u)
        self.rp, self.rn, self.rpb, self.rv = rp, rn, self.bhat + rj, rn - self.base
        if self.warm > 0:
            self.warm -= 1
            self.base = rn
            return self._alarms(), "hold"
        if self.hold > 0:
            self.hold -= 1
            return self._alarms(), "hold"
        for f, r in (("valve", self.rv), ("pressure", self.rpb)):
            c = self.cus[f]
            self.s[f] = min(c["smax"], max(0.0, self.s[f] + c["gain"] * (r - c["mid"])))
            if self.s[f] >= c["h"] and self.first[f] < 0:
                self.first[f] = tick
            if f == "valve" and self.s[f] <= 0.0:
                self.base += self.alpha_b * (rn - self.base)
        return self._alarms(), "ok"
