"""Scenario files (TOML) for the simulator ECU: one scenario, or one per operation cycle.

Keys (all optional; the same as the ``idlemon ecu`` flags)::

    scenario = "fig3-faulty"        # a named scenario as the base; with it only the settings that apply on top
                                    # of a scenario may be given: seed, duration, noise, kv0, load_nm, the
                                    # two fault sizes and the ambient (scenarios.OVERRIDES)
    seed = 3                        # noise seed (integer)
    cold = 0.7                      # cold-start level z in [0, 1]; or `warm = true` for z = 0
    kv0 = 1.0                       # volumetric efficiency factor
    valve_fault_at = 20.0           # s after ignition on; omit for no fault
    pressure_fault_at = 80.0
    valve_fault_size = -0.11        # % opening, signed (default 0.219, the paper's; negative = less air)
    pressure_fault_size = 0.9       # kPa, signed (default 1.797, the paper's; negative = the sensor reads low)
    load_pulses = [[40, 60], [75, 90]]   # at most two [on, off] pairs, s
    load_nm = 10.0                  # torque of the load pulses
    duration = 120.0                # s of the operation cycle
    noise = 1.0                     # sensor noise scale (1 = the paper's SNRs)
    altitude = 2000.0               # ambient pressure from the standard atmosphere; or ambient_kpa = 79.5
    ambient_c = -10.0               # ambient temperature, degC (default 24.85 = the paper's 298 K)
    accessories = [{nm = 15, on = 30}, {nm = 8, on = 50, rise = 2, off = 80, fall = 0.5}]   # at most 3

    [[cycle]]                       # optional: one table per operation cycle; top-level keys are defaults
    valve_fault_at = 20.0
    [[cycle]]
    warm = true

Unknown keys and bad values raise ConfigError naming the key (and the cycle).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError

KEYS = {
    "scenario": str, "seed": int, "cold": float, "warm": bool, "kv0": float, "valve_fault_at": float,
    "pressure_fault_at": float, "load_pulses": list, "load_nm": float, "duration": float, "noise": float,
    "valve_fault_size": float, "pressure_fault_size": float,
    "ambient_kpa": float, "altitude": float, "ambient_c": float, "accessories": list,
}  # fmt: skip


def row_from_settings(settings: dict, where: str = "", notes: list | None = None) -> np.ndarray:
    """One validated scenario row from a dict of the keys above; notes for the user (a named scenario shortened
    by `duration` before one of its events) are appended to ``notes``."""
    pre = f"{where}." if where else ""
    for key, val in settings.items():
        if key not in KEYS:
            raise ConfigError(pre + key, f"unknown key (known: {', '.join(sorted(KEYS))})")
        want = KEYS[key]
        ok = isinstance(val, want) and not (want is int and isinstance(val, bool))
        if want is float:
            ok = isinstance(val, int | float) and not isinstance(val, bool)
        if not ok:
            raise ConfigError(pre + key, f"must be {want.__name__}, got {val!r}")
    seed = settings.get("seed", 0)
    if "scenario" in settings:
        extra = sorted(set(settings) - {"scenario", *S.OVERRIDES})
        if extra:
            raise ConfigError(pre + extra[0], "cannot be combined with a named scenario (only "
                              f"{', '.join(S.OVERRIDES)} can)")  # fmt: skip
        try:
            base = S.named(settings["scenario"], seed=seed).table[0]
            kw = {k: float(v) for k, v in settings.items() if k in S.OVERRIDES and k != "seed"}
            row, said = S.with_settings(base, **kw)
        except ConfigError as exc:
            raise ConfigError(pre + exc.field, str(exc).split(": ", 1)[-1]) from None
        if notes is not None:
            notes += [f"{pre}{n}" if pre else n for n in said]
        return row
    if "warm" in settings and "cold" in settings:
        raise ConfigError(pre + "warm", "give either warm or cold, not both")
    kw: dict = {"seed": seed}
    if settings.get("warm"):
        kw["cold"] = 0.0
    for key in ("cold", "kv0", "valve_fault_at", "pressure_fault_at", "load_nm", "duration", "noise",
                "valve_fault_size", "pressure_fault_size", "ambient_kpa", "altitude", "ambient_c"):  # fmt: skip
        if key in settings:
            kw[key] = float(settings[key])
    if "accessories" in settings:
        try:
            kw["accessories"] = S.accessories_from_toml(settings["accessories"])
        except ConfigError as exc:
            raise ConfigError(pre + exc.field, str(exc).split(": ", 1)[-1]) from None
    if "load_pulses" in settings:
        pulses = []
        for p in settings["load_pulses"]:
            if not (isinstance(p, list) and len(p) == 2 and all(isinstance(v, int | float) for v in p)):
                raise ConfigError(pre + "load_pulses", f"each pulse is [on, off] in s, got {p!r}")
            pulses.append((float(p[0]), float(p[1])))
        kw["load_pulses"] = pulses
    try:
        sc = S.from_args(**kw)
    except ConfigError as exc:
        raise ConfigError(pre + exc.field, str(exc).split(": ", 1)[-1]) from None
    return sc.table[0].copy()


def load(path: str | Path, notes: list | None = None) -> list[np.ndarray]:
    """The scenario rows of a TOML file: one per [[cycle]] table, or a single one.

    The keys are those above (``idlemon sim --scenario-file`` reads the same, one run only);
    every value is type-checked here, so a bad file gives a ConfigError naming the key."""
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise ConfigError("scenario-file", f"cannot read {str(path)!r}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("scenario-file", f"{str(path)!r} is not valid TOML: {exc}") from None
    cycles = doc.pop("cycle", None)
    if cycles is None:
        return [row_from_settings(doc, notes=notes)]
    if not (isinstance(cycles, list) and cycles and all(isinstance(c, dict) for c in cycles)):
        raise ConfigError("cycle", "must be a non-empty array of tables ([[cycle]])")
    rows = []
    for i, c in enumerate(cycles, start=1):
        # top-level keys are defaults; a cycle naming its own scenario keeps only the top-level seed
        merged = {k: v for k, v in doc.items() if k == "seed"} if "scenario" in c else dict(doc)
        if "warm" in c or "cold" in c:  # a cycle's own start temperature replaces the default one
            merged.pop("warm", None)
            merged.pop("cold", None)
        merged.update(c)
        rows.append(row_from_settings(merged, where=f"cycle[{i}]", notes=notes))
    return rows


def cycle_rows(rows: list[np.ndarray], n: int | None = None) -> list[np.ndarray]:
    """One validated row per operation cycle: ``n`` cycles (default: one per row) taking the rows in turn; cycle i
    (from 0) has the noise seed of its row + i, so no two cycles share their noise."""
    n = len(rows) if n is None else n
    if not 1 <= n <= 65535:
        raise ConfigError("cycles", f"must be in 1..65535, got {n}")
    out = []
    for i in range(n):
        row = np.array(rows[i % len(rows)], dtype=np.float64).copy()
        row[S.COL_SEED] = row[S.COL_SEED] + i
        S.validate_row(row)
        out.append(row)
    return out
