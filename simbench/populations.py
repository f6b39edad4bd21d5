"""Test populations of `idlemon bench fdi --population NAME`: sets of runs a detector is rated on.

The thresholds always come from the paper's validation set (the paper protocol); a population only changes the
runs the tuned detectors are then rated on, and how its report is broken down. A population is registered with
``register(name, make, description, breakdown)``:

  make(seed, n_runs) -> Scenarios      the population's runs, drawn from ``seed`` on a random stream of its own
                                      (held out: no run is one of the validation, test or training runs)
  breakdown(sc, j) -> [(label, mask)]  groups of the runs that have fault j (0 valve, 1 pressure) for the report,
                                      e.g. by size bin and sign; default: one group of all of them
  healthy_breakdown(sc) -> [(label, mask)]  optional: groups of runs in which the false alarms of the healthy
                                      runs are also counted (e.g. by load step)

Populations (docs/model-based.md, "Fault sizes and signs"):
  paper   the paper's test runs (the second half of the validation/test set): the paper protocol itself
  sizes   the paper's distribution of cold start, volumetric efficiency and load pulses, with each fault's size
          drawn over +/-[0.25, 3] x the paper's size: |multiplier| log-uniform in [0.25, 3], sign + or - with
          probability 1/2, independently per fault and run; fault onsets in U(2, 110) s so that 10 s remain
  keyon   the paper's disturbances with one fault per run (the paper's sizes) starting in the monitoring's first
          60 frames (0.3 s), reported by onset frame: the estimator's key-on flow balance and warm-up
  envelope the engine's idle envelope (simbench/envelope.py): altitude 0-2,500 m, ambient -20..40 degC,
          overlapping accessory steps, ramps and drops of 5-25 Nm, cold starts, kv0 spread, noise; N healthy
          runs and N faulty ones (the paper's sizes, onsets U(2, 110) s)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError

FAULT_COLS = ((S.COL_T_VALVE, S.COL_F_VALVE, P.F_VALVE), (S.COL_T_PRESS, S.COL_F_PRESS, P.F_PRESS))
SIZE_RANGE = (0.25, 3.0)  # |size| / the paper's size, population `sizes`
SIZE_BINS = (0.25, 0.5, 1.0, 2.0, 3.0)  # bin edges of |size| / the paper's size in the report
SIZES_LAST_ONSET_S = 110.0  # s: 10 s of every run remain after a fault's onset


@dataclass(frozen=True)
class Population:
    name: str
    description: str
    make: Callable[[int, int], S.Scenarios]
    breakdown: Callable[[S.Scenarios, int], list[tuple[str, np.ndarray]]]
    healthy_breakdown: Callable[[S.Scenarios], list[tuple[str, np.ndarray]]] | None = None


REGISTRY: dict[str, Population] = {}


def _all_runs(sc: S.Scenarios, j: int) -> list[tuple[str, np.ndarray]]:
    return [("all", np.isfinite(sc.table[:, FAULT_COLS[j][0]]))]


def register(name: str, make, description: str, breakdown=None, healthy_breakdown=None) -> Population:
    """Add a population (see the module docstring); returns it. A name can be registered once."""
    if name in REGISTRY:
        raise ValueError(f"population {name!r} is already registered")
    pop = Population(name, description, make, breakdown or _all_runs, healthy_breakdown)
    REGISTRY[name] = pop
    return pop


def get(name: str) -> Population:
    if name not in REGISTRY:
        raise ConfigError("population", f"unknown population {name!r}; known: {', '.join(REGISTRY)}")
    return REGISTRY[name]


def size_multiple(sc: S.Scenarios, j: int) -> np.ndarray:
    """Signed size of fault j in each run as a multiple of the paper's size."""
    _, col, paper = FAULT_COLS[j]
    return sc.table[:, col] / paper


def by_size_and_sign(sc: S.Scenarios, j: int) -> list[tuple[str, np.ndarray]]:
    """Runs with fault j, by sign and by |size| / the paper's size in the SIZE_BINS (the last bin closed)."""
    has = np.isfinite(sc.table[:, FAULT_COLS[j][0]])
    m = size_multiple(sc, j)
    out = []
    for sign, sgn in (("+", 1.0), ("-", -1.0)):
        for i, (lo, hi) in enumerate(zip(SIZE_BINS[:-1], SIZE_BINS[1:], strict=True)):
            a = sgn * m
            top = (a <= hi) if i == len(SIZE_BINS) - 2 else (a < hi)
            out.append((f"{sign}[{lo:g},{hi:g}{']' if i == len(SIZE_BINS) - 2 else ')'}", has & (a >= lo) & top))
    return out


def _paper(seed: int, n_runs: int) -> S.Scenarios:
    sc = S.validation_test_set(seed=seed, n_runs=2 * n_runs)
    return sc[n_runs:]


def _sizes(seed: int, n_runs: int) -> S.Scenarios:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x512E5]))
    tab = S.paper_runs(rng, n_runs, last_onset_s=SIZES_LAST_ONSET_S)
    lo, hi = np.log(SIZE_RANGE[0]), np.log(SIZE_RANGE[1])
    for _, col, paper in FAULT_COLS:
        mult = np.exp(rng.uniform(lo, hi, n_runs)) * np.where(rng.integers(0, 2, n_runs) == 0, 1.0, -1.0)
        tab[:, col] = mult * paper
    for row in tab:
        S.validate_row(row)
    return S.Scenarios(tab, name="sizes", seed=seed)


register("paper", _paper, "the paper's test runs (the paper protocol)")
register("sizes", _sizes, "the paper's disturbances, fault sizes +/-[0.25, 3] x the paper's (log-uniform, both "
         "signs), held-out seeds", by_size_and_sign)  # fmt: skip


KEYON_FRAMES = 60  # population `keyon`: onsets in the monitoring's first 60 frames (0.3 s)
KEYON_GROUPS = ((0, 4), (4, 8), (8, 19), (19, 21), (21, 40), (40, KEYON_FRAMES))  # frame ranges [lo, hi) reported


def _keyon(seed: int, n_runs: int) -> S.Scenarios:
    """The paper's distribution with one fault per run (valve or MAP, equally likely; the paper's sizes) whose onset
    is monitoring frame k ~ U{0 .. KEYON_FRAMES - 1}: the estimator's key-on flow balance (frames 0-20) and warm-up
    (to frame 40) and the first tested frames."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x6E40]))
    tab = S.paper_runs(rng, n_runs)
    k = rng.integers(0, KEYON_FRAMES, n_runs)
    valve = rng.integers(0, 2, n_runs) == 0
    t = P.T_KEEP_S + (k - 0.5) * P.TS  # the onset frame is the first sample at or after the onset
    tab[:, S.COL_T_VALVE] = np.where(valve, t, np.inf)
    tab[:, S.COL_T_PRESS] = np.where(valve, np.inf, t)
    for row in tab:
        S.validate_row(row)
    return S.Scenarios(tab, name="keyon", seed=seed)


def by_onset_frame(sc: S.Scenarios, j: int) -> list[tuple[str, np.ndarray]]:
    """Runs with fault j by their onset's monitoring frame, in the KEYON_GROUPS ranges."""
    t = sc.table[:, FAULT_COLS[j][0]]
    has = np.isfinite(t)
    k = np.where(has, np.ceil((np.where(has, t, 0.0) - P.T_KEEP_S) / P.TS - 1e-9), -1)
    return [(f"frames {lo}-{hi - 1}", has & (k >= lo) & (k < hi)) for lo, hi in KEYON_GROUPS]


register("keyon", _keyon, "the paper's disturbances, one fault per run (paper sizes) with its onset in the "
         "monitoring's first 60 frames (0.3 s: the estimator's key-on flow balance and warm-up), by onset frame",
         by_onset_frame)  # fmt: skip


def _envelope(seed: int, n_runs: int) -> S.Scenarios:
    from idlemon.simbench import envelope

    return envelope.envelope_set(seed, n_runs)


def _envelope_groups(sc: S.Scenarios, j: int) -> list[tuple[str, np.ndarray]]:
    from idlemon.simbench import envelope

    return envelope.by_ambient(sc, j)


def _envelope_healthy(sc: S.Scenarios) -> list[tuple[str, np.ndarray]]:
    from idlemon.simbench import envelope

    return envelope.healthy_groups(sc)


register("envelope", _envelope, "the engine's idle envelope: 0-2,500 m, -20..40 degC, accessory steps, ramps and "
         "drops of 5-25 Nm, cold starts, kv0 spread, noise; N healthy + N faulty runs (paper sizes), held-out "
         "seeds", _envelope_groups, _envelope_healthy)  # fmt: skip
