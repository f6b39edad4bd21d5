"""The whole monitor step's golden vectors (tests/vectors/monitor_f64.txt.gz, monitor_f32.txt.gz): regenerated
with the jitted core, the same text byte for byte; the reader gives back every call of every scenario."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from idlemon.firmware.core import monitor as M
from idlemon.tools import golden
from idlemon.tools.commands import vectors as cmd_vectors

VEC = Path(__file__).parent.parent / "vectors"


@pytest.mark.parametrize("name", sorted(cmd_vectors.MONITOR_FILES))
def test_regenerated_vectors_are_the_shipped_ones_bit_for_bit(name):
    shipped = golden.read(VEC / name)
    fresh = golden.generate(cmd_vectors.MONITOR_FILES[name])
    if fresh != shipped:  # name the first record that differs
        a, b = shipped.splitlines(), fresh.splitlines()
        k = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)
        raise AssertionError(f"{name}: line {k}: shipped {a[k][:100]!r}, now {b[k][:100]!r}" if k is not None
                             else f"{name}: {len(a)} lines shipped, {len(b)} now")
    v = golden.parse(shipped)
    assert v.float_type == ("f64" if "f64" in name else "f32")
    assert [s.name for s in v.scenarios] == list(golden.SCENARIOS)
    kinds = {c.kind for s in v.scenarios for c in s.calls}
    assert kinds == {"R", "T", "Q"}
    ev = 0
    for s in v.scenarios:
        for c in s.calls:
            ev |= c.events
    assert ev == 127  # every event bit occurs (DTC, resync, timeout, cycle end / start, alarm, learned)


def test_the_files_replay_state_by_state_through_the_python_step():
    """The float64 file read back and replayed call by call through a fresh core: every word after every call is
    the file's (the reader, the deltas and the inputs together are the whole story a port needs)."""
    v = golden.parse(golden.read(VEC / "monitor_f64.txt.gz"))
    rec = golden.Recorder(np.float64)
    rec.header()
    for sc in v.scenarios[:4]:
        rec.scenario(sc.name, sc.doc)
        arrs = rec.arrays()
        state = {a: list(sc.dump[a]) for a in golden.STATE}
        assert all(golden.words(arrs[a]) == state[a] for a in golden.STATE), sc.name
        for k, c in enumerate(sc.calls):
            for a, ch in c.cal_changes.items():
                for i, w in ch.items():
                    rec.set_cal(a, i, golden.to_array([w], v.arrays[a][1])[0])
            if c.kind == "R":
                rec.core._mv[:] = c.data
                ev = M.step(*rec.core.args, c.frame_id, c.dlc, rec.core._buf, c.now)
            elif c.kind == "T":
                ev = rec.core.on_time(c.now)
            else:
                ans = rec.request(c.request, c.functional)
                assert ans == c.answer, (sc.name, k)
                ev = c.events
            assert ev == c.events, (sc.name, k)
            for a, ch in c.changes.items():
                for i, w in ch.items():
                    state[a][i] = w
            got = {a: golden.words(arrs[a]) for a in golden.STATE}
            bad = [a for a in golden.STATE if got[a] != state[a]]
            assert not bad, (sc.name, k, bad)


def test_service_22_answers_fit_one_isotp_message_and_one_did_the_least_buffer():
    """With every DTC holding a freeze frame and every live value available, the longest record of any DID
    (0000-FFFF, with the UDS DIDs) times the most DIDs a request may name (max_dids at the top of its declared
    range) stays inside one ISO-TP message (MAX_ANSWER): only a caller's shorter buffer makes a service 22 answer
    NRC 14 (the answer-buffer guards, driven by obd_j1979.csv), and a request of one DID fits the least buffer."""
    from idlemon.firmware.core import dtc, live, obd_service, uds_service

    st = dtc.init(dtc.make_cal())
    st.d[:, dtc.D_FF_SEQ] = np.arange(1, dtc.N_DTC + 1)
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
    lf, li = live.make(np.float64)
    lf[:] = 1.0
    li[:] = 1
    out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
    longest = max(obd_service.did_record_put(did, 1, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, cb, ci, out,
                                             0, out.size) for did in range(0x10000))  # fmt: skip
    assert longest == 1 + 14 * dtc.N_DTC  # the freeze frames' record (FD02)
    max_dids = obd_service.CAL_I.entries[obd_service.C_MAX_DIDS].hi
    assert 1 + max_dids * (2 + longest) < obd_service.MAX_ANSWER
    assert 1 + 2 + longest <= obd_service.MIN_ANSWER


def test_coverage_counts_what_the_run_time_entries_call():
    """The branch coverage's denominator (`idlemon vectors --coverage`): the core functions reachable from the
    port's run-time calls, the fault estimator's step included, the batch drivers and host-side helpers not."""
    reached = golden.reached_functions()
    for f in (("monitor", "step"), ("monitor", "_sensor"), ("fault_estimator", "step"), ("dtc", "_report_raw_k"),
              ("obd_service", "did_record_put"), ("uds_service", "_service_19"), ("lda_detector", "frame")):
        assert f in reached, f
    for f in (("monitor", "run_frames"), ("monitor", "ratio"), ("dtc", "_set_mon_k"), ("frames", "pack_sensors_k"),
              ("fault_estimator", "telemetry"), ("model_fdi", "run_frames")):
        assert f not in reached, f


def test_porting_guide_not_taken_table_names_its_source_lines():
    """docs/porting.md's table of the branches the vectors do not take: each row's branch is the source line of that
    number in its function, and the rows are as many as the measured figure above the table leaves."""
    import re
    from pathlib import Path

    import idlemon.firmware.core as core

    text = (Path(__file__).resolve().parents[2] / "docs" / "porting.md").read_text()
    m = re.search(r"Measured \(`idlemon vectors --coverage`, this commit\): ([\d,]+) of ([\d,]+) branches, "
                  r"([\d.]+) %, (\d+) not taken", text)  # fmt: skip
    taken, total, pct, left = int(m[1].replace(",", "")), int(m[2].replace(",", "")), float(m[3]), int(m[4])
    assert total - taken == left and round(100.0 * taken / total, 1) == pct
    rows = re.findall(r"^\| `(\w+)\.(\w+)` \| (\d+) -> (\d+|exit) \| `(.+?)` \|", text, re.M)
    assert len(rows) == left
    for mod, fn, line, _, code in rows:
        path = Path(core.__file__).parent / f"{mod}.py"
        src = path.read_text().splitlines()
        assert src[int(line) - 1].split("  #")[0].strip() == code, (mod, fn, line)  # the line without its comment
        assert any(a <= int(line) <= b for name, a, b in golden.jitted_functions(str(path)) if name == fn), (mod, fn)
