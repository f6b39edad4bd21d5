"""Build and run the C port's vector runner on the host and on an emulated Cortex-M4F (QEMU mps2-an386).

Tools (Debian packages): gcc and make (host), gcc-arm-none-eabi and libnewlib-arm-none-eabi (target build),
qemu-system-arm (the board). ``missing()`` names the packages of the tools that are absent.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

CDIR = Path(__file__).resolve().parent.parent
ELF = CDIR / "build" / "m4u" / "vecrun.elf"  # the target runner: the core with the UDS services (IDM_WITH_UDS)
HOST_RUNNER = CDIR / "build" / "host" / "vecrun"
FIXED_ELF = CDIR / "build" / "m3" / "qvecrun.elf"  # the fixed-point build on the Cortex-M3 (mps2-an385)
FIXED_HOST_RUNNER = CDIR / "build" / "host" / "qvecrun"
PACKAGES = {"arm-none-eabi-gcc": "gcc-arm-none-eabi", "qemu-system-arm": "qemu-system-arm",
            "arm-none-eabi-size": "binutils-arm-none-eabi"}  # fmt: skip
# one SysTick count (the board's 25 MHz clock) per 40 guest instructions under -icount shift=0 (1 ns each)
INSTR_PER_SYSTICK = 40


def missing() -> list[str]:
    """Debian packages whose tools the target check needs and does not find."""
    out = [pkg for tool, pkg in PACKAGES.items() if shutil.which(tool) is None]
    if shutil.which("arm-none-eabi-gcc") and not _has_newlib():
        out.append("libnewlib-arm-none-eabi")
    return out


def _has_newlib() -> bool:
    r = subprocess.run(["arm-none-eabi-gcc", "--specs=rdimon.specs", "-print-file-name=librdimon.a"],
                       capture_output=True, text=True)  # fmt: skip
    return r.returncode == 0 and Path(r.stdout.strip()).is_file()


def make(*targets: str) -> None:
    r = subprocess.run(["make", "-s", "-C", str(CDIR), *targets], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"make {' '.join(targets)} failed:\n{r.stdout}\n{r.stderr}")


def run_host(workdir: Path, runner: Path = HOST_RUNNER) -> int:
    """The host runner on workdir/vectors.bin -> workdir/results.bin; its exit status."""
    return subprocess.run([str(runner)], cwd=workdir, timeout=60).returncode


def run_target(workdir: Path, timeout_s: float = 60.0, elf: Path = ELF, board: str = "mps2-an386") -> tuple[int, str]:
    """The target runner under QEMU (semihosting, instruction counting); (exit status, what it printed). The
    fixed-point build: ``elf=FIXED_ELF, board="mps2-an385"`` (Cortex-M3)."""
    cmd = ["qemu-system-arm", "-M", board, "-nographic", "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel", str(elf)]  # fmt: skip
    r = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, timeout=timeout_s)
    return r.returncode, r.stdout + r.stderr


def op_counts(text: str) -> dict[int, tuple[int, int, int]]:
    """{op: (calls, systick sum, systick max)} from the runner's lines."""
    return {op: v[:3] for op, v in op_records(text).items()}


def op_records(text: str) -> dict[int, tuple[int, int, int, int]]:
    """{op: (calls, systick sum, systick max, index of the record with the max)} from the runner's lines."""
    out = {}
    for line in text.splitlines():
        p = line.split()
        if len(p) in (8, 10) and p[0] == "op":  # the fixed-point runner prints no index ("at")
            out[int(p[1])] = (int(p[3]), int(p[5]), int(p[7]), int(p[9]) if len(p) == 10 else -1)
    return out


def step_histogram(text: str) -> dict[int, int]:
    """{SysTick count: monitor steps that took it} from the runner's lines (the last bin, 255, holds the longer)."""
    out = {}
    for line in text.splitlines():
        p = line.split()
        if len(p) == 3 and p[0] == "hist":
            out[int(p[1])] = int(p[2])
    return out


def mon_state_size() -> int:
    """sizeof(idm_mon_t) on the target: the size of the .bss object the target runner keeps it in."""
    r = subprocess.run(["arm-none-eabi-nm", "-S", str(ELF)], capture_output=True, text=True, check=True)
    for line in r.stdout.splitlines():
        p = line.split()
        if len(p) == 4 and p[3] == "mon":
            return int(p[1], 16)
    raise RuntimeError("the target runner has no 'mon' object")


TARGET_BUILDS = ("m4", "m4e", "m4u")  # the lines of ``make objects``


def image_objects(build: str) -> set[str] | None:
    """The object names of the float core's target builds as the Makefile lists them (``make objects``): "m4" the
    core's target objects (no fault estimator, no UDS services), "m4e" the build with the estimator, "m4u" the
    build with the UDS services (the vector runner's); None for another build (every object in it)."""
    if build not in TARGET_BUILDS:
        return None
    r = subprocess.run(["make", "-s", "-C", str(CDIR), "objects"], capture_output=True, text=True, check=True)
    lines = r.stdout.splitlines()
    return set(lines[TARGET_BUILDS.index(build)].split())


def image_size(build: str = "m4") -> dict[str, int]:
    """ROM (text + rodata) of the linked image of target/image.c (the core through its API with --gc-sections,
    with the C library's and the compiler's routines it calls) and the size of its main, which is not the core's;
    ``build="m4u"``: the image with the UDS services (the dispatcher instead of the J1979 handler)."""
    elf = CDIR / "build" / build / "image.elf"
    r = subprocess.run(["arm-none-eabi-size", "-A", str(elf)], capture_output=True, text=True, check=True)
    rom = sum(int(p[1]) for p in (line.split() for line in r.stdout.splitlines())
              if len(p) >= 2 and p[1].isdigit() and p[0].startswith((".text", ".rodata")))  # fmt: skip
    r = subprocess.run(["arm-none-eabi-nm", "-S", str(elf)], capture_output=True, text=True, check=True)
    syms = {p[3]: int(p[1], 16) for p in (line.split() for line in r.stdout.splitlines()) if len(p) == 4}
    lib = {n: syms[n] for n in ("memset", "memcpy", "memcmp", "memmove") if n in syms}
    soft = sorted(n for n in syms if n.startswith("__aeabi_") or n.endswith(("df3", "sf3")))
    return {"rom": rom, "main": syms["main"], "libc": sum(lib.values()), "soft_float": len(soft)}


def core_size(only: tuple[str, ...] = (), build: str = "m4") -> dict[str, int]:
    """ROM (text + rodata) and RAM (data + bss) of the core's objects alone (or of the objects named in ``only``,
    e.g. ``("obd_service.o",)``), from arm-none-eabi-size -A; ``build="m4e"``: the build with the fault estimator,
    ``"m4u"``: with the UDS services, ``"m3"``: the fixed-point build's objects."""
    listed = image_objects(build)
    objs = sorted(p for p in (CDIR / "build" / build).glob("*.o")
                  if (not only or p.name in only) and (listed is None or p.name in listed))  # fmt: skip
    r = subprocess.run(["arm-none-eabi-size", "-A", *map(str, objs)], capture_output=True, text=True, check=True)
    rom = ram = 0
    for line in r.stdout.splitlines():
        p = line.split()
        if len(p) >= 2 and p[1].isdigit():
            name, n = p[0], int(p[1])
            if name.startswith((".text", ".rodata")):
                rom += n
            elif name.startswith((".data", ".bss")):
                ram += n
    return {"rom": rom, "ram": ram, "objects": len(objs)}
