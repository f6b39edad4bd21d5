"""A slow, obvious reference of the model-based FDI step, written from the equations in the module docs.

Plain Python floats, one attribute per state variable, constants derived here again from the calibration table
(not from the jitted code's cal arrays). tests/test_model_fdi.py checks the jitted core against it.
Manifold model: the nonlinear one (uio.manifold_model = 1) or the paper's linear one, as the table says.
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
        self.nl = int(_v(u, "manifold_model")) == 1
        self.c_thr, self.thr_b, self.thr_c = _v(u, "c_thr"), _v(u, "thr_b"), _v(u, "thr_c")
        self.th_min, self.th_max = _v(u, "th_min"), _v(u, "th_max")
        self.c_port, self.p_port = _v(u, "c_port"), _v(u, "p_port")
        self.lim = [(_v(u, "in_y1_min"), _v(u, "in_y1_max")), (_v(u, "in_y2_min"), _v(u, "in_y2_max")),
                    (_v(u, "in_th_min"), _v(u, "in_th_max"))]  # fmt: skip
        self.rho, self.phi = _v(s, "rho"), _v(s, "phi")
        self.gate, self.gate2, self.tau_base = _v(c, "jump_gate"), _v(c, "jump_gate2"), _v(c, "tau_base")
        self.n_warm, self.n_hold, self.gap_reset = int(_v(c, "n_warm")), int(_v(c, "n_hold")), int(_v(c, "gap_reset"))
        self.t_gate, self.n_gate = _v(c, "en_torque"), _v(c, "en_speed")
        self.n_susp = round(_v(c, "en_hold_s") / self.ts)
        self.alpha_te = 1 - math.exp(-self.ts / _v(c, "tau_te"))
        self.alpha_ts = 1 - math.exp(-self.ts / _v(c, "tau_ts"))
        self.alpha_g = (1 - math.exp(-self.ts / _v(c, "tau_gamma"))) / self.p0
        # four CUSUMs: valve up/down on r_v, pressure up/down on r_pb; alternative = frac of the fitted shift
        self.cus = {}
        for f, tag in (("valve", "v"), ("pressure", "p")):
            mu0, mu1, sg = _v(c, f"{tag}_mu0"), _v(c, f"{tag}_mu1"), _v(c, f"{tag}_sigma")
            h = _v(c, f"{tag}_h") if thresholds is None else thresholds[f]
            d = _v(c, f"{tag}_frac") * (mu1 - mu0)
            for side, alt in (("up", mu0 + d), ("lo", mu0 - d)):
                self.cus[f + "_" + side] = dict(gain=(alt - mu0) / sg**2, mid=(mu0 + alt) / 2, h=h,
                                                smax=max(_v(c, f"{tag}_smax"), h))  # fmt: skip
        # linear model: exact zero-order hold of a first-order system
        fu = self.a11 - self.k1
        self.phi_u = math.exp(fu * self.ts)
        self.gu_ = (self.phi_u - 1) / fu
        self.phi_p = math.exp(self.a11 * self.ts)
        self.gp_ = (self.phi_p - 1) / self.a11
        self.alpha_t = 1 - math.exp(-self.ts / self.tau_t)
        self.alpha_b = 1 - math.exp(-self.ts / self.tau_base)
        self.last_tick = None
        self.started = False
        self.bhat = 0.0
        self.base = 0.0
        self.g = 0.0  # valve-flow factor - 1
        self.s = {k: 0.0 for k in self.cus}
        self.first = {"valve": -1, "valve_low": -1, "pressure": -1}
        self.counts = dict(ok=0, nonfinite=0, range=0, tick=0, skipped=0, accom=0)
        self.rp = self.rn = self.rpb = self.rv = 0.0
        self.n_tested = 0
        self.susp = 0
        self.gcal = 0

    # ---- the manifold model ----
    def _valve_flow(self, u):
        th = min(self.th_max, max(self.th_min, u + self.th0))
        return self.c_thr * math.sqrt(max(0.0, th * th + self.thr_b * th + self.thr_c))

    def _port_flow(self, p, n):
        return self.c_port * (n + self.n0) * (p + self.p0 - self.p_port)

    def _port_res(self, n):
        """The residual-gas part of the port flow, c_port N p_port (scaled by the flow factor too)."""
        return self.c_port * (n + self.n0) * self.p_port

    def _factor(self, p, n, u):
        """(1 + g) (valve flow + c_port N p_port) = c_port N Pm in steady state: (numerator, denominator)."""
        return self.c_port * (n + self.n0) * (p + self.p0), self._valve_flow(u) + self._port_res(n)

    def _advance(self, p, n, u, k, y):
        """p one frame ahead, with injection k (y - p)."""
        if not self.nl:
            if k == 0:
                return self.phi_p * p + self.gp_ * (self.a12 * n + self.b11 * u)
            return self.phi_u * p + self.gu_ * (self.a12 * n + self.b11 * u + k * y)
        d = (1 + self.g) * self._valve_flow(u) - self._port_flow(p, n) + self.g * self._port_res(n) + k * (y - p)
        x = self.ts * (self.c_port * (n + self.n0) + k)
        return p + self.ts * (1 - x / 2 + x * x / 6) * d

    def _alarms(self):
        a = {f: self.s[f + "_up"] >= self.cus[f + "_up"]["h"] or self.s[f + "_lo"] >= self.cus[f + "_lo"]["h"]
             for f in ("valve", "pressure")}  # fmt: skip
        a["valve_up"] = self.s["valve_up"] >= self.cus["valve_up"]["h"]
        a["valve_lo"] = self.s["valve_lo"] >= self.cus["valve_lo"]["h"]
        return a

    def _init_observers(self, p, n):
        pc = p - self.bhat
        self.z = self.pu_prev = pc  # UIO pressure prediction and its last value
        self.n_prev = n
        self.t_f = 0.0
        self.t_raw = 0.0
        self.pm = self.pm_prev = pc  # SMO pressure estimate for this tick and the last
        self.nh = n
        self.v = 0.0
        self.rn_s = 0.0  # the SMO's speed error (its state; self.rn is the last output)
        self.rp = self.bhat
        self.rj_prev = 0.0
        self.te = self.tslow = (-self.a21 * pc - self.a22 * n) / self.e
        self.warm, self.hold, self.susp = self.n_warm, 0, 0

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
            if not self.started and self.nl:  # cold start: the flow factor that makes the model steady here
                num, den = self._factor(p - self.bhat, n, u)
                self.g = num / den - 1
                self.gcal, self.sport, self.sthr = self.n_warm // 2, 0.0, 0.0
            self.started = True
            self._init_observers(p, n)
            return self._alarms(), "hold"
        if gap > 1:
            self.rp = p - self.pm
            pu = self.z
            self.pu_prev = pu
            self.n_prev = n
            self.z = self._advance(pu, n, u, self.k1, p - self.bhat)
            self.nh = n - self.rn_s
            self.pm_prev = self.pm
            self.pm = self._advance(self.pm, n, u, 0.0, 0.0)
            self.hold = self.n_hold
            return self._alarms(), "hold"
        # residual and the jump test: a one-frame step of the innovation
        rp = p - self.pm
        rj = rp - self.rp
        dj = rj - self.rj_prev
        self.rj_prev = rj
        if (rj > self.gate and dj > self.gate2) or (rj < -self.gate and dj < -self.gate2):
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
        self.z = self._advance(pu, n, u, self.k1, pc)
        # SMO
        self.nh = self.nh + self.ts * (self.a21 * self.pm_prev + self.a22 * self.nh + self.e * t_raw + self.v)
        rn = n - self.nh
        self.rn_s = rn
        self.v = self.rho * max(-1.0, min(1.0, rn / self.phi))
        pm = self.pm
        self.pm_prev = pm
        self.pm = self._advance(pm, n, u, 0.0, 0.0)
        self.rp, self.rn, self.rpb, self.rv = rp, rn, self.bhat + rj, rn - self.base
        # enable conditions
        self.te += self.alpha_te * (t_raw - self.te)
        self.tslow += self.alpha_ts * (self.te - self.tslow)
        transient = abs(self.te - self.tslow) > self.t_gate or abs(n) > self.n_gate
        if self.warm > 0:
            if transient:
                self.warm = self.n_warm
                if self.nl and self.n_tested == 0:
                    self.gcal, self.sport, self.sthr = self.n_warm // 2, 0.0, 0.0
            self.warm -= 1
            if self.gcal > 0:
                num, den = self._factor(p - self.bhat, n, u)
                self.sport += num
                self.sthr += den
                self.gcal -= 1
                if self.gcal == 0:
                    self.g = self.sport / self.sthr - 1
                    warm, te, ts_ = self.warm, self.te, self.tslow
                    self._init_observers(p, n)
                    self.warm, self.te, self.tslow = warm, te, ts_
                    return self._alarms(), "hold"
            self.base = rn
            return self._alarms(), "hold"
        if self.hold > 0:
            self.hold -= 1
            return self._alarms(), "hold"
        if transient:
            self.susp = self.n_susp
        status = "ok"
        if self.susp > 0:
            self.susp -= 1
            status = "suspended"
        else:
            self.n_tested += 1
            for side, key in (("up", "valve"), ("lo", "valve_low")):
                c = self.cus["valve_" + side]
                s = min(c["smax"], max(0.0, self.s["valve_" + side] + c["gain"] * (self.rv - c["mid"])))
                self.s["valve_" + side] = s
                if s >= c["h"] and self.first[key] < 0:
                    self.first[key] = tick
            if self.s["valve_up"] <= 0.0 and self.s["valve_lo"] <= 0.0:
                self.base += self.alpha_b * (rn - self.base)
                self.g += self.alpha_g * (rp - self.bhat)
        for side in ("up", "lo"):
            c = self.cus["pressure_" + side]
            s = min(c["smax"], max(0.0, self.s["pressure_" + side] + c["gain"] * (self.rpb - c["mid"])))
            self.s["pressure_" + side] = s
            if s >= c["h"] and self.first["pressure"] < 0:
                self.first["pressure"] = tick
        return self._alarms(), status
