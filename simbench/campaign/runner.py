"""A campaign from start to report: parameters, the store, the engine, the figures (see docs/campaigns.md)."""

from __future__ import annotations

import math
import time
import tomllib
from pathlib import Path

from idlemon.simbench.campaign import engine, report, store, tasks

from idlemon.errors import ConfigError

KINDS = ("false-alarm", "sweep", "seeds")
DEFAULT_RUNS = {"false-alarm": 10_000, "sweep": 400, "seeds": 10}
DEFAULT_CHUNK = {"false-alarm": 500, "sweep": 200, "seeds": 100}
METHODS = tasks.K.METHODS
TOML_KEYS = {"runs", "seed", "chunk_runs", "cycles", "valve_sizes", "pressure_sizes", "population_runs", "methods",
             *(f"h_{m}_{f}" for m in METHODS for f in ("valve", "pressure"))}  # fmt: skip


def load_toml(path: str | Path) -> dict:
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError("config", f"{p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("config", f"{p} is not valid TOML: {exc}") from None
    unknown = set(doc) - TOML_KEYS
    if unknown:
        raise ConfigError(sorted(unknown)[0], f"unknown key in {p}; known: {', '.join(sorted(TOML_KEYS))}")
    return doc


def _int(name: str, v, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(name.replace("_", "-"), f"must be an integer >= {lo}, got {v!r}")
    return v


def _sizes(name: str, v, fault: str) -> list[float]:
    lim = 5.0 if fault == "valve" else 20.0
    if not isinstance(v, list | tuple) or not v:
        raise ConfigError(name.replace("_", "-"), "must be a non-empty list of sizes")
    out = []
    for s in v:
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or not 0 < abs(s) <= lim:
            raise ConfigError(name.replace("_", "-"), f"sizes must be nonzero numbers in [-{lim}, {lim}], got {s!r}")
        out.append(float(s))
    if len(set(out)) != len(out):
        raise ConfigError(name.replace("_", "-"), "sizes must be distinct")
    return sorted(out)


def _methods(v) -> list[str]:
    if isinstance(v, str):
        v = [x.strip() for x in v.split(",") if x.strip()]
    if not isinstance(v, list | tuple) or not v or not all(isinstance(m, str) for m in v):
        raise ConfigError("methods", f"must be a non-empty list of {', '.join(METHODS)}, got {v!r}")
    bad = [m for m in v if m not in METHODS]
    if bad:
        raise ConfigError("methods", f"unknown method {bad[0]!r}; known: {', '.join(METHODS)}")
    return [m for m in METHODS if m in v]  # the kernel's order, each once


def make_params(kind: str, opts: dict) -> dict:
    """The campaign's parameters (the manifest's "params"), validated; opts: flag/TOML values (None = default)."""
    if kind not in KINDS:
        raise ConfigError("kind", f"unknown campaign {kind!r}; known: {', '.join(KINDS)}")
    g = lambda k, d: d if opts.get(k) is None else opts[k]  # noqa: E731
    p = {"kind": kind, "runs": _int("runs", g("runs", DEFAULT_RUNS[kind]), 1), "seed": _int("seed", g("seed", 0), 0),
         "chunk_runs": _int("chunk_runs", g("chunk_runs", DEFAULT_CHUNK[kind]), 1),
         "methods": _methods(g("methods", list(METHODS)))}  # fmt: skip
    if kind == "false-alarm":
        p["cycles"] = _int("cycles", g("cycles", 2), 1)
        if p["chunk_runs"] % p["cycles"]:
            raise ConfigError("chunk-runs", f"must be a multiple of --cycles ({p['cycles']})")
        if p["runs"] % p["cycles"]:
            raise ConfigError("runs", f"must be a multiple of --cycles ({p['cycles']}): whole engines")
    if kind == "sweep":
        p["sizes"] = {f: _sizes(f"{f}_sizes", g(f"{f}_sizes", tasks.default_sizes(f)), f) for f in tasks.FAULTS}
    if kind == "seeds":
        p["population_runs"] = _int("population_runs", g("population_runs", 2000), 20)
        if p["population_runs"] % 2:
            raise ConfigError("population-runs", "must be even (validation and test halves)")
    if kind != "seeds":
        th = {}
        for m in METHODS:
            for f in tasks.FAULTS:
                v = opts.get(f"h_{m}_{f}")
                if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not v > 0):
                    raise ConfigError(f"h-{m}-{f}", f"must be a positive threshold, got {v!r}")
                th[f"{m}_{f}"] = None if v is None else float(v)
        p["thresholds"] = th
    return p


def run(params: dict, out: str | Path, scheduler: str | None = None, workers: int | None = None,
        resume: bool = False, progress: bool = True, warm: bool = False, on_chunk=None) -> dict:  # fmt: skip
    """Compute (what is missing of) a campaign and return its results document (also stored as results.json)."""
    workers = engine.default_workers() if workers is None else workers
    if workers < 1:
        raise ConfigError("workers", f"must be >= 1, got {workers}")
    chunks = tasks.plan(params)
    st = store.Store(out)
    man = st.open(params, chunks, resume)
    t0 = time.perf_counter()
    pending = st.missing(chunks)
    info = {"chunks_computed": 0, "runs_computed": 0}
    if pending:
        info = engine.execute(params, st, chunks, scheduler, workers, progress=progress, warm=warm,
                              on_chunk=on_chunk)  # fmt: skip
    cols = st.read(chunks)
    res = report.REPORTS[params["kind"]](cols, params)
    doc = {"kind": params["kind"], "params": params, "code": man["code"], "out": str(out), "results": res,
           "run": {**info, "wall_s": time.perf_counter() - t0, "recomputed": bool(pending)}}  # fmt: skip
    if info.get("seconds"):
        doc["run"]["runs_per_s"] = info["runs_computed"] / info["seconds"]
    st.write_results(doc)
    return doc
