"""A slow, obvious reference of the data-driven detector (pure Python, written from docs/data-driven.md, not from
the jitted code) for the tests to check firmware_py/core/lda_detector against.

Samples are grouped by half-frame index tick // HALF; a half is closed by its last tick or by the first accepted
sample of a later half; the frame of halves (h-1, h) is classified when h closes, if both hold >= MIN_HALF
samples. Sums are of the centred values in arrival order, in float64, as the core does.
"""

from __future__ import annotations

import math

from idlemon.firmware.core import lda_detector

V, P = 1, 2


def nllr(e, a, b, clip):
    v = (e + e - a - b) / (b - a)
    return max(-clip, min(clip, v))


class RefLda:
    def __init__(self, cal, ical, cali=None):
        self.c = [float(x) for x in cal]
        self.ci = [int(x) for x in (lda_detector.make_cal_i() if cali is None else cali)]
        self.ic = [float(x) for x in ical]
        c = self.c
        self.half = self.ci[lda_detector.KI_HALF]
        self.last_tick = None
        self.halves = {}  # half index -> list of (y1 - x0p, theta - x0t, y2 - n_set)
        self.closed = set()
        self.prev_closed = None  # (index, samples) of the last closed half
        self.alarm = {V: -1, P: -1}
        self.referenced = c[lda_detector.K_ALPHA] > 0 and self.ci[lda_detector.KI_N_INIT] > 0
        self.mode = "init" if self.referenced else "healthy"
        self.r = [0.0, 0.0] if self.referenced else [c[lda_detector.K_RH1], c[lda_detector.K_RH2]]
        self.n_init = 0
        self.s1 = self.sv = self.sp = 0.0
        self.first = 0
        self.hold = 0
        self.cur_half = None
        self.rejected = 0

    # ---- input check (the shared block's rules) ----
    def _accept(self, y1, y2, th, tick):
        ic = self.ic
        if not all(math.isfinite(v) for v in (y1, y2, th)):
            return False
        if not (ic[0] <= y1 <= ic[1] and ic[2] <= y2 <= ic[3] and ic[4] <= th <= ic[5]):
            return False
        if self.last_tick is not None and tick <= self.last_tick:
            return False
        return True

    def step(self, y1, y2, th, tick):
        if not self._accept(y1, y2, th, tick):
            self.rejected += 1
            return
        self.last_tick = tick
        h = tick // self.half
        if self.cur_half is not None and h > self.cur_half:
            self._close(self.cur_half, tick)
        if self.cur_half is None or h > self.cur_half:
            self.cur_half = h
            self.halves.setdefault(h, [])
        c = self.c
        self.halves[h].append((y1 - c[lda_detector.K_X0_P], th - c[lda_detector.K_X0_T], y2 - c[lda_detector.K_N_SET]))
        if tick % self.half == self.half - 1:
            self._close(h, tick)
            self.cur_half = h + 1
            self.halves.setdefault(h + 1, [])

    def _close(self, h, tick):
        if h in self.closed:
            return
        self.closed.add(h)
        cur = self.halves.get(h, [])
        prev = self.halves.get(h - 1, []) if (h - 1) in self.closed else []
        mh = self.ci[lda_detector.KI_MIN_HALF]
        if len(prev) >= mh and len(cur) >= mh:
            n = len(prev) + len(cur)
            sp = [sum_in_order([s[i] for s in prev]) for i in range(3)]
            sc = [sum_in_order([s[i] for s in cur]) for i in range(3)]
            sums = [(sp[i] + sc[i]) / n for i in range(3)]
            self._frame(*sums, tick)
        if self.mode == "init" and len(cur) >= mh:
            s = [sum_in_order([q[i] for q in cur]) / len(cur) for i in range(2)]
            c = self.c
            self.n_init += 1
            z1 = c[lda_detector.K_W11] * s[0] + c[lda_detector.K_W12] * s[1]
            z2 = c[lda_detector.K_W21] * s[0] + c[lda_detector.K_W22] * s[1]
            self.r[0] += (z1 - self.r[0]) / self.n_init
            self.r[1] += (z2 - self.r[1]) / self.n_init
            if self.n_init >= self.ci[lda_detector.KI_N_INIT]:
                self.mode = "healthy"

    def _track(self, z1, z2):
        a, rc = self.c[lda_detector.K_ALPHA], self.c[lda_detector.K_RCLIP]
        if a > 0:
            self.r[0] += a * max(-rc, min(rc, z1 - self.r[0]))
            self.r[1] += a * max(-rc, min(rc, z2 - self.r[1]))

    def _frame(self, pm, tm, nm, tick):
        c = self.c
        z1 = c[lda_detector.K_W11] * pm + c[lda_detector.K_W12] * tm
        z2 = c[lda_detector.K_W21] * pm + c[lda_detector.K_W22] * tm
        if self.mode in ("init", "done"):
            return
        if c[lda_detector.K_N_GATE] > 0:
            if nm < -c[lda_detector.K_N_GATE] or nm > c[lda_detector.K_N_GATE_HI]:
                self.hold = self.ci[lda_detector.KI_HOLD]
                return
            if self.hold > 0:
                self.hold -= 1
                return
        clip = c[lda_detector.K_LCLIP]
        e1 = z1 - self.r[0]
        dv, dp, db = c[lda_detector.K_DV1], c[lda_detector.K_DP1], c[lda_detector.K_DB1]
        if self.mode == "other":
            other = P if self.first == V else V
            b = db - (dv if self.first == V else dp)
            h = c[lda_detector.K_HP] if other == P else c[lda_detector.K_HV]
            self.s1 = max(0.0, self.s1 + nllr(e1, 0.0, b, clip))
            if self.s1 >= h:
                self.alarm[other] = tick
                self.mode = "done"
            elif self.s1 == 0.0:
                self._track(z1, z2)
            return
        self.s1 = max(0.0, self.s1 + nllr(e1, 0.0, dv, clip))
        if self.s1 == 0.0:
            self.sv = self.sp = 0.0
            self._track(z1, z2)
            self.mode = "healthy"
            return
        l2 = nllr(e1, dv, dp, clip)
        self.sv = max(0.0, self.sv - l2)
        self.sp = max(0.0, self.sp + l2)
        if self.mode == "healthy" and (self.s1 >= c[lda_detector.K_HV] or self.s1 >= c[lda_detector.K_HP]):
            self.mode = "isolate"
        if self.mode == "isolate":
            x = 0
            if self.s1 >= c[lda_detector.K_HV] and self.sv >= c[lda_detector.K_H2] and self.sv >= self.sp:
                x = V
            elif self.s1 >= c[lda_detector.K_HP] and self.sp >= c[lda_detector.K_H2] and self.sp > self.sv:
                x = P
            if x:
                self.alarm[x] = tick
                self.first = x
                self.mode = "other"
                self.r[0] += dv if x == V else dp
                self.r[1] += c[lda_detector.K_DV2] if x == V else c[lda_detector.K_DP2]
                self.s1 = self.sv = self.sp = 0.0


def sum_in_order(values):
    s = 0.0
    for v in values:
        s += v
    return s


def run(cal, ical, y1, y2, th, tick0):
    ref = RefLda(cal, ical)
    for k in range(len(y1)):
        ref.step(float(y1[k]), float(y2[k]), float(th[k]), tick0 + k)
    return ref
