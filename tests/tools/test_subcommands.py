"""The command line stays usable when parts are missing: lazy benchmark modules, one command per missing module."""

import subprocess
import sys

import pytest
from idlemon.tools import cli
from idlemon.tools.commands import bench


def _fresh(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_help_imports_no_benchmark_module():
    r = _fresh(
        "import sys\nfrom idlemon.tools import cli\ncli.build_parser()\n"
        "print(sorted(m for m in sys.modules if m.startswith('idlemon.simbench.bench_')))"
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_a_missing_module_disables_only_its_command():
    r = _fresh(
        "import sys\nsys.modules['isotp'] = None  # as if can-isotp were not installed\n"
        "from idlemon.tools import cli\n"
        "print('obd', cli.main(['obd', 'dtc']))\n"
        "print('linearize', cli.main(['linearize']))\n"
    )
    assert "obd 2" in r.stdout and "linearize 0" in r.stdout, (r.stdout, r.stderr)
    assert "idlemon obd: error: obd: unavailable: the Python module 'isotp'" in r.stderr


def test_a_benchmark_that_cannot_import_is_an_error_naming_it(monkeypatch, capsys):
    monkeypatch.setitem(bench.BENCHES, "ghost", ("idlemon.simbench.no_such_bench", "a benchmark that is not there"))
    assert cli.main(["bench", "ghost"]) == 2
    assert "unavailable: the Python module 'idlemon.simbench.no_such_bench'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "plant", "--help"])
    assert exc.value.code == 0
    assert "--ivp-runs" in capsys.readouterr().out
