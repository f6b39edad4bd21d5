"""The vector files (firmware_c/gen/blockvectors.py) through the Python core, the host C runner and the Cortex-M4F
build on QEMU mps2-an386: the three result streams identical byte for byte. The block-level file: a seeded drive
through the frame codec, supervision, input check, CUSUM, DTC memory with its NVM image and the OBD handler, the
clock crossing the 32-bit wrap. The whole-monitor file: a faulty two-cycle drive of the monitor step (frames as the
simulator ECU encodes them, bad frames, foreign IDs, a silence, watchdog ticks, OBD requests with a clear, the
clock crossing the wrap), each call's events, output and state CRC, and the whole state at check points; and some
scenarios of the float32 golden vectors of the whole monitor with their calibration changes and restores. Skips,
naming the Debian packages, where the cross tools or QEMU are absent."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from .cbind import gen_module

qemu = gen_module("qemu")
blockvectors = gen_module("blockvectors")


def _blocks_ran(counts):
    assert counts[blockvectors.OP_SUP_FRAME][0] == 1500  # every call ran on the target
    assert counts[blockvectors.OP_OBD][0] == len(blockvectors.OBD_REQUESTS) + 1  # each request once, and a clear


def _monitor_ran(counts):
    n_sensor = counts[blockvectors.OP_N + 1][0]
    assert counts[blockvectors.OP_MON_STEP][0] > n_sensor > 4000  # every frame ran on the target
    assert counts[blockvectors.OP_MON_TICK][0] > 0 and counts[blockvectors.OP_MON_OBD][0] > 5


def _golden_ran(counts):
    assert counts[blockvectors.OP_MON_STEP][0] > 2000 and counts[blockvectors.OP_MON_TICK][0] > 0


# scenarios of the float32 golden vectors (blockvectors.golden_drive): gaps and resyncs, silences without ticks,
# calibration changes (the linear model, the shortest half-frames), a restart from an NVM image and learned values
GOLDEN = ("gaps", "silence_end", "variants", "restart", "lda_saturation")
# the vector files: how each is written, and what its target run must have counted
DRIVES = {"blocks": (blockvectors.drive, {}, _blocks_ran),
          "monitor": (blockvectors.monitor_drive, {"seconds": 12.0}, _monitor_ran),
          "golden": (blockvectors.golden_drive, {"only": GOLDEN}, _golden_ran)}  # fmt: skip


@pytest.fixture(scope="module", params=sorted(DRIVES))
def vectors(request, tmp_path_factory, clib):
    drive, kwargs, ran = DRIVES[request.param]
    w = drive(**kwargs)
    d = tmp_path_factory.mktemp(request.param)
    (d / "vectors.bin").write_bytes(bytes(w.inp))
    return d, bytes(w.out), ran


def test_host_runner_matches_python(vectors):
    d, want, _ = vectors
    assert qemu.run_host(d) == 0
    got = (d / "results.bin").read_bytes()
    assert len(got) == len(want) > 100_000
    assert got == want


def test_cortex_m4f_matches_python_and_host(vectors):
    miss = qemu.missing()
    if miss:
        pytest.skip(f"the target check needs the Debian packages {', '.join(miss)}")
    d, want, ran = vectors
    qemu.make("target")
    (d / "results.bin").unlink(missing_ok=True)
    rc, text = qemu.run_target(d)
    assert rc == 0, text
    assert (d / "results.bin").read_bytes() == want
    ran(qemu.op_counts(text))


# the float32 blocks of the per-frame path: on the Cortex-M4F (single-precision FPU) a double in them would be a
# call into the software floating-point library (__aeabi_dadd, __aeabi_f2d, ...); the rest of the target image
# (the OBD handler, the calibration) calls none either
FLOAT_BLOCKS = ("input_check", "cusum", "manifold", "uio", "smo", "model_fdi", "lda_detector", "monitor", "frames",
                "dtc")  # fmt: skip
SOFT_DOUBLE = re.compile(r"^__aeabi_(d[a-z0-9]+|[a-z0-9]+2d)$")


def test_float_blocks_call_no_soft_double_on_the_target():
    miss = qemu.missing()
    if miss:
        pytest.skip(f"the target check needs the Debian packages {', '.join(miss)}")
    qemu.make("target")
    build = Path(qemu.CDIR) / "build" / "m4"
    found = {}
    # the float blocks, and every other object of the target image (the OBD handler's PID scalings included)
    image = sorted(o.removesuffix(".o") for o in qemu.image_objects("m4"))
    assert set(FLOAT_BLOCKS) <= set(image) and "obd_service" in image
    for block in image:
        r = subprocess.run(["arm-none-eabi-nm", "-u", str(build / f"{block}.o")], capture_output=True, text=True,
                           check=True)  # fmt: skip
        syms = [line.split()[-1] for line in r.stdout.splitlines() if line.strip()]
        if block in FLOAT_BLOCKS:  # the listing works (most blocks call something)
            assert syms or block in ("manifold", "cusum", "frames", "input_check"), block
        found[block] = [s for s in syms if SOFT_DOUBLE.match(s)]
    assert found == {b: [] for b in image}


def test_decoded_samples_are_the_same_float_without_a_double():
    """The C monitor hands the detectors raw / units in float (monitor.c MON_*_UNITS); the reference decodes
    raw * factor in double and rounds that to float32: the same float for every raw value of the four signals."""
    import numpy as np
    from idlemon.firmware.core import frames as F

    for sc, units, raw in ((F.MAP, 100, np.arange(0, 65536)), (F.SPEED, 4, np.arange(-32768, 32768)),
                           (F.IAC, 1000, np.arange(0, 65536)), (F.COOLANT, 10, np.arange(-32768, 32768))):
        ref = (raw.astype(np.float64) * sc.factor).astype(np.float32)
        c = raw.astype(np.float32) / np.float32(units)
        assert np.array_equal(ref.view(np.uint32), c.view(np.uint32)), sc
