"""`idlemon bench estimator-floor`: what limits the fault estimator's smallest detectable valve bias.

Two populations of the campaigns' rows (campaign seed ``--seed``, not the paper protocol's): the paper's
disturbances (cold starts, load pulses, accessory steps), and the same engines with the noise alone (warm, no
load changes). On healthy runs: the valve estimate's spread (frame-to-frame noise, rms, per-run extremes) over the
tested frames, split into frames within 5 s after a suspension (a load transient: the one-factor model's error)
and quiet ones. On runs with a valve bias of 0.15-0.3 x the paper's (onset ~ U(2, 115) s): detection within 5 s of
the onset and the estimate 1-5 s after it. Each run drives two estimators on the same frames: the shipped
calibration and one whose valve tests' midpoint is ``--mid`` of it (0.5: v_alt 0.05 %, the threshold as shipped),
to show what a test nearer the noise floor would detect and what it would cost on each population.
"""

from __future__ import annotations

import argparse
import time

import numba as nb
import numpy as np

NQ = 12  # per-run outputs (see _run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=int, default=400, help="healthy runs per population (default 400)")
    p.add_argument("--fault-runs", type=int, default=200, help="runs per valve bias and population (default 200)")
    p.add_argument("--seed", type=int, default=21, help="campaign seed of the rows (default 21)")
    p.add_argument("--mid", type=float, default=0.5,
                   help="the second estimator's valve-test midpoint as a share of the shipped one (default 0.5)")


def _kernel():
    from idlemon.firmware.core import fault_estimator as FE
    from idlemon.simbench import params as P
    from idlemon.simbench import plant
    from idlemon.simbench import scenarios as S
    from idlemon.simbench.campaign import kernel as K

    quiet_k = int(round(5.0 / P.TS))
    win = (int(round(1.0 / P.TS)), int(round(5.0 / P.TS)))

    @nb.njit(cache=False, parallel=True)
    def run(tab, cal_a, cal_b, cali, on_tick, out):
        """out[r]: 0 tested frames, 1 sum fv, 2 sum fv^2, 3 sum (dfv)^2 of consecutive tested frames, 4 max fv,
        5 min fv, 6 max |fv| of quiet frames (5 s after a suspension), 7 max |fv| after one, 8 first valve alarm
        tick (shipped), 9 the same (scaled midpoint), 10 sum fv over 1-5 s after the onset, 11 its frames."""
        for r in nb.prange(tab.shape[0]):
            row = tab[r]
            by1 = np.empty(K.BLOCK)
            by2 = np.empty(K.BLOCK)
            bth = np.empty(K.BLOCK)
            truth = np.empty((plant.NTRUTH, 0))
            x = np.empty(plant.NX)
            hist = np.empty(plant.NH)
            rng = np.zeros(1, dtype=np.uint64)
            sa = np.zeros(FE.NF)
            ia = np.zeros(FE.NI, dtype=np.int64)
            sb = np.zeros(FE.NF)
            ib = np.zeros(FE.NI, dtype=np.int64)
            FE.reset(sa, ia)
            FE.reset(sb, ib)
            plant.init_state(row, x, hist, rng)
            n_total = int(round(row[S.COL_DURATION] / P.TS))
            plant._advance(row, x, hist, rng, K.TICK0, 1, by1, by2, bth, truth, False, -K.TICK0)
            o = out[r]
            o[:] = 0.0
            o[4] = -1e9
            o[5] = 1e9
            o[8] = -1.0
            o[9] = -1.0
            last_susp = -10**9
            prev = np.nan
            tick = K.TICK0
            while tick < n_total:
                nb_ = min(K.BLOCK, n_total - tick)
                plant._advance(row, x, hist, rng, nb_, 1, by1, by2, bth, truth, False, 0)
                for s in range(nb_):
                    da = FE.step(sa, ia, cal_a, cali, by1[s], by2[s], bth[s], tick)
                    db = FE.step(sb, ib, cal_b, cali, by1[s], by2[s], bth[s], tick)
                    if o[8] < 0 and (da & (FE.D_VALVE | FE.D_VALVE_LOW)) != 0:
                        o[8] = tick
                    if o[9] < 0 and (db & (FE.D_VALVE | FE.D_VALVE_LOW)) != 0:
                        o[9] = tick
                    fv = sa[FE.F_FV]
                    if da & FE.D_SUSP:
                        last_susp = tick
                        prev = np.nan
                    elif (da & FE.D_HOLD) == 0:
                        o[0] += 1
                        o[1] += fv
                        o[2] += fv * fv
                        if prev == prev:
                            o[3] += (fv - prev) ** 2
                        prev = fv
                        o[4] = max(o[4], fv)
                        o[5] = min(o[5], fv)
                        if tick - last_susp >= quiet_k:
                            o[6] = max(o[6], abs(fv))
                        else:
                            o[7] = max(o[7], abs(fv))
                    else:
                        prev = np.nan
                    if on_tick[r] >= 0 and on_tick[r] + win[0] <= tick < on_tick[r] + win[1]:
                        o[10] += fv
                        o[11] += 1
                    tick += 1

    return run


def _quiet(tab: np.ndarray) -> np.ndarray:
    """The same engines with the noise alone: warm, no load pulse, no accessory step."""
    from idlemon.simbench import scenarios as S

    q = tab.copy()
    q[:, S.COL_Z] = 0.0
    q[:, S.COL_ON1] = np.inf
    q[:, S.COL_ON2] = np.inf
    for i in range(S.N_ACC):
        q[:, S.COL_ACC + S.ACC_W * i] = np.inf
    return q


def run(args) -> int:
    from idlemon.firmware.core import cusum
    from idlemon.firmware.core import fault_estimator as FE
    from idlemon.simbench import params as P
    from idlemon.simbench.campaign import kernel as K
    from idlemon.simbench.campaign import rows as R

    from idlemon.errors import ConfigError

    if not 1 <= args.runs <= 50000 or not 1 <= args.fault_runs <= 5000:
        raise ConfigError("runs", "--runs must be 1..50000 and --fault-runs 1..5000")
    if not 0.0 < args.mid <= 1.0:
        raise ConfigError("mid", f"must be in (0, 1], got {args.mid}")
    t0 = time.monotonic()
    cal_a = FE.make_cal(np.float64)
    cal_b = cal_a.copy()
    for k in (FE.K_CV, FE.K_CVL):  # the valve tests' alternative and midpoint scaled, the same threshold
        cal_b[k + cusum.C_MID] *= args.mid
        cal_b[k + cusum.C_GAIN] *= args.mid
    cali = FE.make_cal_i()
    kern = _kernel()  # compiled here (a minute): the estimator's step inlined in it
    pops = {"paper disturbances": lambda t: t, "noise alone": _quiet}
    print(f"fault estimator, the valve estimate's floor: campaign seed {args.seed}; {args.runs} healthy runs and "
          f"{args.fault_runs} runs per valve bias in each population; valve tests' midpoint "
          f"{cal_a[FE.K_CV + cusum.C_MID]:.4f} % (shipped) and {cal_b[FE.K_CV + cusum.C_MID]:.4f} % (scaled)")
    for name, make in pops.items():
        tab = make(R.false_alarm_rows(args.seed, 0, args.runs, 1))
        out = np.zeros((tab.shape[0], NQ))
        kern(tab, cal_a, cal_b, cali, np.full(tab.shape[0], -1, dtype=np.int64), out)
        n = out[:, 0].sum()
        mean = out[:, 1].sum() / n
        rms = np.sqrt(out[:, 2].sum() / n)
        std = np.sqrt(max(out[:, 2].sum() / n - mean**2, 0.0))
        step = np.sqrt(out[:, 3].sum() / n)  # the one-frame change: l2 Ts e, the innovation's noise through the gain
        top = np.maximum(out[:, 4], -out[:, 5])
        print(f"\n{name}: healthy valve estimate over {int(n)} tested frames: mean {mean:+.4f} %, rms {rms:.4f} %, "
              f"std {std:.4f} %, one-frame change rms {step:.6f} %")
        for lab, v in (("per-run max |estimate|", top), ("  in quiet frames", out[:, 6]),
                       ("  within 5 s after a suspension", out[:, 7])):  # fmt: skip
            print(f"  {lab:32s} median {np.median(v):.4f}  p99 {np.quantile(v, 0.99):.4f}  max {v.max():.4f} %")
        for j, lab in ((8, "shipped"), (9, "scaled midpoint")):
            print(f"  runs with a valve alarm ({lab}): {int((out[:, j] >= 0).sum())} of {tab.shape[0]}")
        print(f"  {'valve bias':>10s} {'det. 5 s shipped':>16s} {'scaled':>7s} {'estimate 1-5 s: mean':>21s} "
              f"{'p1':>7s} {'(share of the size)':>19s}")
        for frac in (0.15, 0.2, 0.25, 0.3):
            size = frac * P.F_VALVE
            tab = make(R.sweep_rows(args.seed, 0, args.fault_runs, "valve", size))
            on = K.onset_ticks(tab)[:, 0]
            out = np.zeros((tab.shape[0], NQ))
            kern(tab, cal_a, cal_b, cali, on, out)
            det = [((out[:, j] >= on) & (out[:, j] - on <= int(round(5.0 / P.TS)))).mean() * 100 for j in (8, 9)]
            est = out[:, 10] / np.maximum(out[:, 11], 1)
            print(f"  {size:9.3f} % {det[0]:15.1f} % {det[1]:6.1f} % {est.mean():20.4f} % {np.quantile(est, 0.01):7.4f}"
                  f" {est.mean() / size:19.2f}")
    print(f"total {time.monotonic() - t0:.1f} s")
    return 0
