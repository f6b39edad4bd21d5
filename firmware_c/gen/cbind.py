"""ctypes binding of the C port's host library (firmware_c/build/host/libidm.so): the differential tests
(tests/cport, through its loader) and the host benchmark (host_bench.py) use it.

ctypes rather than cffi: it is in the standard library (cffi is not installed here and would be one more
compiled dependency), the C API is flat (pointers to fixed-size structs of 32-bit words, scalars, byte buffers),
which ctypes covers without a declaration parser, and the tests need no speed from the binding (a batch entry
point in C is the fast path). The structs are handled as arrays of 32-bit words (every field of the state structs
is one int32_t / uint32_t / float), so a test compares them with the Python arrays word for word, bit for bit.
"""

from __future__ import annotations

import ctypes as C
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

CDIR = Path(__file__).resolve().parents[1]
ROOT = CDIR.parent
# IDM_C_LIB: another build of the same sources (e.g. with -fsanitize=undefined: docs/porting.md)
LIB = Path(os.environ.get("IDM_C_LIB", CDIR / "build" / "host" / "libidm.so"))

ABI = {"sup_state": 0, "sup_cal": 1, "ic_state": 2, "ic_cal": 3, "cusum_state": 4, "cusum_cal": 5,
       "dtc_state": 6, "dtc_cal": 7, "frames_cal": 8, "sensors": 9, "status": 10}  # fmt: skip

P = C.c_void_p
u8p = C.POINTER(C.c_uint8)
i32, u32, f32, f64, b = C.c_int32, C.c_uint32, C.c_float, C.c_double, C.c_bool

PROTOS = {
    "idm_abi_size": (C.c_size_t, [i32]),
    "idm_crc8_j1850": (C.c_uint8, [P, u8p, u32, C.c_uint8]),
    "idm_e2e_crc": (C.c_uint8, [P, u32, u8p]),
    "idm_counter_check": (i32, [P, i32, i32, C.POINTER(i32)]),
    "idm_to_raw": (b, [f64, P, C.POINTER(i32)]),
    "idm_pack_sensors_raw": (None, [P, i32, i32, i32, i32, i32, u8p]),
    "idm_pack_sensors": (i32, [P, P, i32, f64, f64, f64, u8p]),
    "idm_unpack_sensors": (None, [P, P, u8p, u32, P]),
    "idm_pack_status": (b, [P, P, i32, b, b, b, i32, f64, f64, u8p]),
    "idm_unpack_status": (None, [P, P, u8p, u32, P]),
    "idm_sup_reset": (None, [P]),
    "idm_sup_step_frame": (i32, [P, P, u32, i32, i32, i32]),
    "idm_sup_step_time": (i32, [P, P, u32]),
    "idm_sup_set_ignition": (None, [P, b]),
    "idm_sup_telemetry": (None, [P, P]),
    "idm_ic_reset": (None, [P]),
    "idm_ic_step": (i32, [P, P, f32, f32, f32, i32]),
    "idm_cusum_reset": (None, [P, P]),
    "idm_cusum_step": (b, [P, P, f32]),
    "idm_cusum_alarm": (b, [P, P]),
    "idm_mf_valve_flow": (f32, [P, f32]),
    "idm_mf_rate": (f32, [P, f32, f32, f32, f32]),
    "idm_mf_advance": (f32, [P, f32, f32, f32, f32, f32, f32, f32]),
    "idm_uio_init": (None, [P, P, f32, f32]),
    "idm_uio_step": (f32, [P, P, f32, f32, f32]),
    "idm_uio_resync": (f32, [P, P, f32, f32, f32]),
    "idm_smo_init": (None, [P, P, f32, f32]),
    "idm_smo_step": (f32, [P, P, f32, f32, f32]),
    "idm_smo_resync": (f32, [P, P, f32, f32]),
    "idm_mfdi_reset": (None, [P, P]),
    "idm_mfdi_step": (i32, [P, P, P, P, f32, f32, f32, i32]),
    "idm_mfdi_learned": (None, [P, P, P, P, P]),
    "idm_mfdi_reset_learned": (None, [P, P, P, P, P]),
    "idm_lda_init": (None, [P, P, P, P]),
    "idm_lda_step": (i32, [P, P, P, P, P, P, f32, f32, f32, i32]),
    "idm_lda_learned": (None, [P, P, P, P, P]),
    "idm_lda_reset_learned": (None, [P, P, P, P, P]),
    "idm_mfdi_run_frames": (None, [P, P, P, P, P, P, P, P, P, u32]),
    "idm_lda_run_frames": (None, [P, P, P, P, P, P, P, P, P, P, P, u32]),
    "idm_learned_to_image": (None, [P, u32, u32, u32, u8p]),
    "idm_learned_from_image": (i32, [u8p, u32, u32, u32, P]),
    "idm_learned_captures": (u32, [u8p, u32]),
    "idm_dtc_init": (None, [P]),
    "idm_dtc_report": (u32, [P, P, i32, b, u32, f64, f64, f64, f64, f64, f64, f64]),
    "idm_dtc_report_raw": (u32, [P, P, i32, b, u32, P]),
    "idm_dtc_set_monitor_raw": (i32, [P, P, i32, i32, b, b, i32, i32]),
    "idm_fe_reset": (None, [P, P]),
    "idm_fe_step": (i32, [P, P, P, P, f32, f32, f32, i32]),
    "idm_fe_learned": (None, [P, P, P, P]),
    "idm_fe_reset_learned": (None, [P, P, P, P]),
    "idm_dtc_cycle_start": (None, [P, P, u32, P]),
    "idm_dtc_cycle_end": (None, [P, P, b, P]),
    "idm_dtc_clear": (None, [P]),
    "idm_dtc_set_monitor_result": (i32, [P, P, P, i32, i32, f64, f64, f64]),
    "idm_crc32": (u32, [u8p, u32, u32]),
    "idm_dtc_to_image": (None, [P, P, u8p]),
    "idm_dtc_check_image": (i32, [u8p, u32, P]),
    "idm_dtc_from_image": (i32, [P, u8p, u32, P]),
}
DEFAULT_CALS = ("idm_frames_cal_default", "idm_sup_cal_default", "idm_ic_cal_default", "idm_dtc_cal_default",
                "idm_mfdi_cal_default", "idm_lda_cal_default", "idm_fe_cal_default", "idm_mfdi_cali_default",
                "idm_lda_cali_default", "idm_fe_cali_default",
                # the scaled conveniences' scalings (cal_scaled.c: host code)
                "idm_frames_scale_default", "idm_dtc_scale_default")


def build() -> None:
    """make -C firmware_c host (a no-op when up to date); raises with the compiler's output on failure."""
    r = subprocess.run(["make", "-s", "-C", str(CDIR), "host"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"building the C port failed:\n{r.stdout}\n{r.stderr}")


def missing_tools() -> list[str]:
    return [t for t in ("gcc", "make") if shutil.which(t) is None]


class Lib:
    """The loaded library with its prototypes and its default calibrations (addresses in the library)."""

    def __init__(self, path: Path = LIB):
        self.dll = C.CDLL(str(path))
        for name, (res, args) in PROTOS.items():
            fn = getattr(self.dll, name)
            fn.restype, fn.argtypes = res, args
            setattr(self, name[4:], fn)
        for name in DEFAULT_CALS:
            # idm_ic_cal_default is the model-based calibration's first member, ic (cal_default.h)
            sym = "idm_mfdi_cal_default" if name == "idm_ic_cal_default" else name
            setattr(self, name[4:], C.cast(C.addressof(C.c_uint8.in_dll(self.dll, sym)), P))

    def size(self, what: str) -> int:
        return int(self.abi_size(ABI[what]))

    def words(self, what: str, dtype=np.uint32) -> np.ndarray:
        """A zeroed buffer for one struct, as 32-bit words (pass ``ptr(buf)``)."""
        n = self.size(what)
        assert n % 4 == 0
        return np.zeros(n // 4, dtype=dtype)


def ptr(arr: np.ndarray) -> C.c_void_p:
    return C.c_void_p(arr.ctypes.data)


def bytes_in(data: bytes) -> C.Array:
    return (C.c_uint8 * max(1, len(data))).from_buffer_copy(data if data else b"\0")


def u8buf(n: int) -> C.Array:
    return (C.c_uint8 * n)()


def u32view(arr: np.ndarray) -> np.ndarray:
    """The Python int64 (or float32) state as the 32-bit words a C struct holds."""
    if arr.dtype == np.float32:
        return arr.view(np.uint32).copy()
    return (np.asarray(arr, dtype=np.int64) & 0xFFFFFFFF).astype(np.uint32)


def gen_module(name: str):
    """A module of firmware_c/gen/ (the C port's Python tooling, not part of the installed package)."""
    import importlib.util
    import sys

    key = f"firmware_c_gen_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, CDIR / "gen" / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod
        spec.loader.exec_module(mod)
    return sys.modules[key]
