"""The data-driven method (firmware_py.core.lda_detector) as a method of the shared FDI evaluation (fdi_eval).

The detector is a state machine (two CUSUM stages), not one statistic per fault, so the statistic the shared
ROC sweeps is defined through the detector itself: for each fault, A(t) = the largest threshold of ``H_GRID``
at which the detector, run with that threshold for both faults (h_valve = h_pressure = h), has raised the
fault's alarm by time t. Its envelopes (max before onset, at onset + 5 s, every ENV_STEP samples after onset)
go to fdi_eval.roc like any other statistic. With thresholds given, each fault's threshold is rounded up to the
grid (the detector the ROC saw) and the test runs go sample by sample through the monitor's own
``lda_detector.step`` (input check included) in the jitted batch loop; ``first`` is its alarm sample.
The stage-2 threshold h2 and the other parameters come from the calibration file (see docs/data-driven.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from idlemon.firmware.host import lda_cal
from idlemon.simbench import eval_lda as EL
from idlemon.simbench import fdi_eval as E
from idlemon.simbench import lda_train as T
from idlemon.simbench import params as P

H_GRID = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0,
          40.0, 60.0)  # fmt: skip


def snap(h: float) -> float:
    """The smallest grid threshold >= h (the largest one above the grid)."""
    for g in H_GRID:
        if g >= h - 1e-12:
            return g
    return H_GRID[-1]


class LdaMethod:
    """Frame means -> LDA projection -> two-stage CUSUM; fit = nothing (the calibration file is the training)."""

    name = "lda"

    def __init__(self, dtype=np.float64, cal: dict | None = None, cal_path: str | Path | None = None):
        self.dtype = dtype
        self.calibration = cal if cal is not None else lda_cal.load(cal_path)
        self.fits = None
        self.samples = None  # (no residual-distribution figure: Figures 12/13 come from figures())

    def fit(self, chunks) -> dict:
        """Nothing is fitted on validation runs (the chunks are not even simulated); returns the calibration's
        summary."""
        c = self.calibration
        det = c["detector"]
        mz = np.asarray(c["classes"][det["projection"]]["mean_z"])
        self.fits = {
            "calibration": c["checksum"],
            "training_seed": c["training"]["seed"],
            "n_per_class": c["training"]["n_per_class"],
            "projection": det["projection"],
            "class_mean_z1": dict(zip(lda_cal.CLASS_NAMES, mz[:, 0].tolist(), strict=True)),
            "h2": det["h2"],
            "alpha": det["alpha"],
            "n_gate_rpm": det["n_gate"],
            "hold_frames": det["hold"],
        }
        return self.fits

    def cal_array(self, h_valve: float, h_pressure: float, dtype=None) -> np.ndarray:
        return lda_cal.cal_array(self.calibration, self.dtype if dtype is None else dtype, h_valve=h_valve,
                                 h_pressure=h_pressure)  # fmt: skip

    # the batch loops (eval_lda's jitted ones; the C port's in fdi_c.CLdaMethod)
    def cal_int(self) -> np.ndarray:
        """The detector's integer constants (half-frame lengths, frame counts) from the calibration."""
        return lda_cal.cal_int(self.calibration)

    def half_alarms(self, cal_arr: np.ndarray, hp, ht, hn, tick0: int) -> np.ndarray:
        """Alarm ticks [n, 3] of the classifier over half-frame means (the threshold sweep)."""
        return EL.half_alarms(cal_arr, hp, ht, hn, tick0, self.cal_int())

    def sample_alarms(self, cal_arr: np.ndarray, y1, y2, theta, tick0: int) -> np.ndarray:
        """Alarm ticks [n, 3] of the per-sample step (input check included)."""
        return EL.sample_alarms(cal_arr, y1, y2, theta, tick0, cali=self.cal_int())[0]

    def statistics(self, chunk: E.Chunk, thresholds: dict | None) -> E.ChunkStats:
        n, k = chunk.y1.shape
        tick0 = int(round(chunk.t[0] / P.TS))
        hp, ht, hn = T.half_means(chunk.y1), T.half_means(chunk.theta), T.half_means(chunk.y2)
        n_env = int(round(E.WINDOW_S / E.TS)) // E.ENV_STEP * 3
        grid_alarms = np.stack([self.half_alarms(self.cal_array(h, h), hp, ht, hn, tick0)[:, :2] for h in H_GRID])
        grid_k = np.where(grid_alarms >= 0, grid_alarms - tick0, np.iinfo(np.int64).max)  # [G, n, 2] sample index
        h = np.asarray(H_GRID)
        pre = np.zeros((n, 2))
        win = np.zeros((n, 2))
        env = np.zeros((n, 2, n_env))
        w = int(round(E.WINDOW_S / E.TS))
        for j in range(2):
            on = chunk.onset_k[:, j]
            kk = grid_k[:, :, j]  # [G, n]
            limit_pre = np.where(on >= 0, on, np.iinfo(np.int64).max)  # whole run without the fault
            pre[:, j] = _amax(h, kk < limit_pre[None, :])
            has = on >= 0
            win[:, j] = np.where(has, _amax(h, kk <= (on + w)[None, :]), 0.0)
            steps = on[:, None] + E.ENV_STEP * np.arange(n_env)[None, :]  # [n, E]
            crossed = kk[:, :, None] <= steps[None, :, :]  # [G, n, E]
            env[:, j, :] = np.where(has[:, None], np.max(np.where(crossed, h[:, None, None], 0.0), axis=0), 0.0)
        first = np.full((n, 2), -1, dtype=np.int64)
        if thresholds is not None:
            al = self.sample_alarms(self.cal_array(snap(thresholds["valve"]), snap(thresholds["pressure"])),
                                    chunk.y1, chunk.y2, chunk.theta, tick0)  # fmt: skip
            first = np.where(al[:, :2] >= 0, al[:, :2] - tick0, -1)
        return E.ChunkStats(pre, win, env, first)

    def step_ns_per_frame(self, repeat: int = 20) -> float:
        """lda_detector.step (input check included) in the jitted single-run loop, ns per sensor frame."""
        return EL.step_ns_per_frame(self.calibration, self.dtype, repeat=repeat)

    def figures(self, outdir: Path, result: dict) -> list[Path]:
        """Figures 12 and 13 (training clusters before and after LDA with their fitted distributions)."""
        from idlemon.simbench import plots_lda

        return plots_lda.cluster_figures(Path(outdir), self.calibration)


def _amax(h: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per run, the largest grid value whose mask is set (0 if none): mask [G, n]."""
    return np.max(np.where(mask, h[:, None], 0.0), axis=0)

