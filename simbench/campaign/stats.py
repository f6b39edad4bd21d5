"""Exact binomial bounds and the figures of a campaign, from per-run summaries.

Clopper-Pearson interval of k successes in n trials at confidence 1 - alpha (two-sided, each tail alpha / 2):
  lower = the p with P(X >= k | p) = alpha / 2  (0 if k = 0),  i.e. I_p(k, n - k + 1) = alpha / 2
  upper = the p with P(X <= k | p) = alpha / 2  (1 if k = n),  i.e. I_p(k + 1, n - k) = 1 - alpha / 2
with I the regularised incomplete beta function, computed here by its continued fraction (Lentz) and solved by
bisection, so that the bounds do not depend on the library that the tests check them against.
"""

from __future__ import annotations

import math

import numpy as np


def _betacf(a: float, b: float, x: float) -> float:
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 100_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < 1e-15:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta I_x(a, b), a, b > 0, 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    ln = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(ln) * _betacf(a, b, x) / a
    return 1.0 - math.exp(ln) * _betacf(b, a, 1.0 - x) / b


def _solve(f, target: float) -> float:
    """p in [0, 1] with f(p) = target for an increasing f (bisection to 1e-15)."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    return 0.5 * (lo + hi)


def clopper_pearson(k: int, n: int, conf: float = 0.95) -> tuple[float, float]:
    """Exact two-sided interval of a proportion k / n (fractions); (nan, nan) for n = 0."""
    k, n = int(k), int(n)
    if n <= 0:
        return (float("nan"), float("nan"))
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    a = 1.0 - conf
    lo = 0.0 if k == 0 else _solve(lambda p: betainc(k, n - k + 1, p), a / 2)
    hi = 1.0 if k == n else _solve(lambda p: betainc(k + 1, n - k, p), 1.0 - a / 2)
    return (lo, hi)


def proportion(k: int, n: int, conf: float = 0.95) -> dict:
    """k, n, the rate and its exact bounds, in percent."""
    lo, hi = clopper_pearson(k, n, conf)
    return {"k": int(k), "n": int(n), "pct": 100.0 * k / n if n else float("nan"), "lo_pct": 100.0 * lo,
            "hi_pct": 100.0 * hi}  # fmt: skip


def quantiles(x: np.ndarray, qs=(0.5, 0.9, 0.95, 0.99)) -> dict:
    x = np.asarray(x, dtype=np.float64)
    return {f"p{int(round(q * 100))}": (float(np.quantile(x, q)) if x.size else float("nan")) for q in qs}
