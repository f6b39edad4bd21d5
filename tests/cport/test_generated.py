"""firmware_c/layouts.h and firmware_c/cal_default.c are what firmware_c/gen/gen_cal.py writes from the Python
declarations and the calibration table today (regenerate with it when a layout or a calibration changes)."""

from __future__ import annotations

from .cbind import CDIR, gen_module

gen = gen_module("gen_cal")


def test_generated_files_are_up_to_date():
    for name, render in gen.FILES.items():
        assert (CDIR / name).read_text() == render(), f"firmware_c/{name} is stale: run firmware_c/gen/gen_cal.py"


def test_check_mode_reports_a_stale_file(tmp_path, monkeypatch, capsys):
    for name in gen.FILES:
        (tmp_path / name).write_text((CDIR / name).read_text())
    monkeypatch.setattr(gen, "ROOT", tmp_path)
    assert gen.main(["--check"]) == 0
    (tmp_path / "cal_default.c").write_text((CDIR / "cal_default.c").read_text().replace("1250", "1251"))
    assert gen.main(["--check"]) == 1
    assert "cal_default.c" in capsys.readouterr().out
