"""The paper protocol through the C port: the evaluation's methods with their per-run loops in C.

``CModelMethod`` and ``CLdaMethod`` are the float32 model-based and data-driven methods (fdi_model, fdi_lda) whose
batch loops run in the C port's host library (firmware_c/batch.c): ``idm_mfdi_eval_runs`` (the model-based
detector's envelopes, first alarms and residual traces: fit, validation and test), ``idm_lda_eval_halves`` (the
data-driven threshold sweep over half-frame means) and ``idm_lda_eval_runs`` (its per-sample step, input check
included: the test runs' first alarms). Everything around the loops (simulation, fits, ROC, rates) is the shared
Python code, so every figure equals the Python float32 methods' (a test checks it). The runs of a chunk are split
over two threads (ctypes releases the GIL; each thread a range of runs, no shared state).
"""

from __future__ import annotations

import ctypes as C
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import lda_detector, model_fdi
from idlemon.firmware.host import c_core
from idlemon.simbench import fdi_eval as E
from idlemon.simbench.fdi_lda import LdaMethod
from idlemon.simbench.fdi_model import ModelMethod

P = C.c_void_p
u32, i32, i64 = C.c_uint32, C.c_int32, C.c_int64
THREADS = 2
# the methods with a C version (the fault estimator has none yet)
METHODS = ("model", "lda")

_DLL: C.CDLL | None = None


def library() -> C.CDLL:
    """The host library with the evaluation's prototypes (``c_core.CLibraryMissing`` naming `make cport`)."""
    global _DLL
    if _DLL is None:
        dll = c_core.load()
        for name, args in (("idm_mfdi_eval_runs", [P, P, P, P, P, u32, u32, u32, P, i64, i64, u32, P, P, P, P, P,
                                                   C.c_bool, P, P]),
                           ("idm_lda_eval_runs", [P, P, P, P, P, P, u32, u32, u32, i32, P]),
                           ("idm_lda_eval_halves", [P, P, P, P, P, u32, u32, u32, i32, i32, P])):  # fmt: skip
            fn = getattr(dll, name)
            fn.restype, fn.argtypes = None, args
        _DLL = dll
    return _DLL


def _f32(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


def _i32(a) -> np.ndarray:
    """An integer calibration array (CALIB_I, int64 in the core) as the C struct's int32_t members."""
    return np.ascontiguousarray(a, dtype=np.int32)


def _split(n: int, call) -> None:
    """call(r0, r1) over THREADS ranges of the n runs."""
    edges = np.linspace(0, n, THREADS + 1).astype(int)
    parts = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
    if len(parts) <= 1:
        for a, b in parts:
            call(a, b)
        return
    with ThreadPoolExecutor(len(parts)) as ex:
        for f in [ex.submit(call, a, b) for a, b in parts]:
            f.result()


class CModelMethod(ModelMethod):
    """The float32 model-based method, its per-run loop in C."""

    def __init__(self, dtype=np.float32):
        if np.dtype(dtype) != np.float32:
            raise ValueError("the C port is float32")
        super().__init__(np.float32)
        self._dll = library()

    def _run(self, chunk: E.Chunk, cal: np.ndarray, trace: bool):
        n, k = chunk.y1.shape
        first = np.empty((n, 2), np.int64)
        pre, win, pre_oth = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
        n_env = int(round(E.WINDOW_S / E.TS)) // E.ENV_STEP * 3  # as ModelMethod._run
        env = np.empty((n, 2, n_env))
        tv = np.empty((n if trace else 0, k))
        tp = np.empty((n if trace else 0, k))
        y1, y2, th = (_f32(a) for a in (chunk.y1, chunk.y2, chunk.theta))
        cal, cali = _f32(cal), _i32(model_fdi.make_cal_i())
        onset = np.ascontiguousarray(chunk.onset_k, dtype=np.int64)
        win_k = int(round(E.WINDOW_S / E.TS))
        fn = self._dll.idm_mfdi_eval_runs
        ptrs = [a.ctypes.data for a in (first, pre, win, env, pre_oth)]
        _split(n, lambda a, b: fn(cal.ctypes.data, cali.ctypes.data, y1.ctypes.data, y2.ctypes.data,
                                  th.ctypes.data, k, a, b, onset.ctypes.data, win_k, E.ENV_STEP, n_env, *ptrs, trace,
                                  tv.ctypes.data if trace else None, tp.ctypes.data if trace else None))  # fmt: skip
        return E.ChunkStats(pre, win, env, first, pre_oth), tv, tp

    def step_ns_per_frame(self, repeat: int = 20) -> float:
        return model_step_ns_per_frame(repeat)


class CLdaMethod(LdaMethod):
    """The float32 data-driven method, its threshold sweep and per-sample loop in C."""

    def __init__(self, dtype=np.float32, **kwargs):
        if np.dtype(dtype) != np.float32:
            raise ValueError("the C port is float32")
        super().__init__(np.float32, **kwargs)
        self._dll = library()
        self._ical = _f32(IC.make_cal(np.float32))

    def half_alarms(self, cal_arr: np.ndarray, hp, ht, hn, tick0: int) -> np.ndarray:
        cal_arr, cali = _f32(cal_arr), _i32(self.cal_int())
        # centred in float64 and rounded to float32 per half, as eval_lda.half_alarms and halves_one do
        hpc, htc, hnc = (_f32(a - float(cal_arr[i])) for a, i in ((hp, lda_detector.K_X0_P),
                                                                   (ht, lda_detector.K_X0_T),
                                                                   (hn, lda_detector.K_N_SET)))  # fmt: skip
        n, n_h = hpc.shape
        al = np.empty((n, 3), dtype=np.int64)
        fn = self._dll.idm_lda_eval_halves
        _split(n, lambda a, b: fn(cal_arr.ctypes.data, cali.ctypes.data, hpc.ctypes.data, htc.ctypes.data,
                                  hnc.ctypes.data, n_h, a, b, int(cali[lda_detector.KI_HALF]), tick0,
                                  al.ctypes.data))  # fmt: skip
        return al

    def sample_alarms(self, cal_arr: np.ndarray, y1, y2, theta, tick0: int) -> np.ndarray:
        cal_arr, cali = _f32(cal_arr), _i32(self.cal_int())
        y1, y2, th = (_f32(a) for a in (y1, y2, theta))
        n, k = y1.shape
        al = np.empty((n, 3), dtype=np.int64)
        fn = self._dll.idm_lda_eval_runs
        _split(n, lambda a, b: fn(cal_arr.ctypes.data, cali.ctypes.data, self._ical.ctypes.data, y1.ctypes.data,
                                  y2.ctypes.data, th.ctypes.data, k, a, b, tick0, al.ctypes.data))  # fmt: skip
        return al

    def step_ns_per_frame(self, repeat: int = 20) -> float:
        return lda_step_ns_per_frame(self.cal_array(1.0, 1.0), repeat, self.cal_int())


def _fig3_run(n_frames: int = 23600):
    from idlemon.simbench import plant
    from idlemon.simbench import scenarios as S

    b = plant.simulate_batch(S.named("fig3-faulty").table)
    return tuple(_f32(a[0, :n_frames]) for a in (b.y1, b.y2, b.theta))


def _median_ns(call, n: int, repeat: int) -> float:
    import time

    call()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        call()
        times.append(time.perf_counter() - t)
    return 1e9 * float(np.median(times)) / n


def model_step_ns_per_frame(repeat: int = 20) -> float:
    """idm_mfdi_step in the C loop (idm_mfdi_run_frames) over the Figure-3 faulty run, ns per frame (median)."""
    dll = library()
    fn = dll.idm_mfdi_run_frames
    fn.restype, fn.argtypes = None, [P] * 9 + [u32]
    y1, y2, th = _fig3_run()
    ticks = np.arange(y1.size, dtype=np.int32)
    dec = np.empty(y1.size, dtype=np.int32)
    cal, cali = _f32(model_fdi.make_cal(np.float32)), _i32(model_fdi.make_cal_i())
    st, ist = np.zeros(model_fdi.NF, np.float32), np.zeros(model_fdi.NI, np.int32)
    reset = dll.idm_mfdi_reset
    reset.restype, reset.argtypes = None, [P, P]

    def run():
        reset(st.ctypes.data, ist.ctypes.data)
        fn(st.ctypes.data, ist.ctypes.data, cal.ctypes.data, cali.ctypes.data, y1.ctypes.data, y2.ctypes.data,
           th.ctypes.data, ticks.ctypes.data, dec.ctypes.data, y1.size)  # fmt: skip

    return _median_ns(run, y1.size, repeat)


def lda_step_ns_per_frame(cal_arr: np.ndarray, repeat: int = 20, cali: np.ndarray | None = None) -> float:
    """idm_lda_step (input check included) in the C loop over the Figure-3 faulty run, ns per frame (median);
    cali: the integer constants (default the calibration table's)."""
    dll = library()
    y1, y2, th = _fig3_run()
    al = np.empty((1, 3), dtype=np.int64)
    cal_arr, ical = _f32(cal_arr), _f32(IC.make_cal(np.float32))
    cali = _i32(lda_detector.make_cal_i() if cali is None else cali)
    fn = dll.idm_lda_eval_runs
    return _median_ns(lambda: fn(cal_arr.ctypes.data, cali.ctypes.data, ical.ctypes.data, y1.ctypes.data,
                                 y2.ctypes.data, th.ctypes.data, y1.size, 0, 1, 400, al.ctypes.data),
                      y1.size, repeat)  # fmt: skip


def method(name: str):
    """The C version of an evaluation method (``METHODS``)."""
    if name == "model":
        return CModelMethod()
    if name == "lda":
        return CLdaMethod()
    raise ValueError(f"no C version of the {name} method")
