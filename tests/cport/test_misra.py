"""MISRA C:2012 on the C port's core sources with cppcheck's MISRA addon: no finding outside the deviation list of
docs/porting.md ("MISRA C:2012 deviations": rule and reason each), and no listed deviation that no longer occurs.
Skips, naming the Debian package, where cppcheck is absent."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from .cbind import CDIR, ROOT


def core_sources() -> list[str]:
    """The core's sources, its options, its scaled conveniences, host entries and the batch entry points as the
    Makefile lists them (CORE_SRC, the UDS services UDS_SRC, the fault estimator EST_SRC, SCALED_SRC, HOSTX_SRC,
    BATCH_SRC)."""
    out = []
    for line in (CDIR / "Makefile").read_text().splitlines():
        if line.startswith(("CORE_SRC :=", "UDS_SRC :=", "EST_SRC :=", "SCALED_SRC :=", "HOSTX_SRC :=",
                            "BATCH_SRC :=")):
            out += line.split(":=", 1)[1].split()
    assert out, "firmware_c/Makefile has no CORE_SRC"
    return out


def deviations() -> dict[str, str]:
    text = (ROOT / "docs" / "porting.md").read_text()
    sec = text.split("### MISRA C:2012 deviations", 1)[1].split("\n#", 1)[0]
    return {m.group(1): m.group(2) for m in re.finditer(r"^\| (\d+\.\d+) \| [a-z]+ \| (.+?) \|$", sec, re.M)}


def findings() -> dict[str, list[str]]:
    # the configuration with the fault estimator and the UDS services (the host library's): the target image's build
    # without them only leaves code out (IDM_WITH_ESTIMATOR, monitor.h; IDM_WITH_UDS, obd_service.h), so its lines
    # are a subset of these
    cmd = ["cppcheck", "--addon=misra", "--std=c99", "--enable=style", "-q", "--error-exitcode=0",
           "-DIDM_WITH_ESTIMATOR=1", "-DIDM_WITH_UDS=1",
           "--template={file}:{line}: {id}", *core_sources()]  # fmt: skip
    r = subprocess.run(cmd, cwd=CDIR, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out: dict[str, list[str]] = {}
    for line in (r.stdout + r.stderr).splitlines():
        m = re.search(r"^(\S+): (\S+)$", line.strip())
        if m:
            rid = m.group(2)
            rule = rid.removeprefix("misra-c2012-") if rid.startswith("misra-c2012-") else rid
            out.setdefault(rule, []).append(m.group(1))
    return out


@pytest.mark.skipif(shutil.which("cppcheck") is None, reason="MISRA check needs cppcheck (Debian package cppcheck)")
def test_no_misra_finding_outside_the_deviations():
    dev = deviations()
    assert dev, "docs/porting.md lists no deviations section"
    found = findings()
    unexpected = {rule: where for rule, where in found.items() if rule not in dev}
    assert not unexpected, f"findings outside docs/porting.md's deviation list: {unexpected}"
    stale = sorted(set(dev) - set(found))
    assert not stale, f"deviations listed in docs/porting.md that no longer occur: {stale}"
