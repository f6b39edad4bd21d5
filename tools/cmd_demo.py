"""`idlemon demo`: the project's main job (see README)."""

from __future__ import annotations

from pathlib import Path


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("demo", help="the main job: the paper's Figure 3 healthy and faulty cases")
    p.add_argument("--out", default="demo_fig3.png", help="plot to write (default demo_fig3.png)")
    p.set_defaults(func=run)


def run(args) -> int:
    from idlemon.simbench import plant, plots
    from idlemon.simbench import scenarios as S

    runs = []
    for name in ("fig3-healthy", "fig3-faulty"):
        sc = S.named(name)
        b = plant.simulate_batch(sc.table, keep_truth=True)
        runs.append((name, b))
        print(f"{name}: {b.t.size} samples, speed {b.y2.min():.0f}..{b.y2.max():.0f} rpm, "
              f"MAP {b.y1.min():.2f}..{b.y1.max():.2f} kPa, IAC {b.theta.min():.3f}..{b.theta.max():.3f} %")  # fmt: skip
    plots.plot_runs(runs, Path(args.out))
    print(f"wrote {args.out}")
    return 0
