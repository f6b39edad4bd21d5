"""MISRA C:2012 on the C fixed-point build's sources (firmware_c/fixed: FIXED_SRC and its batch loops) with
cppcheck's MISRA addon: no finding outside the fixed-point build's deviation list in docs/porting.md, no listed
deviation that no longer occurs, and the one deviation of a required rule (10.1, the arithmetic right shift of
the rounding rule) only in qfixed.h. Skips, naming the Debian package, where cppcheck is absent."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from .cbind import CDIR, ROOT


def fixed_sources() -> list[str]:
    for line in (CDIR / "Makefile").read_text().splitlines():
        if line.startswith("FIXED_SRC :="):
            return [*line.split(":=", 1)[1].split(), "fixed/qbatch.c"]
    raise AssertionError("firmware_c/Makefile has no FIXED_SRC")


def deviations() -> dict[str, str]:
    text = (ROOT / "docs" / "porting.md").read_text()
    sec = text.split("### The fixed-point build's MISRA C:2012 deviations", 1)[1].split("\n#", 1)[0]
    return {m.group(1): m.group(2) for m in re.finditer(r"^\| (\d+\.\d+) \| [a-z]+ \| (.+?) \|$", sec, re.M)}


@pytest.mark.skipif(shutil.which("cppcheck") is None, reason="MISRA check needs cppcheck (Debian package cppcheck)")
def test_no_misra_finding_outside_the_fixed_deviations():
    dev = deviations()
    assert dev
    cmd = ["cppcheck", "--addon=misra", "--std=c99", "--enable=style", "-q", "--error-exitcode=0", "-Ifixed", "-I.",
           "-DIDM_INTEGER_ONLY",
           "--template={file}:{line}: {id}", *fixed_sources()]  # fmt: skip
    r = subprocess.run(cmd, cwd=CDIR, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    found: dict[str, list[str]] = {}
    for line in (r.stdout + r.stderr).splitlines():
        m = re.search(r"^(\S+): (\S+)$", line.strip())
        if m:
            found.setdefault(m.group(2).removeprefix("misra-c2012-"), []).append(m.group(1))
    unexpected = {rule: where for rule, where in found.items() if rule not in dev}
    assert not unexpected, f"findings outside the fixed-point build's deviation list: {unexpected}"
    stale = sorted(set(dev) - set(found))
    assert not stale, f"deviations listed that no longer occur: {stale}"
    assert all(w.startswith("fixed/qfixed.h:") for w in found.get("10.1", [])), found["10.1"]
