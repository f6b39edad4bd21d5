"""Runs a campaign's pending chunks on Dask (a LocalCluster, or a running cluster) or in-process, storing each
chunk's results as it completes.

- ``scheduler=None``: a ``dask.distributed.LocalCluster`` on 127.0.0.1 with ``workers`` worker processes of one
  thread each (default: one per core), started and stopped here.
- ``scheduler="ADDRESS"`` (``tcp://host:8786``): a running cluster (``dask scheduler`` / ``dask worker``, or
  dask-jobqueue, dask-kubernetes); its workers need idlemon installed (the same version: the manifest records it).
- ``scheduler="none"``: in this process, one chunk after the other, each chunk's engines spread over ``workers``
  numba threads (the reference the Dask runs are compared with).
A chunk whose worker dies is rescheduled by Dask on another worker; its result is the same (the chunk is a
function of its identity). The client writes every result, so workers need no shared file system.
"""

from __future__ import annotations

import os
import resource
import sys
import time

from idlemon.simbench.campaign import tasks as T

from idlemon.errors import ConfigError


def _task(params: dict, chunk: int, n_runs: int):
    """What a Dask worker runs: the kernel on its task thread alone (one numba thread, whatever the worker's
    NUMBA_NUM_THREADS). Returns the chunk's columns and the CPU seconds of the task's own thread (what the chunk
    cost without the engine around it)."""
    t = time.thread_time()
    cols = T.run_chunk(params, chunk, n_runs, parallel=False)
    return cols, time.thread_time() - t


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process so far, all its threads."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _warm(params: dict, parallel: bool = False) -> float:
    """Load the compiled kernel in a worker (a two-run chunk, as the worker will run it: on one thread in a Dask
    worker, on the in-process threads in-process); returns the seconds it took."""
    t = time.perf_counter()
    if params["kind"] != "seeds":
        T.run_chunk({**params, "runs": 2, "chunk_runs": 2}, 0, 2 if params["kind"] == "false-alarm" else 1,
                    parallel=parallel)  # fmt: skip
    return time.perf_counter() - t


# Dask settings of a campaign's LocalCluster (and of this client). The defaults run periodic callbacks for the
# dashboard and for memory management that a campaign does not use; on a machine whose every core runs a
# worker, their CPU time comes out of a worker's. Measured idle, a LocalCluster of 2 workers for 10 s:
# 0.63 CPU-s with the defaults, 0.10 with these (docs/campaigns.md).
DASK_CONFIG = {
    "distributed.worker.daemon": False,
    "distributed.scheduler.allowed-failures": 5,
    "distributed.logging.distributed": "error",
    "distributed.worker.profile.enabled": False,  # the statistical profiler: a sample every 10 ms
    "distributed.admin.system-monitor.interval": "5s",  # CPU/memory/network samples for the dashboard (0.5 s)
    "distributed.admin.system-monitor.disk": False,
    "distributed.admin.system-monitor.gil.enabled": False,  # GIL contention polled every 1 ms, with gilknocker
    "distributed.admin.tick.interval": "1s",  # the event-loop watchdog of every server (20 ms)
    "distributed.scheduler.work-stealing": False,  # equal chunks, queued on the scheduler: nothing to steal
    "distributed.scheduler.active-memory-manager.start": False,  # each result is released once written
}


def _bar(total: int, initial: int, off: bool):
    if off:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="campaign", unit="run", unit_scale=True, file=sys.stderr,
                smoothing=0.1, dynamic_ncols=True)  # fmt: skip


def execute(params: dict, store, chunks: list[tuple[int, int]], scheduler: str | None, workers: int,
            progress: bool = True, warm: bool = False, on_chunk=None) -> dict:  # fmt: skip
    """Compute and store the chunks not stored yet. Returns timing and memory figures of this run."""
    pending = store.missing(chunks)
    total = sum(n for _, n in chunks)
    bar = _bar(total, total - sum(n for _, n in pending), not progress)
    info = {"scheduler": scheduler or "local", "workers": workers, "chunks_computed": len(pending),
            "runs_computed": sum(n for _, n in pending)}  # fmt: skip
    try:
        if scheduler == "none":
            info.update(_run_inprocess(params, store, pending, workers, bar, warm, on_chunk))
        else:
            info.update(_run_dask(params, store, pending, scheduler, workers, bar, warm, on_chunk))
    finally:
        if bar is not None:
            bar.close()
    return info


def _run_inprocess(params, store, pending, workers, bar, warm, on_chunk) -> dict:
    import numba

    numba.set_num_threads(max(1, min(workers, numba.config.NUMBA_NUM_THREADS)))
    t_warm = _warm(params, parallel=True) if warm else 0.0
    t0 = time.perf_counter()
    c0 = _cpu_s()
    task_cpu = 0.0
    for c, n in pending:
        t = _cpu_s()
        cols = T.run_chunk(params, c, n, parallel=True)
        task_cpu += _cpu_s() - t
        store.write(c, cols)
        if bar is not None:
            bar.update(n)
        if on_chunk is not None:
            on_chunk(c)
    return {"seconds": time.perf_counter() - t0, "warm_s": t_warm, "cpu_s": _cpu_s() - c0, "task_cpu_s": task_cpu,
            "peak_rss_mb": {"in-process": _peak_rss_mb()}}


def _run_dask(params, store, pending, scheduler, workers, bar, warm, on_chunk) -> dict:
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    with dask.config.set(DASK_CONFIG):
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None, memory_limit=0,
                                   env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})  # fmt: skip
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError("scheduler", f"no Dask scheduler at {scheduler!r} ({exc})") from None
        try:
            t_warm = 0.0
            if warm:
                t = time.perf_counter()
                client.run(_warm, params)
                t_warm = time.perf_counter() - t
            t0 = time.perf_counter()
            w0, c0 = client.run(_cpu_s), _cpu_s()
            key = _key(params)
            futs = [client.submit(_task, params, c, n, key=f"idlemon-{key}-{c}", pure=False, retries=2)
                    for c, n in pending]  # fmt: skip
            sizes = {f.key: n for f, (_, n) in zip(futs, pending, strict=True)}
            chunk_of = {f.key: c for f, (c, _) in zip(futs, pending, strict=True)}
            task_cpu = 0.0
            for fut in as_completed(futs):
                cols, cpu_task = _result(fut)
                task_cpu += cpu_task
                store.write(chunk_of[fut.key], cols)
                fut.release()
                if bar is not None:
                    bar.update(sizes[fut.key])
                if on_chunk is not None:
                    on_chunk(chunk_of[fut.key])
            seconds = time.perf_counter() - t0
            w1, c1 = client.run(_cpu_s), _cpu_s()
            # this process (client, and the scheduler of a LocalCluster) and the workers that were there
            # throughout (a restarted worker's CPU time before its death is not counted)
            cpu = c1 - c0 + sum(w1[a] - w0[a] for a in w1 if a in w0)
            rss = client.run(_peak_rss_mb)
            return {"seconds": seconds, "warm_s": t_warm, "cpu_s": cpu, "task_cpu_s": task_cpu, "peak_rss_mb": rss,
                    "workers": sum(client.nthreads().values())}
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _result(fut):
    try:
        return fut.result()
    except (ImportError, RuntimeError) as exc:  # a cluster without (this) idlemon
        if isinstance(exc, RuntimeError) and "deserializ" not in str(exc):
            raise
        raise ConfigError("scheduler", f"the Dask cluster cannot run idlemon's tasks ({exc}); install the same "
                          "idlemon on its scheduler and workers") from None  # fmt: skip


def _key(params: dict) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:12]


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))
