"""The one table of calibrations of the monitor.

Every gain, threshold, frame ID, DTC code and cycle count of the monitor lives here, with its unit and whether
it is a raw (bus / integer) or scaled (engineering-unit) value. Blocks turn their section into the constant
arrays their step functions take, once, at init; nothing here changes while the monitor runs.

Sections: "frames" (bus IDs, periods, supervision), "uio", "smo", "cusum_model" (model-based detector),
"lda" (data-driven detector), "dtc" (DTC memory and life cycle), "obd" (service handler, identification).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Cal:
    name: str
    value: float | int | str
    unit: str
    kind: str  # "raw" (bus/integer encoding) or "scaled" (engineering units)
    doc: str


def _section(*cals: Cal) -> dict[str, Cal]:
    return {c.name: c for c in cals}


TABLE: dict[str, dict[str, Cal]] = {
    # Each section is filled by the block that owns it; see that block's module for how it is used.
    "frames": _section(),
    "uio": _section(),
    "smo": _section(),
    "cusum_model": _section(),
    "lda": _section(),
    "dtc": _section(),
    "obd": _section(),
}


def value(section: str, name: str):
    """The value of one calibration; KeyError names what is missing."""
    return TABLE[section][name].value
