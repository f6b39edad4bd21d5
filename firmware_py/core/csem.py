"""C semantics of the core's integer and rounding arithmetic, written once (docs/porting.md, "Semantics").

A straightforward C port of Python arithmetic goes wrong in a few places; the core uses these helpers there, so the
Python reference computes what the C code computes:

- rounding: ``round_half_up(x) = floor(x + 0.5)`` everywhere a scaled value becomes an integer (frame encoding,
  freeze frames, mode 06 values, OBD live values, calibration conversions). Python's ``round`` is half-to-even
  (``round(3200.5) == 3200``) and C's ``lround`` is half away from zero (``lround(-0.5) == -1``): both differ from
  ``floor(x + 0.5)`` on ties, so the core calls neither. In C: ``(int32_t)floor(x + 0.5)`` (float: ``floorf``).
- integer division and modulo only on non-negative operands (Python floors, C truncates: they differ below zero);
  ``mod_nonneg(a, m)`` is the counter-difference modulo written so both agree for any ``a > -m``;
- the millisecond clock is a 32-bit unsigned counter that wraps (49.7 days): times are stored as ``u32(t)`` and
  compared only through ``elapsed_ms(now, then)``, the difference as a signed 32-bit value (C:
  ``(int32_t)(uint32_t)(now - then)``), so a comparison stays right across the wrap; a negative result is a clock
  that went backwards;
- event counters are signed 32-bit and saturate at ``I32_MAX`` (``sat_inc``): never wrap, never overflow.

All functions are numba-jitted scalar functions (usable from jitted and from plain Python code) and allocate nothing.
"""

from __future__ import annotations

import math

import numba as nb
from numba.extending import overload
from numba.np import numpy_support

U32_MASK = 0xFFFFFFFF
U32_MOD = 1 << 32
I32_MAX = (1 << 31) - 1
I32_MIN = -(1 << 31)


@nb.njit(cache=True, inline="always")
def round_half_up(x):
    """floor(x + 0.5) as an integer (the core's one rounding rule). x must be finite."""
    return int(math.floor(x + 0.5))


@nb.njit(cache=True, inline="always")
def u32(t):
    """A time or tick as the 32-bit unsigned counter an ECU keeps (two's complement wrap of any integer)."""
    return t & U32_MASK


@nb.njit(cache=True, inline="always")
def elapsed_ms(now, then):
    """now - then for 32-bit wrapping clocks, as a signed 32-bit value (wrap-safe: right across the wrap; negative
    when the clock went backwards, or when more than 2**31 ms ~ 24.8 days passed)."""
    d = (now - then) & U32_MASK
    return d - U32_MOD if d > I32_MAX else d


@nb.njit(cache=True, inline="always")
def mod_nonneg(a, m):
    """a mod m in [0, m) for m > 0 and a > -m (the difference of two counters in [0, m)): (a + m) % m, whose
    operands are non-negative, so C's % and Python's % agree."""
    return (a + m) % m


@nb.njit(cache=True, inline="always")
def sat_add(x, n):
    """x + n saturated to [0, I32_MAX] for a counter x in that range and n >= 0 (C: int32_t, no overflow)."""
    if n >= I32_MAX - x:
        return I32_MAX
    return x + n


@nb.njit(cache=True, inline="always")
def sat_i32(x):
    """x clipped to the int32 range."""
    if x > I32_MAX:
        return I32_MAX
    if x < I32_MIN:
        return I32_MIN
    return x


def fconst(v, like):
    """The constant v in the float type of ``like`` (a float32 or float64 scalar of the core's arrays).

    Numba types a bare Python float literal as float64, and float32 x float64 is float64: a literal such as
    ``1.0 + g`` with a float32 ``g`` would compute the float32 core in double (software arithmetic on a
    single-precision FPU). ``fconst(1.0, g) + g`` stays in g's type: float32 in the float32 core (C: ``1.0f``),
    float64 in the float64 core, where it is the same literal as before. The conversion is folded at compile
    time (no per-frame cost)."""
    return type(like)(v)


@overload(fconst, inline="always")
def _fconst_jit(v, like):
    if isinstance(like, nb.types.Float):
        cast = numpy_support.as_dtype(like).type

        def impl(v, like):
            return cast(v)

        return impl
    return None
