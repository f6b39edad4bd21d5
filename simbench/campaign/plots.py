"""Figures of a campaign: detection and delay against fault size (sweep), the false-alarm bound against the
number of runs (false-alarm), the spread of the Table-2 figures over populations (seeds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from idlemon.simbench.campaign import report, stats, store, tasks

COLORS = {"model": "tab:blue", "lda": "tab:orange", "estimator": "tab:green"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write(outdir: str | Path, doc: dict) -> list[Path]:
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    kind = doc["kind"]
    if kind == "sweep":
        return _sweep(out, doc["results"])
    if kind == "false-alarm":
        st = store.Store(doc["out"])
        cols = st.read(tasks.plan(doc["params"]))
        return _false_alarm(out, cols, tasks.methods(doc["params"]))
    return _seeds(out, store.Store(doc["out"]).read(tasks.plan(doc["params"])), tasks.methods(doc["params"]))


def _sweep(out: Path, res: dict) -> list[Path]:
    plt = _plt()
    paths = []
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    for c, (f, fd) in enumerate(res["faults"].items()):
        s = np.asarray(fd["sizes"])
        for m, md in fd["methods"].items():
            pts = md["points"]
            det = np.array([p["detection"]["pct"] for p in pts])
            lo = np.array([p["detection"]["lo_pct"] for p in pts])
            hi = np.array([p["detection"]["hi_pct"] for p in pts])
            ax = axes[0, c]
            ax.plot(s, det, "o-", color=COLORS[m], label=report.METHOD_NAMES[m])
            ax.fill_between(s, lo, hi, color=COLORS[m], alpha=0.2)
            d50 = np.array([p["delay_s"]["p50"] for p in pts])
            d90 = np.array([p["delay_s"]["p90"] for p in pts])
            axes[1, c].plot(s, d50, "o-", color=COLORS[m], label=f"{report.METHOD_NAMES[m]} median")
            axes[1, c].plot(s, d90, "s--", color=COLORS[m], alpha=0.6, label=f"{report.METHOD_NAMES[m]} p90")
        for r in (0, 1):
            axes[r, c].axvline(fd["paper_size"], color="gray", ls=":", label="paper's size")
            axes[r, c].set_xlabel(f"{f} fault size ({fd['unit']})")
            axes[r, c].grid(alpha=0.3)
        axes[0, c].axhline(report.DETECT_PROB, color="k", lw=0.6, ls="--")
        axes[0, c].set_ylabel("detected within 5 s (%), exact 95 % band")
        axes[1, c].set_ylabel("detection delay (s)")
        axes[0, c].legend(fontsize=8)
        axes[1, c].legend(fontsize=7)
    fig.suptitle(f"fault-size sweep, {res['runs_per_point']} runs per point")
    fig.tight_layout()
    p = out / "sweep_detection_delay.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def _false_alarm(out: Path, cols: dict, methods) -> list[Path]:
    plt = _plt()
    n = cols["index"].size
    ns = np.unique(np.geomspace(10, n, 40).astype(int))
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for m in methods:
        fa = np.zeros(n, dtype=bool)
        for f in tasks.FAULTS:
            fa |= cols[f"{m}_{f}_first"] >= 0
        k = np.cumsum(fa)
        hi = [100 * stats.clopper_pearson(int(k[i - 1]), int(i))[1] for i in ns]
        ax.loglog(ns, hi, color=COLORS[m], label=f"{report.METHOD_NAMES[m]}: upper 95 % bound")
        rate = 100 * k[ns - 1] / ns
        ax.loglog(ns[rate > 0], rate[rate > 0], ".", color=COLORS[m], alpha=0.6)
    zero = [100 * stats.clopper_pearson(0, int(i))[1] for i in ns]
    ax.loglog(ns, zero, "k:", lw=0.8, label="bound with no false alarm")
    ax.axvline(1000, color="gray", ls="--", lw=0.8, label="the paper's 1000 test runs")
    ax.set_xlabel("healthy runs")
    ax.set_ylabel("false alarms per run (%), either fault")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out / "false_alarm_bound.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [p]


def _seeds(out: Path, cols: dict, methods) -> list[Path]:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(4 + 2.7 * len(methods), 4))
    test = cols["set"] == "test"
    for ax, key in zip(axes, ("detection", "false_alarm", "delay_median_s"), strict=True):
        labels, data = [], []
        for m in methods:
            for f in tasks.FAULTS:
                sel = test & (cols["method"] == m) & (cols["fault"] == f)
                data.append(cols[key][sel].astype(float))
                labels.append(f"{m}\n{f}")
        ax.boxplot(data, tick_labels=labels)
        for i, d in enumerate(data):
            ax.plot(np.full(d.size, i + 1), d, ".", alpha=0.5)
        ax.set_title(key.replace("_", " "))
        ax.grid(alpha=0.3)
    fig.suptitle("paper protocol over populations (test halves)")
    fig.tight_layout()
    p = out / "seeds_spread.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [p]
