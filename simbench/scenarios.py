"""Scenarios: one float64 row per run, and the generators of the paper's data sets.

A row says everything that makes a run: its noise seed, the cold-start level, the volumetric-efficiency
offset, each fault's onset (``inf`` = never), the load pulses and the duration. The batch kernel takes a table of
rows, so a data set is just an array and a run is reproducible from its row alone.

Distributions (the paper gives the ranges in words only; these are our choices, documented in docs/plant.md):

validation/test set (paper 2.2), per run
  - cold start level z ~ U(0, 1) (extra friction 0.30 z T_fw at t = 0, linear to 0 at 60 s; z = 0 is warm)
  - volumetric efficiency offset kv0 ~ U(0.97, 1.03)
  - 1 or 2 load pulses of 10 Nm (equally likely), each lasting U(3, 20) s, starting U(2, 120 - duration) s,
    redrawn until two pulses do not overlap
  - 0, 1 or 2 faults (equally likely); which single fault and the order of two are equally likely; onsets
    U(2, 115) s so that at least 5 s remain after every onset
  - rows [0, n/2) are the validation (tuning) half, [n/2, n) the test half
training set (paper 2.2): 4 classes (healthy, valve, pressure, both) x n_per_class runs, the faults present from
  2 s, and half of each class with a constant 10 Nm load from 2 s to the end; z and kv0 as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from idlemon.simbench import params as P

from idlemon.errors import ConfigError

# Columns of a scenario row
COL_SEED = 0  # noise seed (an integer < 2**53)
COL_Z = 1  # cold-start level 0..1
COL_KV0 = 2  # volumetric efficiency factor
COL_T_VALVE = 3  # valve actuator fault onset, s (inf = none)
COL_T_PRESS = 4  # pressure sensor fault onset, s (inf = none)
COL_F_VALVE = 5  # valve fault size, % opening
COL_F_PRESS = 6  # pressure fault size, kPa
COL_ON1 = 7  # load pulse 1 on, s (inf = none)
COL_OFF1 = 8  # load pulse 1 off, s
COL_ON2 = 9
COL_OFF2 = 10
COL_LOAD = 11  # pulse load torque, Nm
COL_DURATION = 12  # run length, s
COL_NOISE = 13  # sensor noise scale (1 = the paper's SNRs, 0 = noise-free)
COL_EXTRA_LOAD = 14  # constant extra load torque, Nm (runtime injection by the simulator ECU)
NCOL = 15
# A new column goes after the last one, with its name in COLUMN_NAMES, a default in blank_row that reproduces the
# paper's runs (so that every existing row, named scenario and data set stays bit-identical), a range check in
# validate_row, and, if the command line may set it on top of a scenario, an entry in OVERRIDES.

COLUMN_NAMES = (
    "seed", "z", "kv0", "t_valve", "t_press", "f_valve", "f_press",
    "on1", "off1", "on2", "off2", "load", "duration", "noise", "extra_load",
)  # fmt: skip

INF = math.inf
CLASS_NAMES = ("healthy", "valve", "pressure", "both")


@dataclass
class Scenarios:
    """A table of scenario rows, with labels where the set has classes."""

    table: np.ndarray
    name: str = ""
    seed: int | None = None
    label: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return self.table.shape[0]

    def __getitem__(self, idx) -> Scenarios:
        idx = slice(idx, idx + 1) if isinstance(idx, int) else idx
        lab = None if self.label is None else self.label[idx]
        return Scenarios(self.table[idx], self.name, self.seed, lab, dict(self.meta))

    @property
    def onset_valve(self) -> np.ndarray:
        return _nan_if_inf(self.table[:, COL_T_VALVE])

    @property
    def onset_press(self) -> np.ndarray:
        return _nan_if_inf(self.table[:, COL_T_PRESS])


def _nan_if_inf(a: np.ndarray) -> np.ndarray:
    out = a.astype(np.float64).copy()
    out[~np.isfinite(out)] = np.nan
    return out


def blank_row(seed: int = 0) -> np.ndarray:
    """A warm, healthy, load-free, noisy run of the default duration."""
    row = np.full(NCOL, INF)
    row[COL_SEED] = seed
    row[COL_Z] = 0.0
    row[COL_KV0] = 1.0
    row[COL_F_VALVE] = P.F_VALVE
    row[COL_F_PRESS] = P.F_PRESS
    row[COL_LOAD] = P.LOAD_NM
    row[COL_DURATION] = P.DURATION_S
    row[COL_NOISE] = 1.0
    row[COL_EXTRA_LOAD] = 0.0
    return row


def validate_row(row: np.ndarray) -> None:
    """Raise ConfigError naming the first bad field of a scenario row."""
    if row.shape != (NCOL,):
        raise ConfigError("scenario", f"a row has {NCOL} columns, got shape {row.shape}")
    for i, name in enumerate(COLUMN_NAMES):
        v = row[i]
        if math.isnan(v):
            raise ConfigError(name, "is NaN")
    dur = row[COL_DURATION]
    if not (math.isfinite(dur) and dur > 0):
        raise ConfigError("duration", f"must be a positive number of seconds, got {dur}")
    if dur < P.T_KEEP_S + P.TS:
        raise ConfigError("duration", f"must exceed the {P.T_KEEP_S} s settling time, got {dur}")
    seed = row[COL_SEED]
    if not (0 <= seed < 2**53 and seed == int(seed)):
        raise ConfigError("seed", f"must be an integer in [0, 2**53), got {seed}")
    if not 0.0 <= row[COL_Z] <= 1.0:
        raise ConfigError("z", f"cold-start level must be in [0, 1], got {row[COL_Z]}")
    if not 0.5 <= row[COL_KV0] <= 1.5:
        raise ConfigError("kv0", f"must be in [0.5, 1.5], got {row[COL_KV0]}")
    for col in (COL_T_VALVE, COL_T_PRESS):
        t = row[col]
        if t != INF and not (0.0 <= t < dur):
            raise ConfigError(COLUMN_NAMES[col], f"onset {t} s is outside the run [0, {dur}) s")
    for on, off in ((COL_ON1, COL_OFF1), (COL_ON2, COL_OFF2)):
        if row[on] != INF:
            if not 0.0 <= row[on] < dur:
                raise ConfigError(COLUMN_NAMES[on], f"load pulse start {row[on]} s is outside the run [0, {dur}) s")
            if not row[off] > row[on]:
                raise ConfigError(COLUMN_NAMES[off], f"load pulse end {row[off]} s must come after its start")
    for col, lo, hi in ((COL_F_VALVE, -5.0, 5.0), (COL_F_PRESS, -20.0, 20.0), (COL_LOAD, -30.0, 30.0),
                        (COL_EXTRA_LOAD, -30.0, 30.0), (COL_NOISE, 0.0, 10.0)):  # fmt: skip
        if not lo <= row[col] <= hi:
            raise ConfigError(COLUMN_NAMES[col], f"must be in [{lo}, {hi}], got {row[col]}")


def from_args(
    *,
    seed: int = 0,
    cold: float = 1.0,
    kv0: float = 1.0,
    valve_fault_at: float | None = None,
    pressure_fault_at: float | None = None,
    load_pulses: list[tuple[float, float]] | tuple = (),
    duration: float = P.DURATION_S,
    noise: float = 1.0,
    load_nm: float = P.LOAD_NM,
    valve_fault_size: float = P.F_VALVE,
    pressure_fault_size: float = P.F_PRESS,
) -> Scenarios:
    """One run from explicit settings (command line, scenario files), validated.

    The fault sizes are signed: a positive valve fault opens the valve by that many % more than commanded (more
    air), a negative one less; a positive pressure fault makes the MAP sensor read high (kPa), a negative one low.
    """
    row = blank_row(seed)
    row[COL_Z] = cold
    row[COL_KV0] = kv0
    row[COL_DURATION] = duration
    row[COL_NOISE] = noise
    row[COL_LOAD] = load_nm
    row[COL_F_VALVE] = valve_fault_size
    row[COL_F_PRESS] = pressure_fault_size
    if valve_fault_at is not None:
        row[COL_T_VALVE] = valve_fault_at
    if pressure_fault_at is not None:
        row[COL_T_PRESS] = pressure_fault_at
    if len(load_pulses) > 2:
        raise ConfigError("load_pulses", f"at most 2 load pulses, got {len(load_pulses)}")
    for (on, off), (c_on, c_off) in zip(load_pulses, ((COL_ON1, COL_OFF1), (COL_ON2, COL_OFF2)), strict=False):
        row[c_on], row[c_off] = on, off
    try:
        validate_row(row)
    except ConfigError as exc:  # name the field as the caller spelled it
        alias = _ARG_NAMES.get(exc.field, exc.field)
        raise ConfigError(alias, str(exc).split(": ", 1)[1]) from None
    return Scenarios(row[None, :].copy(), name="custom", seed=seed)


_ARG_NAMES = {
    "z": "cold", "t_valve": "valve_fault_at", "t_press": "pressure_fault_at", "on1": "load_pulses",
    "off1": "load_pulses", "on2": "load_pulses", "off2": "load_pulses", "load": "load_nm",
    "f_valve": "valve_fault_size", "f_press": "pressure_fault_size",
}  # fmt: skip

# Settings that may be applied on top of any scenario row (a named scenario, a file, a cycle): argument name ->
# column. Everything else (start temperature, fault onsets, load pulses) defines the scenario and is not
# overridden.
OVERRIDES = {
    "seed": COL_SEED, "duration": COL_DURATION, "noise": COL_NOISE, "kv0": COL_KV0, "load_nm": COL_LOAD,
    "valve_fault_size": COL_F_VALVE, "pressure_fault_size": COL_F_PRESS,
}  # fmt: skip


def with_settings(row: np.ndarray, **settings) -> tuple[np.ndarray, list[str]]:
    """A copy of ``row`` with the given OVERRIDES settings applied (None = keep the row's), validated, and notes
    for the user. A shorter duration ends the run early: a fault onset or load pulse at or after the new end does
    not happen in the run (its column becomes inf) and a note says so; a pulse running past the end is cut."""
    out = np.array(row, dtype=np.float64).reshape(NCOL).copy()
    notes: list[str] = []
    for name, value in settings.items():
        if name not in OVERRIDES:
            raise ConfigError(name, f"cannot be applied on top of a scenario (can: {', '.join(OVERRIDES)})")
        if value is not None:
            out[OVERRIDES[name]] = value
    dur = out[COL_DURATION]
    if settings.get("duration") is not None and math.isfinite(dur):
        for col, what in ((COL_T_VALVE, "the valve fault"), (COL_T_PRESS, "the pressure fault"),
                          (COL_ON1, "load pulse 1"), (COL_ON2, "load pulse 2")):  # fmt: skip
            if out[col] != INF and out[col] >= dur:
                notes.append(f"the run ends at {dur:g} s, before {what} at {out[col]:g} s: it does not happen")
                out[col] = INF
                if col in (COL_ON1, COL_ON2):
                    out[col + 1] = INF
    try:
        validate_row(out)
    except ConfigError as exc:
        alias = _ARG_NAMES.get(exc.field, exc.field)
        raise ConfigError(alias, str(exc).split(": ", 1)[1]) from None
    return out, notes


def _fig3(faulty: bool, seed: int) -> Scenarios:
    sc = from_args(
        seed=seed, cold=1.0, load_pulses=[(40.0, 60.0), (75.0, 90.0)],
        valve_fault_at=20.0 if faulty else None, pressure_fault_at=80.0 if faulty else None,
    )  # fmt: skip
    sc.name = "fig3-faulty" if faulty else "fig3-healthy"
    return sc


def _warm_step(seed: int) -> Scenarios:
    sc = from_args(seed=seed, cold=0.0, load_pulses=[(10.0, 30.0)], duration=40.0)
    sc.name = "load-step"
    return sc


NAMED = {
    "fig3-healthy": lambda seed: _fig3(False, seed),
    "fig3-faulty": lambda seed: _fig3(True, seed),
    "load-step": _warm_step,
}


def named(name: str, seed: int = 0) -> Scenarios:
    """A scenario for people: the paper's Figure 3 cases and a few others."""
    if name not in NAMED:
        raise ConfigError("scenario", f"unknown scenario {name!r}; known: {', '.join(sorted(NAMED))}")
    return NAMED[name](seed)


def _run_seeds(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.integers(0, 2**53, size=n, dtype=np.int64).astype(np.float64)


def validation_test_set(seed: int = 0, n_runs: int = 2000) -> Scenarios:
    """The paper's 2000 validation/test runs (first half validation, second half test), from one seed."""
    if n_runs < 2 or n_runs % 2:
        raise ConfigError("n_runs", f"must be an even number >= 2, got {n_runs}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x1D1E]))
    tab = paper_runs(rng, n_runs)
    return Scenarios(tab, name="validation-test", seed=seed, meta={"n_validation": n_runs // 2})


def paper_runs(rng: np.random.Generator, n_runs: int, last_onset_s: float = P.DURATION_S - 5.0) -> np.ndarray:
    """n_runs rows of the paper's validation/test distribution (module docstring) drawn from rng, the fault onsets
    in U(T_KEEP_S, last_onset_s); the fault sizes are the paper's."""
    tab = np.tile(blank_row(), (n_runs, 1))
    tab[:, COL_SEED] = _run_seeds(rng, n_runs)
    tab[:, COL_Z] = rng.uniform(0.0, 1.0, n_runs)
    tab[:, COL_KV0] = rng.uniform(0.97, 1.03, n_runs)
    for i in range(n_runs):
        n_pulses = 1 + rng.integers(0, 2)
        while True:
            d = rng.uniform(3.0, 20.0, n_pulses)
            on = rng.uniform(P.T_KEEP_S, P.DURATION_S - d)
            off = on + d
            if n_pulses == 1 or off[0] < on[1] or off[1] < on[0]:
                break
        order = np.argsort(on)
        tab[i, COL_ON1], tab[i, COL_OFF1] = on[order[0]], off[order[0]]
        if n_pulses == 2:
            tab[i, COL_ON2], tab[i, COL_OFF2] = on[order[1]], off[order[1]]
        n_faults = rng.integers(0, 3)
        onsets = rng.uniform(P.T_KEEP_S, last_onset_s, 2)
        if n_faults == 1:
            col = COL_T_VALVE if rng.integers(0, 2) == 0 else COL_T_PRESS
            tab[i, col] = onsets[0]
        elif n_faults == 2:
            tab[i, COL_T_VALVE], tab[i, COL_T_PRESS] = onsets
    return tab


def training_set(seed: int = 0, n_per_class: int = 800) -> Scenarios:
    """The paper's training set: 4 classes x n_per_class, half of each with a constant 10 Nm load."""
    if n_per_class < 2 or n_per_class % 2:
        raise ConfigError("n_per_class", f"must be an even number >= 2, got {n_per_class}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7A1]))
    n = 4 * n_per_class
    tab = np.tile(blank_row(), (n, 1))
    tab[:, COL_SEED] = _run_seeds(rng, n)
    tab[:, COL_Z] = rng.uniform(0.0, 1.0, n)
    tab[:, COL_KV0] = rng.uniform(0.97, 1.03, n)
    label = np.repeat(np.arange(4), n_per_class)
    tab[(label == 1) | (label == 3), COL_T_VALVE] = P.T_KEEP_S
    tab[(label == 2) | (label == 3), COL_T_PRESS] = P.T_KEEP_S
    loaded = np.tile(np.arange(n_per_class) % 2 == 1, 4)
    tab[loaded, COL_ON1] = P.T_KEEP_S
    tab[loaded, COL_OFF1] = INF
    return Scenarios(tab, name="training", seed=seed, label=label, meta={"loaded": loaded})


def from_toml(path) -> Scenarios:
    """One run from a TOML file (the keys of simbench/scenario_file.py); a file with several [[cycle]] tables is
    refused (one run is asked for)."""
    from pathlib import Path

    from idlemon.simbench import scenario_file

    rows = scenario_file.load(path)
    if len(rows) != 1:
        raise ConfigError("scenario-file", f"{path} has {len(rows)} [[cycle]] tables; this command runs one")
    return Scenarios(rows[0][None, :].copy(), name=Path(path).stem, seed=int(rows[0][COL_SEED]))
