"""Campaign statistics: the exact (Clopper-Pearson) bounds against scipy on known counts; the DTC view of
two-cycle sequences; chunk rows that depend on their identity only."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.simbench import scenarios as S
from idlemon.simbench.campaign import rows as R
from idlemon.simbench.campaign import stats
from idlemon.simbench.campaign import tasks as T
from scipy.stats import binomtest

KNOWN = [(0, 10), (0, 1000), (3, 1000), (1000, 1000), (995, 1000), (0, 100_000), (7, 100_000), (50, 100),
         (1, 2), (99_990, 100_000)]  # fmt: skip


@pytest.mark.parametrize("k,n", KNOWN)
def test_clopper_pearson_matches_scipy(k, n):
    lo, hi = stats.clopper_pearson(k, n)
    ref = binomtest(k, n).proportion_ci(0.95, method="exact")
    assert lo == pytest.approx(ref.low, rel=1e-6, abs=1e-12)
    assert hi == pytest.approx(ref.high, rel=1e-6, abs=1e-12)


def test_zero_in_1000_is_the_issue_of_the_paper_protocol():
    # no false alarm in 1000 runs still allows 0.37 % per run (two-sided 95 %)
    assert stats.clopper_pearson(0, 1000)[1] == pytest.approx(1 - 0.025 ** (1 / 1000), rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))),
       st.sampled_from([0.9, 0.95, 0.99]))  # fmt: skip
def test_bounds_against_scipy_any_count(kn, conf):
    k, n = kn
    lo, hi = stats.clopper_pearson(k, n, conf)
    ref = binomtest(k, n).proportion_ci(conf, method="exact")
    assert lo == pytest.approx(ref.low, rel=1e-6, abs=1e-12) and hi == pytest.approx(ref.high, rel=1e-6, abs=1e-12)
    assert lo <= k / n <= hi


def test_bad_counts_are_refused():
    with pytest.raises(ValueError):
        stats.clopper_pearson(5, 4)
    assert all(np.isnan(stats.clopper_pearson(0, 0)))


def test_dtc_view_two_trip_logic():
    # engines of 2 cycles; qual [run, method, fault] = tick of the qualified failure (-1 none)
    q = np.full((6, 3, 2), -1)
    q[0, 0, 0] = 5000  # engine 0: model valve fails in cycle 1 only -> pending, not confirmed
    q[2, 0, 0] = q[3, 0, 0] = 5000  # engine 1: fails in both cycles -> confirmed, MIL
    q[5, 1, 1] = 7000  # engine 2: data-driven pressure fails in cycle 2 -> pending
    q[4, 2, 1] = q[5, 2, 1] = 6000  # engine 2: the estimator's pressure test fails in both cycles -> confirmed
    d = T.dtc_view(q, 2, np.zeros((6, S.NCOL)))
    pend, conf, mil = 0x04, 0x08, 0x80
    v = d["dtc_model_valve"]
    assert v[0] & pend and not v[0] & conf and not v[1] & conf
    assert v[3] & conf and v[3] & mil and not v[2] & conf
    assert d["dtc_lda_pressure"][5] & pend and not d["dtc_lda_pressure"][5] & conf
    assert d["dtc_estimator_pressure"][5] & conf and not any(d["dtc_estimator_pressure"][:4])
    assert not any(d["dtc_model_pressure"]) and not any(d["dtc_lda_valve"]) and not any(d["dtc_estimator_valve"])


def test_chunk_rows_from_identity_only():
    a = R.false_alarm_rows(7, 3, 10, 2)
    R.false_alarm_rows(7, 4, 10, 2)  # another chunk in between changes nothing
    assert np.array_equal(a, R.false_alarm_rows(7, 3, 10, 2))
    assert not np.array_equal(a, R.false_alarm_rows(7, 4, 10, 2))
    assert np.all(np.isinf(a[:, [S.COL_T_VALVE, S.COL_T_PRESS]]))
    assert np.array_equal(a[0::2, S.COL_KV0], a[1::2, S.COL_KV0])  # the cycles of an engine share its kv0
    s1 = R.sweep_rows(7, 2, 8, "valve", 0.1)
    s2 = R.sweep_rows(7, 2, 8, "valve", 0.3)
    same = [c for c in range(S.NCOL) if c != S.COL_F_VALVE]
    assert np.array_equal(s1[:, same], s2[:, same])  # common random numbers across sizes
    assert np.all(s1[:, S.COL_F_VALVE] == 0.1) and np.all(np.isinf(s1[:, S.COL_T_PRESS]))
    assert np.all((s1[:, S.COL_T_VALVE] >= 2.0) & (s1[:, S.COL_T_VALVE] <= 115.0))


def test_minimum_detectable_fault_needs_every_larger_size():
    from idlemon.simbench.campaign import report

    def pt(pct, lo):
        return {"detection": {"pct": pct, "lo_pct": lo}}

    sizes = [0.1, 0.2, 0.3, 0.4, 0.5]
    pts = [pt(99.5, 97.0), pt(60.0, 50.0), pt(99.6, 98.0), pt(100.0, 99.3), pt(100.0, 99.5)]
    assert report._mdf(sizes, pts, "pct") == 0.3  # 0.1 reaches 99 % by chance, but 0.2 does not
    assert report._mdf(sizes, pts, "lo_pct") == 0.4  # certified: the lower bound reaches 99 %
    assert report._mdf(sizes, [pt(100.0, 99.5)] * 4 + [pt(98.0, 95.0)], "pct") is None
