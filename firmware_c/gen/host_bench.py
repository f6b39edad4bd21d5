"""Prints the C port's speed on this host beside the numba core's, for the two detectors over one long run
(the same float32 inputs through both; the decisions and final states are compared, and must be identical).

C: one ctypes call into the batch entry point (firmware_c/batch.c, gcc -O2), so the figure is the C loop's;
numba: the reference's jitted loops (model_fdi.run_frames; lda_detector.run_one). Best of 3 runs each.
Run: ``.venv/bin/python firmware_c/gen/host_bench.py [--frames N]``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cbind  # noqa: E402
from cbind import ptr  # noqa: E402
from idlemon.firmware.core import input_check as IC  # noqa: E402
from idlemon.firmware.core import lda_detector as L  # noqa: E402
from idlemon.firmware.core import model_fdi as M  # noqa: E402
from idlemon.firmware.host import lda_cal  # noqa: E402


def inputs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    y1 = (22.46 + rng.normal(0, 0.05, n)).astype(np.float32)
    y2 = (800 + rng.normal(0, 4, n)).astype(np.float32)
    th = (4.93 + rng.normal(0, 0.1, n)).astype(np.float32)
    y1[n // 2:] += np.float32(1.8)  # a MAP sensor bias half way: accommodation and alarms on the way
    ticks = np.arange(n, dtype=np.int64)
    return y1, y2, th, ticks


def best(fn, reps: int = 3) -> float:
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return min(t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200_000)
    n = ap.parse_args(argv).frames
    cbind.build()
    lib = cbind.Lib()
    y1, y2, th, ticks = inputs(n)
    t32 = ticks.astype(np.int32)
    # model-based detector
    cal = M.make_cal(np.float32)
    cal_i = M.make_cal_i()
    cal_ic = cal_i.astype(np.int32)
    dec_py = np.zeros(n, dtype=np.int64)
    dec_c = np.zeros(n, dtype=np.int32)
    st, ist = M.make_state(np.float32)
    cst, cist = np.zeros(M.NF, dtype=np.float32), np.zeros(M.NI, dtype=np.int32)

    def py_m():
        M.reset(st, ist)
        M.run_frames(st, ist, cal, cal_i, y1, y2, th, ticks, dec_py)

    def c_m():
        lib.mfdi_reset(ptr(cst), ptr(cist))
        lib.mfdi_run_frames(ptr(cst), ptr(cist), ptr(cal), ptr(cal_ic), ptr(y1), ptr(y2), ptr(th), ptr(t32),
                            ptr(dec_c), n)  # fmt: skip

    py_m()  # compile
    tp, tc = best(py_m), best(c_m)
    same_m = (dec_py == dec_c).all() and (st.view(np.uint32) == cst.view(np.uint32)).all()
    # data-driven detector with its input check
    lcal = lda_cal.load_array(dtype=np.float32)
    ical = IC.make_cal(np.float32)
    lci = L.make_cal_i()
    lci_c = lci.astype(np.int32)
    sf, si = L.new_state(np.float32)
    lic = IC.make_state()
    csf, csi, cic = np.zeros(L.NF, np.float32), np.zeros(L.NI, np.uint32), np.zeros(IC.NI, np.int32)
    sts = np.zeros(n, dtype=np.int32)

    def py_l():
        L.run_one(lcal, lci, ical, y1, y2, th, 0, sf, si, lic)

    def c_l():
        lib.lda_init(ptr(csf), ptr(csi), ptr(lcal), ptr(lci_c))
        lib.ic_reset(ptr(cic))
        lib.lda_run_frames(ptr(csf), ptr(csi), ptr(lcal), ptr(lci_c), ptr(cic), ptr(ical), ptr(y1), ptr(y2), ptr(th),
                           ptr(t32), ptr(sts), n)  # fmt: skip

    py_l()
    tpl, tcl = best(py_l), best(c_l)
    same_l = (sf.view(np.uint32) == csf.view(np.uint32)).all() and ((si & 0xFFFFFFFF) == csi).all()
    print(f"{n} frames, float32, best of 3 (this host; a shared machine, so figures vary by run)")
    print(f"{'detector':<28} {'numba ns/frame':>15} {'C ns/frame':>11} {'same bits':>10}")
    print(f"{'model-based (model_fdi)':<28} {tp / n * 1e9:>15.1f} {tc / n * 1e9:>11.1f} {str(bool(same_m)):>10}")
    print(f"{'data-driven (lda + check)':<28} {tpl / n * 1e9:>15.1f} {tcl / n * 1e9:>11.1f} {str(bool(same_l)):>10}")
    return 0 if (same_m and same_l) else 1


if __name__ == "__main__":
    sys.exit(main())
