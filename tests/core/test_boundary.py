"""The core's boundary: a module under firmware_py/core/ imports only numpy, numba, math (and a few pure language
modules) and the core itself, and reads no file. Checked on the syntax tree, so a lazy import inside a function
counts as much as one at the top. See docs/architecture.md ("The core boundary")."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "firmware_py" / "core"
CORE_PACKAGE = "idlemon.firmware.core"

# What a C port copies the meaning of: numerical libraries, and language-level helpers that do no I/O
# (``struct`` packs bytes as a C struct or memcpy does; ``dataclasses`` and ``typing`` declare records).
ALLOWED = {"numpy", "numba", "math", "__future__", "dataclasses", "typing", "struct"}

# calls that read or write files, whatever module they come from
FILE_FUNCS = {"open", "__import__", "exec", "eval", "compile"}
FILE_METHODS = {
    "read_text", "read_bytes", "write_text", "write_bytes", "open", "load", "loads", "loadtxt", "genfromtxt",
    "fromfile", "tofile", "memmap", "save", "savez", "savez_compressed", "savetxt",
}  # fmt: skip


def violations(source: str, name: str = "<core>") -> list[str]:
    """What in one core module's source crosses the boundary: '<name>:<line>: <what>' per finding."""
    out = []
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 1:  # from . import x: the core package itself
                continue
            mods = [node.module or ""] if node.level == 0 else [f"{'.' * node.level}{node.module or ''}"]
        elif isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in FILE_FUNCS:
                out.append(f"{name}:{node.lineno}: calls {f.id}()")
            elif isinstance(f, ast.Attribute) and f.attr in FILE_METHODS:
                out.append(f"{name}:{node.lineno}: calls .{f.attr}() (file access)")
            continue
        else:
            continue
        for m in mods:
            if m == CORE_PACKAGE or m.startswith(CORE_PACKAGE + "."):
                continue
            if m.split(".")[0] not in ALLOWED:
                out.append(f"{name}:{node.lineno}: imports {m}")
    return out


def core_modules() -> list[Path]:
    return sorted(CORE.glob("*.py"))


def test_the_core_folder_has_the_blocks():
    names = {p.stem for p in core_modules()}
    assert {"monitor", "model_fdi", "lda_detector", "dtc", "obd_service", "frames", "supervision"} <= names


@pytest.mark.parametrize("path", core_modules(), ids=lambda p: p.name)
def test_core_module_stays_inside_the_boundary(path):
    assert violations(path.read_text(), path.name) == []


@pytest.mark.parametrize(
    "source, finding",
    [
        ("import can", "imports can"),
        ("def f():\n    import json\n", "imports json"),
        ("from idlemon.firmware.host import lda_cal", "imports idlemon.firmware.host"),
        ("from idlemon.errors import ConfigError", "imports idlemon.errors"),
        ("from .. import simbench", "imports .."),
        ("x = open('cal.json').read()", "calls open()"),
        ("import numpy as np\nc = np.load('c.npz')", "calls .load()"),
        ("from pathlib import Path", "imports pathlib"),
        ("t = p.read_text()", "calls .read_text()"),
    ],
)
def test_the_check_finds_what_crosses(source, finding):
    found = violations(source)
    assert len(found) == 1 and finding in found[0], found


def test_the_check_lets_the_core_through():
    ok = "from __future__ import annotations\nimport math\nimport numba as nb\nimport numpy as np\n"
    ok += "from idlemon.firmware.core import calibration as CAL\nfrom . import dtc\nx = np.zeros(3)\n"
    assert violations(ok) == []
