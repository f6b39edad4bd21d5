"""The fixed-point vector file (firmware_c/gen/qvectors.py: the shipped fixed golden vectors through both
fixed-point detectors) through the Python models, the host C runner and the Cortex-M3 build (no FPU) on QEMU
mps2-an385: the three result streams identical byte for byte; and the Cortex-M3 build is integer only (make
fixed-check). Skips, naming the Debian packages, where the cross tools or QEMU are absent."""

from __future__ import annotations

import fcntl
import re
import subprocess

import pytest

from .cbind import CDIR, gen_module

qemu = gen_module("qemu")
qvectors = gen_module("qvectors")


def _make(*targets: str) -> subprocess.CompletedProcess:
    """make in firmware_c under a lock file (parallel test processes build the same objects)."""
    (CDIR / "build").mkdir(exist_ok=True)
    with open(CDIR / "build" / ".fixed-make.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return subprocess.run(["make", "-s", "-C", str(CDIR), *targets], capture_output=True, text=True)


@pytest.fixture(scope="module")
def vectors(tmp_path_factory, qlib):
    w = qvectors.drive()
    d = tmp_path_factory.mktemp("qvectors")
    (d / "vectors.bin").write_bytes(bytes(w.inp))
    return d, bytes(w.out)


def test_host_runner_matches_python(vectors):
    d, want = vectors
    assert qemu.run_host(d, qemu.FIXED_HOST_RUNNER) == 0
    got = (d / "results.bin").read_bytes()
    assert len(got) == len(want) > 100_000
    assert got == want


def _need_target():
    miss = qemu.missing()
    if miss:
        pytest.skip(f"the target check needs the Debian packages {', '.join(miss)}")


def test_cortex_m3_matches_python_and_host(vectors):
    _need_target()
    d, want = vectors
    r = _make("fixed-target")
    assert r.returncode == 0, r.stdout + r.stderr
    (d / "results.bin").unlink(missing_ok=True)
    rc, text = qemu.run_target(d, elf=qemu.FIXED_ELF, board="mps2-an385")
    assert rc == 0, text
    assert (d / "results.bin").read_bytes() == want
    counts = qemu.op_counts(text)
    n = len(qvectors.golden_frames()[0])
    assert counts[qvectors.OP_MSTEP][0] == counts[qvectors.OP_LSTEP][0] == n  # every step ran on the target


SOFT_FLOAT = re.compile(r"__aeabi_(f|d|[ui]*l?2[fd])")  # the pattern of make fixed-check


def test_cortex_m3_build_is_integer_only(tmp_path):
    """make fixed-check: no float type in the preprocessed sources, no soft-float routine referenced or linked;
    the pattern it looks for is found in an object that does use floating point (so the check can fail)."""
    _need_target()
    r = _make("fixed-check")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "integer only" in r.stdout
    src = tmp_path / "f.c"
    src.write_text("float f(float a, int b) { return a / (float)b; }\n")
    subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", "-c", "-o",
                    str(tmp_path / "f.o"), str(src)], check=True)  # fmt: skip
    nm = subprocess.run(["arm-none-eabi-nm", "-u", str(tmp_path / "f.o")], capture_output=True, text=True, check=True)
    assert SOFT_FLOAT.search(nm.stdout)


# scenarios of the fixed golden vectors with frames, ticks, clears (one refused), restores and calibration changes
# (the whole file: firmware_c/gen/target_figures.py, the C replay of every call: test_c_monitor_q_vectors.py)
SOME = ("faulty_two_cycles", "lost_comm", "obd", "variants", "restart")


@pytest.fixture(scope="module")
def monitor_vectors(tmp_path_factory, qlib):
    """Scenarios of the fixed golden vectors of the whole monitor (tests/vectors/monitor_q.txt.gz) as runner
    records."""
    w = qvectors.monitor_drive(only=SOME)
    d = tmp_path_factory.mktemp("qmonitor")
    (d / "vectors.bin").write_bytes(bytes(w.inp))
    return d, bytes(w.out)


def test_whole_monitor_host_runner_matches_python(monitor_vectors):
    d, want = monitor_vectors
    r = _make("build/host/qvecrun")
    assert r.returncode == 0, r.stdout + r.stderr
    assert qemu.run_host(d, qemu.FIXED_HOST_RUNNER) == 0
    got = (d / "results.bin").read_bytes()
    assert len(got) == len(want) > 36 * 7_000  # 36 bytes per call
    assert got == want


def test_whole_monitor_on_the_cortex_m3_matches_python(monitor_vectors):
    _need_target()
    d, want = monitor_vectors
    r = _make("fixed-target")
    assert r.returncode == 0, r.stdout + r.stderr
    (d / "results.bin").unlink(missing_ok=True)
    rc, text = qemu.run_target(d, 300.0, qemu.FIXED_ELF, "mps2-an385")
    assert rc == 0, text
    assert (d / "results.bin").read_bytes() == want
    counts = qemu.op_counts(text)
    assert counts[qvectors.OP_QSTEP][0] + counts[qvectors.OP_QSTEP_OTHER][0] == sum(qemu.step_histogram(text).values())


def test_cortex_m3_build_with_the_estimator_runs_its_golden_vectors(tmp_path, qlib):
    """The Cortex-M3 build with the fault estimator (build/m3e/, `make fixed-target-est`: its integer-only checks
    included): the estimator's golden vectors (two cycles through the key-on check) give on QEMU the Python
    model's decision and every state word after every frame, byte for byte."""
    _need_target()
    r = _make("fixed-target-est")
    assert r.returncode == 0, r.stdout + r.stderr
    w = qvectors.estimator_drive()
    (tmp_path / "vectors.bin").write_bytes(bytes(w.inp))
    elf = CDIR / "build" / "m3e" / "qvecrun.elf"
    rc, text = qemu.run_target(tmp_path, elf=elf, board="mps2-an385")
    assert rc == 0, text
    got = (tmp_path / "results.bin").read_bytes()
    assert len(got) == len(w.out) > 1_000_000 and got == bytes(w.out)
    n = sum(1 for _ in open(qvectors.ROOT / "tests" / "vectors" / "estimator_fixed.csv")) - 1
    assert qemu.op_counts(text)[qvectors.OP_ESTEP][0] == n  # every frame of both cycles ran on the target
