"""Prints the C port's Cortex-M4F figures: ROM and RAM of the core's objects (arm-none-eabi-size; the core without
the UDS services against the budget, the build with them beside), the monitor state's size, and guest instructions
per call on QEMU mps2-an386 (-icount shift=0, SysTick read around every call: 40 instructions per count, so a
single call's figure is +/-40; the means are over all calls): per block over the
block-level vector file, and per whole monitor frame (idm_mon_step: typical and worst case) over the faulty
two-cycle drive of the step benchmark, the tick and an OBD request on the monitor's memory; then beside them the
fixed-point build's on the Cortex-M3 (no FPU, QEMU mps2-an385): ROM and RAM of its objects, its state RAM, and
instructions per frame of each detector over the fixed golden vectors and two simulated paper-protocol runs
(faults, loads; 23,600 frames each), checked bit for bit against the Python models; and the whole fixed-point
monitor's: ROM, state RAM and instructions per call over the fixed golden vectors and the faulty two-cycle drive;
then the Cortex-M3 build with the fixed-point fault estimator (IDQ_WITH_ESTIMATOR, build/m3e/): ROM and RAM, state
RAM, instructions per frame of the estimator over its golden vectors and the two simulated runs, and of the whole
monitor with it as the source of every DTC over the faulty two-cycle drive, bit for bit against the Python models.

Run: ``.venv/bin/python firmware_c/gen/target_figures.py`` (or ``make cport-figures``)."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import blockvectors  # noqa: E402
import qemu  # noqa: E402
import qvectors  # noqa: E402

BUDGET = {"rom": 16384, "ram": 1024, "instr": 1500}  # the targets: ROM of the core, state, worst frame


def _percentile(hist: dict[int, int], p: float) -> int:
    n = sum(hist.values())
    acc = 0
    for c in sorted(hist):
        acc += hist[c]
        if acc >= p * n:
            return c * qemu.INSTR_PER_SYSTICK
    return 0


def _run(inp: bytes, want: bytes, extra: bytes = b"") -> tuple[int, bool, str]:
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "vectors.bin").write_bytes(inp + extra)
        rc, text = qemu.run_target(Path(d), timeout_s=300.0)
        same = (Path(d) / "results.bin").read_bytes() == want
    return rc, same, text


def main() -> int:
    miss = qemu.missing()
    if miss:
        print(f"needs the Debian packages: {', '.join(miss)}")
        return 2
    qemu.make("target")
    k = qemu.INSTR_PER_SYSTICK
    size = qemu.core_size()
    obd = qemu.core_size(("obd_service.o",))
    left = BUDGET["rom"] - size["rom"]
    print(f"core on Cortex-M4F (-Os, {size['objects']} objects, build/m4/: the J1979 handler, no UDS services, "
          f"IDM_WITH_UDS 0): ROM (text + rodata) {size['rom']} bytes (target {BUDGET['rom']}: "
          f"{'met' if left >= 0 else 'missed'}, {abs(left)} bytes {'left' if left >= 0 else 'over'}), RAM (data + "
          f"bss) {size['ram']} bytes")  # fmt: skip
    print(f"  of it the J1979 handler (obd_service.o): ROM {obd['rom']} bytes; without it "
          f"{size['rom'] - obd['rom']} bytes")  # fmt: skip
    per = ", ".join(f"{n[:-2]} {qemu.core_size((n,))['rom']}" for n in sorted(qemu.image_objects("m4") or ()))
    print(f"  by object: {per}")
    uds = qemu.core_size(build="m4u")
    diff = ", ".join(f"{n[:-2]} +{qemu.core_size((n,), build='m4u')['rom'] - qemu.core_size((n,))['rom']}"
                     for n in ("obd_service.o", "monitor.o"))  # fmt: skip
    print(f"  the core with the UDS services (IDM_WITH_UDS 1, build/m4u/: the dispatcher, service 22 and its DIDs; "
          f"the target vector runner's objects): {uds['objects']} objects, ROM {uds['rom']} bytes "
          f"(+{uds['rom'] - size['rom']}: uds_service.o {qemu.core_size(('uds_service.o',), build='m4u')['rom']}, "
          f"{diff}), RAM {uds['ram']} bytes")  # fmt: skip
    mcal = qemu.core_size(("mon_cal_default.o",), build="m4/scaled")
    print(f"  the monitor's generated calibration (idm_mon_cal_default, mon_cal_default.o; not one of the core's "
          f"objects): ROM {mcal['rom']} bytes")  # fmt: skip
    for build, what in (("m4", "the J1979 handler"), ("m4u", "the dispatcher, with the UDS services")):
        img = qemu.image_size(build)
        print(f"  a firmware image linked from the API with {what} (target/image.c, --gc-sections, build/{build}/): "
              f"ROM {img['rom'] - img['main']} bytes without its main ({img['main']}), the C library's memset / "
              f"memcmp ({img['libc']}) and the monitor's calibration in it, {img['soft_float']} software "
              f"floating-point routines")  # fmt: skip
    est = qemu.core_size(build="m4e")
    fe = qemu.core_size(("fault_estimator.o",), build="m4e")
    print(f"  the core has no fault estimator (IDM_WITH_ESTIMATOR 0); the build with it "
          f"({est['objects']} objects): ROM {est['rom']} bytes (+{est['rom'] - size['rom']}: fault_estimator.o "
          f"{fe['rom']}, its calibration and the monitor's wiring), RAM {est['ram']} bytes")  # fmt: skip
    w = blockvectors.drive()
    turns = 1_000_000
    # the block vector file, then a loop of 2 * turns instructions (the runner writes nothing for it)
    cal_rec = bytes([blockvectors.OP_CALIBRATE]) + turns.to_bytes(4, "little")
    rc, same, text = _run(bytes(w.inp), bytes(w.out), cal_rec)
    print(f"block vectors on the target: exit {rc}, results {'identical to' if same else 'DIFFERENT from'} the "
          f"Python core's")  # fmt: skip
    counts = qemu.op_counts(text)
    _, ticks, _ = counts.pop(blockvectors.OP_CALIBRATE)
    print(f"SysTick check: a loop of {2 * turns} instructions took {ticks} counts: "
          f"{2 * turns / ticks:.2f} instructions per count (taken as {k})")
    print(f"{'block call':<30} {'calls':>6} {'instr mean':>11} {'instr max':>10}")
    for op, (n, total, top) in sorted(counts.items()):
        print(f"{blockvectors.OP_NAMES.get(op, str(op)):<30} {n:>6} {total * k / n:>11.0f} {top * k:>10}")
    m = blockvectors.monitor_drive()
    rc2, same2, text2 = _run(bytes(m.inp), bytes(m.out))
    print(f"\nwhole monitor on the target (the step benchmark's faulty two-cycle drive, {len(m.inp):,} bytes of "
          f"records): exit {rc2}, results {'identical to' if same2 else 'DIFFERENT from'} the Python float32 "
          f"core's")  # fmt: skip
    recs = qemu.op_records(text2)
    print(f"{'monitor call':<30} {'calls':>6} {'instr mean':>11} {'instr max':>10}")
    for op, (n, total, top, _at) in sorted(recs.items()):
        print(f"{blockvectors.OP_NAMES.get(op, str(op)):<30} {n:>6} {total * k / n:>11.0f} {top * k:>10}")
    hist = qemu.step_histogram(text2)
    n_over = sum(v for c, v in hist.items() if c * k > BUDGET["instr"])
    print(f"monitor step, any frame: median {_percentile(hist, 0.5)}, 99th percentile {_percentile(hist, 0.99)}, "
          f"max {recs[blockvectors.OP_MON_STEP][2] * k} instructions; {n_over} of {sum(hist.values())} frames over "
          f"{BUDGET['instr']}")  # fmt: skip
    print(f"monitor state (idm_mon_t, the target image's): {qemu.mon_state_size()} bytes (target {BUDGET['ram']}; "
          f"with the estimator built in, 4 more for the pointer to its state, idm_fe_t, the caller's)")
    ok_fixed = fixed_figures()
    return 0 if rc == 0 and same and rc2 == 0 and same2 and ok_fixed else 1


def fixed_figures(long_runs: int = 2, turns: int = 1_000_000) -> bool:
    """The fixed-point build on the Cortex-M3: sizes, state RAM, instructions per frame; True if bit-identical."""
    from idlemon.firmware.core import input_check, lda_detector, model_fdi
    from idlemon.firmware.core.fixed import qspec

    qemu.make("fixed-target", "fixed-check")
    size = qemu.core_size(("model_fdi_q.o", "lda_q.o"), build="m3")  # the two detectors
    m_state = 4 * (qspec.NQ + model_fdi.NI)
    l_state = 4 * (qspec.NQL + lda_detector.NI + input_check.NI)
    print(f"fixed-point detectors on Cortex-M3 (-Os, soft-float ABI, no FPU; {size['objects']} objects, integer only: "
          f"make fixed-check): ROM (text + rodata) {size['rom']} bytes, RAM (data + bss) {size['ram']} bytes")
    print(f"  state RAM (caller-owned int32 arrays): model-based {m_state} bytes, data-driven {l_state} bytes "
          f"(with its input check), both {m_state + l_state} bytes (target <= 1024); calibration "
          f"{4 * (qspec.NQC + qspec.NQLC)} bytes (int32, constant)")  # fmt: skip
    w = qvectors.drive(long_runs)
    w.calibrate(turns)
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "vectors.bin").write_bytes(bytes(w.inp))
        rc, text = qemu.run_target(Path(d), 300.0, qemu.FIXED_ELF, "mps2-an385")
        same = (Path(d) / "results.bin").read_bytes() == bytes(w.out)
    print(f"Cortex-M3 run: exit {rc}, results {'identical to' if same else 'DIFFERENT from'} the Python fixed-point "
          "models'")  # fmt: skip
    counts = qemu.op_counts(text)
    _, ticks, _ = counts.pop(qvectors.OP_CALIBRATE)
    print(f"SysTick check: a loop of {2 * turns} instructions took {ticks} counts: "
          f"{2 * turns / ticks:.2f} instructions per count (taken as {qemu.INSTR_PER_SYSTICK})")
    k = qemu.INSTR_PER_SYSTICK
    print(f"{'step (per frame)':<30} {'calls':>6} {'instr mean':>11} {'instr max':>10}")
    worst = 0
    for op, (n, total, top) in sorted(counts.items()):
        print(f"{qvectors.OP_NAMES.get(op, str(op)):<30} {n:>6} {total * k / n:>11.0f} {top * k:>10}")
        worst += top * k
    print(f"both detectors, worst frame of each added: {worst} instructions (target <= 2500)")
    return rc == 0 and same and fixed_monitor_figures() and fixed_estimator_figures(long_runs, turns)


def _mon_size(elf: Path) -> int:
    import subprocess

    r = subprocess.run(["arm-none-eabi-nm", "-S", str(elf)], capture_output=True, text=True, check=True)
    for line in r.stdout.splitlines():
        p = line.split()
        if len(p) == 4 and p[3] == "mon":
            return int(p[1], 16)
    raise RuntimeError("the runner has no 'mon' object")


def fixed_monitor_figures() -> bool:
    """The whole fixed-point monitor on the Cortex-M3: ROM of its objects (the detectors, the monitor, its
    calibration and the shared integer blocks), its state RAM (sizeof(idq_mon_t)), instructions per call over the
    fixed golden vectors and over the step benchmark's faulty two-cycle drive; True if bit-identical."""
    k = qemu.INSTR_PER_SYSTICK
    own = qemu.core_size(build="m3")
    shared = qemu.core_size(build="m3/shared")
    print(f"\nwhole fixed-point monitor on Cortex-M3: ROM (text + rodata) {own['rom'] + shared['rom']} bytes "
          f"({own['objects']} objects of firmware_c/fixed: {own['rom']}, the calibration among them; the frame codec, "
          f"supervision and DTC memory compiled integer-only: {shared['rom']}), RAM of the objects "
          f"{own['ram'] + shared['ram']} bytes; state (idq_mon_t) {_mon_size(qemu.FIXED_ELF)} bytes (target <= 1024)")
    ok = True
    for what, w in (("fixed golden vectors (tests/vectors/monitor_q.txt.gz)", qvectors.monitor_drive()),
                    ("the step benchmark's faulty two-cycle drive", qvectors.monitor_stream_drive())):  # fmt: skip
        rc, same, text = _run_m3(w, qemu.FIXED_ELF)
        ok = ok and rc == 0 and same
        print(f"{what}: exit {rc}, results {'identical to' if same else 'DIFFERENT from'} the Python fixed-point "
              "monitor's")  # fmt: skip
        _monitor_calls(text, k)
    return ok


FIXED_EST_ELF = qemu.CDIR / "build" / "m3e" / "qvecrun.elf"


def _run_m3(w, elf: Path, timeout_s: float = 600.0) -> tuple[int, bool, str]:
    """The vectors ``w`` through the runner ``elf`` on the Cortex-M3 board: exit code, results identical, output."""
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "vectors.bin").write_bytes(bytes(w.inp))
        rc, text = qemu.run_target(Path(d), timeout_s, elf, "mps2-an385")
        same = (Path(d) / "results.bin").read_bytes() == bytes(w.out)
    return rc, same, text


def _monitor_calls(text: str, k: int) -> None:
    """The fixed-point monitor runner's per-call instruction table and its step histogram (frames over 2500)."""
    print(f"{'monitor call':<30} {'calls':>7} {'instr mean':>11} {'instr max':>10}")
    for op, (n, total, top) in sorted(qemu.op_counts(text).items()):
        print(f"{qvectors.OP_NAMES.get(op, str(op)):<30} {n:>7} {total * k / n:>11.0f} {top * k:>10}")
    hist = qemu.step_histogram(text)
    n_over = sum(v for c, v in hist.items() if c * k > 2500)
    print(f"monitor step, any frame: median {_percentile(hist, 0.5)}, 99th percentile {_percentile(hist, 0.99)}, "
          f"max {max(hist) * k} instructions; {n_over} of {sum(hist.values())} frames over 2500")


def fixed_estimator_figures(long_runs: int = 2, turns: int = 1_000_000) -> bool:
    """The Cortex-M3 build with the fixed-point fault estimator (build/m3e/, IDQ_WITH_ESTIMATOR 1; the same
    integer-only checks): ROM and RAM of its objects beside the build without it, its state RAM, instructions per
    frame of idq_est_step over its golden vectors and ``long_runs`` simulated runs, and of the whole monitor with
    it as the source of every DTC over the faulty two-cycle drive; True if bit-identical to the Python models."""
    from idlemon.firmware.core import fault_estimator as FE
    from idlemon.firmware.core.fixed import qspec

    k = qemu.INSTR_PER_SYSTICK
    qemu.make("fixed-target", "fixed-target-est")
    est = qemu.core_size(("estimator_q.o",), build="m3e")
    # its own objects (the monitor, its calibration, the estimator: build/m3e/), the detectors' and the shared
    # blocks' (build/m3/'s: they do not read the option)
    parts = (qemu.core_size(build="m3e"), qemu.core_size(("model_fdi_q.o", "lda_q.o"), build="m3"),
             qemu.core_size(build="m3/shared"))  # fmt: skip
    own0, shared0 = qemu.core_size(build="m3"), qemu.core_size(build="m3/shared")
    rom, rom0 = sum(p["rom"] for p in parts), own0["rom"] + shared0["rom"]
    ram = sum(p["ram"] for p in parts)
    print(f"\nfixed-point monitor with the fault estimator on Cortex-M3 (IDQ_WITH_ESTIMATOR 1, build/m3e/; integer "
          f"only: no soft-float routine referenced or linked): ROM (text + rodata) {rom} bytes (+{rom - rom0} "
          f"against the build without it: estimator_q.o {est['rom']}, its calibration and the monitor's wiring), RAM "
          f"of the objects {ram} bytes")  # fmt: skip
    e_state = 4 * (qspec.NQE + qspec.NQEI)
    print(f"  state RAM: idq_mon_t {_mon_size(FIXED_EST_ELF)} bytes (with the pointer) and the estimator's "
          f"idq_mon_est_t {e_state + 4 * FE.NL} bytes (Q state and integer state {e_state}, learned values "
          f"{4 * FE.NL}), the caller's; its calibration {4 * qspec.NQEC} bytes (int32, constant)")  # fmt: skip
    w = qvectors.estimator_drive(long_runs)
    w.calibrate(turns)
    rc, same, text = _run_m3(w, FIXED_EST_ELF)
    print(f"estimator golden vectors (tests/vectors/estimator_fixed.csv) and {long_runs} simulated paper-protocol "
          f"runs: exit {rc}, results {'identical to' if same else 'DIFFERENT from'} the Python fixed-point model's")
    counts = qemu.op_counts(text)
    _, ticks, _ = counts.pop(qvectors.OP_CALIBRATE)
    print(f"SysTick check: a loop of {2 * turns} instructions took {ticks} counts: "
          f"{2 * turns / ticks:.2f} instructions per count (taken as {k})")
    print(f"{'step (per frame)':<30} {'calls':>6} {'instr mean':>11} {'instr max':>10}")
    for op, (n, total, top) in sorted(counts.items()):
        print(f"{qvectors.OP_NAMES.get(op, str(op)):<30} {n:>6} {total * k / n:>11.0f} {top * k:>10}")
    hist = qemu.step_histogram(text)
    print(f"estimator step, any frame: median {_percentile(hist, 0.5)}, 99th percentile {_percentile(hist, 0.99)}, "
          f"99.9th {_percentile(hist, 0.999)}, max {max(hist) * k} instructions")
    ok = rc == 0 and same
    m = qvectors.monitor_stream_drive(estimator=True)
    rc2, same2, text2 = _run_m3(m, FIXED_EST_ELF)
    ok = ok and rc2 == 0 and same2
    print(f"the step benchmark's faulty two-cycle drive, the estimator the source of every DTC: exit {rc2}, results "
          f"{'identical to' if same2 else 'DIFFERENT from'} the Python fixed-point monitor's")  # fmt: skip
    _monitor_calls(text2, k)
    return ok


if __name__ == "__main__":
    sys.exit(main())
