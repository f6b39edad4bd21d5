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
# the engine's envelope beyond the paper (defaults: the paper's ambient, no accessory; see docs/plant.md)
COL_P_AMB = 15  # ambient pressure, kPa (the paper's 99.79)
COL_T_AMB = 16  # ambient temperature, K (the paper's 298)
N_ACC = 3  # accessory load slots (A/C compressor, power steering, electrical load, ...), each a trapezoid:
COL_ACC = 17  # slot i at COL_ACC + ACC_W * i: on s (inf = none), rise s, torque Nm, off s (inf = never), fall s
ACC_ON, ACC_RISE, ACC_NM, ACC_OFF, ACC_FALL = range(5)
ACC_W = 5
NCOL = COL_ACC + ACC_W * N_ACC
# A new column goes after the last one, with its name in COLUMN_NAMES, a default in blank_row that reproduces the
# paper's runs (so that every existing row, named scenario and data set stays bit-identical), a range check in
# validate_row, and, if the command line may set it on top of a scenario, an entry in OVERRIDES.

COLUMN_NAMES = (
    "seed", "z", "kv0", "t_valve", "t_press", "f_valve", "f_press",
    "on1", "off1", "on2", "off2", "load", "duration", "noise", "extra_load", "ambient_kpa", "ambient_k",
) + tuple(f"acc{i + 1}_{f}" for i in range(N_ACC) for f in ("on", "rise", "nm", "off", "fall"))  # fmt: skip
P_AMB_KPA = P.P0 / 1000.0  # the paper's ambient, the default of every row
ACC_NM_MAX = 100.0  # Nm, the largest accessory torque a row accepts (the engine stalls well below: docs/plant.md)
P_AMB_RANGE = (50.0, 110.0)  # kPa accepted (sea level is 101.325, 2,500 m 74.68, 5,500 m about 50)
T_AMB_RANGE = (233.15, 333.15)  # K accepted (-40 .. +60 degC)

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
    row[COL_P_AMB] = P_AMB_KPA
    row[COL_T_AMB] = P.T0
    for i in range(N_ACC):
        c = COL_ACC + ACC_W * i
        row[c + ACC_RISE] = row[c + ACC_NM] = row[c + ACC_FALL] = 0.0
    return row


def accessory_torque(row: np.ndarray, t: float) -> float:
    """The accessory slots' total load torque at time t, Nm (the plant kernel computes the same per sample)."""
    total = 0.0
    for i in range(N_ACC):
        c = COL_ACC + ACC_W * i
        if t >= row[c + ACC_ON]:
            total += row[c + ACC_NM] * _acc_level(t, row[c + ACC_ON], row[c + ACC_RISE], row[c + ACC_OFF],
                                                   row[c + ACC_FALL])  # fmt: skip
    return total


def _acc_level(t: float, on: float, rise: float, off: float, fall: float) -> float:
    lv = 1.0 if rise <= 0.0 or t >= on + rise else (t - on) / rise
    if t >= off:
        lv = min(lv, 0.0 if fall <= 0.0 or t >= off + fall else 1.0 - (t - off) / fall)
    return lv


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
    for col, (lo, hi), unit in ((COL_P_AMB, P_AMB_RANGE, "kPa"), (COL_T_AMB, T_AMB_RANGE, "K")):
        if not lo <= row[col] <= hi:
            raise ConfigError(COLUMN_NAMES[col], f"must be in [{lo}, {hi}] {unit}, got {row[col]}")
    for i in range(N_ACC):
        c = COL_ACC + ACC_W * i
        name = COLUMN_NAMES[c][:-3]
        on, rise, nm, off, fall = row[c:c + ACC_W]
        if on == INF:
            continue
        if not 0.0 <= on < dur:
            raise ConfigError(name + "_on", f"accessory start {on} s is outside the run [0, {dur}) s")
        if not 0.0 <= nm <= ACC_NM_MAX:
            raise ConfigError(name + "_nm", f"accessory torque must be in [0, {ACC_NM_MAX}] Nm, got {nm}")
        for f, v in (("_rise", rise), ("_fall", fall)):
            if not (math.isfinite(v) and 0.0 <= v <= dur):
                raise ConfigError(name + f, f"ramp time must be in [0, {dur}] s, got {v}")
        if not off > on:
            raise ConfigError(name + "_off", f"accessory end {off} s must come after its start {on} s")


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
    ambient_kpa: float | None = None,
    altitude: float | None = None,
    ambient_c: float | None = None,
    accessories: list[Accessory] | tuple = (),
) -> Scenarios:
    """One run from explicit settings (command line, scenario files), validated.

    The fault sizes are signed: a positive valve fault opens the valve by that many % more than commanded (more
    air), a negative one less; a positive pressure fault makes the MAP sensor read high (kPa), a negative one low.
    Ambient pressure: ``ambient_kpa`` or ``altitude`` (m, the standard atmosphere, ``pressure_at_altitude``), not
    both; default the paper's 99.79 kPa. ``ambient_c`` in degC (default 24.85, the paper's 298 K). At most
    ``N_ACC`` accessories.
    """
    row = blank_row(seed)
    set_ambient(row, ambient_kpa, altitude, ambient_c)
    if len(accessories) > N_ACC:
        raise ConfigError("accessories", f"at most {N_ACC} accessories, got {len(accessories)}")
    for i, a in enumerate(accessories):
        a = a if isinstance(a, Accessory) else Accessory(*a)
        row[COL_ACC + ACC_W * i:COL_ACC + ACC_W * (i + 1)] = (a.on, a.rise, a.nm, a.off, a.fall)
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
        if exc.field.startswith("acc") and exc.field[3:4].isdigit():  # acc2_nm -> accessories[2].nm
            alias = f"accessories[{exc.field[3]}].{exc.field.split('_', 1)[1]}"
        raise ConfigError(alias, str(exc).split(": ", 1)[1]) from None
    return Scenarios(row[None, :].copy(), name="custom", seed=seed)


_ARG_NAMES = {
    "z": "cold", "t_valve": "valve_fault_at", "t_press": "pressure_fault_at", "on1": "load_pulses",
    "off1": "load_pulses", "on2": "load_pulses", "off2": "load_pulses", "load": "load_nm",
    "f_valve": "valve_fault_size", "f_press": "pressure_fault_size",
    "ambient_kpa": "ambient_kpa", "ambient_k": "ambient_c",
}  # fmt: skip

def set_ambient(row: np.ndarray, ambient_kpa: float | None, altitude: float | None, ambient_c: float | None) -> None:
    """Write the ambient columns of row from the settings as the user gives them (None = keep the row's)."""
    if ambient_kpa is not None and altitude is not None:
        raise ConfigError("altitude", "give either ambient_kpa or altitude, not both")
    if altitude is not None:
        if not (math.isfinite(altitude) and ALTITUDE_RANGE[0] <= altitude <= ALTITUDE_RANGE[1]):
            raise ConfigError("altitude", f"must be in [{ALTITUDE_RANGE[0]:g}, {ALTITUDE_RANGE[1]:g}] m, "
                                          f"got {altitude}")  # fmt: skip
        row[COL_P_AMB] = pressure_at_altitude(altitude)
    if ambient_kpa is not None:
        row[COL_P_AMB] = ambient_kpa
    if ambient_c is not None:
        lo, hi = T_AMB_RANGE[0] - 273.15, T_AMB_RANGE[1] - 273.15
        if not (math.isfinite(ambient_c) and lo <= ambient_c <= hi):
            raise ConfigError("ambient_c", f"must be in [{lo:g}, {hi:g}] degC, got {ambient_c}")
        row[COL_T_AMB] = ambient_c + 273.15


ALTITUDE_RANGE = (-500.0, 5000.0)  # m accepted by from_args (the envelope population spans 0 .. 2,500 m)


def pressure_at_altitude(h_m: float) -> float:
    """Ambient pressure at altitude h (m), kPa: the standard atmosphere's troposphere (ISO 2533),
    p = 101.325 (1 - 2.25577e-5 h)^5.25588 (sea level 101.325 kPa, 1,000 m 89.87, 2,000 m 79.50, 2,500 m 74.68)."""
    return 101.325 * (1.0 - 2.25577e-5 * h_m) ** 5.25588


@dataclass(frozen=True)
class Accessory:
    """One accessory load: 0 until `on`, a linear rise over `rise` s to `nm`, held, and from `off` a linear fall
    over `fall` s to 0 (rise/fall 0: a step / a drop; on 0: present from key-on, the run starts carrying it)."""

    nm: float
    on: float
    rise: float = 0.0
    off: float = INF
    fall: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Accessory:
        """``NM@ON[+RISE][:OFF[+FALL]]``: ``15@30`` a 15 Nm step at 30 s, ``15@30+2:60+0.5`` a 2 s ramp on at
        30 s and a 0.5 s ramp off at 60 s, ``20@0:45`` on from key-on and dropped at 45 s."""
        try:
            nm, rest = text.split("@")
            on_part, _, off_part = rest.partition(":")
            on, _, rise = on_part.partition("+")
            off, _, fall = off_part.partition("+")
            return cls(float(nm), float(on), float(rise or 0.0), float(off) if off else INF, float(fall or 0.0))
        except ValueError:
            raise ValueError(f"accessory must be NM@ON[+RISE][:OFF[+FALL]] (Nm, s), got {text!r}") from None


# Settings that may be applied on top of any scenario row (a named scenario, a file, a cycle): argument name ->
# column. Everything else (start temperature, fault onsets, load pulses, accessories) defines the scenario and is
# not overridden. The ambient ones are converted (set_ambient): altitude m, ambient_c degC.
OVERRIDES = {
    "seed": COL_SEED, "duration": COL_DURATION, "noise": COL_NOISE, "kv0": COL_KV0, "load_nm": COL_LOAD,
    "valve_fault_size": COL_F_VALVE, "pressure_fault_size": COL_F_PRESS,
    "ambient_kpa": COL_P_AMB, "altitude": COL_P_AMB, "ambient_c": COL_T_AMB,
}  # fmt: skip
_AMBIENT = ("ambient_kpa", "altitude", "ambient_c")


def with_settings(row: np.ndarray, **settings) -> tuple[np.ndarray, list[str]]:
    """A copy of ``row`` with the given OVERRIDES settings applied (None = keep the row's), validated, and notes
    for the user. A shorter duration ends the run early: a fault onset or load pulse at or after the new end does
    not happen in the run (its column becomes inf) and a note says so; a pulse running past the end is cut."""
    out = np.array(row, dtype=np.float64).reshape(NCOL).copy()
    notes: list[str] = []
    for name, value in settings.items():
        if name not in OVERRIDES:
            raise ConfigError(name, f"cannot be applied on top of a scenario (can: {', '.join(OVERRIDES)})")
        if value is not None and name not in _AMBIENT:
            out[OVERRIDES[name]] = value
    set_ambient(out, *(settings.get(k) for k in _AMBIENT))
    dur = out[COL_DURATION]
    if settings.get("duration") is not None and math.isfinite(dur):
        for col, what in ((COL_T_VALVE, "the valve fault"), (COL_T_PRESS, "the pressure fault"),
                          (COL_ON1, "load pulse 1"), (COL_ON2, "load pulse 2")):  # fmt: skip
            if out[col] != INF and out[col] >= dur:
                notes.append(f"the run ends at {dur:g} s, before {what} at {out[col]:g} s: it does not happen")
                out[col] = INF
                if col in (COL_ON1, COL_ON2):
                    out[col + 1] = INF
        for i in range(N_ACC):
            c = COL_ACC + ACC_W * i
            if out[c + ACC_ON] != INF and out[c + ACC_ON] >= dur:
                notes.append(f"the run ends at {dur:g} s, before accessory {i + 1} at {out[c + ACC_ON]:g} s: it "
                             "does not happen")  # fmt: skip
                out[c + ACC_ON] = out[c + ACC_OFF] = INF
            elif out[c + ACC_RISE] > dur or out[c + ACC_FALL] > dur:
                out[c + ACC_RISE] = min(out[c + ACC_RISE], dur)
                out[c + ACC_FALL] = min(out[c + ACC_FALL], dur)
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


def _ac_on(seed: int) -> Scenarios:
    sc = from_args(seed=seed, cold=0.0, accessories=[Accessory(15.0, 30.0, off=90.0)])
    sc.name = "ac-on"
    return sc


def _accessories(seed: int) -> Scenarios:
    sc = from_args(seed=seed, cold=0.5, accessories=[
        Accessory(15.0, 20.0, off=80.0),  # A/C compressor clutch: a step on, a drop off
        Accessory(10.0, 40.0, rise=1.0, off=50.0, fall=1.0),  # power steering to full lock and back
        Accessory(8.0, 0.0, off=60.0),  # electrical load (rear defroster) from key-on, switched off
    ])  # fmt: skip
    sc.name = "accessories"
    return sc


def _altitude(seed: int) -> Scenarios:
    sc = from_args(seed=seed, cold=1.0, altitude=2000.0, ambient_c=5.0, accessories=[Accessory(15.0, 40.0, off=70.0)])
    sc.name = "altitude-2000"
    return sc


NAMED = {
    "fig3-healthy": lambda seed: _fig3(False, seed),
    "fig3-faulty": lambda seed: _fig3(True, seed),
    "load-step": _warm_step,
    "ac-on": _ac_on,
    "accessories": _accessories,
    "altitude-2000": _altitude,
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


_ACC_KEYS = ("nm", "on", "rise", "off", "fall")


def accessories_from_toml(value, field: str = "accessories") -> list[Accessory]:
    """``accessories = [{nm = 15, on = 30, rise = 2, off = 60, fall = 0.5}, ...]`` (nm and on required) or the
    command line's strings (``["15@30+2:60+0.5"]``); ConfigError naming ``accessories[i].key``."""
    if not isinstance(value, list):
        raise ConfigError(field, f"must be a list of accessories, got {value!r}")
    out = []
    for i, a in enumerate(value, start=1):
        name = f"{field}[{i}]"
        if isinstance(a, str):
            try:
                out.append(Accessory.parse(a))
            except ValueError as exc:
                raise ConfigError(name, str(exc)) from None
            continue
        if not isinstance(a, dict):
            raise ConfigError(name, f"must be a table {{nm = .., on = .., rise, off, fall}} or a string, got {a!r}")
        for key, v in a.items():
            if key not in _ACC_KEYS:
                raise ConfigError(f"{name}.{key}", f"unknown key (known: {', '.join(_ACC_KEYS)})")
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise ConfigError(f"{name}.{key}", f"must be a number, got {v!r}")
        for key in ("nm", "on"):
            if key not in a:
                raise ConfigError(f"{name}.{key}", "is required")
        out.append(Accessory(**{k: float(v) for k, v in a.items()}))
    return out


def from_toml(path) -> Scenarios:
    """One run from a TOML file (the keys of simbench/scenario_file.py); a file with several [[cycle]] tables is
    refused (one run is asked for)."""
    from pathlib import Path

    from idlemon.simbench import scenario_file

    rows = scenario_file.load(path)
    if len(rows) != 1:
        raise ConfigError("scenario-file", f"{path} has {len(rows)} [[cycle]] tables; this command runs one")
    return Scenarios(rows[0][None, :].copy(), name=Path(path).stem, seed=int(rows[0][COL_SEED]))
