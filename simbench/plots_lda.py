"""Figures of the data-driven method: the paper's Figure 12 (clusters of the training frame means with the fitted
distributions on each original axis) and Figure 13 (the clusters after LDA, fitted distributions on each
discriminant), for the paper's LDA and for the run-referenced projection. Figure 15 (ROC) is drawn by
fdi_plots.roc_figure from the shared bench (fig11_roc_lda.png).

The clusters are redrawn from a smaller training set of the calibration's seed (``n_per_class`` runs per class,
every ``stride``-th frame), the fitted distributions are the calibration's own normals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from idlemon.simbench import lda_train as T
from idlemon.simbench import scenarios as S

COLORS = ("tab:green", "tab:blue", "tab:red", "tab:purple")
NAMES = ("healthy", "valve fault", "pressure fault", "both faults")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _normal(x, mu, sd):
    return np.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * np.sqrt(2 * np.pi))


def _scatter_with_marginals(path: Path, pts: list, labels: tuple, title: str, means: np.ndarray, cov: np.ndarray):
    """pts[k] = [m, 2] points of class k; means [4, 2], cov [4, 2, 2] the fitted normals."""
    plt = _plt()
    fig = plt.figure(figsize=(10, 8))
    gs = fig.add_gridspec(2, 2, width_ratios=(3, 1), height_ratios=(1, 3), wspace=0.05, hspace=0.05)
    ax = fig.add_subplot(gs[1, 0])
    axx = fig.add_subplot(gs[0, 0], sharex=ax)
    axy = fig.add_subplot(gs[1, 1], sharey=ax)
    for k, p in enumerate(pts):
        ax.plot(p[:, 0], p[:, 1], ".", ms=1.5, alpha=0.25, color=COLORS[k])
        ax.plot(means[k, 0], means[k, 1], "o", ms=10, color=COLORS[k], mec="k", label=NAMES[k])
    allp = np.concatenate(pts)
    for i, a in enumerate((axx, axy)):
        lo, hi = np.percentile(allp[:, i], [0.1, 99.9])
        g = np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), 300)
        for k in range(len(pts)):
            y = _normal(g, means[k, i], np.sqrt(cov[k, i, i]))
            (a.plot(g, y, color=COLORS[k]) if i == 0 else a.plot(y, g, color=COLORS[k]))
    axx.set_title(title)
    axx.set_ylabel("fitted pdf")
    axy.set_xlabel("fitted pdf")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    plt.setp(axx.get_xticklabels(), visible=False)
    plt.setp(axy.get_yticklabels(), visible=False)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def cluster_figures(outdir: Path, cal: dict, n_per_class: int = 100, stride: int = 8) -> list[Path]:
    outdir.mkdir(parents=True, exist_ok=True)
    seed = int(cal["training"]["seed"])
    sc = S.training_set(seed=seed, n_per_class=n_per_class)
    pm, tm, _ = T.simulate_frames(sc.table, with_speed=False)
    x = np.stack([pm, tm], axis=-1)[:, ::stride]
    lab = sc.label
    pts_x = [x[lab == k].reshape(-1, 2) for k in range(4)]
    mx = np.asarray(cal["classes"]["mean_x"])
    cov_x = np.array([np.cov(p.T) for p in pts_x])
    files = []
    p = outdir / "fig12_clusters_lda.png"
    _scatter_with_marginals(p, pts_x, ("mean y1 (MAP) per frame [kPa]", "mean theta_cmd per frame [%]"),
                            f"Figure 12: training frame means ({n_per_class} runs/class, seed {seed})", mx,
                            cov_x)  # fmt: skip
    files.append(p)
    center = np.asarray(cal["lda"]["center"])
    views = (("lda", "fig13_after_lda.png", "the paper's LDA"),
             ("lda_ref", "fig13b_after_lda_ref.png", "run-referenced discriminants (detector)"))
    for proj, fname, what in views:
        w = np.asarray(cal[proj]["scalings"])
        pts_z = [(q - center) @ w.T for q in pts_x]
        st = cal["classes"][proj]
        p = outdir / fname
        _scatter_with_marginals(p, pts_z, ("discriminant 1", "discriminant 2"),
                                f"Figure 13: clusters after LDA, {what}", np.asarray(st["mean_z"]),
                                np.asarray(st["cov_z"]))  # fmt: skip
        files.append(p)
    return files
