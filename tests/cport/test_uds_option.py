"""The UDS services as a build option (IDM_WITH_UDS, obd_service.h): the core built without them (the default, the
core's target objects) answers J1979's services 01-0A as the J1979 kernel (obd_service.j1979_k) does and every
ISO 14229-1 request (10 14 19 22 3E) as a service it does not support (7F SID 11, silence to a functional
request), with the same DTC memory afterwards; its monitor gives the J1979 services the same live values (the
counters only service 22 reads: zeros); its objects are the build with the option's but for the OBD handler's and
the monitor's live values; a build without the option cannot include the dispatcher's header."""

from __future__ import annotations

import ctypes as C
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, live, obd_service
from idlemon.firmware.core import frames as F

from ..core.test_obd_handler_differential import lives, obd_cals, requests, ucals
from .cbind import CDIR, gen_module, make_lock, ptr
from .obd_bind import ARGS, Obd, dtc_words
from .test_c_obd import MEMORIES, OUT_SIZES, _kernel, _live

qemu = gen_module("qemu")
UDS_SIDS = (0x10, 0x14, 0x19, 0x22, 0x3E)


def _make_var(name: str) -> list[str]:
    line = next(x for x in (CDIR / "Makefile").read_text().splitlines() if x.startswith(f"{name} :="))
    return line.split(":=", 1)[1].split()


@pytest.fixture(scope="module")
def j1979_only(clib, tmp_path_factory):
    """The core's sources without the option (the Makefile's CORE_SRC) and the monitor's generated calibration as a
    host library: its J1979 handler, its default DTC calibration, the host library's OBD binding and the library."""
    assert "uds_service.c" not in _make_var("CORE_SRC") and _make_var("UDS_SRC") == ["uds_service.c"]
    lib = tmp_path_factory.mktemp("nouds") / "libnouds.so"
    r = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wshadow", "-Werror",
                        "-ffp-contract=off", "-fno-math-errno", "-O1", "-fPIC", "-shared", f"-I{CDIR}", "-o", str(lib),
                        *(str(CDIR / s) for s in [*_make_var("CORE_SRC"), *_make_var("MONCAL_SRC")])],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    d = C.CDLL(str(lib))
    f = d.idm_obd_j1979
    f.restype, f.argtypes = C.c_uint32, [*ARGS, C.c_bool]
    assert not hasattr(d, "idm_uds_handle") and not hasattr(d, "idm_obd_service_22")
    return f, C.cast(C.addressof(C.c_uint8.in_dll(d, "idm_dtc_cal_default")), C.c_void_p), Obd(clib), d


@settings(max_examples=150, deadline=None)
@given(requests, hst.booleans(), MEMORIES, lives, obd_cals, ucals, hst.booleans(), OUT_SIZES)
def test_the_core_without_uds_answers_j1979_as_the_kernel(j1979_only, req, functional, st, lv, cal, ucal, uds_dids,
                                                          out_size):  # fmt: skip
    f, dcal, obd, _ = j1979_only
    ci, cb = obd_service.cal_arrays(cal, ucal)
    lf32, _, li = _live(lv)
    uds = req[0] in UDS_SIDS
    if uds:  # a service this build does not serve (ISO 15031-5: no answer to a functional request)
        silent = functional or out_size < obd_service.MIN_ANSWER
        want, mem = (None if silent else bytes([0x7F, req[0], 0x11])), st
    else:
        want, mem = _kernel(req, functional, st, lf32, li, ci, cb, out_size, int(uds_dids))
    words = dtc_words(st)
    rq = (C.c_uint8 * len(req)).from_buffer_copy(req)
    out = (C.c_uint8 * out_size)()
    k = f(rq, len(req), functional, ptr(words), dcal, ptr(np.ascontiguousarray(lf32)), ptr(li),
          ptr(obd.cal(ci, cb)), out, out_size, uds_dids)  # fmt: skip
    got = bytes(out[:k]) if k else None
    where = (req.hex(), functional, out_size)
    assert got == want, where
    assert (words == dtc_words(mem)).all(), where


def _live_after(dll, stream) -> tuple[bytes, np.ndarray]:
    """A monitor of ``dll`` (its generated calibration) after the frames ``stream``: its live values' bytes and
    integer entries (idm_mon_live; the integer struct filled with 0x55 bytes before)."""
    mon = (C.c_uint8 * 8192)()  # more than either build's idm_mon_t
    cal = C.cast(C.addressof(C.c_uint8.in_dll(dll, "idm_mon_cal_default")), C.c_void_p)
    dll.idm_mon_init(mon, cal)
    for fid, data, now in stream:
        dll.idm_mon_step(mon, cal, C.c_uint32(fid), C.c_uint32(8), (C.c_uint8 * 8)(*data), C.c_uint32(now))
    lf, li = (C.c_uint8 * (4 * live.NLF))(), np.full(live.NLI, 0x55555555, dtype=np.uint32)
    dll.idm_mon_live(mon, cal, lf, ptr(li))
    return bytes(lf), li.view(np.int32)


def test_the_monitor_without_uds_gives_the_j1979_live_values(clib, j1979_only):
    """The same frames through the monitor of both builds: the same float live values and engine_running; the
    build without the option writes zeros for the counters only service 22 reads (have_supervision 0)."""
    stream = []
    for k in range(400):
        stream.append((F.SENSOR_ID, F.pack_sensors_raw(k % 16, 0, 3500 + k, 3200, 9000), 5 * k))
        if k % 20 == 0:
            stream.append((F.STATUS_ID, F.pack_status(k // 20 % 16, True, True, False, 1, 80.0, k / 200)[0], 5 * k))
    lf0, li0 = _live_after(j1979_only[3], stream)
    lf1, li1 = _live_after(clib.dll, stream)
    assert lf0 == lf1 and np.frombuffer(lf0, dtype=np.float32)[0] == np.float32(38.99)
    assert li0[live.I_ENGINE_RUNNING] == li1[live.I_ENGINE_RUNNING] == 1
    assert li1[live.I_HAVE_SUPERVISION] == 1 and li1[live.I_FRAMES_RX] == 400
    assert (np.delete(li0, live.I_ENGINE_RUNNING) == 0).all()


def test_the_option_changes_only_the_obd_handler_on_the_target():
    """build/m4/ (without the option) and build/m4u/ (with it: the target vector runner's objects): every object
    but the OBD handler's the same bytes, and in the monitor's only idm_mon_live, which fills service 22's counters
    in a build with the option: the target vectors run the core's own code but for those."""
    miss = qemu.missing()
    if miss:
        pytest.skip(f"the target check needs the Debian packages {', '.join(miss)}")
    with make_lock():  # the other workers' builds of firmware_c/ wait
        qemu.make("target")
    core, with_uds = qemu.image_objects("m4"), qemu.image_objects("m4u")
    assert with_uds == core | {"uds_service.o"}
    build = CDIR / "build"
    differ = sorted(o for o in core if (build / "m4" / o).read_bytes() != (build / "m4u" / o).read_bytes())
    assert differ == ["monitor.o", "obd_service.o"]
    secs = [_sections(build / b / "monitor.o") for b in ("m4", "m4u")]
    assert sorted(n for n in secs[0].keys() | secs[1].keys() if secs[0].get(n) != secs[1].get(n)) == [
        ".text.idm_mon_live"
    ]
    assert qemu.core_size(("obd_service.o",))["rom"] < qemu.core_size(("obd_service.o",), build="m4u")["rom"]


def _sections(obj) -> dict[str, bytes]:
    """The bytes of each code and constants section of an object (arm-none-eabi-objcopy)."""
    r = subprocess.run(["arm-none-eabi-size", "-A", str(obj)], capture_output=True, text=True, check=True)
    names = [p[0] for p in (x.split() for x in r.stdout.splitlines()) if p and p[0].startswith((".text", ".rodata"))]
    out = {}
    for n in names:
        with tempfile.NamedTemporaryFile() as f:
            subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", "-j", n, str(obj), f.name], check=True)
            out[n] = Path(f.name).read_bytes()
    return out


def test_the_dispatcher_needs_the_option(tmp_path):
    src = tmp_path / "x.c"
    src.write_text('#include "uds_service.h"\n')
    r = subprocess.run(["gcc", "-std=c99", "-fsyntax-only", f"-I{CDIR}", str(src)], capture_output=True, text=True)
    assert r.returncode != 0 and "IDM_WITH_UDS" in r.stderr
    r = subprocess.run(["gcc", "-std=c99", "-fsyntax-only", "-DIDM_WITH_UDS=1", f"-I{CDIR}", str(src)],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr


def test_a_memory_cleared_by_04_is_the_kernels(j1979_only):
    """The clear (04) of the build without the option on a memory with stored DTCs: the kernel's memory after it."""
    f, dcal, obd, _ = j1979_only
    st = dtc.init(dtc.make_cal())
    for idx in range(dtc.N_DTC):
        dtc.report(st, idx, True, 1000, 30.0, 800.0, 0.0, 10.0, 80.0)
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(), None)
    lf32, _, li = _live(obd_service.Live())
    want, mem = _kernel(b"\x04", False, st, lf32, li, ci, cb, 64, 0)
    words = dtc_words(st)
    out = (C.c_uint8 * 64)()
    k = f((C.c_uint8 * 1)(4), 1, False, ptr(words), dcal, ptr(lf32), ptr(li), ptr(obd.cal(ci, cb)), out, 64, False)
    assert bytes(out[:k]) == want == b"\x44"
    assert (words == dtc_words(mem)).all() and not (words == dtc_words(st)).all()
