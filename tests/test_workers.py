"""What the suite needs to run in two worker processes (make test): a ``timing`` test has no other test beside it
(tests/workers_plugin.py), and two processes saving numba cache entries of one function at once lose none and mix
none up (tests/numba_cache_lock.py)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]
ROOT = Path(__file__).resolve().parents[1]

INNER = """
import json, os, time
import pytest

def _log(kind):
    t0 = time.monotonic()
    time.sleep(0.3 if kind == "timing" else 0.1)
    with open(os.environ["SPANS"], "a") as f:
        f.write(json.dumps([kind, os.environ.get("PYTEST_XDIST_WORKER"), t0, time.monotonic()]) + "\\n")

@pytest.mark.timing
@pytest.mark.parametrize("i", range(2))
def test_timed(i):
    _log("timing")

@pytest.mark.parametrize("i", range(12))
def test_other(i):
    _log("other")
"""


def test_a_timing_test_runs_with_no_other_test_beside_it(pytester, monkeypatch, tmp_path):
    pytest.importorskip("xdist", reason="pytest-xdist is not installed")
    spans = tmp_path / "spans.jsonl"
    monkeypatch.setenv("SPANS", str(spans))
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess("-n", "2", "-p", "tests.workers_plugin", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=14)
    rows = [json.loads(line) for line in spans.read_text().splitlines()]
    assert len({w for _, w, _, _ in rows}) == 2  # both workers ran tests
    timed = [r for r in rows if r[0] == "timing"]
    for _, _, a0, a1 in timed:
        beside = [r for r in rows if r[0] == "other" and r[2] < a1 and a0 < r[3]]
        assert not beside, beside
    other = sorted((r for r in rows if r[0] == "other"), key=lambda r: r[2])
    assert any(b[2] < a[3] for a, b in zip(other, other[1:], strict=False)), "the other tests never ran side by side"


SAVER = """
import sys, time
sys.path.insert(0, {root!r})
from tests import numba_cache_lock
numba_cache_lock.install()
from numba.core import caching
f = caching.IndexDataCacheFile({cache!r}, "f", (1.0, 1))
who, start = sys.argv[1], float(sys.argv[2])
time.sleep(max(0.0, start - time.time()))  # both processes start saving at the same moment
for i in range(N):
    f.save((who, i), (who, i))
"""
N = 150


def test_two_processes_saving_entries_of_one_function_keep_every_entry(tmp_path):
    code = textwrap.dedent(SAVER).format(root=str(ROOT), cache=str(tmp_path)).replace("N)", f"{N})")
    start = time.time() + 3.0  # after both interpreters have imported numba
    procs = [subprocess.Popen([sys.executable, "-c", code, who, str(start)]) for who in ("a", "b")]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    from numba.core import caching

    f = caching.IndexDataCacheFile(str(tmp_path), "f", (1.0, 1))
    for who in ("a", "b"):
        for i in range(N):
            assert f.load((who, i)) == (who, i)  # present, and its own data


COMPILER = """
import sys, time
sys.path.insert(0, {root!r})
sys.path.insert(0, {mod!r})
from tests import numba_cache_lock
if sys.argv[3] == "locked":
    numba_cache_lock.install()
import kern
who, start = sys.argv[1], float(sys.argv[2])
time.sleep(max(0.0, start - time.time()))  # both processes ask for the kernel at the same moment
kern.f(1.5)
print(sum(kern.f.stats.cache_misses.values()))
"""
KERNEL = """
import numba as nb

@nb.njit(cache=True)
def f(x):
    s = 0.0
""" + "".join(f"    s += x * {i}.0 if s < {i} else x - {i}.0\n" for i in range(60)) + """    return s
"""


def test_two_processes_compiling_one_kernel_compile_it_once(tmp_path):
    """The second process waits for the first's compile and loads its cache entry."""
    (tmp_path / "kern.py").write_text(KERNEL)
    code = textwrap.dedent(COMPILER).format(root=str(ROOT), mod=str(tmp_path))
    start = time.time() + 3.0  # after both interpreters have imported numba
    argv = [[sys.executable, "-c", code, who, str(start), "locked"] for who in ("a", "b")]
    procs = [subprocess.Popen(a, stdout=subprocess.PIPE, text=True) for a in argv]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0]
    # one compiled (a miss), the other loaded its entry; without the lock (argument "unlocked") both compile
    assert sorted(int(o.split()[-1]) for o in outs) == [0, 1]
