"""Assertion helpers with failure messages that say what was expected, what was read, and the difference.

All of them raise ``AssertionError`` (pytest shows the message as the failure) and return nothing on success.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from idlemon.hil.tester import STATUS_BITS, status_bits

_BIT = {name: 1 << b for b, name in enumerate(STATUS_BITS)}
# short names a test plan uses, beside the ISO 14229-1 ones
_BIT.update({"pending": 0x04, "confirmed": 0x08, "mil": 0x80, "failed": 0x01})


def assert_dtcs(read: Iterable[str], expected: Iterable[str], what: str = "DTCs", context: str = "") -> None:
    """The DTC set read equals the set expected (order and repeats do not matter)."""
    got, want = set(read), set(expected)
    if got == want:
        return
    parts = []
    if want - got:
        parts.append(f"missing {sorted(want - got)}")
    if got - want:
        parts.append(f"unexpected {sorted(got - want)}")
    ctx = f" ({context})" if context else ""
    raise AssertionError(f"{what}{ctx}: expected {sorted(want) or 'none'}, read {sorted(got) or 'none'}: "
                         + ", ".join(parts))  # fmt: skip


def bit_mask(names: Iterable[str]) -> int:
    """The status mask of bit names (ISO 14229-1: 'testFailed' ... 'warningIndicatorRequested', or the short
    'failed', 'pending', 'confirmed', 'mil'); ValueError for an unknown name."""
    m = 0
    for n in names:
        if n not in _BIT:
            raise ValueError(f"unknown status bit {n!r}; known: {', '.join(_BIT)}")
        m |= _BIT[n]
    return m


def assert_status(code: str, status: int, set: Iterable[str] = (), clear: Iterable[str] = ()) -> None:  # noqa: A002
    """The DTC's UDS status byte has the bits ``set`` set and the bits ``clear`` cleared (by name)."""
    want_set, want_clear = bit_mask(set), bit_mask(clear)
    wrong = [n for n in STATUS_BITS if (_BIT[n] & want_set and not status & _BIT[n])]
    wrong += [n for n in STATUS_BITS if (_BIT[n] & want_clear and status & _BIT[n])]
    if wrong:
        raise AssertionError(f"{code} status 0x{status:02X} = {status_bits(status) or ['no bit set']}: "
                             f"expected set {sorted(_names(want_set))}, clear {sorted(_names(want_clear))}; "
                             f"wrong: {wrong}")  # fmt: skip


def _names(mask: int) -> list[str]:
    return [n for n in STATUS_BITS if mask & _BIT[n]]


def assert_values(read: Mapping[str, float], expected: Mapping[str, tuple[float, float] | float],
                  what: str = "values") -> None:  # fmt: skip
    """Each named value is within its tolerance: ``expected = {"rpm": (800, 50), "map_kpa": (31, 3)}`` means
    800 +- 50 rpm and 31 +- 3 kPa; a bare number means exactly that value."""
    bad = []
    for key, spec in expected.items():
        nominal, tol = spec if isinstance(spec, tuple) else (spec, 0.0)
        if key not in read:
            bad.append(f"{key}: not read (read: {sorted(read)})")
            continue
        v = read[key]
        if v is None or not isinstance(v, int | float) or not math.isfinite(v) or abs(v - nominal) > tol:
            bad.append(f"{key} = {v!r}, expected {nominal:g} +- {tol:g}")
    if bad:
        raise AssertionError(f"{what}: " + "; ".join(bad) + f" (all read: {dict(read)})")


def assert_delay(delay_s: float | None, max_s: float, min_s: float = 0.0, what: str = "detection delay") -> None:
    """A delay (simulated seconds, e.g. ``Detection.delay_s``) lies in [min_s, max_s]."""
    if delay_s is None:
        raise AssertionError(f"{what}: no delay measured (nothing was injected before the detection)")
    if not min_s <= delay_s <= max_s:
        raise AssertionError(f"{what} {delay_s:.3f} s outside [{min_s:g}, {max_s:g}] s")
