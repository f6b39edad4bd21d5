"""Worst-case ranges: adversarial in-range input keeps every declared state entry of both detectors in its range."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st_
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector as LD
from idlemon.firmware.core import model_fdi as MF
from idlemon.firmware.host import lda_cal

U = CAL.TABLE["uio"]
BOX = [(float(U[f"in_{k}_min"].value), float(U[f"in_{k}_max"].value)) for k in ("y1", "y2", "th")]
CALS = {dt: (MF.make_cal(dt), lda_cal.load_array(dtype=dt), IC.make_cal(dt)) for dt in (np.float64, np.float32)}
MCI, LCI = MF.make_cal_i(), LD.make_cal_i()  # the integer calibrations


@nb.njit(cache=True)
def _track(lo, hi, nan, a, off):
    for j in range(a.shape[0]):
        v = float(a[j])
        if v != v:
            nan[off + j] = True
        else:
            lo[off + j] = min(lo[off + j], v)
            hi[off + j] = max(hi[off + j], v)


@nb.njit(cache=True)
def _drive(y1, y2, th, ticks, st, ist, mcal, mci, sf, si, li, lcal, lci, ical, lo, hi, nan):
    """Both detectors frame by frame; the running min / max of every state entry (model float, model int, LDA
    float, LDA int: in that order in lo / hi / nan). The integer calibrations come as arguments: a global array
    is a read-only constant to numba, a signature of its own, and the steps would compile once more for it."""
    o1, o2, o3 = st.shape[0], st.shape[0] + ist.shape[0], st.shape[0] + ist.shape[0] + sf.shape[0]
    for k in range(y1.shape[0]):
        MF.step(st, ist, mcal, mci, y1[k], y2[k], th[k], ticks[k])
        LD.step(sf, si, lcal, lci, li, ical, y1[k], y2[k], th[k], ticks[k])
        _track(lo, hi, nan, st, 0)
        _track(lo, hi, nan, ist, o1)
        _track(lo, hi, nan, sf, o2)
        _track(lo, hi, nan, si, o3)


def _value(i, box):
    a, b = box
    return st_.one_of(st_.sampled_from([a, b, 0.5 * (a + b)]), st_.floats(a, b))


# one segment: (kind, length, value pair per signal); kinds: hold, step (first half a, then b), alternate
# (a, b, a, b ... every `period` frames), ramp (a -> b); a tick gap before the segment; bad frames inside
SEGMENT = st_.tuples(
    st_.sampled_from(["hold", "step", "alternate", "ramp"]),
    st_.sampled_from([1, 2, 7, 60, 400, 3000, 12000]),
    st_.tuples(*(st_.tuples(_value(i, b), _value(i, b)) for i, b in enumerate(BOX))),
    st_.integers(1, 4),  # alternation period
    st_.sampled_from([1, 1, 1, 2, 5, 41, 500]),  # tick step before the segment (gaps, a long gap restarts)
    st_.sampled_from([None, "inf", "range"]),  # a rejected frame at the segment's start
)


def _signals(segments):
    cols, ticks, tick = [[], [], []], [], 0
    for kind, n, vals, period, gap, bad in segments:
        k = np.arange(n)
        for c, (a, b) in zip(cols, vals, strict=True):
            if kind == "hold":
                x = np.full(n, a)
            elif kind == "step":
                x = np.where(k < n // 2, a, b)
            elif kind == "alternate":
                x = np.where((k // period) % 2 == 0, a, b)
            else:
                x = a + (b - a) * k / max(n - 1, 1)
            c.append(x)
        t = tick + gap + k
        ticks.append(t)
        tick = int(t[-1])
        if bad is not None:  # the first frame of the segment is rejected (its tick is then simply skipped)
            cols[0][-1] = cols[0][-1].copy()
            cols[0][-1][0] = math.inf if bad == "inf" else BOX[0][1] + 5.0
    return [np.concatenate(c) for c in cols], np.concatenate(ticks).astype(np.int64)


def _layouts():
    return [MF.STATE, MF.ISTATE, LD.STATE, LD.ISTATE]


def _check(lo, hi, nan, where, dtype):
    """Every entry inside its declared range, up to the float type's rounding of the bound (a float32 clamp at
    77.538 kPa is float32(77.538), a few 1e-6 above)."""
    eps = 4 * float(np.finfo(dtype).eps)
    bad, off = [], 0
    for lay in _layouts():
        for e in lay.entries:
            j = off + e.offset
            if nan[j] or lo[j] < e.lo - eps * max(1.0, abs(e.lo)) or hi[j] > e.hi + eps * max(1.0, abs(e.hi)):
                bad.append(f"{lay.title}.{e.name}: seen [{lo[j]:.6g}, {hi[j]:.6g}]{' NaN' if nan[j] else ''} "
                           f"not in [{e.lo:.6g}, {e.hi:.6g}]")  # fmt: skip
        off += lay.size
    assert not bad, where + ": " + "; ".join(bad)


LEARNED = st_.lists(st_.one_of(st_.floats(allow_nan=True, allow_infinity=True), st_.floats(-30, 30)),
                    min_size=MF.NL + LD.NL, max_size=MF.NL + LD.NL)  # fmt: skip


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st_.lists(SEGMENT, min_size=1, max_size=8), st_.sampled_from([np.float64, np.float32]), LEARNED)
def test_states_stay_in_declared_ranges(segments, dtype, restored):
    (y1, y2, th), ticks = _signals(segments)
    mcal, lcal, ical = CALS[dtype]
    st, ist = MF.make_state(dtype)
    sf, si = LD.new_state(dtype)
    LD.init(sf, si, lcal, LCI)
    li = IC.make_state()
    n = MF.NF + MF.NI + LD.NF + LD.NI
    lo, hi, nan = np.full(n, np.inf), np.full(n, -np.inf), np.zeros(n, dtype=bool)
    args = (y1.astype(dtype), y2.astype(dtype), th.astype(dtype), ticks)
    _drive(*args, st, ist, mcal, MCI, sf, si, li, lcal, LCI, ical, lo, hi, nan)
    _check(lo, hi, nan, "first cycle", dtype)
    # the next operation cycle: restore what was learned (then arbitrary learned values: NaN, inf, huge), the
    # same input again
    for vals_m, vals_l in ((None, None), (restored[:MF.NL], restored[MF.NL:])):
        if vals_m is None:
            vals_m, vals_l = np.empty(MF.NL, dtype), np.empty(LD.NL, dtype)
            MF.learned(st, ist, mcal, MCI, vals_m)
            LD.learned(sf, si, lcal, LCI, vals_l)
        with np.errstate(over="ignore"):  # a huge float64 is inf in float32: restored as such
            vm, vl = np.asarray(vals_m, dtype), np.asarray(vals_l, dtype)
        MF.reset_learned(st, ist, mcal, MCI, vm)
        LD.reset_learned(sf, si, lcal, LCI, vl)
        IC.reset(li)
        _drive(*args, st, ist, mcal, MCI, sf, si, li, lcal, LCI, ical, lo, hi, nan)
        _check(lo, hi, nan, "restored cycle", dtype)


def test_the_measured_worst_cases_hit_their_saturations():
    """The input sequences that drove the unsaturated core far out (a held 1,990 rpm, a speed alternating
    1,990 / 310 rpm, a MAP step to 99 kPa, an IAC step to 15 %, a MAP sawtooth that ratchets b_hat) now stop at
    the declared limits, and the saturations are counted."""
    cal, n = CALS[np.float64][0], 20000
    hold = np.ones(n)
    cases = {
        "speed 1990": (22.46 * hold, 1990.0 * hold, 4.93 * hold),
        "alternating": (22.46 * hold, np.where(np.arange(n) % 2 == 1, 1990.0, 310.0), 4.93 * hold),
        "MAP 99": (np.where(np.arange(n) < 2000, 22.46, 99.0), 800.0 * hold, 4.93 * hold),
        "IAC 15": (22.46 * hold, 800.0 * hold, np.where(np.arange(n) < 2000, 4.93, 15.0)),
        "sawtooth": (22.46 - 0.05 * (np.arange(n) % 40), 800.0 * hold, 4.93 * hold),
    }
    seen = {}
    for name, (y1, y2, th) in cases.items():
        st, ist = MF.make_state()
        dec, out = np.zeros(n, np.int64), np.zeros((n, MF.NF))
        MF.run_trace(st, ist, cal, MCI, y1, y2, th, np.arange(n, dtype=np.int64), dec, out)
        assert not MF.STATE.out_of_range(out.min(axis=0)) and not MF.STATE.out_of_range(out.max(axis=0)), name
        seen[name] = (np.abs(out[:, MF.F_RN]).max(), np.abs(out[:, MF.F_BHAT]).max(), int(ist[MF.I_N_SAT]),
                      np.abs(out[:, MF.F_UIO + MF.uio.S_TRAW]).max())  # fmt: skip
    assert seen["IAC 15"][0] == MF.RN_MAX and seen["IAC 15"][2] > 0  # was ~48,000 rpm
    assert seen["sawtooth"][1] == MF.BHAT_MAX and seen["sawtooth"][2] > 0  # was ~1,900 kPa
    assert seen["MAP 99"][0] == MF.RN_MAX
    assert 2000.0 < seen["alternating"][3] <= MF.uio.T_RAW_MAX  # the torque's derived bound is nearly reached


def test_porting_doc_prints_the_declared_layouts_and_ranges():
    """docs/porting.md holds the detectors' layouts as declared, and its range table's ranges are the declared ones."""
    from pathlib import Path

    from idlemon.firmware.core.layout import _num

    doc = (Path(__file__).parents[2] / "docs" / "porting.md").read_text()
    for lay in (MF.STATE, MF.ISTATE, MF.CALIB, LD.STATE, LD.ISTATE):
        assert lay.markdown() in doc, lay.title
    lines = set(doc.splitlines())
    for line in LD.CALIB.markdown().splitlines():  # the reciprocal table is printed as one row
        assert line in lines or "`inv_n_" in line, line
    rows = 0
    for pre, lay in (("model_fdi.", MF.STATE), ("lda_detector.", LD.STATE)):
        for e in lay.entries:
            hit = [x for x in lines if x.startswith(f"| `{pre}{e.name}` |")]
            if hit:
                rows += 1
                cells = [c.strip() for c in hit[0].split("|")]
                assert cells[2] == e.unit and cells[3] == f"{_num(e.lo)} .. {_num(e.hi)}", hit[0]
    assert rows >= 40


def test_lda_statistic_saturates_while_a_fault_is_not_isolated():
    """Frame means held midway between the valve and the pressure class: stage 1 adds 1 per frame, stage 2 nothing,
    so the fault is never named; S1 stops at s_max instead of growing for as long as it lasts."""
    lcal = CALS[np.float64][1]
    sf, si = LD.new_state()
    LD.reset_learned(sf, si, lcal, LCI, np.array([0.0, 0.0, 1.0]))  # a learned reference at z = 0, healthy mode
    mid = 0.5 * (lcal[LD.K_DV1] + lcal[LD.K_DP1])
    pm = mid / lcal[LD.K_W11]
    tm = 0.0
    s1 = []
    for k in range(400):
        LD.frame(sf, si, lcal, LCI, pm, tm, 0.0, k)
        s1.append(sf[LD.F_S1])
    assert si[LD.I_FIRST] == 0 and si[LD.I_MODE] == LD.MODE_ISOLATE  # detected, never isolated
    assert max(s1) == lcal[LD.K_SMAX] == float(CAL.TABLE["lda"]["s_max"].value)
    assert s1[150] == lcal[LD.K_SMAX]  # reached after s_max frames of one unit each, then held


def test_constants_outside_their_declared_range_are_refused(monkeypatch):
    """A calibration outside its declared range is a ConfigError naming the entry, at make_cal (never a step that
    leaves its declared ranges): a negative r_N saturation, a projection that reaches |z| > z_max."""
    import copy

    import pytest
    from idlemon.firmware.core import smo
    from idlemon.firmware.core.errors import ConfigError as CoreConfigError

    from idlemon.errors import ConfigError

    old = CAL.TABLE["smo"]["rn_max"]
    monkeypatch.setitem(CAL.TABLE["smo"], "rn_max", CAL.Cal("rn_max", -5.0, old.unit, old.kind, old.doc))
    with pytest.raises(CoreConfigError, match="rn_max"):
        smo.make_cal()
    cal = copy.deepcopy(lda_cal.load())
    proj = cal["detector"]["projection"]
    cal[proj]["scalings"] = (10 * np.asarray(cal[proj]["scalings"])).tolist()
    with pytest.raises(ConfigError, match="z_max"):
        lda_cal.cal_array(cal)
