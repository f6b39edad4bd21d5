"""What the batch evaluation keeps of one run of a detector, frame by frame, and the step timing of a block.

``track`` is the per-frame bookkeeping shared by the methods whose statistic per fault is a CUSUM pair in their
state (model-based, fault estimator): for fault j (0 valve, 1 pressure) with statistic s and decision bits
``bits``:
  first[j]    the first frame whose decision has one of ``bits`` (-1: none)
  pre[j]      max of s before the fault's onset (the whole run for a healthy one): false alarms
  win[j]      max of s in [onset, onset + win_k): detection
  env[j, m]   max of s over [onset, onset + m * env_step]: the delay for any threshold
  pre_oth[j]  max of s before the other fault's onset (the whole run if none): isolation
``run_max[j]`` is the running max after the onset (the caller's scratch, zeroed per run).
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np


@nb.njit(cache=True)
def start(first, pre, win, env, pre_oth, run_max):
    """A run's statistics before its first frame."""
    for j in range(2):
        first[j] = -1
        pre[j] = 0.0
        win[j] = 0.0
        pre_oth[j] = 0.0
        run_max[j] = 0.0
        for m in range(env.shape[1]):
            env[j, m] = 0.0


@nb.njit(cache=True)
def track(k, j, s, hit, onset_k, win_k, env_step, first, pre, win, env, pre_oth, run_max):
    """Frame k of fault j: statistic s, ``hit`` = the decision has the fault's bits."""
    if first[j] < 0 and hit:
        first[j] = k
    oo = onset_k[1 - j]
    if (oo < 0 or k < oo) and s > pre_oth[j]:
        pre_oth[j] = s
    ok = onset_k[j]
    if ok < 0 or k < ok:
        if s > pre[j]:
            pre[j] = s
        return
    if k < ok + win_k and s > win[j]:
        win[j] = s
    if s > run_max[j]:
        run_max[j] = s
    q = k - ok
    if q % env_step == 0 and q // env_step < env.shape[1]:
        env[j, q // env_step] = run_max[j]


def block_step_ns(block, dtype=np.float64, n_frames: int = 23600, repeat: int = 20) -> float:
    """``block.step`` in its jitted single-run loop (``block.run_frames``) over the Figure-3 faulty run, ns per
    frame (median of ``repeat``). ``block`` is a core detector module with make_cal / make_cal_i / make_state /
    reset / run_frames (model_fdi, fault_estimator)."""
    from idlemon.simbench import plant
    from idlemon.simbench import scenarios as S

    b = plant.simulate_batch(S.named("fig3-faulty").table)
    y1, y2, th = (np.ascontiguousarray(a[0, :n_frames], dtype=dtype) for a in (b.y1, b.y2, b.theta))
    ticks = np.arange(y1.size, dtype=np.int64)
    dec = np.empty(y1.size, np.int64)
    cal, cali = block.make_cal(dtype), block.make_cal_i()
    st, ist = block.make_state(dtype)
    block.run_frames(st, ist, cal, cali, y1, y2, th, ticks, dec)  # compiled before the clock starts
    times = []
    for _ in range(repeat):
        block.reset(st, ist)
        t = time.perf_counter()
        block.run_frames(st, ist, cal, cali, y1, y2, th, ticks, dec)
        times.append(time.perf_counter() - t)
    return 1e9 * float(np.median(times)) / y1.size
