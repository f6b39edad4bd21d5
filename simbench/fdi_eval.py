"""The paper's evaluation protocol (section 3.3), shared by every FDI method of `idlemon bench fdi`.

A method is an object with
  name: str
  fit(chunks) -> dict            optional fitting on validation chunks (residual distributions); returns a summary
  statistics(chunk, thresholds) -> ChunkStats   per run and fault: the detector's statistic envelopes and, with
                                 thresholds given (fault -> h), the first alarm frame
The ROC (threshold sweep on the validation envelopes, minimum average error) and the rates are computed here, the
same way for every method, on the same runs.

Definitions, per fault (valve, pressure), with the first alarm of that fault's detector in a run:
  false alarm   the first alarm comes before the fault's onset, or the run never has the fault and alarms
  detection     onset <= first alarm <= onset + 5 s            (rate over runs with the fault)
  late          first alarm later than onset + 5 s;  missed: no alarm at all after onset
  delay         first alarm - onset of the detected runs (median, p95)
  isolation     runs without this fault but with the other one: the share in which this detector alarms at or
                after the other fault's onset ("isolation_error"), isolation = 100 - isolation_error
False-alarm rate over all runs, detection / missed / late rates over the runs with the fault, in percent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from idlemon.simbench import scenarios as S

FAULTS = ("valve", "pressure")
TS = 0.005
WINDOW_S = 5.0
ENV_STEP = 2  # frames between envelope samples (10 ms)


@dataclass
class Chunk:
    """Simulated runs handed to a method: signals [n, K] and fault onsets as frame indices (-1 = none)."""

    t: np.ndarray
    y1: np.ndarray
    y2: np.ndarray
    theta: np.ndarray
    onset_k: np.ndarray  # int64 [n, 2] (valve, pressure)
    table: np.ndarray
    truth: object = None  # the plant Batch when kept


@dataclass
class ChunkStats:
    """Per run and fault (axis 1: valve, pressure)."""

    pre: np.ndarray  # max statistic before onset (whole run without the fault)
    win: np.ndarray  # max statistic in [onset, onset + 5 s)
    env: np.ndarray  # running max from onset, every ENV_STEP frames [n, 2, E]
    first: np.ndarray  # first alarm frame with the given thresholds (-1 = none; ignore if no thresholds)
    pre_other: np.ndarray | None = None  # max statistic before the OTHER fault's onset (optional: isolation)


def onset_frames(table: np.ndarray, t0: float) -> np.ndarray:
    ons = np.stack([table[:, S.COL_T_VALVE], table[:, S.COL_T_PRESS]], axis=1)
    k = np.where(np.isfinite(ons), np.ceil((ons - t0) / TS - 1e-9), -1)
    return k.astype(np.int64)


def concat(stats: list[ChunkStats]) -> ChunkStats:
    out = ChunkStats(*(np.concatenate([getattr(s, f) for s in stats]) for f in ("pre", "win", "env", "first")))
    if all(s.pre_other is not None for s in stats):
        out.pre_other = np.concatenate([s.pre_other for s in stats])
    return out


# ---------------------------------------------------------------- ROC
def roc(pre: np.ndarray, win: np.ndarray, onset: np.ndarray, n_grid: int = 400) -> dict:
    """Sweep the threshold over the envelopes of one fault. Returns thresholds, pfa, pd (fractions) and the
    chosen threshold (minimum average error (pfa + 1 - pd) / 2, the paper's northwest-most corner; within the
    first run of candidates that reach the minimum, twice its lower end, capped at its geometric middle).

    pfa: share of all runs whose statistic reaches the threshold before the fault's onset (the whole run if it
    never has the fault). pd is run-level: share of the faulty runs that reach it in [onset, onset + 5 s) AND did
    not reach it before the onset (a run alarming early counts as a false alarm, never as a detection), so pd
    falls as the threshold falls far enough. pd_separate is the usual ROC's detection (the paper's Figure 11):
    share of the faulty runs that reach it in [onset, onset + 5 s), counted on its own; it never falls as the
    threshold falls."""
    has = onset >= 0
    vals = np.concatenate([pre, win[has]])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size == 0:
        vals = np.array([1.0])
    # from well below the smallest detection-window maximum (or the largest healthy maximum, if that is lower)
    hi = vals.max()
    lo = max(1e-3 * float(np.median(win[has])) if has.any() else vals.min(), 1e-9)
    lo = min(lo, vals.min())
    grid = np.unique(np.concatenate([np.geomspace(lo, hi * 1.5 + 1e-9, n_grid), vals]))
    if grid.size > 4 * n_grid:
        grid = np.unique(np.quantile(vals, np.linspace(0, 1, 4 * n_grid)))
        grid = np.unique(np.concatenate([grid, np.geomspace(lo, hi * 1.5 + 1e-9, n_grid)]))
    fa = pre[None, :] >= grid[:, None]
    det = (~fa) & has[None, :] & (win[None, :] >= grid[:, None])
    pfa = fa.mean(axis=1)
    pd = det.sum(axis=1) / max(1, has.sum())
    pd_separate = (has[None, :] & (win[None, :] >= grid[:, None])).sum(axis=1) / max(1, has.sum())
    err = 0.5 * (pfa + 1.0 - pd)
    emin = err.min()
    best = np.flatnonzero(err <= emin + 1e-12)
    # first contiguous block of minimum-error candidates
    stop = best[0]
    while stop + 1 < grid.size and err[stop + 1] <= emin + 1e-12:
        stop += 1
    # every threshold of the block gives the same ROC point; take a 2x margin above its lower end (the largest
    # healthy statistic), at most the block's geometric middle, so that the delay stays short
    g_lo, g_hi = grid[best[0]], grid[stop]
    h = min(2.0 * g_lo, math.sqrt(g_lo * g_hi)) if g_lo > 0 else g_hi
    return {"thresholds": grid, "pfa": pfa, "pd": pd, "pd_separate": pd_separate, "threshold": float(h),
            "min_error": float(emin)}  # fmt: skip


# ---------------------------------------------------------------- rates
def _pct(x: float, n: int) -> float:
    return 100.0 * x / n if n else float("nan")


def rates(first: np.ndarray, onset: np.ndarray, other_onset: np.ndarray) -> dict:
    """Rates of one fault from first alarm frames (-1 none) and onsets (frames, -1 none)."""
    n = first.size
    has = onset >= 0
    alarm = first >= 0
    fa = alarm & (~has | (first < onset))
    det = has & alarm & (first >= onset) & (first <= onset + int(round(WINDOW_S / TS)))
    late = has & alarm & (first > onset + int(round(WINDOW_S / TS)))
    missed = has & ~alarm
    delays = (first[det] - onset[det]) * TS
    iso_runs = ~has & (other_onset >= 0)
    iso_err = iso_runs & alarm & (first >= other_onset)
    return _rates_dict(n, has.sum(), fa.sum(), det.sum(), late.sum(), missed.sum(), delays, iso_runs.sum(),
                       iso_err.sum())  # fmt: skip


def misses(first: np.ndarray, onset: np.ndarray, table: np.ndarray, t0: float) -> list[dict]:
    """The runs a method got wrong, by the definitions above (first alarms and onsets [n, 2] in frames, -1 none;
    the runs' scenario rows; t0 = the time of frame 0, s): per run its index, and per fault its onset (s and frame),
    its size, the first alarm of its test (s) and what went wrong, if anything: 'before onset' (a false alarm),
    'missed', 'late' (after onset + 5 s), and in a run without the fault, 'misisolated' (its test alarmed at or after
    the other fault's onset) or 'false alarm'."""
    w = int(round(WINDOW_S / TS))
    out = []
    cols = ((S.COL_T_VALVE, S.COL_F_VALVE), (S.COL_T_PRESS, S.COL_F_PRESS))
    for i in range(first.shape[0]):
        rec: dict = {"run": i}
        bad = False
        for j, f in enumerate(FAULTS):
            fj, on, oth = int(first[i, j]), int(onset[i, j]), int(onset[i, 1 - j])
            err = None
            if on >= 0:
                if 0 <= fj < on:
                    err = "before onset"
                elif fj < 0:
                    err = "missed"
                elif fj > on + w:
                    err = "late"
            elif fj >= 0:
                err = "misisolated" if 0 <= oth <= fj else "false alarm"
            bad |= err is not None
            rec[f] = {"onset_s": float(table[i, cols[j][0]]) if on >= 0 else None,
                      "onset_frame": on if on >= 0 else None,
                      "size": float(table[i, cols[j][1]]) if on >= 0 else None,
                      "first_alarm_s": t0 + fj * TS if fj >= 0 else None, "error": err}  # fmt: skip
        if bad:
            rec["cold"] = float(table[i, S.COL_Z])
            rec["load_pulses_s"] = [(float(table[i, a]), float(table[i, b])) for a, b in
                                    ((S.COL_ON1, S.COL_OFF1), (S.COL_ON2, S.COL_OFF2)) if np.isfinite(table[i, a])]
            out.append(rec)
    return out


def misses_text(name: str, rows: list[dict], t0: float, where: str = "test half") -> str:
    """misses() as lines: one per run (t0 = the time of frame 0, s; where: the runs' set, e.g. a population)."""
    lines = [f"method {name}: {len(rows)} run(s) of the {where} with an error (run = index in it; times from the "
             f"start of the simulation, frame 0 at {t0:g} s)"]  # fmt: skip
    for r in rows:
        parts = []
        for f, unit in (("valve", "%"), ("pressure", "kPa")):
            d = r[f]
            txt = f"{f} {d['error'] or 'ok'}"
            if d["onset_s"] is not None:
                txt += f" (onset {d['onset_s']:.3f} s = frame {d['onset_frame']}, {d['size']:+.3f} {unit}"
                txt += f", first alarm {d['first_alarm_s']:.3f} s)" if d["first_alarm_s"] is not None else ")"
            elif d["first_alarm_s"] is not None:
                txt += f" (no fault, first alarm {d['first_alarm_s']:.3f} s)"
            parts.append(txt)
        loads = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in r["load_pulses_s"]) or "none"
        lines.append(f"  run {r['run']:>5}: " + "; ".join(parts) + f"; cold {r['cold']:.2f}, load pulses {loads}")
    return "\n".join(lines)


def rates_from_envelopes(st: ChunkStats, j: int, h: float, onset: np.ndarray, other_onset: np.ndarray) -> dict:
    """The same rates at threshold h from the envelopes (validation: delays to ENV_STEP frames; isolation when the
    method gives pre_other)."""
    pre, win, env = st.pre[:, j], st.win[:, j], st.env[:, j, :]
    n = pre.size
    has = onset >= 0
    fa = pre >= h
    det = has & ~fa & (win >= h)
    crossed = env >= h
    ever = has & ~fa & crossed.any(axis=1)
    late = ever & ~det
    missed = has & ~fa & ~ever
    idx = np.argmax(crossed, axis=1)
    delays = idx[det] * ENV_STEP * TS
    if st.pre_other is None:
        return _rates_dict(n, has.sum(), fa.sum(), det.sum(), late.sum(), missed.sum(), delays, 0, 0, iso=False)
    iso_runs = ~has & (other_onset >= 0)
    iso_err = iso_runs & (st.pre_other[:, j] < h) & (pre >= h)  # first alarm at or after the other's onset
    return _rates_dict(n, has.sum(), fa.sum(), det.sum(), late.sum(), missed.sum(), delays, iso_runs.sum(),
                       iso_err.sum())  # fmt: skip


def _rates_dict(n, n_has, n_fa, n_det, n_late, n_missed, delays, n_iso, n_iso_err, iso=True) -> dict:
    d = {
        "false_alarm": _pct(n_fa, n),
        "detection": _pct(n_det, n_has),
        "missed": _pct(n_missed, n_has),
        "late": _pct(n_late, n_has),
        "delay_median_s": float(np.median(delays)) if delays.size else float("nan"),
        "delay_p95_s": float(np.percentile(delays, 95)) if delays.size else float("nan"),
        "n_runs": int(n),
        "n_with_fault": int(n_has),
        "n_false_alarm": int(n_fa),
        "n_detected": int(n_det),
    }
    if iso:
        d["isolation_error"] = _pct(n_iso_err, n_iso)
        d["isolation"] = 100.0 - d["isolation_error"] if n_iso else float("nan")
        d["n_other_fault_only"] = int(n_iso)
    return d


def binomial_ci(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson interval of a proportion, percent."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    w = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (100 * max(0.0, c - w), 100 * min(1.0, c + w))


PAPER = {
    "model": {
        "source": "section 3.3 text (Table 2 repeats the data-driven numbers)",
        "valve": {"test": {"detection": 100.0, "false_alarm": 4.6}},
        "pressure": {"test": {"detection": 100.0, "false_alarm": 0.0}},
    },
    "lda": {
        "source": "section 4.3 text and Table 2",
        "valve": {"validation": {"detection": 100.0, "false_alarm": 1.2},
                  "test": {"detection": 99.8, "false_alarm": 0.8}},
        "pressure": {"validation": {"detection": 99.4, "false_alarm": 0.2},
                     "test": {"detection": 99.04, "false_alarm": 0.0}},
    },
}  # fmt: skip
