"""The core's C semantics (firmware_py/core/csem.py): one rounding rule, wrap-safe 32-bit time, C-agreeing modulo,
saturating counters; and the layout declarations (firmware_py/core/layout.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from idlemon.firmware.core import csem, layout
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import supervision as SV


def _c_trunc_mod(a: int, m: int) -> int:
    """C99's a % m: truncating division (what a port computes)."""
    return a - m * int(a / m)


@pytest.mark.parametrize(
    ("x", "want"),
    [
        (3200.5, 3201),
        (2.5, 3),
        (3.5, 4),
        (-0.5, 0),
        (-1.5, -1),
        (-2.5, -2),
        (0.49999999999999994, 1),
        (22.5, 23),
        (-0.0, 0),
        (1e9 + 0.5, 1000000001),
    ],
)
def test_round_half_up_is_floor_x_plus_half(x, want):
    # 0.49999999999999994 + 0.5 rounds to 1.0 in IEEE double before the floor: C's floor(x + 0.5) gives 1 as well
    assert csem.round_half_up(x) == want == math.floor(x + 0.5)


def test_round_half_up_differs_from_python_round_on_ties():
    assert round(3200.5) == 3200 and csem.round_half_up(3200.5) == 3201  # Python rounds ties to even
    assert csem.round_half_up(800.125 * 4) == 3201


@given(st.integers(0, 2**32 - 1), st.integers(-(2**31), 2**31 - 1))
def test_elapsed_is_wrap_safe(then, d):
    now = (then + d) & 0xFFFFFFFF  # the clock advanced by d ms (negative: went back), wrapping at 2**32
    assert csem.elapsed_ms(now, then) == d
    assert csem.elapsed_ms(then + d + 7 * 2**32, then) == d  # a host clock wider than 32 bits: same answer


@given(st.integers(0, 255), st.integers(0, 255), st.integers(2, 256))
def test_counter_modulo_agrees_with_c(a, b, m):
    a, b = a % m, b % m
    got = csem.mod_nonneg(a - b, m)
    assert 0 <= got < m and got == (a - b) % m == _c_trunc_mod(a - b + m, m)


def test_saturating_counter():
    assert csem.sat_add(csem.I32_MAX - 2, 1) == csem.I32_MAX - 1
    assert csem.sat_add(csem.I32_MAX - 2, 5) == csem.I32_MAX
    assert csem.sat_add(csem.I32_MAX, 1) == csem.I32_MAX
    assert csem.sat_i32(2**40) == csem.I32_MAX and csem.sat_i32(-(2**40)) == csem.I32_MIN


def test_layout_offsets_come_from_the_declaration():
    for lay, n in ((SV.STATE, SV.NS), (SV.CALIB, SV.NC)):
        assert lay.size == n and [e.offset for e in lay.entries] == list(range(n))
        assert len(set(lay.names())) == n
    assert SV.S_MAX_GAP_MS == SV.STATE.offset("max_gap_ms") == SV.NS - 1
    assert SV.STATE.size_bytes() == 4 * SV.NS
    assert "uint32_t last_rx_ms;" in SV.STATE.c_struct("sup_state_t")
    lay = layout.Layout("t")
    lay.add("a", "i32", "-", 0, 1, "")
    with pytest.raises(ValueError, match="declared twice"):
        lay.add("a", "i32", "-", 0, 1, "")
    with pytest.raises(ValueError, match="type"):
        lay.add("b", "int", "-", 0, 1, "")
    with pytest.raises(ValueError, match="empty"):
        lay.add("c", "f", "-", 1, 0, "")
    assert lay.out_of_range(np.array([2.0])) == ["a=2.0 not in [0, 1]"]
    assert lay.out_of_range(np.array([np.nan])) != []


def test_porting_doc_prints_the_declared_layouts():
    from pathlib import Path

    doc = (Path(__file__).parents[2] / "docs" / "porting.md").read_text()
    assert SV.STATE.markdown() in doc and SV.CALIB.markdown() in doc
    assert IC.STATE.markdown() in doc and IC.CALIB.markdown() in doc
