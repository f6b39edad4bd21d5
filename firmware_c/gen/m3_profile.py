"""Where the fixed-point monitor's instructions go on the Cortex-M3: a counting run of the vector runner under QEMU
mps2-an385 with one instruction per translation block and the executed-block log (``-singlestep -d exec,nochain``,
logged only inside the monitor's code: ``-dfilter``), so every executed instruction of a monitor call is seen with
its address (exact counts, not SysTick's 40-instruction steps). The addresses are mapped to the source functions,
inlined ones included (``addr2line -f -i`` on the build's debug information: the code is the same with and without
``-g``). Prints, per kind of frame (what the call did: a DTC report, a half-frame of the data-driven detector
closed, a frame of it evaluated, a restart ...), the calls, mean and worst instructions; then the worst calls with
their instructions per function.

Run: ``.venv/bin/python firmware_c/gen/m3_profile.py [--stream] [--top N]`` (the fixed golden vectors; --stream:
the step benchmark's faulty two-cycle drive). A diagnosis tool: ``target_figures.py`` prints the figures."""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import qemu  # noqa: E402
import qvectors  # noqa: E402

ENTRIES = ("idq_mon_step", "idq_mon_tick", "idq_mon_poll_clear")  # a monitor call starts at one of these
# which functions a call ran name its kind (the first that matches, in this order, makes up the label)
MARKS = (("report", "mon_report"), ("lda frame", "frame"), ("lda half", "close_half"), ("restart", "start"),
         ("resync", "mon_resync_detectors"), ("cycle", "mon_end_cycle"), ("cycle", "mon_start_cycle"),
         ("cold-start ratio", "factor_ratio"))  # fmt: skip


def _symbols(elf: Path) -> dict[str, tuple[int, int]]:
    r = subprocess.run(["arm-none-eabi-nm", "-S", str(elf)], capture_output=True, text=True, check=True)
    out = {}
    for line in r.stdout.splitlines():
        p = line.split()
        if len(p) == 4 and p[2] in "tT":
            out[p[3]] = (int(p[0], 16) & ~1, int(p[1], 16))
    return out


_LINES: dict[int, str] = {}  # pc -> its source line (innermost), filled by _inline_chains


def _inline_chains(elf: Path, pcs: list[int]) -> dict[int, list[str]]:
    """pc -> the functions it belongs to, innermost first (inlined ones included)."""
    if not pcs:
        return {}
    r = subprocess.run(["arm-none-eabi-addr2line", "-f", "-i", "-e", str(elf), "-a", *[hex(p) for p in pcs]],
                       capture_output=True, text=True, check=True)  # fmt: skip
    out: dict[int, list[str]] = {}
    where = _LINES
    cur = None
    lines = r.stdout.splitlines()
    i = 0
    while i < len(lines):
        s = lines[i]
        if s.startswith("0x"):
            cur = int(s, 16)
            out[cur] = []
            i += 1
            continue
        out[cur].append(s)
        where.setdefault(cur, lines[i + 1].rsplit("/", 1)[-1].split(" ")[0] if i + 1 < len(lines) else "?")
        i += 2  # function, then file:line
    return out


def _read(fifo, entry_pc, stop_pc, by_pc_fn, top):
    kinds: dict[str, list[int]] = collections.defaultdict(list)
    worst: list[tuple[int, int, str, collections.Counter]] = []  # (count, call index, kind, pcs)
    n_call = 0
    with open(fifo, "rb") as f:
        pcs: list[int] | None = None
        entry = ""
        for line in f:
            if not line.startswith(b"Trace"):
                continue
            b = line.find(b"[")
            pc = int(line[b + 10:b + 18], 16)
            if pc in entry_pc and pcs is None:
                pcs = []
                entry = entry_pc[pc]
            if pcs is None:
                continue
            if pc == stop_pc:
                fns = {by_pc_fn.get(p) for p in set(pcs)}
                label = entry.replace("idq_mon_", "")
                marks = [m for m, fn in MARKS if fn in fns]
                label += (": " + " + ".join(dict.fromkeys(marks))) if marks else ""
                kinds[label].append(len(pcs))
                if len(worst) < top or len(pcs) > worst[-1][0]:
                    worst.append((len(pcs), n_call, label, collections.Counter(pcs)))
                    worst.sort(key=lambda t: -t[0])
                    del worst[top:]
                n_call += 1
                pcs = None
                continue
            pcs.append(pc)
    return kinds, worst


def profile(stream: bool, top: int, only: tuple[str, ...] | None = None, lines: int = 0) -> int:
    elf = qemu.FIXED_ELF
    qemu.make("fixed-target")
    syms = _symbols(elf)
    m3 = qemu.CDIR / "build" / "m3"
    objs = sorted(m3.glob("*.o")) + sorted((m3 / "shared").glob("*.o"))  # the monitor's objects, not the runner's
    r = subprocess.run(["arm-none-eabi-nm", *map(str, objs)], capture_output=True, text=True, check=True)
    mine = {p[2] for p in (ln.split() for ln in r.stdout.splitlines()) if len(p) == 3 and p[1] in "tT"}
    lib = [n for n in syms if n.startswith(("__aeabi_", "__udivmoddi4")) or n in ("memset", "memcpy")]  # its callees
    ranges = [syms[n] for n in sorted(mine | {"t1", *lib}) if n in syms]
    dfilter = ",".join(f"{a:#x}+{s:#x}" for a, s in ranges if s > 0)
    entry_pc = {syms[n][0]: n for n in ENTRIES}
    stop_pc = syms["t1"][0]
    w = qvectors.monitor_stream_drive() if stream else qvectors.monitor_drive(only=only)
    by_pc_fn = {}
    for n, (a, s) in syms.items():
        for pc in range(a, a + s, 2):
            by_pc_fn[pc] = n
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "vectors.bin").write_bytes(bytes(w.inp))
        fifo = Path(d) / "trace"
        os.mkfifo(fifo)
        cmd = ["qemu-system-arm", "-M", "mps2-an385", "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-singlestep",
               "-d", "exec,nochain", "-dfilter", dfilter, "-D", str(fifo), "-kernel", str(elf)]  # fmt: skip
        proc = subprocess.Popen(cmd, cwd=d, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            kinds, worst = _read(fifo, entry_pc, stop_pc, by_pc_fn, top)
        finally:
            proc.kill()
            proc.wait()
    print(f"{'kind of call':<44} {'calls':>7} {'mean':>7} {'max':>6}")
    for label, v in sorted(kinds.items(), key=lambda kv: -max(kv[1])):
        print(f"{label:<44} {len(v):>7} {sum(v) / len(v):>7.0f} {max(v):>6}")
    allpcs = sorted({p for _, _, _, c in worst for p in c})
    chains = _inline_chains(elf, allpcs)
    for cnt, idx, label, c in worst:
        per = collections.Counter()
        for p, k in c.items():
            ch = chains.get(p) or [by_pc_fn.get(p, "?")]
            per[" < ".join(ch[:2])] += k
        print(f"\ncall {idx} ({label}): {cnt} instructions")
        for fn, k in per.most_common(14):
            print(f"  {k:>5}  {fn}")
        if lines and cnt == worst[0][0]:
            per_line = collections.Counter()
            for p, k in c.items():
                per_line[_LINES.get(p, "?")] += k
            print("  its source lines:")
            for ln, k in per_line.most_common(lines):
                print(f"  {k:>5}  {ln}")
    return 0


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stream", action="store_true", help="the faulty two-cycle drive instead of the vectors")
    ap.add_argument("--top", type=int, default=5, help="worst calls to break down")
    ap.add_argument("--only", default="", help="comma-separated scenarios of the vectors (default: all)")
    ap.add_argument("--lines", type=int, default=0, help="the worst call's N busiest source lines")
    a = ap.parse_args(argv)
    if qemu.missing():
        print(f"needs the Debian packages: {', '.join(qemu.missing())}")
        return 2
    return profile(a.stream, a.top, tuple(a.only.split(",")) if a.only else None, a.lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
