"""The LDA calibration file (firmware_py/host/lda_cal): format, checksum, the errors of a missing, corrupt or
mismatched file, the constant array, and `idlemon train` on the command line."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from idlemon.firmware.core import lda_detector
from idlemon.firmware.host import lda_cal
from idlemon.tools import cli

from idlemon.errors import ConfigError


@pytest.fixture(scope="module")
def shipped():
    return lda_cal.load()


def test_default_file_ships_with_the_package(shipped):
    p = lda_cal.default_path()
    assert p.name == "lda_cal.json" and p.parent == Path(__file__).parent.parent.parent / "firmware_py" / "host"
    assert shipped["format"] == lda_cal.FORMAT and shipped["version"] == lda_cal.FORMAT_VERSION
    assert shipped["training"]["n_per_class"] == 800 and shipped["training"]["seed"] == 0


def test_round_trip(tmp_path, shipped):
    p = lda_cal.save(shipped, tmp_path / "c.json")
    assert lda_cal.load(p) == shipped
    assert not (tmp_path / "c.json.tmp").exists()


def _write(tmp_path, cal, fix_checksum=True):
    body = {k: v for k, v in cal.items() if k != "checksum"}
    body["checksum"] = lda_cal.checksum(body) if fix_checksum else cal.get("checksum")
    p = tmp_path / "c.json"
    p.write_text(json.dumps(body))
    return p


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found.*idlemon train"):
        lda_cal.load(tmp_path / "nope.json")


def test_corrupt_file(tmp_path, shipped):
    p = tmp_path / "c.json"
    p.write_text(lda_cal.dumps(shipped)[:-200])
    with pytest.raises(ConfigError, match="not valid JSON"):
        lda_cal.load(p)
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="lda_cal"):
        lda_cal.load(p)


def test_edited_value_breaks_the_checksum(tmp_path, shipped):
    bad = copy.deepcopy(shipped)
    bad["lda_ref"]["scalings"][0][0] *= 1.0001
    with pytest.raises(ConfigError, match="checksum mismatch"):
        lda_cal.load(_write(tmp_path, bad, fix_checksum=False))


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda c: c.update(version=2), "version 2 is not supported"),
        (lambda c: c.update(format="something-else"), "format"),
        (lambda c: c["training"].update(sample_s=0.01), "monitor runs at 0.005"),
        (lambda c: c["training"].update(hop_s=0.5), "do not match"),
        (lambda c: c["training"].update(features=["y1_kPa", "y2_rpm"]), "features"),
        (lambda c: c["detector"].pop("h2"), "missing field 'h2'"),
        (lambda c: c["detector"].update(projection="pca"), "projection"),
        (lambda c: c["detector"].update(alpha=1.5), "alpha"),
        (lambda c: c["lda"].update(scalings=[[1.0, 2.0]]), "shape"),
        (lambda c: c["classes"]["lda_ref"].update(mean_z=[[0, 0]] * 3), "shape"),
    ],
)
def test_mismatched_content(tmp_path, shipped, edit, match):
    bad = copy.deepcopy(shipped)
    edit(bad)
    with pytest.raises(ConfigError, match=match):
        lda_cal.load(_write(tmp_path, bad))


def test_cal_array_layout(shipped):
    c = lda_cal.cal_array(shipped, np.float32, h2=3.0)
    assert c.dtype == np.float32 and c.shape == (lda_detector.NCAL,)
    det = shipped["detector"]
    mz = np.asarray(shipped["classes"][det["projection"]]["mean_z"])
    w = np.asarray(shipped[det["projection"]]["scalings"])
    assert c[lda_detector.K_H2] == 3.0 and c[lda_detector.K_HV] == np.float32(det["h_valve"])
    assert c[lda_detector.K_DV1] == np.float32(mz[1, 0] - mz[0, 0]) and c[lda_detector.K_W12] == np.float32(w[0, 1])
    assert c[lda_detector.K_N_GATE_HI] == np.float32(det["n_gate_hi"])
    ci = lda_cal.cal_int(shipped, hold=7)
    assert ci.dtype == np.int64 and ci.shape == (lda_detector.NCI,)
    assert ci[lda_detector.KI_HALF] == 50 and ci[lda_detector.KI_HOLD] == 7
    assert ci[lda_detector.KI_MIN_HALF] == det["min_half"] and ci[lda_detector.KI_N_INIT] == det["n_init"]
    # the table's defaults (what MonitorCore takes without a file) are the shipped file's
    assert lda_cal.cal_int(shipped).tolist() == lda_detector.make_cal_i().tolist()
    with pytest.raises(ConfigError, match="not a detector parameter"):
        lda_cal.cal_array(shipped, bogus=1)


def test_cli_train_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "small.json"
    assert cli.main(["train", "--seed", "7", "--n-per-class", "4", "--out", str(out), "--no-progress"]) == 0
    cal = lda_cal.load(out)
    assert cal["training"]["seed"] == 7 and cal["training"]["n_runs"] == 16
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--seed", "-1"], "seed"),
        (["--n-per-class", "3"], "n_per_class"),
        (["--out", "/nonexistent-dir/x.json"], "does not exist"),
    ],
)
def test_cli_train_bad_input_exits_2(tmp_path, capsys, argv, match):
    args = ["train", "--no-progress", "--out", str(tmp_path / "x.json"), *argv]
    assert cli.main(args) == 2
    assert match in capsys.readouterr().err
