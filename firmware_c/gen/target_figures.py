"""Prints the C port's Cortex-M4F figures: ROM and RAM of the core's objects (arm-none-eabi-size) and guest
instructions per block call over the block-level vector file on QEMU mps2-an386 (-icount shift=0, SysTick read
around every call: 40 instructions per count, so a single call's figure is +/-40; the mean is over all calls).

Run: ``.venv/bin/python firmware_c/gen/target_figures.py`` (or ``make cport-figures``)."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import blockvectors  # noqa: E402
import qemu  # noqa: E402


def main() -> int:
    miss = qemu.missing()
    if miss:
        print(f"needs the Debian packages: {', '.join(miss)}")
        return 2
    qemu.make("target")
    size = qemu.core_size()
    print(f"core on Cortex-M4F (-Os, {size['objects']} objects): ROM (text + rodata) {size['rom']} bytes, "
          f"RAM (data + bss) {size['ram']} bytes")  # fmt: skip
    obd = qemu.core_size(("obd_service.o", "uds_service.o"))
    print(f"  of it the OBD handler (obd_service.o, uds_service.o): ROM {obd['rom']} bytes, RAM {obd['ram']} bytes")
    w = blockvectors.drive()
    turns = 1_000_000
    with tempfile.TemporaryDirectory() as d:
        # the vector file, then a loop of 2 * turns instructions (the runner writes nothing for it)
        cal_rec = bytes([blockvectors.OP_CALIBRATE]) + turns.to_bytes(4, "little")
        (Path(d) / "vectors.bin").write_bytes(bytes(w.inp) + cal_rec)
        rc, text = qemu.run_target(Path(d))
        same = (Path(d) / "results.bin").read_bytes() == bytes(w.out)
    print(f"target run: exit {rc}, results {'identical to' if same else 'DIFFERENT from'} the Python core's")
    counts = qemu.op_counts(text)
    _, ticks, _ = counts.pop(blockvectors.OP_CALIBRATE)
    print(f"SysTick check: a loop of {2 * turns} instructions took {ticks} counts: "
          f"{2 * turns / ticks:.2f} instructions per count (taken as {qemu.INSTR_PER_SYSTICK})")
    print(f"{'block call':<22} {'calls':>6} {'instr mean':>11} {'instr max':>10}")
    for op, (n, total, top) in sorted(counts.items()):
        k = qemu.INSTR_PER_SYSTICK
        print(f"{blockvectors.OP_NAMES.get(op, str(op)):<22} {n:>6} {total * k / n:>11.0f} {top * k:>10}")
    return 0 if rc == 0 and same else 1


if __name__ == "__main__":
    sys.exit(main())
