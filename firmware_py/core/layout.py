"""State and calibration layouts declared once: each entry has a name, a C type, a unit, a range and a meaning.

A block declares its flat arrays entry by entry, in order; the offsets are the positions in that declaration (never
hand-computed), the size is the number of entries:

    STATE = Layout("supervision state")
    S_LAST_COUNTER = STATE.add("last_counter", "i32", "-", -1, 15, "counter of the last frame (-1 = none)")
    ...
    NS = STATE.size

The declaration is what docs/porting.md prints (``markdown``), what a port turns into a C struct (``c_struct``;
``size_bytes``), and what the range tests check a state against (``out_of_range``). Types: ``i32`` (int32_t),
``u32`` (uint32_t, a wrapping clock), ``f`` (the detectors' float type, float32 or float64). Ranges are the worst
case over any accepted input sequence, with the saturation that enforces them named in the entry's meaning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TYPES = {"i32": ("int32_t", 4), "u32": ("uint32_t", 4), "f": ("float_t", None)}


@dataclass(frozen=True)
class Entry:
    offset: int
    name: str
    ctype: str
    unit: str
    lo: float
    hi: float
    doc: str


class Layout:
    """An ordered declaration of one flat array."""

    def __init__(self, title: str):
        self.title = title
        self.entries: list[Entry] = []
        self._by_name: dict[str, Entry] = {}

    def add(self, name: str, ctype: str, unit: str, lo: float, hi: float, doc: str) -> int:
        """Declare the next entry; returns its offset."""
        if ctype not in TYPES:
            raise ValueError(f"{self.title}.{name}: type {ctype!r} is not one of {sorted(TYPES)}")
        if name in self._by_name:
            raise ValueError(f"{self.title}.{name}: declared twice")
        if not lo <= hi:
            raise ValueError(f"{self.title}.{name}: range [{lo}, {hi}] is empty")
        e = Entry(len(self.entries), name, ctype, unit, lo, hi, doc)
        self.entries.append(e)
        self._by_name[name] = e
        return e.offset

    @property
    def size(self) -> int:
        return len(self.entries)

    def offset(self, name: str) -> int:
        return self._by_name[name].offset

    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries)

    def size_bytes(self, float_bytes: int = 4) -> int:
        """Bytes of the C struct (every entry 4 bytes for float32, floats 8 bytes for float64)."""
        return sum(TYPES[e.ctype][1] or float_bytes for e in self.entries)

    def out_of_range(self, arr) -> list[str]:
        """Entries of ``arr`` outside their declared range (NaN counts as outside), as 'name=value' strings."""
        bad = []
        for e in self.entries:
            v = float(arr[e.offset])
            if math.isnan(v) or v < e.lo or v > e.hi:
                bad.append(f"{e.name}={v!r} not in [{e.lo}, {e.hi}]")
        return bad

    def c_struct(self, struct_name: str) -> str:
        lines = [f"typedef struct {{  /* {self.title} */"]
        for e in self.entries:
            lines.append(f"    {TYPES[e.ctype][0]} {e.name};  /* [{e.unit}] {_num(e.lo)}..{_num(e.hi)} */")
        lines.append(f"}} {struct_name};")
        return "\n".join(lines)

    def markdown(self) -> str:
        rows = ["| offset | name | type | unit | range | meaning |", "|---|---|---|---|---|---|"]
        for e in self.entries:
            rows.append(f"| {e.offset} | `{e.name}` | {e.ctype} | {e.unit} | {_num(e.lo)} .. {_num(e.hi)} | {e.doc} |")
        return "\n".join(rows)


def _num(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    if abs(x) >= 1e15:
        return f"{float(x):g}"
    return repr(float(x))


def round_out(x: float, digits: int = 4) -> float:
    """x rounded away from zero to `digits` significant digits: a derived worst-case bound stays a bound and reads
    well in the tables (3081.92 -> 3082)."""
    if x == 0 or not math.isfinite(x):
        return x
    e = math.floor(math.log10(abs(x))) - digits + 1
    q = 10.0**e
    return math.copysign(math.ceil(abs(x) / q - 1e-9) * q, x)
