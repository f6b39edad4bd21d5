"""Offline training of the data-driven detector (paper 4.1): frame means of the training set, LDA, class fits.

Pipeline (``train``): the training set of docs/plant.md (4 classes x n_per_class runs, half of each with a constant
10 Nm load) is simulated in chunks; each chunk is reduced at once to frame means of y1 and theta_cmd (0.5 s frames,
0.25 s increments; the same half-frame arithmetic as the detector) and the samples are dropped. LDA follows
Hastie et al. (2009, 4.3.3): within-class covariance W = sum_k sum_{i in k} (x_i - mu_k)(x_i - mu_k)^T / N,
between-class covariance B = sum_k N_k (mu_k - mu)(mu_k - mu)^T / N, discriminants = the generalised
eigenvectors B v = lambda W v in decreasing lambda, scaled so that v^T W v = 1 (z in within-class standard
deviations; the same as scikit-learn's ``LinearDiscriminantAnalysis(solver="eigen").scalings_`` up to sign).
Signs are fixed so that the healthy class lies at the top of discriminant 1 and pressure above valve on
discriminant 2. The projected classes are fitted with Gaussians (mean, std, covariance); the spread of a run's
frames around its own mean (``within_run_std_z``) is recorded too: it is what the run-referenced detector sees.

The run-referenced projection (``lda_ref``, what the detector uses by default): the detector compares each frame
with its own run's healthy reference, so what it must be robust to is not the spread between runs (volumetric
efficiency, warm-up state, a constant load: removed by the reference) but what changes within a run: noise and
warm-up drift (the training runs' frames around their own run mean, ``within_run_cov_x``) and a load switching
on or off (the training set's loaded minus unloaded class means, ``load_shift_x``, one full change:
load_weight * dL dL^T). The same generalised eigenproblem with W_ref = W_run + load_weight * dL dL^T gives its
discriminants; they are rescaled to v^T W v = 1 (the paper's within-class units) so that both projections'
z are in the same units. In two features this is close to the direction orthogonal to the load line.

Everything is deterministic for a given seed: the plant is deterministic per scenario row, the reductions are
fixed-order numpy sums in float64.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.host import lda_cal
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S

from idlemon import __version__
from idlemon.errors import ConfigError

HALF = int(round(0.25 / P.TS))  # samples per half-frame


def frame_means(a: np.ndarray, half: int = HALF) -> np.ndarray:
    """[n, K] samples -> [n, F] means of frames of 2*half samples every half samples (F = K // half - 1)."""
    a = np.asarray(a, dtype=np.float64)
    n_half = a.shape[1] // half
    h = a[:, : n_half * half].reshape(a.shape[0], n_half, half).sum(axis=2)
    return (h[:, :-1] + h[:, 1:]) / (2 * half)


def half_means(a: np.ndarray, half: int = HALF) -> np.ndarray:
    """[n, K] samples -> [n, K // half] means of consecutive half-frames (what the detector's sweeps take)."""
    a = np.asarray(a, dtype=np.float64)
    n_half = a.shape[1] // half
    return a[:, : n_half * half].reshape(a.shape[0], n_half, half).mean(axis=2)


def frame_ticks(n_frames: int, tick0: int, half: int = HALF) -> np.ndarray:
    """Tick of the sample that completes each frame, for runs whose first sample has tick tick0."""
    return tick0 + half * np.arange(2, n_frames + 2, dtype=np.int64) - 1


def simulate_frames(table: np.ndarray, chunk: int = 400, progress=None, with_speed: bool = True, reduce=None):
    """Simulate a scenario table in chunks and keep only frame means (or ``reduce``, e.g. half_means):
    (pm, tm, nm) each [n, F] (kPa, %, rpm)."""
    reduce = frame_means if reduce is None else reduce
    parts = []
    for i0 in range(0, table.shape[0], chunk):
        b = plant.simulate_batch(table[i0 : i0 + chunk])
        parts.append((reduce(b.y1), reduce(b.theta), reduce(b.y2) if with_speed else None))
        if progress is not None:
            progress(min(i0 + chunk, table.shape[0]))
        del b
    pm = np.concatenate([p[0] for p in parts])
    tm = np.concatenate([p[1] for p in parts])
    nm = np.concatenate([p[2] for p in parts]) if with_speed else None
    return pm, tm, nm


def fit_lda(x: np.ndarray, y: np.ndarray, n_classes: int = 4) -> dict:
    """LDA of samples x [N, d] with labels y [N] in 0..n_classes-1 (see the module docstring)."""
    x = np.asarray(x, dtype=np.float64)
    n, d = x.shape
    mu = x.mean(axis=0)
    sw = np.zeros((d, d))
    sb = np.zeros((d, d))
    means = np.zeros((n_classes, d))
    counts = np.zeros(n_classes, dtype=np.int64)
    for k in range(n_classes):
        xk = x[y == k]
        counts[k] = xk.shape[0]
        if counts[k] == 0:
            raise ConfigError("training", f"class {k} has no samples")
        means[k] = xk.mean(axis=0)
        dk = xk - means[k]
        sw += dk.T @ dk
        sb += counts[k] * np.outer(means[k] - mu, means[k] - mu)
    sw /= n
    sb /= n
    evals, evecs = scipy.linalg.eigh(sb, sw)  # v^T W v = 1
    order = np.argsort(evals)[::-1]
    evals, evecs = evals[order], evecs[:, order]
    scal = evecs.T.copy()  # rows = discriminants
    zm = (means - mu) @ scal.T
    if zm[0, 0] < zm[1:, 0].mean():  # healthy on top of discriminant 1
        scal[0] *= -1
    if d > 1 and n_classes > 2 and (means[2] - means[1]) @ scal[1] < 0:  # pressure above valve on disc. 2
        scal[1] *= -1
    return {"center": mu, "scalings": scal, "eigenvalues": evals, "sw": sw, "sb": sb, "means_x": means,
            "counts": counts}  # fmt: skip


def fit_referenced(x: np.ndarray, labels_run: np.ndarray, loaded: np.ndarray, lda: dict,
                   load_weight: float = 1.0) -> dict:  # fmt: skip
    """Run-referenced discriminants from frames x [n_runs, F, d] (see the module docstring)."""
    xr = x - x.mean(axis=1, keepdims=True)
    w_run = np.einsum("nfi,nfj->ij", xr, xr) / (xr.shape[0] * xr.shape[1])
    shifts = []
    for k in range(lda["means_x"].shape[0]):
        on, off = (labels_run == k) & loaded, (labels_run == k) & ~loaded
        if on.any() and off.any():
            shifts.append(x[on].mean(axis=(0, 1)) - x[off].mean(axis=(0, 1)))
    dl = np.mean(shifts, axis=0) if shifts else np.zeros(x.shape[-1])
    w_ref = w_run + load_weight * np.outer(dl, dl)
    evals, evecs = scipy.linalg.eigh(lda["sb"], w_ref)
    order = np.argsort(evals)[::-1]
    evals, evecs = evals[order], evecs[:, order]
    scal = evecs.T.copy()
    for i in range(scal.shape[0]):  # the paper's within-class units
        scal[i] /= np.sqrt(scal[i] @ lda["sw"] @ scal[i])
    means = lda["means_x"]
    if (means[0] - means[1:].mean(axis=0)) @ scal[0] < 0:
        scal[0] *= -1
    if scal.shape[0] > 1 and means.shape[0] > 2 and (means[2] - means[1]) @ scal[1] < 0:
        scal[1] *= -1
    return {"scalings": scal, "eigenvalues": evals, "within_run_cov_x": w_run, "load_shift_x": dl,
            "load_weight": float(load_weight)}  # fmt: skip


def class_stats(z: np.ndarray, labels_run: np.ndarray, n_classes: int = 4) -> dict:
    """Gaussian fits of projected frames z [n_runs, F, m] per class, and the within-run spread."""
    mean_z, std_z, cov_z, wr = [], [], [], []
    for k in range(n_classes):
        zk = z[labels_run == k]
        flat = zk.reshape(-1, zk.shape[-1])
        mean_z.append(flat.mean(axis=0))
        std_z.append(flat.std(axis=0))
        cov_z.append(np.cov(flat.T, bias=True))
        wr.append((zk - zk.mean(axis=1, keepdims=True)).reshape(-1, zk.shape[-1]).std(axis=0))
    return {"mean_z": np.array(mean_z), "std_z": np.array(std_z), "cov_z": np.array(cov_z),
            "within_run_std_z": np.array(wr)}  # fmt: skip


def detector_defaults() -> dict:
    """The detector's scalar parameters from the calibration table's "lda" section."""
    v = lambda name: CAL.value("lda", name)  # noqa: E731
    return {
        "projection": str(v("projection")),
        "half": HALF,
        "min_half": int(v("min_half")),
        "alpha": float(v("alpha")),
        "rclip": float(v("rclip")),
        "n_init": int(v("n_init")),
        "lclip": float(v("lclip")),
        "h_valve": float(v("h_valve")),
        "h_pressure": float(v("h_pressure")),
        "h2": float(v("h2")),
        "n_set": float(P.N_SET),
        "n_gate": float(v("n_gate")),
        "n_gate_hi": float(v("n_gate_hi")),
        "hold": int(v("hold")),
    }


def train(seed: int = 0, n_per_class: int = 800, chunk: int = 400, progress=None, keep_frames: bool = False):
    """Train on scenarios.training_set(seed, n_per_class); returns (calibration dict, info dict)."""
    if seed < 0:
        raise ConfigError("seed", f"must be >= 0, got {seed}")
    t0 = time.perf_counter()
    sc = S.training_set(seed=seed, n_per_class=n_per_class)
    pm, tm, nm = simulate_frames(sc.table, chunk=chunk, progress=progress)
    t_sim = time.perf_counter() - t0
    n_runs, n_frames = pm.shape
    x = np.stack([pm, tm], axis=-1)  # [n, F, 2]
    y = np.repeat(sc.label, n_frames)
    lda = fit_lda(x.reshape(-1, 2), y)
    ref = fit_referenced(x, sc.label, sc.meta["loaded"], lda, load_weight=float(CAL.value("lda", "load_weight")))
    z = (x - lda["center"]) @ lda["scalings"].T
    zr = (x - lda["center"]) @ ref["scalings"].T
    cs = class_stats(z, sc.label)
    csr = class_stats(zr, sc.label)
    _stats = lambda c: {k: c[k].tolist() for k in ("mean_z", "std_z", "cov_z", "within_run_std_z")}  # noqa: E731
    cal = {
        "format": lda_cal.FORMAT,
        "version": lda_cal.FORMAT_VERSION,
        "created_by": f"idlemon {__version__} simbench.lda_train",
        "training": {
            "seed": int(seed),
            "n_per_class": int(n_per_class),
            "n_runs": int(n_runs),
            "n_frames": int(n_runs * n_frames),
            "frames_per_run": int(n_frames),
            "sample_s": P.TS,
            "frame_s": 2 * HALF * P.TS,
            "hop_s": HALF * P.TS,
            "t_start_s": P.T_KEEP_S,
            "duration_s": P.DURATION_S,
            "features": ["y1_kPa", "theta_cmd_pct"],
            "scenarios": "simbench.scenarios.training_set",
        },
        "lda": {
            "center": lda["center"].tolist(),
            "scalings": lda["scalings"].tolist(),
            "eigenvalues": lda["eigenvalues"].tolist(),
            "explained_variance_ratio": (lda["eigenvalues"] / lda["eigenvalues"].sum()).tolist(),
            "within_cov_x": lda["sw"].tolist(),
            "between_cov_x": lda["sb"].tolist(),
        },
        "lda_ref": {
            "scalings": ref["scalings"].tolist(),
            "eigenvalues": ref["eigenvalues"].tolist(),
            "within_run_cov_x": ref["within_run_cov_x"].tolist(),
            "load_shift_x": ref["load_shift_x"].tolist(),
            "load_weight": ref["load_weight"],
        },
        "classes": {
            "names": list(lda_cal.CLASS_NAMES),
            "count_frames": lda["counts"].tolist(),
            "mean_x": lda["means_x"].tolist(),
            "lda": _stats(cs),
            "lda_ref": _stats(csr),
        },
        "detector": detector_defaults(),
    }
    cal["checksum"] = lda_cal.checksum(cal)
    info = {"t_simulate_s": t_sim, "t_total_s": time.perf_counter() - t0, "n_runs": n_runs, "n_frames": n_frames}
    if keep_frames:
        info.update(pm=pm, tm=tm, nm=nm, z=z, z_ref=zr, label=sc.label, loaded=sc.meta["loaded"])
    return cal, info
