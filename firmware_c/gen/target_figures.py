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
    w = blockvectors.drive()
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "vectors.bin").write_bytes(bytes(w.inp))
        rc, text = qemu.run_target(Path(d))
        same = (Path(d) / "results.bin").read_bytes() == bytes(w.out)
    print(f"target run: exit {rc}, results {'identical to' if same else 'DIFFERENT from'} the Python core's")
    print(f"{'block call':<22} {'calls':>6} {'instr mean':>11} {'instr max':>10}")
    for op, (n, total, top) in sorted(qemu.op_counts(text).items()):
        k = qemu.INSTR_PER_SYSTICK
        print(f"{blockvectors.OP_NAMES.get(op, str(op)):<22} {n:>6} {total * k / n:>11.0f} {top * k:>10}")
    return 0 if rc == 0 and same else 1


if __name__ == "__main__":
    sys.exit(main())
