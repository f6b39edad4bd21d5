"""Campaign engine figures, side by side in one run: Dask overhead against in-process, 1 against 2 workers, peak
memory per worker, and how busy the machine was meanwhile.

Each round measures the four configurations (in-process with 1 and 2 threads, LocalCluster with 1 and 2 workers)
on the same false-alarm campaign, in a fresh directory, workers warmed first (kernels loaded); the order is
reversed every other round, so a load that drifts over a round weighs on both sides of each ratio alike. The
ratios are taken within a round and their median over the rounds is the figure. Beside each measurement: the CPU
time that other processes took on this machine meanwhile (from /proc/stat, in cores), which says how far a
wall-clock ratio can be trusted.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time

from idlemon.simbench.campaign import runner

CONFIGS = (("none", 1), ("none", 2), ("local", 1), ("local", 2))


def add_arguments(p) -> None:
    p.add_argument("--runs", type=int, default=2400, help="false-alarm runs per configuration (default 2400)")
    p.add_argument("--chunk-runs", type=int, default=100,
                   help="runs per chunk (default 100: 12 chunks per worker, so the last chunk's tail is short)")
    p.add_argument("--rounds", type=int, default=3, help="rounds over the four configurations (default 3)")
    p.add_argument("--methods", default=None, metavar="M,M,..",
                   help="detectors in the kernel (default: the campaign's, all three)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def _busy_core_s() -> float | None:
    """Core-seconds the whole machine has been busy (all processes), from /proc/stat; None elsewhere."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = v[3] + (v[4] if len(v) > 4 else 0)
    return (sum(v[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def measure(params: dict, scheduler: str, workers: int) -> dict:
    """One campaign in a fresh directory, workers warmed first: its figures."""
    with tempfile.TemporaryDirectory(prefix="idlemon-campaign-bench-") as d:
        t = time.perf_counter()
        b0 = _busy_core_s()
        load0 = os.getloadavg()[0]
        doc = runner.run(params, d, scheduler=None if scheduler == "local" else scheduler, workers=workers,
                         progress=False, warm=True)  # fmt: skip
        b1 = _busy_core_s()
        wall = time.perf_counter() - t
    r = doc["run"]
    runs = r["runs_computed"]
    out = {"scheduler": scheduler, "workers": workers, "runs": runs, "compute_s": r["seconds"],
           "runs_per_s": runs / r["seconds"], "wall_s": wall, "warm_s": r["warm_s"], "cpu_s": r["cpu_s"],
           "runs_per_cpu_s": runs / r["cpu_s"], "task_cpu_s": r["task_cpu_s"],
           "runs_per_task_cpu_s": runs / r["task_cpu_s"],
           "engine_cpu_pct": 100.0 * (r["cpu_s"] - r["task_cpu_s"]) / r["cpu_s"],
           "peak_rss_mb": r["peak_rss_mb"], "load_avg_1min": [load0, os.getloadavg()[0]]}  # fmt: skip
    if b0 is not None and b1 is not None:
        # the machine's busy core-seconds over the whole measurement less this campaign's own (compute only:
        # cluster start-up and warm-up are outside cpu_s, so this is an upper bound of the others' share)
        out["others_cores"] = max(0.0, (b1 - b0 - r["cpu_s"]) / wall)
    return out


def _ratios(rd: dict) -> dict:
    rate = {k: v["runs_per_s"] for k, v in rd.items()}
    cpu = {k: v["runs_per_cpu_s"] for k, v in rd.items()}
    return {"dask_overhead_pct": 100.0 * rate["localx2"] / rate["nonex2"],
            "dask_overhead_1_pct": 100.0 * rate["localx1"] / rate["nonex1"],
            "scaling_workers": rate["localx2"] / rate["localx1"],
            "scaling_threads": rate["nonex2"] / rate["nonex1"],
            # what the CPU time says the wall-clock ratios would be on free cores: with 2 workers on 2 cores every
            # CPU-second counts (runs per CPU-second x 2 cores); with 1 worker the chunks' own CPU sets the pace
            # (client and scheduler on the other core). It leaves out what two busy cores cost each other.
            "cpu_dask_overhead_pct": 100.0 * cpu["localx2"] / cpu["nonex2"],
            "cpu_scaling_workers": 2.0 * cpu["localx2"] / rd["localx1"]["runs_per_task_cpu_s"]}  # fmt: skip


def run(args) -> int:
    from idlemon.errors import ConfigError

    for name, v, lo in (("runs", args.runs, 2), ("chunk-runs", args.chunk_runs, 2), ("rounds", args.rounds, 1)):
        if v < lo:
            raise ConfigError(name, f"must be >= {lo}, got {v}")
    opts = {"runs": args.runs, "chunk_runs": args.chunk_runs, "seed": 0}
    if args.methods is not None:
        opts["methods"] = args.methods
    params = runner.make_params("false-alarm", opts)
    t0 = time.perf_counter()
    rounds = []
    for i in range(args.rounds):
        order = CONFIGS if i % 2 == 0 else CONFIGS[::-1]
        rd = {f"{s}x{w}": measure(params, s, w) for s, w in order}
        rounds.append({k: rd[k] for k in (f"{s}x{w}" for s, w in CONFIGS)})
    per_round = [_ratios(rd) for rd in rounds]
    med = {k: statistics.median(r[k] for r in per_round) for k in per_round[0]}
    others = [m["others_cores"] for rd in rounds for m in rd.values() if "others_cores" in m]
    doc = {"runs": args.runs, "chunk_runs": args.chunk_runs, "methods": params["methods"], "rounds": rounds,
           "ratios_per_round": per_round, "median": med, "cores": len(os.sched_getaffinity(0)),
           "others_cores": {"min": min(others), "max": max(others)} if others else None,
           "peak_worker_rss_mb": max(max(m["peak_rss_mb"].values()) for rd in rounds for k, m in rd.items()
                                     if k.startswith("local")),
           "seconds": time.perf_counter() - t0}  # fmt: skip
    best_x2 = max(rd["localx2"]["runs_per_s"] for rd in rounds)
    doc["fa_100k_estimate_s"] = 100_000 / best_x2
    cpu_x2 = statistics.median(rd["localx2"]["runs_per_cpu_s"] for rd in rounds)
    doc["fa_100k_cpu_estimate_s"] = 100_000 / (2.0 * cpu_x2)
    if args.json:
        print(json.dumps(doc, indent=1))
        return 0
    print(_text(doc))
    return 0


def _name(m: dict) -> str:
    if m["scheduler"] == "none":
        return f"in-process, {m['workers']} thread{'s' if m['workers'] > 1 else ''}"
    return f"LocalCluster, {m['workers']} worker{'s' if m['workers'] > 1 else ''}"


def _text(doc: dict) -> str:
    lines = [f"false-alarm campaigns of {doc['runs']} runs ({doc['chunk_runs']} per chunk; methods "
             f"{','.join(doc['methods'])}), workers warmed first; {doc['cores']} cores; {len(doc['rounds'])} "
             "rounds, the order reversed every other round"]  # fmt: skip
    lines.append(f"{'round':>5} {'configuration':<24} {'runs/s':>8} {'runs/CPU-s':>11} {'runs/task CPU-s':>16} "
                 f"{'engine CPU %':>13} {'others, cores':>14} {'load':>10} {'peak RSS MB':>12}")  # fmt: skip
    for i, rd in enumerate(doc["rounds"]):
        for m in rd.values():
            rss = ", ".join(f"{v:.0f}" for v in m["peak_rss_mb"].values())
            oth = f"{m['others_cores']:.2f}" if "others_cores" in m else "-"
            load = f"{m['load_avg_1min'][0]:.1f}-{m['load_avg_1min'][1]:.1f}"
            lines.append(f"{i + 1:>5} {_name(m):<24} {m['runs_per_s']:>8.1f} {m['runs_per_cpu_s']:>11.1f} "
                         f"{m['runs_per_task_cpu_s']:>16.1f} {m['engine_cpu_pct']:>13.1f} {oth:>14} {load:>10} "
                         f"{rss:>12}")  # fmt: skip
    lines.append("per round: " + "; ".join(
        f"{i + 1}: overhead {r['dask_overhead_pct']:.1f} %, 2/1 workers {r['scaling_workers']:.2f}x, "
        f"2/1 threads {r['scaling_threads']:.2f}x" for i, r in enumerate(doc["ratios_per_round"])))  # fmt: skip
    med = doc["median"]
    lines.append(f"Dask overhead (median of the rounds): LocalCluster x2 at {med['dask_overhead_pct']:.1f} % of "
                 f"in-process x2 (target >= 90 %); x1 at {med['dask_overhead_1_pct']:.1f} % of in-process x1")
    lines.append(f"scaling (median of the rounds): 2 workers = {med['scaling_workers']:.2f} x 1 worker (target "
                 f">= 1.8); in-process 2 threads = {med['scaling_threads']:.2f} x 1 thread")  # fmt: skip
    lines.append(f"peak memory per worker: {doc['peak_worker_rss_mb']:.0f} MB (target <= 500 MB)")
    lines.append(f"from CPU time, on free cores (an estimate that leaves out what two busy cores cost each other): "
                 f"overhead {med['cpu_dask_overhead_pct']:.1f} %, 2/1 workers {med['cpu_scaling_workers']:.2f}x")
    if doc["others_cores"]:
        o = doc["others_cores"]
        lines.append(f"other processes on this machine took {o['min']:.2f}-{o['max']:.2f} of the "
                     f"{doc['cores']} cores during the measurements (0 = a quiet machine)")  # fmt: skip
    lines.append(f"at the best LocalCluster x2 rate a 100,000-run campaign of these methods would compute in "
                 f"{doc['fa_100k_estimate_s']:.0f} s (an extrapolation; measure it with `idlemon campaign "
                 "false-alarm --runs 100000`); from CPU time on 2 free cores "
                 f"{doc['fa_100k_cpu_estimate_s']:.0f} s")  # fmt: skip
    lines.append(f"bench total {doc['seconds']:.0f} s")
    return "\n".join(lines)
