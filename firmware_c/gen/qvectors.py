"""Vector files of the fixed-point cores for their C runner (firmware_c/fixed/target/qvecrun.c) and what the
Python fixed-point models give for them (tests/cport/test_fixed_target.py, target_figures.py): the shipped fixed
golden vectors (tests/vectors/model_fdi_fixed.csv, lda_fixed.csv: one run's raw frames with out-of-range frames,
skipped and repeated ticks) and, for the figures, longer raw runs."""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core.fixed import lda_q as LQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ

ROOT = Path(__file__).resolve().parents[2]
OP_MCAL, OP_LCAL, OP_MRESET, OP_MSTEP, OP_LINIT, OP_LSTEP, OP_CALIBRATE = 1, 2, 3, 4, 5, 6, 7
OP_NAMES = {OP_MSTEP: "model-based detector (fixed)", OP_LSTEP: "data-driven detector (fixed)"}


def _words(a) -> bytes:
    return struct.pack(f"<{len(a)}i", *(int(x) for x in np.asarray(a, dtype=np.int64)))


def _u32words(a) -> bytes:
    return struct.pack(f"<{len(a)}I", *(int(x) & 0xFFFFFFFF for x in np.asarray(a, dtype=np.int64)))


class Writer:
    """Runs each record through the Python fixed-point models while writing it: ``inp`` the vector file, ``out``
    the expected results (the runner's format)."""

    def __init__(self, mqc: np.ndarray | None = None, lqc: np.ndarray | None = None):
        self.inp = bytearray()
        self.out = bytearray()
        self.mqc = MQ.make_cal() if mqc is None else mqc
        self.lqc = LQ.make_cal() if lqc is None else lqc
        self.inp += bytes([OP_MCAL]) + _words(self.mqc) + bytes([OP_LCAL]) + _words(self.lqc)
        self.qs, self.ist = MQ.make_state()
        self.qf, self.si, self.lic = LQ.new_state()

    def model_run(self, y1, y2, th, ticks) -> None:
        self.inp.append(OP_MRESET)
        MQ.reset(self.qs, self.ist)
        for k in range(len(y1)):
            a = (int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
            self.inp += bytes([OP_MSTEP]) + _words(a)
            d = MQ.step(self.qs, self.ist, self.mqc, *a)
            self.out += _words([d]) + _u32words(self.qs) + _u32words(self.ist)

    def lda_run(self, y1, y2, th, ticks) -> None:
        self.inp.append(OP_LINIT)
        LQ.init(self.qf, self.si, self.lqc)
        IC.reset(self.lic)
        for k in range(len(y1)):
            a = (int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
            self.inp += bytes([OP_LSTEP]) + _words(a)
            s = LQ.step(self.qf, self.si, self.lqc, self.lic, *a)
            self.out += _words([s]) + _u32words(self.qf) + _u32words(self.si) + _u32words(self.lic)

    def calibrate(self, turns: int) -> None:
        self.inp += bytes([OP_CALIBRATE]) + _words([turns])


def golden_frames() -> tuple[np.ndarray, ...]:
    """The raw frames of the shipped fixed golden vectors: y1, y2, theta, tick (int64)."""
    with open(ROOT / "tests" / "vectors" / "model_fdi_fixed.csv", newline="") as f:
        rows = list(csv.reader(f))[1:]
    a = np.array([[int(r[2]), int(r[3]), int(r[4]), int(r[1])] for r in rows], dtype=np.int64)
    return a[:, 0], a[:, 1], a[:, 2], a[:, 3]


def drive(long_runs: int = 0) -> Writer:
    """The golden frames through both detectors, then ``long_runs`` simulated paper-protocol runs (faults, loads;
    23,600 frames each) through both."""
    w = Writer()
    g = golden_frames()
    w.model_run(*g)
    w.lda_run(*g)
    if long_runs:
        from idlemon.simbench import plant
        from idlemon.simbench import scenarios as S

        b = plant.simulate_batch(S.paper_runs(np.random.default_rng(5), long_runs))
        r1, r2, r3 = MQ.raw_inputs(b.y1, b.y2, b.theta)
        ticks = np.arange(r1.shape[1], dtype=np.int64)
        for i in range(long_runs):
            w.model_run(r1[i], r2[i], r3[i], ticks)
            w.lda_run(r1[i], r2[i], r3[i], ticks + 400)
    return w
