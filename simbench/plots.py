"""Plots of runs, like the paper's Figures 2 and 3 (matplotlib, Agg backend: no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from idlemon.simbench.plant import Batch  # noqa: E402


def plot_runs(batches: list[tuple[str, Batch]], path: Path) -> None:
    """Known variables (theta_cmd, y1, y2) per run, with fault onsets and load pulses marked (Figure 3)."""
    fig, axes = plt.subplots(3, len(batches), figsize=(6 * len(batches), 7), sharex=True, squeeze=False)
    for col, (title, b) in enumerate(batches):
        for row, (data, label) in enumerate(((b.theta, "theta_cmd [%]"), (b.y1, "y1 = MAP [kPa]"),
                                             (b.y2, "y2 = speed [rpm]"))):  # fmt: skip
            ax = axes[row, col]
            ax.plot(b.t, data[0], lw=0.5)
            ax.set_ylabel(label)
            if b.load is not None:
                on = b.load[0] > 0
                ax.fill_between(b.t, 0, 1, where=on, transform=ax.get_xaxis_transform(), alpha=0.1, color="k",
                                label="load" if row == 0 else None)  # fmt: skip
            for t0, name, color in ((b.onset_valve[0], "valve fault", "r"), (b.onset_press[0], "pressure fault", "m")):
                if np.isfinite(t0):
                    ax.axvline(t0, color=color, ls="--", lw=1, label=name if row == 0 else None)
        axes[0, col].set_title(title)
        axes[0, col].legend(loc="upper right", fontsize=7)
        axes[-1, col].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_states(b: Batch, path: Path, title: str = "") -> None:
    """Ground truth of one run: T_fri+dist, Pm, N, Tm (Figure 2)."""
    if b.tfd is None:
        raise ValueError("the run has no ground truth; simulate with keep_truth=True")
    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    for ax, data, label in zip(axes, (b.tfd, b.pm, b.n, b.tm),
                               ("T_fri+dist [Nm]", "Pm [kPa]", "N [rpm]", "Tm [K]"), strict=True):  # fmt: skip
        ax.plot(b.t, data[0], lw=0.7)
        ax.set_ylabel(label)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
