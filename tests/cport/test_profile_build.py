"""The Cortex-M4F profiling build (make profile-target, build/m4g/: the target runner with debug information, which
firmware_c/gen/m3_profile.py --target m4 maps to source functions) has the target runner's (build/m4u/, the core
with the UDS services) instructions, constants and initialised data byte for byte, so its exact counts are the
target runner's. Skips, naming the Debian packages, where the cross tools are absent."""

from __future__ import annotations

import subprocess

import pytest

from .cbind import gen_module

qemu = gen_module("qemu")


def _section(elf, name: str, out) -> bytes:
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", "-j", name, str(elf), str(out)], check=True)
    return out.read_bytes()


def test_profiling_build_has_the_target_code(tmp_path):
    miss = qemu.missing()
    if miss:
        pytest.skip(f"the target check needs the Debian packages {', '.join(miss)}")
    qemu.make("target", "profile-target")
    prof = qemu.CDIR / "build" / "m4g" / "vecrun.elf"
    for sec in (".text", ".data"):  # the runner's linker script keeps the constants in .text
        a = _section(qemu.ELF, sec, tmp_path / "a.bin")
        b = _section(prof, sec, tmp_path / "b.bin")
        assert len(a) > (10_000 if sec == ".text" else 0)
        assert a == b, f"{sec} differs between build/m4u and build/m4g"
