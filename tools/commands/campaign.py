"""`idlemon campaign KIND`: Monte Carlo campaigns of the monitor's detectors on Dask (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import json
import sys

# the options that may also come from the TOML file (the same names there)
METHODS = ("model", "lda", "estimator")
OPTION_KEYS = ("runs", "seed", "chunk_runs", "cycles", "valve_sizes", "pressure_sizes", "population_runs", "methods",
               "h_model_valve", "h_model_pressure", "h_lda_valve", "h_lda_pressure", "h_estimator_valve",
               "h_estimator_pressure")  # fmt: skip


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("campaign", help="Monte Carlo campaigns on Dask: false-alarm, sweep, seeds",
                              description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("kind", choices=("false-alarm", "sweep", "seeds"), help="what to estimate")
    p.add_argument("--runs", type=int, help="runs (false-alarm), runs per grid point (sweep), populations (seeds); "
                   "defaults 10000 / 400 / 10")  # fmt: skip
    p.add_argument("--seed", type=int, help="campaign seed (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="results directory (manifest + Parquet chunks)")
    p.add_argument("--scheduler", metavar="ADDRESS|none",
                   help="a running Dask scheduler (tcp://host:8786), or none (in-process); default: a LocalCluster")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes, or threads with --scheduler none "
                   "(default: one per core)")  # fmt: skip
    p.add_argument("--resume", action="store_true", help="continue an unfinished campaign in DIR")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--config", metavar="FILE.toml", help="options from a TOML file (flags override it)")
    p.add_argument("--chunk-runs", type=int,
                   help="runs per work unit (default 500 / 200; seeds: runs simulated at a time, 100)")
    p.add_argument("--cycles", type=int, help="false-alarm: operation cycles per engine (default 2)")
    p.add_argument("--valve-sizes", type=_floats, metavar="A,B,...", help="sweep: valve bias sizes, %% opening")
    p.add_argument("--pressure-sizes", type=_floats, metavar="A,B,...", help="sweep: MAP bias sizes, kPa")
    p.add_argument("--population-runs", type=int, help="seeds: runs per population (default 2000)")
    p.add_argument("--methods", metavar="M,M,..", help="detectors to run: model, lda, estimator (default all "
                   "three; model,lda = the paper's two)")  # fmt: skip
    for m in METHODS:
        for f in ("valve", "pressure"):
            p.add_argument(f"--h-{m}-{f}", type=float, help=f"{m} {f} threshold (default: the monitor's calibration)")
    p.add_argument("--plots", metavar="DIR", help="write the campaign's figures as PNG files into DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from idlemon.simbench.campaign import report, runner

    opts = runner.load_toml(args.config) if args.config else {}
    for k in OPTION_KEYS:
        v = getattr(args, k)
        if v is not None:
            opts[k] = v
    params = runner.make_params(args.kind, opts)
    sched = args.scheduler
    doc = runner.run(params, args.out, scheduler=sched, workers=args.workers, resume=args.resume,
                     progress=not args.no_progress)  # fmt: skip
    if args.plots:
        from idlemon.simbench.campaign import plots

        doc["plots"] = [str(p) for p in plots.write(args.plots, doc)]
    if args.json:
        print(json.dumps(doc, indent=1, default=str))
    else:
        print(report.table(args.kind, doc["results"]))
        r = doc["run"]
        if r["recomputed"]:
            rate = f", {r['runs_per_s']:.1f} runs/s" if r.get("runs_per_s") else ""
            print(f"computed {r['runs_computed']} runs in {r['chunks_computed']} chunks on {r['scheduler']} "
                  f"({r['workers']} workers) in {r['wall_s']:.1f} s{rate}; results in {args.out}")  # fmt: skip
        else:
            print(f"stored results of {args.out} (nothing recomputed)")
    sys.stdout.flush()
    return 0
