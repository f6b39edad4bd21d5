"""Plant speed: simulated 5 ms steps per second per core, beside scipy's solve_ivp on the same model."""

from __future__ import annotations

import json
import math
import os
import time

import numba as nb
import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S


def add_arguments(parser) -> None:
    parser.add_argument("--runs", type=int, default=400, help="runs of the paper's validation set to simulate")
    parser.add_argument("--ivp-runs", type=int, default=2, help="runs integrated by solve_ivp")
    parser.add_argument("--ivp-seconds", type=float, default=10.0, help="simulated seconds per solve_ivp run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print JSON only")


def _ivp_run(row: np.ndarray, seconds: float) -> int:
    """The same plant and controller, sample by sample, the continuous part by solve_ivp (RK45, tight tolerances).

    A faithful but ordinary Python implementation: per 5 ms sample, the PID and the noise in Python and one
    solve_ivp call over the sample with the inputs held. Returns the number of 5 ms steps done.
    """
    from scipy.integrate import solve_ivp

    x = np.empty(plant.NX)
    hist = np.empty(plant.NH)
    rng = np.zeros(1, dtype=np.uint64)
    plant.init_state(row, x, hist, rng)
    gen = np.random.default_rng(int(row[S.COL_SEED]))
    z, kv0 = row[S.COL_Z], row[S.COL_KV0]
    state = np.array([x[plant.X_M], x[plant.X_TM], x[plant.X_N]])
    integ, dfilt, y2p = x[plant.X_I], 0.0, P.N_SET
    pm_init = x[plant.X_PMI]
    times, pms = [0.0], [pm_init]  # pressure history for the combustion delay
    a_d = P.TF_D / (P.TF_D + P.TS)
    n_steps = int(round(seconds / P.TS))

    def pm_delayed(td):
        if td <= 0:
            return pm_init
        return float(np.interp(td, times, pms))

    for k in range(n_steps):
        t = k * P.TS
        m, tm, n = state
        y2 = n + P.SIGMA_N * gen.standard_normal()
        e = P.N_SET - y2
        dfilt = a_d * dfilt + (1 - a_d) * (y2 - y2p) / P.TS
        y2p = y2
        u = min(max(P.THETA0 + P.KP * e + integ - P.KD * dfilt, P.U_MIN), P.U_MAX)
        integ += P.KI * e * P.TS
        th = u + (row[S.COL_F_VALVE] if t >= row[S.COL_T_VALVE] else 0.0)
        th = min(max(th, P.TH_MIN), P.TH_MAX)
        mdot_thr = P.K_THR * math.sqrt(P.A1 * th * th + P.A2 * th + P.A3)
        pulse = row[S.COL_ON1] <= t < row[S.COL_OFF1] or row[S.COL_ON2] <= t < row[S.COL_OFF2]
        load = row[S.COL_LOAD] if pulse else 0.0

        def f(ts, s, mdot_thr=mdot_thr, load=load):
            m_, tm_, n_ = s
            pm = m_ * P.R * tm_ / P.VM
            cold = z * (1 - min(ts / P.WARMUP_S, 1.0))
            port = P.VD * n_ / (120 * P.R * tm_) * (P.A4 * pm - P.A5) * kv0 * (1 + P.KV_COLD_GAIN * cold)
            tau = min(max(30.0 / max(n_, 1e-9), P.TAU_MIN), P.TAU_MAX)
            t_ind = P.G * (P.A6 * pm_delayed(ts - tau) + P.A7)
            t_fri = (P.F0 + P.F1 * n_ + P.F2 * n_ * n_) * (1 + P.COLD_GAIN * cold)
            return [mdot_thr - port, (mdot_thr * (P.KAPPA * P.T0 - tm_) - port * (P.KAPPA - 1) * tm_) / m_,
                    (t_ind - t_fri - load) * P.K_N]  # fmt: skip

        sol = solve_ivp(f, (t, t + P.TS), state, method="RK45", rtol=1e-8, atol=[1e-12, 1e-6, 1e-6])
        state = sol.y[:, -1]
        times.append(t + P.TS)
        pms.append(state[0] * P.R * state[1] / P.VM)
    return n_steps


def measure(runs: int, ivp_runs: int, ivp_seconds: float, seed: int) -> dict:
    sc = S.validation_test_set(seed, max(2, runs + runs % 2))
    table = sc.table[:runs]
    plant.simulate_batch(table[:2])  # compile (or load the cache) outside the timing
    threads = nb.get_num_threads()
    steps = runs * int(round(P.DURATION_S / P.TS))
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        plant.simulate_batch(table)
        best = min(best, time.perf_counter() - t0)
    nb.set_num_threads(1)
    try:
        one = math.inf
        for _ in range(3):  # best of 3: this machine is shared and noisy
            t0 = time.perf_counter()
            plant.simulate_batch(table[: max(1, runs // threads)])
            one = min(one, time.perf_counter() - t0)
    finally:
        nb.set_num_threads(threads)
    one_steps = max(1, runs // threads) * int(round(P.DURATION_S / P.TS))
    t0 = time.perf_counter()
    ivp_steps = sum(_ivp_run(table[i], ivp_seconds) for i in range(ivp_runs))
    ivp_dt = time.perf_counter() - t0
    per_core = one_steps / one
    ivp_rate = ivp_steps / ivp_dt
    return {
        "steps_per_s_per_core": per_core,
        "steps_per_s_all_cores": steps / best,
        "threads": threads,
        "cpu_count": os.cpu_count(),
        "solve_ivp_steps_per_s": ivp_rate,
        "ratio": per_core / ivp_rate,
        "runs": runs,
        "ivp_runs": ivp_runs,
        "ivp_seconds_per_run": ivp_seconds,
    }


def run(args) -> int:
    from idlemon.errors import ConfigError

    for name in ("runs", "ivp_runs"):
        v = getattr(args, name)
        if v < 1:
            raise ConfigError(name.replace("_", "-"), f"must be >= 1 (the figures are ratios), got {v}")
    if not (math.isfinite(args.ivp_seconds) and 0.1 <= args.ivp_seconds <= P.DURATION_S):
        raise ConfigError("ivp-seconds", f"must be in [0.1, {P.DURATION_S:g}] s, got {args.ivp_seconds}")
    res = measure(args.runs, args.ivp_runs, args.ivp_seconds, args.seed)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"plant batch, {res['runs']} runs x {int(P.DURATION_S / P.TS)} steps of 5 ms")
    print(f"  one core:   {res['steps_per_s_per_core'] / 1e6:8.2f} M steps/s   (target >= 10)")
    print(f"  {res['threads']} threads:  {res['steps_per_s_all_cores'] / 1e6:8.2f} M steps/s")
    ivp = f"({res['ivp_runs']} runs x {res['ivp_seconds_per_run']} s)"
    print(f"  solve_ivp:  {res['solve_ivp_steps_per_s'] / 1e3:8.2f} k steps/s   {ivp}")
    print(f"  ratio (one core / solve_ivp): {res['ratio']:.0f}x   (target >= 300)")
    return 0
