"""`idlemon train`: train the data-driven (LDA) detector and write its versioned calibration file."""

from __future__ import annotations

import sys
from pathlib import Path

from idlemon.errors import ConfigError


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("train", help="train the LDA detector on the training set, write a calibration file",
                              description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="seed of the training set (default 0, the shipped file's)")
    p.add_argument("--n-per-class", type=int, default=800, help="runs per class (default 800: 3200 runs)")
    p.add_argument("--out", type=Path, required=True, help="calibration file to write (JSON)")
    p.add_argument("--chunk", type=int, default=400, help="runs simulated at a time (memory; default 400)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from idlemon.firmware.host import lda_cal
    from idlemon.simbench import lda_train as T

    if args.seed < 0:
        raise ConfigError("seed", f"must be >= 0, got {args.seed}")
    if args.chunk < 1:
        raise ConfigError("chunk", f"must be >= 1, got {args.chunk}")
    if args.out.is_dir():
        raise ConfigError("out", f"{args.out} is a directory")
    if not args.out.parent.exists():
        raise ConfigError("out", f"folder {args.out.parent} does not exist")
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=4 * args.n_per_class, unit="run", desc="train", file=sys.stderr, leave=False)
    progress = None if bar is None else (lambda k: bar.update(k - bar.n))
    cal, info = T.train(seed=args.seed, n_per_class=args.n_per_class, chunk=args.chunk, progress=progress)
    if bar is not None:
        bar.close()
    lda_cal.save(cal, args.out)
    ev = cal["lda"]["explained_variance_ratio"]
    print(f"wrote {args.out}: seed {args.seed}, {info['n_runs']} runs x {info['n_frames']} frames, "
          f"discriminant 1 explains {100 * ev[0]:.1f} %, {cal['checksum']}, "
          f"{info['t_total_s']:.1f} s ({info['t_simulate_s']:.1f} s simulating)")  # fmt: skip
    return 0
