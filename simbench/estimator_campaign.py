"""`idlemon bench estimator`: the fault estimator beside the paper's two methods, as a view of the campaigns.

It runs two `idlemon campaign` campaigns with all three methods (the campaign engine: its kernel, rows, Dask or
in-process, Parquet store) and prints what matters for the estimator:

- a `sweep` on the campaigns' grid (17 sizes, 0.05 to 2 x the paper's): detection within 5 s with
  exact bounds, delay, isolation, the estimate's error 10 s after the onset, and the minimum detectable fault of
  each method (and the estimator's against the best paper method's);
- a `false-alarm` campaign of healthy runs, one operation cycle each (every detector starting cold): runs with
  a false alarm per method and fault, with the exact 95 % interval.

The same figures come from `idlemon campaign sweep --valve-sizes ... --pressure-sizes ...` and `idlemon campaign
false-alarm --cycles 1`; this command only chooses their parameters and puts the three methods side by side.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from idlemon.simbench.campaign import report as CR
from idlemon.simbench.campaign import rows as R
from idlemon.simbench.campaign import runner
from idlemon.simbench.campaign import tasks as T

from idlemon.errors import ConfigError

FAULTS = ("valve", "pressure")
FRACTIONS = T.DEFAULT_FRACTIONS  # the campaigns' default grid


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sweep-runs", type=int, default=400, help="runs per sweep grid point (default 400; 0: no sweep)")
    p.add_argument("--fa-runs", type=int, default=10000,
                   help="healthy runs of the false-alarm part (default 10000; 0: none)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="campaign seed of the rows (default 0)")
    p.add_argument("--fractions", default=None, metavar="A,B,..",
                   help="sweep sizes as multiples of the paper's fault sizes (default "
                        + ",".join(f"{x:g}" for x in FRACTIONS) + ")")  # fmt: skip
    p.add_argument("--out", metavar="DIR", default=None,
                   help="keep the two campaigns in DIR/sweep and DIR/false-alarm (resumable, read back when "
                        "finished); default: a temporary directory")  # fmt: skip
    p.add_argument("--scheduler", metavar="ADDRESS|none", default=None,
                   help="as for `idlemon campaign` (default: a LocalCluster)")  # fmt: skip
    p.add_argument("--workers", type=int, default=None, help="as for `idlemon campaign` (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _fractions(text: str | None) -> list[float]:
    if text is None:
        return list(FRACTIONS)
    try:
        fr = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ConfigError("fractions", f"not a list of numbers: {text!r}") from exc
    if not fr or any(not (0 < abs(x) <= 3) for x in fr):
        raise ConfigError("fractions", "each must be non-zero and at most 3 in magnitude")
    return sorted(set(fr))


def campaigns(args) -> dict[str, dict]:
    """The parameters of the two campaigns this view runs (kind -> params), validated."""
    for name, v in (("sweep-runs", args.sweep_runs), ("fa-runs", args.fa_runs)):
        if v < 0:
            raise ConfigError(name, "must be >= 0")
    fr = _fractions(args.fractions)
    out = {}
    if args.sweep_runs:
        sizes = {f"{f}_sizes": [round(x * R.PAPER_SIZE[f], 6) for x in fr] for f in FAULTS}
        out["sweep"] = runner.make_params("sweep", {"runs": args.sweep_runs, "seed": args.seed, **sizes})
    if args.fa_runs:
        out["false-alarm"] = runner.make_params("false-alarm", {"runs": args.fa_runs, "seed": args.seed,
                                                                "cycles": 1})  # fmt: skip
    return out


def run(args) -> int:
    plan = campaigns(args)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="idlemon-bench-estimator-") as tmp:
        base = Path(args.out) if args.out else Path(tmp)
        docs = {kind: runner.run(params, base / kind, scheduler=args.scheduler, workers=args.workers, resume=True,
                                 progress=not args.no_progress)
                for kind, params in plan.items()}  # fmt: skip
    doc = {"seed": args.seed, "seconds": time.perf_counter() - t0,
           **{kind.replace("-", "_"): d["results"] for kind, d in docs.items()}}  # fmt: skip
    if "sweep" in doc:
        doc["min_detectable_ratio"] = mdf_ratio(doc["sweep"])
    if args.json:
        print(json.dumps(doc, indent=1, default=str))
    else:
        print(_text(doc))
    return 0


def mdf_ratio(sweep: dict) -> dict:
    """Per fault: the estimator's minimum detectable fault, the best (smallest) paper method's, and their ratio
    (None where a method reaches 99 % at no grid size)."""
    out = {}
    for f, fd in sweep["faults"].items():
        ms = fd["methods"]
        paper = [ms[m]["min_detectable"] for m in ("model", "lda") if ms[m]["min_detectable"] is not None]
        est = ms["estimator"]["min_detectable"]
        best = min(paper, key=abs) if paper else None
        out[f] = {"estimator": est, "best_paper": best,
                  "ratio": abs(est) / abs(best) if est is not None and best else None}  # fmt: skip
    return out


def _text(doc: dict) -> str:
    lines = []
    if "sweep" in doc:
        lines.append(CR.table("sweep", doc["sweep"]))
        for f, r in doc["min_detectable_ratio"].items():
            ratio = "-" if r["ratio"] is None else f"{r['ratio']:.2f}"
            lines.append(f"{f}: minimum detectable, estimator {r['estimator']} against the best paper method's "
                         f"{r['best_paper']}: ratio {ratio} (target <= 0.5)")  # fmt: skip
    if "false_alarm" in doc:
        lines.append(CR.table("false-alarm", doc["false_alarm"]))
    lines.append(f"total {doc['seconds']:.1f} s")
    return "\n".join(lines)
