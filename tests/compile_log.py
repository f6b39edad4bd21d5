"""Where the suite's time goes to numba: with ``IDLEMON_COMPILE_LOG=FILE`` set, every numba compile (a cache
miss) is appended to FILE as one JSON line: process, test, function, signature, nesting depth, start and
duration; each test's start and end too (an "event" line: each worker's timeline). ``python -m
tests.compile_log FILE`` sums it up (per test file, per kernel, kernels compiled by more than one worker process,
and per file the CPU its worker and child processes used and the time it waited); ``--write-order`` after FILE
writes each file's CPU to tests/file_cpu.json, the order in which ``make test`` hands the files to its workers.
Nothing is recorded without the variable.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections import defaultdict

_ENV = "IDLEMON_COMPILE_LOG"
_state = {"test": "(collection)"}
_local = threading.local()


def set_test(nodeid: str, finished: bool = False) -> None:
    """The test now running (its start and end are logged too: each worker's timeline)."""
    _state["test"] = "(between tests)" if finished else nodeid
    path = os.environ.get(_ENV)
    if path:
        with open(path, "a") as f:
            ch = os.times()
            f.write(json.dumps({"pid": os.getpid(), "test": nodeid, "event": "end" if finished else "start",
                                "t": time.time(), "cpu": time.process_time(),
                                "child_cpu": ch.children_user + ch.children_system}) + "\n")


def install() -> None:
    path = os.environ.get(_ENV)
    if not path:
        return
    from numba.core import event

    class _Listener(event.Listener):
        def on_start(self, ev):
            stack = getattr(_local, "stack", None)
            if stack is None:
                stack = _local.stack = []
            stack.append((time.perf_counter(), time.process_time()))

        def on_end(self, ev):
            t0, c0 = _local.stack.pop()
            d = ev.data or {}
            disp = d.get("dispatcher")
            name = getattr(getattr(disp, "py_func", None), "__qualname__", "?")
            mod = getattr(getattr(disp, "py_func", None), "__module__", "?")
            rec = {
                "pid": os.getpid(),
                "test": _state["test"],
                "fn": f"{mod}.{name}",
                "sig": str(d.get("args")),
                "depth": len(_local.stack),
                "t0": time.time() - (time.perf_counter() - t0),
                "wall": time.perf_counter() - t0,
                "cpu": time.process_time() - c0,
            }
            with open(path, "a") as f:
                f.write(json.dumps(rec) + "\n")

    event.register("numba:compile", _Listener())


def summary(path: str) -> None:
    recs = [r for r in map(json.loads, open(path)) if "event" not in r]
    top = [r for r in recs if r["depth"] == 0]
    print(f"{len(recs)} compiles, {len(top)} outermost; outermost wall {sum(r['wall'] for r in top):.1f} s, "
          f"cpu {sum(r['cpu'] for r in top):.1f} s")
    by_file = defaultdict(float)
    for r in top:
        by_file[r["test"].split("::")[0]] += r["wall"]
    print("\nper test file (outermost compile wall s):")
    for k, v in sorted(by_file.items(), key=lambda kv: -kv[1])[:40]:
        print(f"  {v:7.1f}  {k}")
    by_kernel = defaultdict(list)
    for r in top:
        by_kernel[(r["fn"], r["sig"])].append(r)
    print("\nper kernel (outermost):")
    for (fn, sig), rs in sorted(by_kernel.items(), key=lambda kv: -sum(r["wall"] for r in kv[1]))[:60]:
        pids = {r["pid"] for r in rs}
        print(f"  {sum(r['wall'] for r in rs):7.1f} s x{len(rs)} in {len(pids)} proc  {fn} {sig[:90]}")
    _signatures(recs)
    _waits(path)
    dup = sum(sum(r["wall"] for r in rs) - max(r["wall"] for r in rs) for rs in by_kernel.values() if len(rs) > 1)
    print(f"\nrepeated outermost compiles: {dup:.1f} s wall")


def _signatures(recs: list[dict]) -> None:
    """The project's functions compiled for more than one signature, at any depth, the cost of all but the dearest:
    an argument typed differently from the other callers' (an int64 array where the rest pass int32, an int flag
    for a bool, a global array, which numba reads as a read-only constant, a literal int that numba types as its
    own value) compiles the function, and everything inlined into it, once more."""
    by = defaultdict(lambda: defaultdict(float))
    for r in recs:
        if r["fn"].startswith(("idlemon.", "tests.")):
            by[r["fn"]][r["sig"]] += r["wall"]
    rows = sorted(((sum(v.values()) - max(v.values()), len(v), fn) for fn, v in by.items() if len(v) > 1),
                  reverse=True)  # fmt: skip
    print("\nfunctions compiled for more than one signature (wall s beyond the dearest one, signatures; float64 and"
          " float32 are two by design):")
    for extra, n, fn in rows[:15]:
        print(f"  {extra:7.1f}  x{n}  {fn}")


def _file_times(path: str) -> dict[str, list[float]]:
    """Per test file [wall, own CPU, child CPU] in s, summed over its tests, from a log's test events."""
    start, rows = {}, defaultdict(lambda: [0.0, 0.0, 0.0])
    for r in map(json.loads, open(path)):
        if r.get("event") == "start" and "cpu" in r:
            start[(r["pid"], r["test"])] = r
        elif r.get("event") == "end" and (s := start.pop((r["pid"], r["test"]), None)) is not None:
            row = rows[r["test"].split("::")[0]]
            row[0] += r["t"] - s["t"]
            row[1] += r["cpu"] - s["cpu"]
            row[2] += r["child_cpu"] - s["child_cpu"]
    return rows


def file_cpu(path: str) -> dict[str, float]:
    """CPU seconds per test file (its worker's and its child processes'), the most first."""
    cpu = {k: c + ch for k, (_w, c, ch) in _file_times(path).items()}
    return {k: round(v, 1) for k, v in sorted(cpu.items(), key=lambda kv: -kv[1])}


def _waits(path: str) -> None:
    """Per test file: wall time, the worker's own CPU, its child processes' CPU (compilers, QEMU, the processes a
    test starts, counted once they are waited for) and the rest: time the file waited (bus timeouts, sleeps, a
    compile lock another worker holds)."""
    rows = _file_times(path)
    if not rows:
        return
    tot = [sum(v[i] for v in rows.values()) for i in range(3)]
    print(f"\ntests: wall {tot[0]:.0f} s, own cpu {tot[1]:.0f} s, child cpu {tot[2]:.0f} s, waited "
          f"{tot[0] - tot[1] - tot[2]:.0f} s (summed over the workers)")
    print("per test file, most waiting first (wall, own cpu, child cpu, waited; s):")
    for k, (w, c, ch) in sorted(rows.items(), key=lambda kv: -(kv[1][0] - kv[1][1] - kv[1][2]))[:40]:
        print(f"  {w:7.1f} {c:7.1f} {ch:7.1f} {w - c - ch:7.1f}  {k}")


if __name__ == "__main__":
    if "--write-order" in sys.argv[2:]:  # the file order of make test's workers (tests/workers_plugin.py)
        from .workers_plugin import ORDER_FILE

        ORDER_FILE.write_text(json.dumps(file_cpu(sys.argv[1]), indent=0) + "\n")
        print(f"wrote {ORDER_FILE}")
    else:
        summary(sys.argv[1])
