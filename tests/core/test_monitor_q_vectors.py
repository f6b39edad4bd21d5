"""The fixed-point monitor's golden vectors (tests/vectors/monitor_q.txt.gz, tools/golden_fixed.py): regenerated
with the jitted core, the shipped text byte for byte; the file holds every scenario of the float sets in integer
words; over all of its calls the fixed-point core gives the float32 set's event bits, OBD answers and NVM
images."""

from __future__ import annotations

from pathlib import Path

import pytest
from idlemon.tools import golden, golden_fixed

VEC = Path(__file__).parent.parent / "vectors"


@pytest.fixture(scope="module")
def shipped():
    return golden.read(VEC / golden_fixed.FILE)


@pytest.fixture(scope="module")
def parsed(shipped):
    return golden.parse(shipped)


def _blocks(text: str) -> dict[str, str]:
    """The header (key "") and each scenario's records, by name."""
    out, name, cur = {}, "", []
    for ln in text.splitlines():
        if ln.startswith("S ") or ln == "END":
            out[name] = "\n".join(cur)
            name, cur = (ln.split()[1] if ln != "END" else "END"), []
        cur.append(ln)
    return out


def test_regenerated_scenarios_are_the_shipped_ones_bit_for_bit(shipped):
    fresh, ship = _blocks(golden_fixed.generate()), _blocks(shipped)
    assert fresh.keys() == ship.keys()
    for name in ship:  # the header (arrays, names, calibration words) and each scenario
        if fresh[name] != ship[name]:
            a, b = ship[name].splitlines(), fresh[name].splitlines()
            k = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), min(len(a), len(b)))
            raise AssertionError(f"{name}: line {k}: shipped {a[k][:100] if k < len(a) else None!r}, "
                                 f"now {b[k][:100] if k < len(b) else None!r}")  # fmt: skip


def test_the_file_holds_every_scenario_in_integer_words(parsed):
    v = parsed
    assert v.float_type == "q"
    assert [s.name for s in v.scenarios] == [n for n in golden.SCENARIOS if n not in golden_fixed.LEFT_OUT]
    assert {t for _, t in v.arrays.values()} == {"w32", "u8"}
    assert {c.kind for s in v.scenarios for c in s.calls} == {"R", "T", "Q"}
    ev = 0
    for s in v.scenarios:
        for c in s.calls:
            ev |= c.events
    assert ev == 127
    assert any(c.cal_changes.get("ci") for s in v.scenarios for c in s.calls)  # the variants, converted


def test_same_events_answers_and_images_as_the_float32_set(parsed):
    q = parsed
    f = golden.parse(golden.read(VEC / "monitor_f32.txt.gz"))
    n = 0
    fs = {s.name: s for s in f.scenarios}
    for a in q.scenarios:
        b = fs[a.name]
        assert len(a.calls) == len(b.calls), a.name
        for k, (x, y) in enumerate(zip(a.calls, b.calls, strict=True)):
            assert (x.kind, x.now, x.data, x.request) == (y.kind, y.now, y.data, y.request), (a.name, k)
            assert x.events == y.events, (a.name, k)
            assert x.answer == y.answer, (a.name, k)
            assert x.image == y.image, (a.name, k)
            n += 1
    assert n > 20_000
    assert set(fs) - {s.name for s in q.scenarios} == set(golden_fixed.LEFT_OUT)
