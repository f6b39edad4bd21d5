"""Figures of `idlemon bench fdi --plots DIR`: the paper's Figures 8-11 for a method's evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def roc_point(r: dict, h: float) -> tuple[float, float, float]:
    """(pfa, pd_separate, pd) in % of a threshold sweep at the threshold h (the first grid value >= h)."""
    i = min(int(np.searchsorted(r["thresholds"], h)), len(r["thresholds"]) - 1)
    return 100 * r["pfa"][i], 100 * r["pd_separate"][i], 100 * r["pd"][i]


def roc_figure(path: Path, rocs: dict, result: dict, title: str) -> None:
    """Figure 11: the ROC per detector on the validation set (detection and false alarm per run, each counted on
    its own, as the paper draws it), the tuned threshold marked, a zoom of the northwest corner; dashed, the
    run-level scoring the threshold is tuned with (a run that alarms before the fault's onset counts as a false
    alarm and not as a detection, so its detection falls once early alarms are common)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    # the two detectors' curves often share the left edge: the first one wide and pale under the second
    style = {"valve": ("tab:blue", 4.0, 0.45, 13), "pressure": ("tab:green", 1.4, 1.0, 8)}
    for ax, zoom in zip(axes, (True, False), strict=False):
        for f, r in rocs.items():
            c, lw, alpha, ms = style.get(f, (None, 1.4, 1.0, 8))
            pfa = 100 * r["pfa"]
            ax.plot(pfa, 100 * r["pd_separate"], "-", color=c, lw=lw, alpha=alpha, label=f"{f} detector: ROC")
            ax.plot(pfa, 100 * r["pd"], "--", color=c, lw=1.0, label=f"{f}: run-level scoring (early alarm = no "
                    "detection)")  # fmt: skip
            h = result["faults"][f]["threshold"]
            x, y, _ = roc_point(r, h)
            ax.plot([x], [y], "o", mfc="none", mec=c, ms=ms, mew=1.5, label=f"{f}: tuned h = {h:.3g}")
        ax.set_xlabel("false alarm probability per run (%)")
        ax.set_ylabel("detection probability per faulty run (%)")
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_xlim(-0.5, 10)
            ax.set_ylim(90, 100.5)
            ax.set_title("northwest corner")
        else:
            ax.set_xlim(-2, 102)
            ax.set_ylim(-2, 102)
            ax.set_title(title)
            ax.legend(fontsize=7, loc="lower right")
    fig.text(0.5, 0.005, "ROC: a run is a false alarm if it alarms before the onset (or at all without the fault), "
             "and a detection if it alarms within 5 s after the onset, each counted on its own",
             ha="center", va="bottom", fontsize=7.5)  # fmt: skip
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def residual_pdf_figure(path: Path, samples: dict, fits: dict, units: dict) -> None:
    """Figure 10: residual histograms, healthy vs faulty, with the fitted normals."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(samples), figsize=(10, 4))
    for ax, (f, (h, q)) in zip(np.atleast_1d(axes), samples.items(), strict=False):
        q = q[np.isfinite(q)]
        lo = min(np.percentile(h, 0.05), np.percentile(q, 0.05) if q.size else 0)
        hi = max(np.percentile(h, 99.95), np.percentile(q, 99.95) if q.size else 1)
        bins = np.linspace(lo, hi, 120)
        ax.hist(h, bins=bins, density=True, alpha=0.45, label="healthy")
        if q.size:
            ax.hist(q, bins=bins, density=True, alpha=0.45, label="faulty (first 5 s)")
        x = np.linspace(lo, hi, 400)
        d = fits[f]
        for mu, sg, ls in ((d["mu0"], d.get("sigma0", d["sigma"]), "-"), (d["mu1"], d.get("sigma1", d["sigma"]), "--")):
            ax.plot(x, np.exp(-0.5 * ((x - mu) / sg) ** 2) / (sg * np.sqrt(2 * np.pi)), "k" + ls, lw=1)
        top = max(np.histogram(h, bins=bins, density=True)[0].max(),
                  np.histogram(q, bins=bins, density=True)[0].max() if q.size else 0.0)  # fmt: skip
        ax.set_yscale("log")
        ax.set_ylim(1e-4, 3 * top)
        ax.set_xlabel(f"{f} residual ({units.get(f, '')})")
        ax.set_ylabel("density")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def estimates_figures(outdir: Path) -> list[Path]:
    """Figures 8 and 9 on the paper's faulty run (fig3-faulty): torque estimate vs truth; estimates vs measurements."""
    from idlemon.firmware.core import model_fdi
    from idlemon.simbench import plant
    from idlemon.simbench import scenarios as S

    plt = _plt()
    b = plant.simulate_batch(S.named("fig3-faulty").table, keep_truth=True)
    k = b.y1.shape[1]
    cal = model_fdi.make_cal()
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state()
    out = np.empty((k, model_fdi.NF))
    dec = np.empty(k, np.int64)
    model_fdi.run_trace(st, ist, cal, cal_i, b.y1[0], b.y2[0], b.theta[0], np.arange(k, dtype=np.int64), dec, out)
    t = b.t
    p8 = outdir / "fig08_torque_estimate.png"
    fig, ax = plt.subplots(figsize=(10, 3.8))
    ax.plot(t, out[:, model_fdi.F_THAT], lw=0.6, label="UIO estimate (low-passed 0.1 s)")
    ax.plot(t, b.tfd[0], "r", lw=1.2, label="actual T_fri+dist")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("Nm")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(p8, dpi=110)
    plt.close(fig)
    p9 = outdir / "fig09_estimates.png"
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    axes[0].plot(t, b.y1[0], lw=0.5, label="measured y1")
    axes[0].plot(t, out[:, model_fdi.F_PMHAT], lw=0.8, label="SMO Pm_hat")
    axes[0].set_ylabel("kPa")
    axes[1].plot(t, b.y2[0], lw=0.5, label="measured y2")
    axes[1].plot(t, out[:, model_fdi.F_NHAT], lw=0.8, label="SMO N_hat")
    axes[1].set_ylabel("rpm")
    axes[2].plot(t, out[:, model_fdi.F_RV], lw=0.6, label="r_v = r_N - base (rpm)")
    axes[2].plot(t, 20 * out[:, model_fdi.F_RPB], lw=0.6, label="20 x r_pb (kPa)")
    axes[2].plot(t, 10 * (dec & model_fdi.D_VALVE), lw=1, label="valve alarm")
    axes[2].plot(t, 20 * ((dec & model_fdi.D_PRESS) > 0), lw=1, label="pressure alarm")
    for ax in axes:
        for x in (b.onset_valve[0], b.onset_press[0]):
            if np.isfinite(x):
                ax.axvline(x, color="k", ls=":", lw=0.8)
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    axes[2].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(p9, dpi=110)
    plt.close(fig)
    return [p8, p9]


def write_all(outdir: Path, method, result: dict) -> list[Path]:
    outdir.mkdir(parents=True, exist_ok=True)
    files = []
    rocs = getattr(method, "_rocs", None)
    if rocs:
        p = outdir / f"fig11_roc_{method.name}.png"
        roc_figure(p, rocs, result, f"ROC on the validation set ({method.name})")
        files.append(p)
    if getattr(method, "samples", None):
        p = outdir / f"fig10_residuals_{method.name}.png"
        residual_pdf_figure(p, method.samples, result["fits"], {"valve": "rpm", "pressure": "kPa"})
        files.append(p)
    if method.name == "model":
        files += estimates_figures(outdir)
    if hasattr(method, "figures"):  # method-specific figures (lda: Figures 12, 13)
        files += method.figures(outdir, result)
    return files
