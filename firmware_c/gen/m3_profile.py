"""Where the monitor's instructions go on the target: the fixed-point monitor on the Cortex-M3 (the default), or
with ``--target m4`` the float monitor on the Cortex-M4F. A counting run of the vector runner under QEMU
(mps2-an385, mps2-an386) with one instruction per translation block and the executed-block log
(``-singlestep -d exec,nochain``, logged only inside the monitor's code: ``-dfilter``), so every executed
instruction of a monitor call is seen with its address (exact counts, not SysTick's 40-instruction steps). The
addresses are mapped to the source functions, inlined ones included (``addr2line -f -i`` on the build's debug
information: the code is the same with and without ``-g``; the M4F's profiling build, ``make profile-target``, has
the target image's instructions byte for byte). Prints, per kind of frame (what the call did: a DTC report, a
half-frame of the data-driven detector closed, a frame of it evaluated, a restart, a resynchronisation ...), the
calls, mean and worst instructions; then the worst calls with their instructions per function.

Run: ``.venv/bin/python firmware_c/gen/m3_profile.py [--stream] [--top N]`` (the fixed golden vectors; --stream:
the step benchmark's faulty two-cycle drive); ``--target m4``: the float build over its whole-monitor vectors (the
same faulty two-cycle drive, ``blockvectors.monitor_drive``, the vectors of ``target_figures.py``'s figures; some
8 minutes); ``--target m4 --golden``: the float build over the float32 golden vectors of the whole monitor
(tests/vectors/monitor_f32.txt.gz through ``blockvectors.golden_drive``: every scenario but the two that switch the
fault estimator on, which the target build has not; ``--only`` picks scenarios; some 10 minutes for all). A
diagnosis tool: ``target_figures.py`` prints the figures."""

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

# which functions a call ran name its kind (the first that matches, in this order, makes up the label); inlined
# functions count too (the debug information's inline chains)
MARKS = (("report", "mon_report"), ("lda frame", "frame"), ("lda half", "close_half"), ("restart", "start"),
         ("resync", "mon_resync_detectors"), ("cycle", "mon_end_cycle"), ("cycle", "mon_start_cycle"),
         ("cold-start ratio", "factor_ratio"))  # fmt: skip
# per target: the runner, its board, its make target, its objects' build directory, the calls it times (a call
# starts at one of these functions and ends at the runner's t1), the prefix its labels drop
TARGETS = {
    "m3": {"elf": qemu.FIXED_ELF, "board": "mps2-an385", "make": "fixed-target", "build": "m3",
           "entries": ("idq_mon_step", "idq_mon_tick", "idq_mon_poll_clear"), "prefix": "idq_mon_", "skip": ()},
    "m4": {"elf": qemu.CDIR / "build" / "m4g" / "vecrun.elf", "board": "mps2-an386", "make": "profile-target",
           "build": "m4g", "entries": ("idm_mon_step", "idm_mon_tick", "idm_mon_live"), "prefix": "idm_mon_",
           "skip": ("idm_crc32",)},
}  # fmt: skip
# "skip": not logged; the M4F runner's CRC-32 of the whole state after every call (some 50,000 instructions a call,
# outside the timed calls: no monitor call reaches idm_crc32, only the NVM and learned images do)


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


def _read(fifo, entry_pc, t0_pc, stop_pc, mark_of, top, prefix, per_kind=False):
    kinds: dict[str, list[int]] = collections.defaultdict(list)
    kind_worst: dict[str, tuple[int, int, str, collections.Counter]] = {}  # the worst call of each kind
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
            if pc == t0_pc:  # the runner starts a timed call (a call outside one, e.g. a state dump, is not one)
                pcs = None
                continue
            if pc in entry_pc and pcs is None:
                pcs = []
                entry = entry_pc[pc]
            if pcs is None:
                continue
            if pc == stop_pc:
                mask = 0
                for p in set(pcs):
                    mask |= mark_of.get(p, 0)
                label = entry.replace(prefix, "")
                marks = [m for k, (m, _fn) in enumerate(MARKS) if mask >> k & 1]
                label += (": " + " + ".join(dict.fromkeys(marks))) if marks else ""
                kinds[label].append(len(pcs))
                if per_kind and (label not in kind_worst or len(pcs) > kind_worst[label][0]):
                    kind_worst[label] = (len(pcs), n_call, label, collections.Counter(pcs))
                if len(worst) < top or len(pcs) > worst[-1][0]:
                    worst.append((len(pcs), n_call, label, collections.Counter(pcs)))
                    worst.sort(key=lambda t: -t[0])
                    del worst[top:]
                n_call += 1
                pcs = None
                continue
            pcs.append(pc)
    if per_kind:  # the worst call of each kind after the worst calls overall
        seen = {w[1] for w in worst}
        worst += sorted((w for w in kind_worst.values() if w[1] not in seen), key=lambda t: -t[0])
    return kinds, worst


def _percentiles(v: list[int]) -> str:
    s = sorted(v)
    return f"median {s[len(s) // 2]}, 99th percentile {s[min(len(s) - 1, (99 * len(s)) // 100)]}, max {s[-1]}"


def profile(stream: bool, top: int, only: tuple[str, ...] | None = None, lines: int = 0, target: str = "m3",
            budget: int = 0, per_kind: bool = False, fns: int = 14, golden: bool = False) -> int:  # fmt: skip
    tc = TARGETS[target]
    elf = tc["elf"]
    qemu.make(tc["make"])
    syms = _symbols(elf)
    bdir = qemu.CDIR / "build" / tc["build"]
    objs = sorted(bdir.glob("*.o")) + sorted((bdir / "shared").glob("*.o"))  # the monitor's objects, not the runner's
    r = subprocess.run(["arm-none-eabi-nm", *map(str, objs)], capture_output=True, text=True, check=True)
    mine = {p[2] for p in (ln.split() for ln in r.stdout.splitlines()) if len(p) == 3 and p[1] in "tT"}
    lib = [n for n in syms if n.startswith(("__aeabi_", "__udivmoddi4")) or n in ("memset", "memcpy")]  # its callees
    ranges = [syms[n] for n in sorted((mine | {"t0", "t1", *lib}) - set(tc["skip"])) if n in syms]
    dfilter = ",".join(f"{a:#x}+{s:#x}" for a, s in ranges if s > 0)
    entry_pc = {syms[n][0]: n for n in tc["entries"]}
    t0_pc = syms["t0"][0]
    stop_pc = syms["t1"][0]
    if target == "m4":
        import blockvectors

        w = blockvectors.golden_drive(only=only) if golden else blockvectors.monitor_drive()
    else:
        w = qvectors.monitor_stream_drive() if stream else qvectors.monitor_drive(only=only)
    by_pc_fn = {}
    for n, (a, s) in syms.items():
        for pc in range(a, a + s, 2):
            by_pc_fn[pc] = n
    # every address of the monitor's code -> the marks its functions (inlined ones included) carry
    code_pcs = sorted({pc for a, s in ranges for pc in range(a, a + s, 2)})
    chains = _inline_chains(elf, code_pcs)
    mark_of = {}
    for pc in code_pcs:
        names = set(chains.get(pc) or ()) | {by_pc_fn.get(pc)}
        mask = 0
        for k, (_m, fn) in enumerate(MARKS):
            if fn in names:
                mask |= 1 << k
        if mask:
            mark_of[pc] = mask
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "vectors.bin").write_bytes(bytes(w.inp))
        fifo = Path(d) / "trace"
        os.mkfifo(fifo)
        cmd = ["qemu-system-arm", "-M", tc["board"], "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-singlestep",
               "-d", "exec,nochain", "-dfilter", dfilter, "-D", str(fifo), "-kernel", str(elf)]  # fmt: skip
        proc = subprocess.Popen(cmd, cwd=d, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            kinds, worst = _read(fifo, entry_pc, t0_pc, stop_pc, mark_of, top, tc["prefix"], per_kind)
        finally:
            proc.kill()
            proc.wait()
    print(f"{'kind of call':<44} {'calls':>7} {'mean':>7} {'max':>6}")
    for label, v in sorted(kinds.items(), key=lambda kv: -max(kv[1])):
        print(f"{label:<44} {len(v):>7} {sum(v) / len(v):>7.0f} {max(v):>6}")
    steps = [c for label, v in kinds.items() if label.split(":")[0] == "step" for c in v]
    if steps:
        over = f"; {sum(c > budget for c in steps)} over {budget}" if budget else ""
        print(f"every step: {len(steps)} calls, {_percentiles(steps)}{over}")
    for cnt, idx, label, c in worst:
        per = collections.Counter()
        for p, k in c.items():
            ch = chains.get(p) or [by_pc_fn.get(p, "?")]
            per[" < ".join(ch[:2])] += k
        print(f"\ncall {idx} ({label}): {cnt} instructions")
        for fn, k in per.most_common(fns):
            print(f"  {k:>5}  {fn}")
        if lines:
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
    ap.add_argument("--lines", type=int, default=0, help="each broken-down call's N busiest source lines")
    ap.add_argument("--target", choices=sorted(TARGETS), default="m3",
                    help="m3: the fixed-point monitor (Cortex-M3); m4: the float monitor (Cortex-M4F)")
    ap.add_argument("--budget", type=int, default=0, help="count the steps over this many instructions")
    ap.add_argument("--per-kind", action="store_true", help="also break down the worst call of each kind")
    ap.add_argument("--golden", action="store_true",
                    help="with --target m4: the float32 golden vectors instead of the faulty two-cycle drive")
    ap.add_argument("--fns", type=int, default=14, help="functions listed per call broken down")
    a = ap.parse_args(argv)
    if qemu.missing():
        print(f"needs the Debian packages: {', '.join(qemu.missing())}")
        return 2
    only = tuple(a.only.split(",")) if a.only else None
    return profile(a.stream, a.top, only, a.lines, a.target, a.budget, a.per_kind, a.fns, a.golden)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
