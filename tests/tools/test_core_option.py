"""`--core c` of monitor, demo and bench fdi without the C port's library built: exit code 2 and a message naming
the command that builds it, before any bus or file is opened."""

from __future__ import annotations

import pytest
from idlemon.firmware.host import c_core, c_monitor
from idlemon.simbench import fdi_c
from idlemon.tools import cli


@pytest.mark.parametrize("argv", [["monitor", "--core", "c", "--duration", "1"],
                                  ["demo", "--core", "c", "--rerun", "never.rrd"],
                                  ["bench", "fdi", "--core", "c", "--no-progress"]])  # fmt: skip
def test_missing_c_library_is_exit_2_naming_make_cport(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(c_core, "LIB", tmp_path / "libidm.so")
    monkeypatch.setattr(c_monitor, "_DLL", None)
    monkeypatch.setattr(fdi_c, "_DLL", None)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "core" in err and "make cport" in err and str(tmp_path / "libidm.so") in err
    assert list(tmp_path.iterdir()) == []  # nothing written (no recording, no image)
