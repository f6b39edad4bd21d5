"""`idlemon bench estimator-cycles`: the fault estimator's learned values over two operation cycles of an engine.

Cycle 1 has one fault (the paper's size, either sign, onset ~ U(10, 60) s); at the next key-on the fault is either
still there (from t = 0: the part was kept) or gone (repaired while the engine was off). With the learned values
and the key-on check (docs/estimator.md, "Learned values"), a kept fault should fail its test again in cycle 2 and
a repaired engine should pass, with no alarm of the other fault's test. The campaign kernel's engines (its
``_engine``: the estimator's learned values carried across the cycles), the campaigns' healthy disturbances.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--engines", type=int, default=200, help="engines per case (default 200)")
    p.add_argument("--seed", type=int, default=3, help="campaign seed of the disturbance rows (default 3)")
    p.add_argument("--fraction", type=float, default=1.0, help="fault size, fraction of the paper's (default 1)")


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
