"""Campaign engine figures: Dask overhead against in-process, 1 against 2 workers, peak memory per worker."""

from __future__ import annotations

import json
import os
import tempfile
import time

from idlemon.simbench.campaign import runner

CONFIGS = (("none", 1), ("none", 2), ("local", 1), ("local", 2))


def add_arguments(p) -> None:
    p.add_argument("--runs", type=int, default=2000, help="false-alarm runs per configuration (default 2000)")
    p.add_argument("--chunk-runs", type=int, default=200, help="runs per chunk (default 200)")
    p.add_argument("--repeat", type=int, default=1, help="rounds over the configurations; best of them is shown")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def measure(runs: int, chunk_runs: int, scheduler: str, workers: int) -> dict:
    """One false-alarm campaign in a fresh directory, workers warmed first (kernels loaded): its figures."""
    params = runner.make_params("false-alarm", {"runs": runs, "chunk_runs": chunk_runs, "seed": 0})
    with tempfile.TemporaryDirectory(prefix="idlemon-campaign-bench-") as d:
        t = time.perf_counter()
        doc = runner.run(params, d, scheduler=None if scheduler == "local" else scheduler, workers=workers,
                         progress=False, warm=True)  # fmt: skip
        wall = time.perf_counter() - t
    r = doc["run"]
    return {"scheduler": scheduler, "workers": workers, "runs": runs, "compute_s": r["seconds"],
            "runs_per_s": runs / r["seconds"], "wall_s": wall, "warm_s": r["warm_s"], "cpu_s": r["cpu_s"],
            "runs_per_cpu_s": runs / r["cpu_s"], "task_cpu_s": r["task_cpu_s"],
            "engine_cpu_pct": 100.0 * (r["cpu_s"] - r["task_cpu_s"]) / r["cpu_s"],
            "peak_rss_mb": r["peak_rss_mb"]}  # fmt: skip


def run(args) -> int:
    rounds = []
    for _ in range(max(1, args.repeat)):
        rounds.append([measure(args.runs, args.chunk_runs, s, w) for s, w in CONFIGS])
    best = [max((rd[i] for rd in rounds), key=lambda m: m["runs_per_s"]) for i in range(len(CONFIGS))]
    fig = {f"{m['scheduler']}x{m['workers']}": m for m in best}
    rate = {k: v["runs_per_s"] for k, v in fig.items()}
    doc = {"runs": args.runs, "chunk_runs": args.chunk_runs, "repeat": args.repeat, "load_avg": os.getloadavg(),
           "cores": len(os.sched_getaffinity(0)), "configs": fig,
           "dask_overhead_pct_of_inprocess": 100.0 * rate["localx2"] / rate["nonex2"],
           "dask_cpu_efficiency_pct": 100.0 * fig["localx2"]["runs_per_cpu_s"] / fig["nonex2"]["runs_per_cpu_s"],
           "scaling_2_vs_1_workers": rate["localx2"] / rate["localx1"],
           "scaling_2_vs_1_threads_inprocess": rate["nonex2"] / rate["nonex1"],
           "peak_worker_rss_mb": max(max(v["peak_rss_mb"].values()) for k, v in fig.items() if k.startswith("local"))}
    if args.json:
        print(json.dumps(doc, indent=1))
        return 0
    print(f"false-alarm campaign of {args.runs} runs ({args.chunk_runs} per chunk), workers warmed first; "
          f"{doc['cores']} cores, load average {doc['load_avg'][0]:.1f} (best of {args.repeat})")
    print(f"{'scheduler':<25} {'runs/s':>8} {'compute s':>10} {'runs/CPU-s':>11} {'runs/task CPU-s':>16} "
          f"{'engine CPU %':>13} {'warm-up s':>10} {'peak RSS MB per process':>24}")
    for m in fig.values():
        name = f"in-process, {m['workers']} thread(s)" if m["scheduler"] == "none" else \
            f"LocalCluster, {m['workers']} worker(s)"  # fmt: skip
        rss = ", ".join(f"{v:.0f}" for v in m["peak_rss_mb"].values())
        print(f"{name:<25} {m['runs_per_s']:>8.1f} {m['compute_s']:>10.1f} {m['runs_per_cpu_s']:>11.1f} "
              f"{m['runs'] / m['task_cpu_s']:>16.1f} {m['engine_cpu_pct']:>13.1f} {m['warm_s']:>10.1f} {rss:>24}")
    print(f"Dask overhead: LocalCluster x2 runs at {doc['dask_overhead_pct_of_inprocess']:.1f} % of in-process x2 "
          "(target >= 90 %); per CPU-second (client, scheduler and workers counted) "
          f"{doc['dask_cpu_efficiency_pct']:.1f} %")
    print(f"scaling: 2 workers = {doc['scaling_2_vs_1_workers']:.2f} x 1 worker (target >= 1.8); in-process "
          f"2 threads = {doc['scaling_2_vs_1_threads_inprocess']:.2f} x 1 thread")
    print(f"peak memory per worker: {doc['peak_worker_rss_mb']:.0f} MB (target <= 500 MB)")
    return 0
