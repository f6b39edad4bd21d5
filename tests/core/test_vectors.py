"""Replay the shipped golden vectors (tests/vectors, written by `idlemon vectors`) against the Python core."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from idlemon.firmware.core import cusum, model_fdi, obd_service, smo, uio
from idlemon.firmware.core import input_check as IC
from idlemon.tools.commands import vectors as cmd_vectors

VEC = Path(__file__).parent.parent / "vectors"
RTOL = 1e-9


def _read(name: str):
    with open(VEC / name, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def _cal(name: str) -> np.ndarray:
    _, rows = _read(name)
    return np.array([float(r[2]) for r in rows])


def _cols(header, prefix):
    return [i for i, h in enumerate(header) if h.startswith(prefix)]


def _close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    both_nan = np.isnan(a) & np.isnan(b)
    return bool(np.all(both_nan | np.isclose(a, b, rtol=RTOL, atol=1e-12)))


def test_cal_files_match_current_calibration():
    cal = model_fdi.make_cal()
    assert _close(_cal("model_fdi_cal.csv"), cal)
    assert _close(_cal("uio_cal.csv"), cal[model_fdi.K_UIO:model_fdi.K_SMO])
    assert _close(_cal("smo_cal.csv"), cal[model_fdi.K_SMO:model_fdi.K_CV])


def test_uio_and_smo_replay():
    hu, ru = _read("uio.csv")
    hs, rs = _read("smo.csv")
    cu, cs = _cal("uio_cal.csv"), _cal("smo_cal.csv")
    su, ss = np.zeros(uio.NS), np.zeros(smo.NS)
    stu, sts = _cols(hu, "st_"), _cols(hs, "st_")
    for a, b in zip(ru, rs, strict=False):
        p, n, u = float(a[2]), float(a[3]), float(a[4])
        if a[1] == "init":
            uio.init(su, cu, p, n)
            smo.init(ss, cs, p, n)
        else:
            assert _close(uio.step(su, cu, p, n, u), float(a[5])), a[0]
            assert _close(smo.step(ss, cs, float(b[2]), float(b[3]), float(b[4])), float(b[5])), b[0]
        assert _close(su, [float(a[i]) for i in stu]), a[0]
        assert _close(ss, [float(b[i]) for i in sts]), b[0]


@pytest.mark.parametrize("name", ["valve", "pressure"])
def test_cusum_replay(name):
    h, rows = _read(f"cusum_{name}.csv")
    c = _cal(f"cusum_{name}_cal.csv")
    st = np.zeros(cusum.NS)
    cusum.init(st, c)
    alarms = 0
    for r in rows:
        a = cusum.step(st, c, float(r[1]))
        assert int(a) == int(r[2]) and _close(st[0], float(r[3])), r[0]
        alarms += int(a)
    assert alarms > 0  # the file exercises the threshold


def test_input_check_replay():
    h, rows = _read("input_check.csv")
    c = _cal("input_check_cal.csv")
    ist = IC.make_state()
    cols = _cols(h, "ist_")
    statuses = set()
    for r in rows:
        s = IC.step(ist, c, float(r[2]), float(r[3]), float(r[4]), int(r[1]))
        assert s == int(r[5]), r[0]
        assert list(ist) == [int(r[i]) for i in cols], r[0]
        statuses.add(s)
    assert statuses == {IC.OK, IC.GAP, IC.REJ_NONFINITE, IC.REJ_RANGE, IC.REJ_TICK}


def test_model_fdi_replay():
    h, rows = _read("model_fdi.csv")
    cal = _cal("model_fdi_cal.csv")
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state()
    fcols, icols = _cols(h, "st_"), _cols(h, "ist_")
    seen = 0
    for r in rows:
        d = model_fdi.step(st, ist, cal, cal_i, float(r[2]), float(r[3]), float(r[4]), int(r[1]))
        assert d == int(r[5]), r[0]
        assert _close(st, [float(r[i]) for i in fcols]), r[0]
        assert list(ist) == [int(r[i]) for i in icols], r[0]
        seen |= d
    assert seen & model_fdi.D_VALVE and seen & model_fdi.D_PRESS
    assert seen & model_fdi.D_REJECTED and seen & model_fdi.D_HOLD
    assert ist[model_fdi.I_N_RESTART] == 1  # the long gap restarted the observers inside the block


def test_obd_j1979_replay():
    """The J1979 handler alone on the low-MID mode 06 table: every request of obd_j1979.csv gives its answer."""
    from idlemon.firmware.core import dtc

    h, rows = _read("obd_j1979.csv")
    reqs = [(bytes.fromhex(r[6]), int(r[3]), int(r[2]), int(r[4]), int(r[1]), int(r[5])) for r in rows]
    got, cal = cmd_vectors.obd_j1979_run(reqs)
    assert [r[7] for r in got] == [r[7] for r in rows]
    _, lv = _read("obd_j1979_live.csv")
    assert [r[0] for r in lv] == list(cmd_vectors.OBD_LIVE_NAMES)
    _, mon = _read("obd_j1979_mon.csv")
    assert [[int(x, 16) for x in r[1:]] for r in mon] == cal.mon[:, [dtc.MC_MID, dtc.MC_TID, dtc.MC_UASID]].tolist()
    silent = {r[6] for r in rows if r[7] == "-"}
    assert {"0100", "4100", "0640"} <= silent  # the empty request / short buffer, an echo, a bitmap chaining nowhere
    assert any(r[6] == "0100" and r[7] != "-" for r in rows)
    least = [r for r in rows if int(r[4]) == obd_service.MIN_ANSWER and r[6].startswith("22fd01fd01")]
    assert len([r for r in least if r[7] == "7f2214"]) == len(cmd_vectors.OBD_FILL_DIDS) + 1  # each kind of DID
    assert [len(r[7]) // 2 for r in least if r[6] == "22fd01fd01"] == [63]


def test_generator_reproduces_shipped_vectors(tmp_path):
    cmd_vectors.generate(tmp_path, monitor=False)  # the monitor step's files: test_monitor_vectors.py
    for f in sorted(VEC.glob("*.csv")):
        a, b = f.read_text().splitlines(), (tmp_path / f.name).read_text().splitlines()
        assert len(a) == len(b), f.name
        for la, lb in zip(a, b, strict=False):
            if la != lb:
                xa, xb = la.split(","), lb.split(",")
                assert len(xa) == len(xb), (f.name, la[:40])
                assert all(u == v or _close(float(u), float(v)) for u, v in zip(xa, xb, strict=True)), la[:40]
    assert (tmp_path / "README.md").read_text() == (VEC / "README.md").read_text()


def test_cli_vectors(tmp_path, capsys):
    from idlemon.tools import cli

    assert cli.main(["vectors", "--set", "blocks", "--out", str(tmp_path / "v")]) == 0  # the monitor step's:
    assert (tmp_path / "v" / "model_fdi.csv").is_file() and (tmp_path / "v" / "README.md").is_file()  # their test
    assert not (tmp_path / "v" / "monitor_f64.txt.gz").exists()
    assert cli.main(["vectors"]) == 2  # neither --out nor --coverage
    (tmp_path / "f").write_text("x")
    assert cli.main(["vectors", "--out", str(tmp_path / "f")]) == 2


def test_lda_replay():
    """The data-driven detector alone (lda.csv) from its own recorded inputs: status and every state word."""
    h, rows = _read("lda.csv")
    got = cmd_vectors.lda_run(*(np.array([float(r[i]) for r in rows]) for i in (2, 3, 4)),
                              np.array([int(r[1]) for r in rows]), _cal("input_check_cal.csv"))  # fmt: skip
    for a, b in zip(got, rows, strict=True):
        assert int(a[5]) == int(b[5]), b[0]
        assert _close(a[6:], [float(x) for x in b[6:]]), b[0]
    seen = {int(r[5]) for r in rows}
    assert (4 | 32) in seen and 1 in seen  # ticks missing with a frame dropped, frame means


def test_csem_replay():
    """The C-semantics helpers at their edges (csem.csv): each case's result, the saturations included."""
    from idlemon.firmware.core import csem

    _, rows = _read("csem.csv")
    for r in rows:
        conv = float if r[1] == "round_half_up" else int
        args = [conv(x) for x in r[2:4] if x != ""]
        assert getattr(csem, r[1])(*args) == int(r[4]), r
    assert {r[1] for r in rows} == {"round_half_up", "u32", "elapsed_ms", "mod_nonneg", "sat_add", "sat_i32"}
    assert [r for r in rows if r[1] == "sat_add" and int(r[4]) == csem.I32_MAX]
