"""The engine's idle envelope beyond the paper: the `envelope` population and the load the engine carries.

Population `envelope` (``idlemon bench fdi --population envelope``; docs/plant.md, "The envelope"): per run
  - ambient: altitude U(0, 2500) m -> pressure by the standard atmosphere (101.325 .. 74.68 kPa), temperature
    U(-20, 40) degC, independent of each other;
  - the paper's cold start z ~ U(0, 1), volumetric efficiency kv0 ~ U(0.97, 1.03), sensor noise (SNRs 57/46 dB);
  - accessories (A/C compressor, power steering, electrical load: the three slots of the scenario row), each
    present with probability 2/3, U(5, 25) Nm; switched on from key-on (1/4) or at U(2, 110) s (3/4), as a step
    (1/2) or a ramp of U(0.5, 5) s; switched off (3/5) U(3, 60) s later (if within the run) by a drop (1/2) or a
    ramp of U(0.5, 5) s, else on to the end. Switching instants of different accessories are at least
    ``MIN_GAP_S`` apart, so that no two steps add up: every step stays below the stall limit (``step_limit``);
  - faults: n_runs healthy runs, then n_runs faulty ones with 1 or 2 faults (equally likely; the single fault's
    kind equally likely) at the paper's sizes, onsets U(2, 110) s (the paper's U(2, 115) cut so that the 10 s
    detection window of the report fits in every run).
Its runs come from a random stream of their own (``SeedSequence([seed, 0xE17E])``): held out from the paper's
validation/test and training runs.
"""

from __future__ import annotations

import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

ALTITUDE_M = (0.0, 2500.0)
AMBIENT_C = (-20.0, 40.0)
ACC_NM = (5.0, 25.0)
P_PRESENT = 2.0 / 3.0
P_KEY_ON = 0.25
P_STEP = 0.5
RAMP_S = (0.5, 5.0)
P_OFF = 0.6
ON_FOR_S = (3.0, 60.0)
MIN_GAP_S = 3.0  # s between switching instants of different accessories
LAST_ONSET_S = 110.0
# measured with step_limit() (noise-free, warm, step at 10 s): the largest step the idling engine takes without
# stalling, at the paper's ambient and at the envelope's worst corner (2,500 m, 40 degC); docs/plant.md
STEP_LIMIT_NM = 27.5
STEP_LIMIT_WORST_NM = 25.75
ACCESSORY_NAMES = ("A/C compressor", "power steering", "electrical load")


def _accessories(rng: np.random.Generator, dur: float) -> list[S.Accessory]:
    """The accessory slots of one run (a slot not present: an Accessory with on = inf)."""
    while True:
        accs, events = [], []
        for _ in range(S.N_ACC):
            if rng.random() >= P_PRESENT:
                accs.append(None)
                continue
            nm = rng.uniform(*ACC_NM)
            if rng.random() < P_KEY_ON:
                on, rise = 0.0, 0.0
            else:
                on = rng.uniform(P.T_KEEP_S, LAST_ONSET_S)
                rise = 0.0 if rng.random() < P_STEP else rng.uniform(*RAMP_S)
                events.append(on)
            off, fall = S.INF, 0.0
            if rng.random() < P_OFF:
                t_off = on + rise + rng.uniform(*ON_FOR_S)
                if t_off < dur - 1.0:
                    off = t_off
                    fall = 0.0 if rng.random() < P_STEP else min(rng.uniform(*RAMP_S), dur - off)
                    events.append(off)
            accs.append(S.Accessory(nm, on, rise, off, fall))
        ev = np.sort(np.array(events))
        if ev.size < 2 or np.diff(ev).min() >= MIN_GAP_S:
            return [a if a is not None else S.Accessory(0.0, S.INF) for a in accs]


def envelope_set(seed: int = 0, n_runs: int = 1000) -> S.Scenarios:
    """n_runs healthy runs then n_runs faulty runs over the envelope (module docstring); label 0 healthy, 1 faulty."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE17E]))
    n = 2 * n_runs
    tab = np.tile(S.blank_row(), (n, 1))
    tab[:, S.COL_SEED] = rng.integers(0, 2**53, size=n, dtype=np.int64).astype(np.float64)
    tab[:, S.COL_Z] = rng.uniform(0.0, 1.0, n)
    tab[:, S.COL_KV0] = rng.uniform(0.97, 1.03, n)
    alt = rng.uniform(*ALTITUDE_M, n)
    tab[:, S.COL_P_AMB] = S.pressure_at_altitude(alt)
    tab[:, S.COL_T_AMB] = rng.uniform(*AMBIENT_C, n) + 273.15
    for i in range(n):
        for k, a in enumerate(_accessories(rng, P.DURATION_S)):
            c = S.COL_ACC + S.ACC_W * k
            if a.on != S.INF:
                tab[i, c:c + S.ACC_W] = (a.on, a.rise, a.nm, a.off, a.fall)
    label = np.repeat(np.arange(2), n_runs)
    for i in range(n_runs, n):
        onsets = rng.uniform(P.T_KEEP_S, LAST_ONSET_S, 2)
        if rng.integers(0, 2) == 0:  # one fault
            col = S.COL_T_VALVE if rng.integers(0, 2) == 0 else S.COL_T_PRESS
            tab[i, col] = onsets[0]
        else:
            tab[i, S.COL_T_VALVE], tab[i, S.COL_T_PRESS] = onsets
    for row in tab:
        S.validate_row(row)
    return S.Scenarios(tab, name="envelope", seed=seed, label=label, meta={"altitude_m": alt, "n_healthy": n_runs})


def largest_step(row: np.ndarray) -> float:
    """The largest accessory step (rise or drop under 0.5 s) of a row, Nm (0 without one)."""
    big = 0.0
    for k in range(S.N_ACC):
        c = S.COL_ACC + S.ACC_W * k
        on, rise, nm, off, fall = row[c:c + S.ACC_W]
        if on == S.INF:
            continue
        if on > 0.0 and rise < 0.5:
            big = max(big, nm)
        if off != S.INF and fall < 0.5:
            big = max(big, nm)
    return big


def step_limit(altitude: float | None = None, ambient_c: float | None = None, cold: float = 0.0,
               rise_s: float = 0.0, t_on: float = 10.0, resolution_nm: float = 0.25,
               hi_nm: float = S.ACC_NM_MAX) -> float:  # fmt: skip
    """The largest accessory load (Nm, to resolution_nm) that the engine takes on at t_on as a step (or a ramp of
    rise_s) without stalling (the speed stays above 300 rpm), noise-free, by bisection on the simulated plant."""
    from idlemon.simbench import plant

    def stalls(nm: float) -> bool:
        row = S.from_args(cold=cold, noise=0.0, altitude=altitude, ambient_c=ambient_c, duration=t_on + 15.0,
                          accessories=[S.Accessory(nm, t_on, rise_s)]).table  # fmt: skip
        return bool(plant.simulate_batch(row).stalled[0])

    lo, hi = 0, int(round(hi_nm / resolution_nm))  # on the grid of resolution_nm: lo passes, hi stalls
    if not stalls(hi * resolution_nm):
        return hi * resolution_nm
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if stalls(mid * resolution_nm) else (mid, hi)
    return lo * resolution_nm


# --- report groups of `idlemon bench fdi --population envelope` ---
ALTITUDE_BINS = (0.0, 1000.0, 2000.0, 2500.0)  # m
STEP_BINS = (0.0, 10.0, 15.0, 20.0, 25.0)  # Nm, the largest accessory step of a run


def altitude_of(sc: S.Scenarios) -> np.ndarray:
    """Altitude (m) of each run, from its ambient pressure (the standard atmosphere inverted)."""
    return (1.0 - (sc.table[:, S.COL_P_AMB] / 101.325) ** (1.0 / 5.25588)) / 2.25577e-5


def _bins(values: np.ndarray, edges: tuple, unit: str, fmt: str = "g") -> list[tuple[str, np.ndarray]]:
    out = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        last = i == len(edges) - 2
        m = (values >= lo) & ((values <= hi + 1e-6) if last else (values < hi))
        out.append((f"{lo:{fmt}}-{hi:{fmt}} {unit}", m))
    return out


def by_ambient(sc: S.Scenarios, j: int) -> list[tuple[str, np.ndarray]]:
    """Runs with fault j by altitude and by ambient temperature (below 0, 0-20, above 20 degC)."""
    has = np.isfinite(sc.table[:, (S.COL_T_VALVE, S.COL_T_PRESS)[j]])
    groups = [(label, has & m) for label, m in _bins(altitude_of(sc), ALTITUDE_BINS, "m")]
    tc = sc.table[:, S.COL_T_AMB] - 273.15
    groups += [("< 0 degC", has & (tc < 0.0)), ("0-20 degC", has & (tc >= 0.0) & (tc < 20.0)),
               (">= 20 degC", has & (tc >= 20.0))]  # fmt: skip
    return groups


def healthy_groups(sc: S.Scenarios) -> list[tuple[str, np.ndarray]]:
    """All runs by their largest accessory step (step 0: ramps only, key-on loads or none) and by altitude."""
    steps = np.array([largest_step(r) for r in sc.table])
    out = [("no step", steps == 0.0)]
    out += [(f"step {label}", (steps > 0.0) & m) for label, m in _bins(steps, STEP_BINS, "Nm")]
    return out + _bins(altitude_of(sc), ALTITUDE_BINS, "m")
