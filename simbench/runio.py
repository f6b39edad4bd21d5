"""Save, load and export simulated runs (npz keeps everything; csv is one run, one row per sample)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from idlemon.simbench import scenarios as S
from idlemon.simbench.plant import Batch

from idlemon.errors import ConfigError

_ARRAYS = ("t", "y1", "y2", "theta", "stall_t", "n_min", "onset_valve", "onset_press", "table",
           "tfd", "pm", "n", "tm", "load")  # fmt: skip
CSV_COLUMNS = ("t_s", "y1_kPa", "y2_rpm", "theta_cmd_pct", "tfd_true_Nm", "pm_true_kPa", "n_true_rpm",
               "tm_true_K", "load_Nm", "valve_fault", "pressure_fault")  # fmt: skip


def save_npz(batch: Batch, path: Path) -> None:
    arrays = {k: getattr(batch, k) for k in _ARRAYS if getattr(batch, k) is not None}
    np.savez_compressed(path, format=np.array("idlemon-run-1"), columns=np.array(S.COLUMN_NAMES), **arrays)


def load_npz(path: Path) -> Batch:
    try:
        with np.load(path, allow_pickle=False) as f:
            if "format" not in f or str(f["format"]) != "idlemon-run-1":
                raise ConfigError("file", f"{path} is not an idlemon run file")
            kw = {k: f[k] for k in _ARRAYS if k in f}
    except (OSError, ValueError) as exc:
        raise ConfigError("file", f"cannot read {path}: {exc}") from None
    return Batch(**kw)


def save_csv(batch: Batch, path: Path, run: int = 0) -> None:
    """One run, with its ground truth (fault flags per sample) when the batch kept it."""
    b = batch.run(run)
    t = b.t
    nan = np.full_like(t, np.nan)
    ov, op = b.onset_valve[0], b.onset_press[0]
    cols = [t, b.y1[0], b.y2[0], b.theta[0]] + [nan if a is None else a[0] for a in (b.tfd, b.pm, b.n, b.tm, b.load)]
    cols += [(t >= ov).astype(float) if np.isfinite(ov) else np.zeros_like(t),
             (t >= op).astype(float) if np.isfinite(op) else np.zeros_like(t)]  # fmt: skip
    header = ",".join(CSV_COLUMNS)
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=header, comments="",
               fmt=["%.3f", "%.5f", "%.3f", "%.5f", "%.4f", "%.5f", "%.3f", "%.3f", "%.2f", "%d", "%d"])  # fmt: skip
