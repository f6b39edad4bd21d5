"""The plant's command line: linearize, sim, bad input with exit code 2."""

import json

import numpy as np
import pytest
from idlemon.simbench import plant, runio
from idlemon.tools.cli import main


def test_linearize_json_within_1_percent_of_the_paper(capsys):
    assert main(["linearize", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) >= {"A", "B", "E", "C", "m", "N", "Pm", "Tm", "theta"}
    for key in "ABEC":
        ours, paper = np.array(doc[key]), plant.PAPER_LINEAR[key]
        assert ours.shape == paper.shape
        nz = paper != 0
        assert np.all(np.abs(ours[nz] / paper[nz] - 1) < 0.01), key
        assert np.all(ours[~nz] == 0), key
    assert doc["B"][1][0] == 0.0


def test_linearize_table_shows_paper_and_error(capsys):
    assert main(["linearize"]) == 0
    out = capsys.readouterr().out
    assert "A21" in out and "1.2401e+07" in out and "rel. error" in out


def test_sim_npz_roundtrip_and_csv(tmp_path, capsys):
    out = tmp_path / "run.npz"
    assert main(["sim", "--scenario", "fig3-faulty", "--seed", "2", "--out", str(out)]) == 0
    b = runio.load_npz(out)
    assert b.y1.shape == (1, 23600) and b.onset_valve[0] == 20.0 and b.onset_press[0] == 80.0
    assert b.tfd is not None and b.t[0] == pytest.approx(2.0)
    csv = tmp_path / "run.csv"
    assert main(["sim", "--warm", "--duration", "10", "--pressure-fault-at", "5", "--out", str(csv)]) == 0
    data = np.genfromtxt(csv, delimiter=",", names=True)
    assert data.size == 1600
    assert np.all(data["pressure_fault"][data["t_s"] >= 5.0] == 1)
    assert np.all(data["pressure_fault"][data["t_s"] < 5.0] == 0)


def test_sim_plots(tmp_path):
    png, states = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["sim", "--scenario", "fig3-healthy", "--out", str(tmp_path / "r.npz"), "--plot", str(png),
                 "--states-plot", str(states)]) == 0  # fmt: skip
    assert png.stat().st_size > 10_000 and states.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["--duration", "-5"], "duration"),
        (["--valve-fault-at", "200"], "valve_fault_at"),
        (["--pressure-fault-at", "nan"], "pressure_fault_at"),
        (["--scenario", "nope"], "scenario"),
        (["--scenario", "fig3-faulty", "--warm"], "warm"),
    ],
)
def test_sim_bad_input_exit_2(tmp_path, capsys, argv, field):
    assert main(["sim", *argv, "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert f"error: {field}" in err
    assert not (tmp_path / "x.npz").exists()


def test_sim_stall_reported(tmp_path, capsys):
    out = tmp_path / "s.npz"
    argv = ["sim", "--warm", "--duration", "10", "--load-pulse", "3:10", "--load-nm", "30", "--out", str(out)]
    assert main(argv) == 0
    assert "stalled (speed below 300 rpm) at 3." in capsys.readouterr().err
    b = runio.load_npz(out)
    assert b.stalled[0] and 3.0 < b.stall_t[0] < 4.0


def test_sim_unknown_suffix(tmp_path, capsys):
    assert main(["sim", "--out", str(tmp_path / "x.txt")]) == 2
    assert "error: out" in capsys.readouterr().err
