"""The C fixed-point build (firmware_c/fixed/, integer only) from Python, through ctypes: every state and
calibration is an int32 array (the Python fixed-point models' int64 arrays narrowed word for word), the batch
entry points of its host library (firmware_c/build/host/libidq.so) for the evaluation, and single steps for the
differential tests.

The library is built from source (``make cport``); ``load`` raises ``c_core.CLibraryMissing`` naming that command
when it is absent. ``IDQ_C_LIB`` names another build."""

from __future__ import annotations

import ctypes as C
import os
from pathlib import Path

import numpy as np
from idlemon.firmware.host.c_core import CLibraryMissing

ROOT = Path(__file__).resolve().parents[2]
LIB = Path(os.environ.get("IDQ_C_LIB", ROOT / "firmware_c" / "build" / "host" / "libidq.so"))

_P = C.c_void_p
_I = C.c_int32
PROTOS = {
    "idq_mfdi_reset": (None, [_P, _P]),
    "idq_mfdi_step": (_I, [_P, _P, _P, _I, _I, _I, _I]),
    "idq_mfdi_learned": (None, [_P, _P, _P, _P]),
    "idq_mfdi_reset_learned": (None, [_P, _P, _P, _P]),
    "idq_mfdi_first_alarms": (None, [_P, _P, _P, _P, _I, _I, _P]),
    "idq_mfdi_run_frames": (None, [_P, _P, _P, _P, _P, _P, _P, _P, _I]),
    "idq_lda_init": (None, [_P, _P, _P]),
    "idq_ic_reset": (None, [_P]),
    "idq_lda_step": (_I, [_P, _P, _P, _P, _I, _I, _I, _I]),
    "idq_lda_learned": (None, [_P, _P, _P, _P]),
    "idq_lda_reset_learned": (None, [_P, _P, _P, _P]),
    "idq_lda_alarms": (None, [_P, _P, _P, _P, _I, _I, _I, _P]),
    "idq_lda_run_frames": (None, [_P, _P, _P, _P, _P, _P, _P, _P, _P, _I]),
    "idq_est_reset": (None, [_P, _P]),
    "idq_est_step": (_I, [_P, _P, _P, _I, _I, _I, _I]),
    "idq_est_learned": (None, [_P, _P, _P, _P]),
    "idq_est_reset_learned": (None, [_P, _P, _P, _P]),
    "idq_est_first_alarms": (None, [_P, _P, _P, _P, _I, _I, _I, _P, _P, _P]),
    "idq_est_run_frames": (None, [_P, _P, _P, _P, _P, _P, _P, _P, _I]),
}


class FixedLib:
    """The host library's functions, typed; arrays are passed as int32 numpy arrays (C-contiguous)."""

    def __init__(self, path: Path | None = None):
        p = Path(path) if path is not None else LIB
        if not p.is_file():
            raise CLibraryMissing(f"the C fixed-point library {p} is not built: run `make cport` (needs gcc, make)")
        try:
            self.dll = C.CDLL(str(p))
        except OSError as e:
            raise CLibraryMissing(f"the C fixed-point library {p} does not load ({e}): rebuild it with "
                                  "`make cport`") from e  # fmt: skip
        for name, (res, args) in PROTOS.items():
            fn = getattr(self.dll, name)
            fn.restype = res
            fn.argtypes = args
            setattr(self, name[4:], fn)


def i32(a) -> np.ndarray:
    """An integer array as C int32 words (values must fit; a uint32 entry keeps its bits)."""
    a = np.asarray(a, dtype=np.int64)
    return np.ascontiguousarray((a & 0xFFFFFFFF).astype(np.uint32).view(np.int32))


def ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def mfdi_first_alarms(lib: FixedLib, qc: np.ndarray, r1, r2, r3) -> np.ndarray:
    """First frames [n, 2] (valve either side, pressure; -1 none) of the C fixed model-based detector on raw runs
    [n, K] (ticks 0 .. K - 1), as simbench.fdi_fixed.first_alarms_fixed."""
    y1, y2, th = (i32(a) for a in (r1, r2, r3))
    n, k = y1.shape
    out = np.empty((n, 2), dtype=np.int32)
    q = i32(qc)
    lib.mfdi_first_alarms(ptr(q), ptr(y1), ptr(y2), ptr(th), n, k, ptr(out))
    return out.astype(np.int64)


def lda_alarms(lib: FixedLib, qc: np.ndarray, r1, r2, r3, tick0: int) -> np.ndarray:
    """Alarm ticks [n, 3] (valve, pressure, last detection; -1 none) of the C fixed LDA detector, as
    lda_q.run_batch."""
    y1, y2, th = (i32(a) for a in (r1, r2, r3))
    n, k = y1.shape
    out = np.empty((n, 3), dtype=np.int32)
    q = i32(qc)
    lib.lda_alarms(ptr(q), ptr(y1), ptr(y2), ptr(th), n, k, int(tick0), ptr(out))
    return out.astype(np.int64)


def est_first_alarms(lib: FixedLib, qc: np.ndarray, r1, r2, r3, traces: bool = False, threads: int = 2):
    """First frames [n, 2] (valve either side, MAP; -1 none) of the C fixed-point fault estimator on raw runs
    [n, K] (each from a reset, ticks 0 .. K - 1), as simbench.fdi_fixed.estimator_side_by_side's ``first_q``; with
    ``traces`` also its valve and MAP bias estimates after every frame (int32 [n, K] each, in U and P), else None.
    The runs are split over ``threads`` threads (ctypes releases the GIL; each a range of runs, no shared state)."""
    from concurrent.futures import ThreadPoolExecutor

    y1, y2, th = (i32(a) for a in (r1, r2, r3))
    n, k = y1.shape
    out = np.empty((n, 2), dtype=np.int32)
    fv = np.empty((n, k), dtype=np.int32) if traces else None
    fp = np.empty((n, k), dtype=np.int32) if traces else None
    q = i32(qc)
    pv, pp = (ptr(fv), ptr(fp)) if traces else (None, None)

    def call(a: int, b: int) -> None:
        lib.est_first_alarms(ptr(q), ptr(y1), ptr(y2), ptr(th), a, b, k, ptr(out), pv, pp)

    edges = [int(x) for x in np.linspace(0, n, max(1, threads) + 1)]
    parts = [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
    if len(parts) <= 1:
        for a, b in parts:
            call(a, b)
    else:
        with ThreadPoolExecutor(len(parts)) as ex:
            for f in [ex.submit(call, a, b) for a, b in parts]:
                f.result()
    return out.astype(np.int64), fv, fp
