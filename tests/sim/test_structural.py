"""Structural analysis (docs/structural.md): the paper's claims under its reading, the other reading, CLI and plots."""

from __future__ import annotations

import json
import sys

import pytest
from idlemon.tools import cli

SKIP_REASON = "faultdiagnosistoolbox is an optional extra: pip install idlemon[structural]"
MANIFOLD = ["e1", "e2", "e3", "e4", "e5", "e6", "d1", "d2"]
ALL_EQUATIONS = [f"e{i}" for i in range(1, 12)] + ["d1", "d2", "d3"]


@pytest.fixture(scope="module")
def structural():
    pytest.importorskip("faultdiagnosistoolbox", reason=SKIP_REASON)
    from idlemon.simbench import structural

    return structural


@pytest.fixture(scope="module")
def results(structural):
    return structural.analyse_all()


def _sets(lists):
    return sorted(sorted(x) for x in lists)


# The paper's reading: T_fri+dist as a fault (section 2.3, Figures 4 and 5)


def test_fault_reading_whole_model_is_over_determined(results):
    r = results["fault"]
    assert (r["unknowns"], r["known"], r["equations"]) == (12, 3, 14)
    assert r["redundancy"] == 2
    assert r["whole_model_overdetermined"] is True
    assert r["dm"]["under"]["equations"] == [] and r["dm"]["just"] == []
    assert sorted(r["dm"]["over"]["equations"]) == sorted(ALL_EQUATIONS)


def test_fault_reading_equivalence_classes_are_the_papers(results):
    # {e1..e6}, {e7..e9}, {e10}, {e11}; the toolbox puts d1, d2 with the manifold and d3 with the speed
    classes = results["fault"]["equivalence_classes"]
    assert [set(c) for c in classes] == [set(MANIFOLD), {"e7", "e8", "e9", "d3"}, {"e10"}, {"e11"}]
    assert results["fault"]["model"]["fault_equations"] == {"f_thr": ["e1"], "f_p": ["e10"], "T_fd": ["e9"]}


def test_fault_reading_all_faults_detectable_and_isolable(results):
    r = results["fault"]
    assert r["detectable"] == ["f_thr", "f_p", "T_fd"] and r["not_detectable"] == []
    iso = r["isolability"]
    # toolbox convention: 1 means NOT isolable, so only the diagonal is 1
    assert iso["matrix"] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert _sets(iso["isolable"]) == _sets([["f_thr", "f_p"], ["f_thr", "T_fd"], ["f_p", "T_fd"]])
    assert iso["not_isolable"] == []


def test_fault_reading_mso_sets(results):
    got = {frozenset(m["equations"]): set(m["faults"]) for m in results["fault"]["mso"]}
    assert got == {
        frozenset(["e7", "e8", "e9", "e10", "e11", "d3"]): {"f_p", "T_fd"},
        frozenset(MANIFOLD + ["e10", "e11"]): {"f_thr", "f_p"},
        frozenset(MANIFOLD + ["e7", "e8", "e9", "e11", "d3"]): {"f_thr", "T_fd"},
        frozenset(MANIFOLD + ["e7", "e8", "e9", "e10", "d3"]): {"f_thr", "f_p", "T_fd"},
    }


def test_fault_reading_not_isolable_while_loaded(results):
    assert results["fault"]["isolability_with_load"] == {"isolable": [], "not_isolable": [["f_thr", "f_p"]]}


def test_sensor_placement(results):
    # the paper: "no additional sensors are needed" holds in its reading only
    assert results["fault"]["sensor_placement"] == [[]]
    sets = results["unknown"]["sensor_placement"]
    assert all(len(s) == 1 for s in sets)
    # a valve position feedback, a manifold temperature sensor or a second MAP sensor would each do
    assert {"theta_act", "Tm", "Pm"} <= {s[0] for s in sets}
    assert ["N"] not in sets and ["T_fd"] in sets


# T_fri+dist as an unknown input


def test_unknown_reading_one_mso_detectable_not_isolable(results):
    r = results["unknown"]
    assert (r["unknowns"], r["equations"]) == (13, 14)
    assert r["redundancy"] == 1
    assert r["whole_model_overdetermined"] is False
    assert sorted(e for b in r["dm"]["just"] for e in b["equations"]) == ["d3", "e7", "e8", "e9"]
    assert [set(m["equations"]) for m in r["mso"]] == [set(MANIFOLD + ["e10", "e11"])]
    assert r["mso"][0]["faults"] == ["f_thr", "f_p"]
    assert r["detectable"] == ["f_thr", "f_p"]
    assert r["isolability"]["matrix"] == [[1, 1], [1, 1]]
    assert r["isolability"]["isolable"] == [] and r["isolability"]["not_isolable"] == [["f_thr", "f_p"]]
    # the unknown reading's MSO is the fault reading's load-blind one
    blind = [m for m in results["fault"]["mso"] if "T_fd" not in m["faults"]]
    assert [set(m["equations"]) for m in blind] == [set(r["mso"][0]["equations"])]


# The model in the toolbox's format, against a hand-written incidence of e1..e11


def test_symbolic_model_has_the_papers_structure(structural):
    import faultdiagnosistoolbox as fdt
    import numpy as np

    uses = {
        "e1": ["theta_act", "theta_cmd", "f_thr"],
        "e2": ["dm", "mdot_thr", "mdot_port"],
        "e3": ["mdot_thr", "theta_act"],
        "e4": ["mdot_port", "N", "Tm", "Pm"],
        "e5": ["dTm", "mdot_thr", "Tm", "m", "mdot_port"],
        "e6": ["Pm", "m", "Tm"],
        "e7": ["T_ind", "T_int"],
        "e8": ["T_int", "Pm"],
        "e9": ["dN", "T_ind", "T_fd"],
        "e10": ["y1", "Pm", "f_p"],
        "e11": ["y2", "N"],
    }
    for reading in structural.READINGS:
        definition = structural.model_definition(reading)
        assert definition["type"] == "Symbolic"
        assert definition["z"] == ["theta_cmd", "y1", "y2"]
        assert ("T_fd" in definition["f"]) == (reading == "fault") != ("T_fd" in definition["x"])
        reference = fdt.DiagnosisModel(
            {
                "type": "VarStruc",
                "x": definition["x"],
                "f": definition["f"],
                "z": definition["z"],
                "rels": list(uses.values())
                + [
                    fdt.DiffConstraint("dm", "m"),
                    fdt.DiffConstraint("dTm", "Tm"),
                    fdt.DiffConstraint("dN", "N"),
                ],
            }
        )
        model = structural.build_model(reading)
        assert model.e == ALL_EQUATIONS
        for name in ("X", "F", "Z"):
            np.testing.assert_array_equal(
                getattr(model, name), getattr(reference, name), err_msg=f"{reading} {name}"
            )


def test_bad_reading_is_rejected(structural):
    with pytest.raises(ValueError, match="reading"):
        structural.model_definition("noise")


# The monitor's residuals


@pytest.mark.parametrize("reading", ["fault", "unknown"])
def test_monitor_residuals_all_realise_the_manifold_test(results, reading):
    fsm = results[reading]["fsm"]
    load_blind = [m["name"] for m in results[reading]["mso"] if "T_fd" not in m["faults"]]
    by_name = {r["name"]: r for r in fsm["residuals"]}
    assert list(by_name) == ["r_p", "r_N", "lda_healthy_vs_faulty", "lda_valve_vs_pressure"]
    for r in fsm["residuals"]:
        assert r["faults"] == ["f_thr", "f_p"]
        assert r["redundancy"] == 1
        assert r["realises_mso"] == load_blind
    assert fsm["matrix"] == [[1, 1] + ([0] if reading == "fault" else [])] * 4
    # the paper's isolating reading of r_p and r_N is not what their equations give
    assert by_name["r_p"]["agrees_with_paper"] is False and by_name["r_N"]["agrees_with_paper"] is False
    assert by_name["lda_healthy_vs_faulty"]["agrees_with_paper"] is True
    assert fsm["isolable"] == []
    assert ["f_thr", "f_p"] in fsm["not_isolable"]
    assert fsm["lost"] == results[reading]["isolability"]["isolable"]


def test_steady_state_shifts_from_the_linear_model(structural):
    s = structural.steady_state_shifts()
    assert s["f_thr_Pa"] == pytest.approx(2.9492e7 * 1.1257e-3 * 0.219 / 5.5482)
    assert 1300 < s["f_thr_Pa"] < 1320 and s["f_p_Pa"] == 1797.0
    assert s["tau_manifold_s"] == pytest.approx(0.180, abs=1e-3)


# The CLI


def test_cli_json_schema(structural, capsys):
    assert cli.main(["structural", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"fault", "unknown"}
    for reading, r in data.items():
        assert r["reading"] == reading
        assert isinstance(r["redundancy"], int)
        assert all(
            isinstance(c, list) and all(isinstance(e, str) for e in c) for c in r["equivalence_classes"]
        )
        assert isinstance(r["detectable"], list)
        faults = r["model"]["faults"]
        for pair in r["isolability"]["isolable"] + r["isolability"]["not_isolable"]:
            assert len(pair) == 2 and set(pair) <= set(faults)
        assert r["mso"] and all({"equations", "faults"} <= set(m) for m in r["mso"])
        assert all(set(m["faults"]) <= set(faults) for m in r["mso"])
        fsm = r["fsm"]
        assert fsm["faults"] == faults
        assert len(fsm["matrix"]) == len(fsm["residuals"]) and all(
            len(row) == len(faults) for row in fsm["matrix"]
        )
        assert r["explanation"] and all(isinstance(s, str) for s in r["explanation"])
    assert data["fault"]["redundancy"] == 2 and data["unknown"]["redundancy"] == 1


def test_cli_text_output(structural, capsys):
    assert cli.main(["structural"]) == 0
    out = capsys.readouterr().out
    assert "T_fri+dist as a fault" in out and "T_fri+dist as an unknown input" in out
    assert "redundancy: 2" in out and "redundancy: 1" in out
    assert "equivalence classes of M+: {e1, e2, e3, e4, e5, e6, d1, d2} {e7, e8, e9, d3} {e10} {e11}" in out
    assert "1 = row fault NOT isolable" in out


def test_cli_writes_plots(structural, tmp_path, capsys):
    out_dir = tmp_path / "figs"
    assert cli.main(["structural", "--json", "--plots", str(out_dir)]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)  # the plot list goes to stderr, the JSON stays clean
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == [
        "dm_isolability_fault.png",
        "dm_isolability_unknown.png",
        "incidence_fault.png",
        "incidence_unknown.png",
    ]
    for p in out_dir.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
        assert str(p) in captured.err


def test_cli_plots_into_a_file_is_an_error(structural, tmp_path, capsys):
    f = tmp_path / "not_a_dir"
    f.write_text("x")
    assert cli.main(["structural", "--plots", str(f)]) == 2
    assert "--plots" in capsys.readouterr().err


def test_cli_without_the_toolbox_says_how_to_install(monkeypatch, capsys):
    # runs whether or not the extra is installed: the import is made to fail
    monkeypatch.setitem(sys.modules, "faultdiagnosistoolbox", None)
    monkeypatch.delitem(sys.modules, "idlemon.simbench.structural", raising=False)
    assert cli.main(["structural", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "pip install idlemon[structural]" in captured.err
