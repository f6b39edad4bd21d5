"""`idlemon bench estimator-cycles`: the fault estimator's learned values over two operation cycles of an engine.

Cycle 1 has one fault (the paper's size, either sign, onset ~ U(10, 60) s); at the next key-on the fault is either
still there (from t = 0: the part was kept) or gone (repaired while the engine was off). With the learned values
and the key-on check (docs/estimator.md, "Learned values"), a kept fault should fail its test again in cycle 2 and
a repaired engine should pass, with no alarm of the other fault's test. The campaign kernel's engines (its
``_engine``: the estimator's learned values carried across the cycles), the campaigns' healthy disturbances.

With ``--both``, cycle 1 has both faults (valve onset ~ U(10, 45) s, MAP onset ~ U(55, 90) s) and cycle 2 is one of
the four repair cases (nothing repaired, the valve repaired, the MAP sensor replaced, both), for pairs of sizes and
the four sign combinations: the false DTCs of cycle 2 (a repaired part's test failing, held for the DTC debounce)
and how soon each kept fault fails its test again, over the engines whose cycle 1 found both faults.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--engines", type=int, default=200, help="engines per case (default 200)")
    p.add_argument("--seed", type=int, default=3, help="campaign seed of the disturbance rows (default 3)")
    p.add_argument("--fraction", type=float, default=1.0, help="fault size, fraction of the paper's (default 1)")
    p.add_argument("--both", action="store_true",
                   help="both faults in cycle 1, the four repair cases in cycle 2, over pairs of sizes and signs")


def run(args) -> int:
    from idlemon.simbench import params as P
    from idlemon.simbench.campaign import kernel as K
    from idlemon.simbench.campaign import rows as R

    from idlemon.errors import ConfigError

    if not 1 <= args.engines <= 250:
        raise ConfigError("engines", f"must be 1..250 (one chunk of rows), got {args.engines}")
    if not 0.0 < args.fraction <= 5.0:
        raise ConfigError("fraction", f"must be in (0, 5], got {args.fraction}")
    n = args.engines
    if args.both:
        return _run_both(n, args.seed)
    t0 = time.monotonic()
    base = R.false_alarm_rows(args.seed, 0, 2 * n, 2)
    rng = np.random.default_rng(np.random.SeedSequence([args.seed, 0xC7C]))
    onsets = rng.uniform(10.0, 60.0, n)
    print(f"fault estimator, learned values over 2 cycles: {n} engines per case (campaign seed {args.seed}); "
          "% of engines")
    print(f"{'fault':8s} {'size':>6s} {'cycle 2':8s} {'cycle 1 det.':>12s} {'cycle 2 alarm':>13s} "
          f"{'median s after key-on':>21s} {'other test':>10s}")
    for fault, size in (("valve", args.fraction * P.F_VALVE), ("pressure", args.fraction * P.F_PRESS)):
        t_col, f_col = R.FAULT_COLS[fault]
        j = 0 if fault == "valve" else 1
        for sign in (1, -1):
            for kept in (True, False):
                tab = base.copy()
                tab[0::2, t_col], tab[0::2, f_col] = onsets, sign * size
                if kept:
                    tab[1::2, t_col], tab[1::2, f_col] = 0.0, sign * size
                res = K.simulate_detect(tab, 2, K.monitor_cals(), parallel=True, methods=("estimator",))
                f = res["first"][:, K.EST, :]
                c2 = f[1::2, j]
                delay = (c2[c2 >= 0] - K.TICK0) * P.TS
                med = f"{np.median(delay):.2f}" if delay.size else "-"
                case = "kept" if kept else "repaired"
                print(f"{fault:8s} {sign * size:+6.3f} {case:8s} {100 * (f[0::2, j] >= 0).mean():12.2f} "
                      f"{100 * (c2 >= 0).mean():13.2f} {med:>21s} {100 * (f[1::2, 1 - j] >= 0).mean():10.2f}")
    print(f"total {time.monotonic() - t0:.1f} s")
    return 0


# (valve, MAP) sizes as fractions of the paper's: equal fractions put the two faults' key-on signatures close
# together (0.311 of flow factor per % against 1 / 22.5 per kPa: 0.068 and 0.080 at the paper's sizes), the
# mixed ones apart
BOTH_SIZES = ((0.5, 0.5), (1.0, 1.0), (2.0, 2.0), (1.0, 2.0), (2.0, 1.0))
CASES = (("none", True, True), ("valve", False, True), ("sensor", True, False), ("both", False, False))


def _run_both(n: int, seed: int) -> int:
    """Both faults learned in cycle 1, the four repair cases in cycle 2 (module docstring)."""
    from idlemon.simbench import params as P
    from idlemon.simbench.campaign import kernel as K
    from idlemon.simbench.campaign import rows as R

    t0 = time.monotonic()
    base = R.false_alarm_rows(seed, 0, 2 * n, 2)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xB07]))
    on_v = rng.uniform(10.0, 45.0, n)
    on_p = rng.uniform(55.0, 90.0, n)
    (tv, fv), (tp, fp) = R.FAULT_COLS["valve"], R.FAULT_COLS["pressure"]
    print(f"fault estimator, both faults learned in cycle 1, repaired or kept at the next key-on: {n} engines per "
          f"row (campaign seed {seed}); cycle 2 over the engines whose cycle 1 found both faults")
    print(f"{'valve %':>8s} {'MAP kPa':>8s} {'repaired':8s} {'both in c1':>10s} {'false DTC':>9s} "
          f"{'valve again':>11s} {'median s':>8s} {'MAP again':>11s} {'median s':>8s}")
    tot = {c[0]: [0, 0, 0, 0] for c in CASES}  # engines, false DTCs, kept faults, kept faults failing again
    for a, b in BOTH_SIZES:
        for sv, sp in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            for name, keep_v, keep_p in CASES:
                tab = base.copy()
                tab[0::2, tv], tab[0::2, fv] = on_v, sv * a * P.F_VALVE
                tab[0::2, tp], tab[0::2, fp] = on_p, sp * b * P.F_PRESS
                if keep_v:
                    tab[1::2, tv], tab[1::2, fv] = 0.0, sv * a * P.F_VALVE
                if keep_p:
                    tab[1::2, tp], tab[1::2, fp] = 0.0, sp * b * P.F_PRESS
                res = K.simulate_detect(tab, 2, K.monitor_cals(), parallel=True, methods=("estimator",))
                f = res["first"][:, K.EST, :]
                ok = (f[0::2, 0] >= 0) & (f[0::2, 1] >= 0)
                c2 = f[1::2][ok]
                false = np.zeros(c2.shape[0], dtype=bool)
                cols = []
                for j, kept in ((0, keep_v), (1, keep_p)):
                    if kept:
                        hit = c2[:, j] >= 0
                        d = (c2[hit, j] - K.TICK0) * P.TS
                        cols.append(f"{100 * hit.mean() if hit.size else 0:11.1f} "
                                    f"{np.median(d) if d.size else float('nan'):8.2f}")
                        tot[name][2] += hit.size
                        tot[name][3] += int(hit.sum())
                    else:
                        false |= c2[:, j] >= 0
                        cols.append(f"{'-':>11s} {'-':>8s}")
                t = tot[name]
                t[0] += c2.shape[0]
                t[1] += int(false.sum())
                print(f"{sv * a * P.F_VALVE:+8.3f} {sp * b * P.F_PRESS:+8.3f} {name:8s} {100 * ok.mean():10.1f} "
                      f"{int(false.sum()):9d} {cols[0]} {cols[1]}")
    for name, _, _ in CASES:
        e, fd, k, h = tot[name]
        print(f"repaired {name:6s}: {e} engines, {fd} false DTCs, kept faults failing again {h} of {k}")
    print(f"total {time.monotonic() - t0:.1f} s")
    return 0
