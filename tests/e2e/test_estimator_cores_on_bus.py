"""The fault estimator in every monitor core on one bus: the C port (`--core c`, its estimator attached with
idm_mon_attach_estimator), the Python core in float32 and in float64, each with the estimator enabled and as the
source of every DTC, receive the same frames of two operation cycles with both faults; the C and float32 cores
answer the OBD requests (the estimator's mode 06 tests and freeze-frame estimates, DID FD05, included) with the
same bytes, and all three confirm the same DTCs from the estimator's decisions."""

from __future__ import annotations

import can
import numpy as np
import pytest
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import monitor as M
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.firmware.host.obd_isotp import WARM_UP_REQUESTS
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu
from idlemon.tools.tester import obd_client as oc

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

VALVE, MAP = 0.219, 1.797  # the scenario's fault sizes (% opening, kPa)
# one short operation cycle: the valve fault from 6 s, the pressure fault from 10 s
ROW = S.from_args(seed=5, cold=0.3, valve_fault_at=6.0, pressure_fault_at=10.0, duration=14.0).table[0]
CORES = {"c": dict(core="c"), "float32": dict(dtype=np.float32), "float64": {}}
FD05, E1, E2 = b"\x22\xfd\x05", b"\x06\xe1", b"\x06\xe2"
READS = tuple(r for r in WARM_UP_REQUESTS if r[0] not in (0x04, 0x14)) + (FD05, E2)


def _bus(ch):
    return can.Bus(interface="virtual", channel=ch, receive_own_messages=False)


@pytest.fixture(scope="module")
def answers(c_library):
    """The three cores after the same drive: their answers to the read-only requests and their status."""
    assert float(ROW[S.COL_F_VALVE]) == VALVE and float(ROW[S.COL_F_PRESS]) == MAP
    ch = unique_channel("est-cores")
    buses = {name: _bus(ch) for name in CORES}
    mons = {name: MonitorEcu(buses[name], clock="sim", tick_s=0.02, **kw) for name, kw in CORES.items()}
    for m in mons.values():
        m.core.estimator_enabled = True
        m.core.src_valve = m.core.src_pressure = M.SRC_EST
        m.start()
    ecu_bus = _bus(ch)
    try:
        ecu = SimulatorEcu(ecu_bus, [ROW, ROW], realtime=False, off_time_s=0.5)
        ecu.run()
        for m in mons.values():
            assert m.wait_received(ecu.counters.sent[F.SENSOR_ID], 30.0)
        out = {}
        for name, m in mons.items():
            with m.lock:
                out[name] = ([m.obd.answer(r, True) for r in READS], m.status(), m.core.estimator_enabled)
        return out
    finally:
        for m in mons.values():
            m.stop()
        for b in (*buses.values(), ecu_bus):
            b.shutdown()


def test_c_core_runs_the_estimator_and_answers_as_the_float32_core(answers):
    c, ref = answers["c"], answers["float32"]
    assert c[2] and ref[2] and c[1]["core"] == "c"
    for req, a, b in zip(READS, c[0], ref[0], strict=True):
        assert a == b, f"request {req.hex()}: C {a and a.hex()}, Python float32 {b and b.hex()}"


def test_every_core_confirms_both_faults_from_the_estimator(answers):
    i03 = READS.index(b"\x03")
    for name, (ans, status, _) in answers.items():
        assert sorted(d["code"] for d in oc.decode_dtc_list(ans[i03])) == ["P0106", "P0507"], name
        assert status["mil"], name
    assert len({tuple(sorted(s[1]["dtcs"].items())) for s in answers.values()}) == 1


def test_the_estimates_reach_the_scan_tool(answers):
    """FD05: each DTC's freeze frame holds the estimates of its failure (the MAP bias in full, the valve bias on its
    way up); mode 06 E1/84 and E2/81 the estimates of the last report, near the sizes."""
    for name, (ans, _, _) in answers.items():
        rows = {e["dtc"]: e for e in oc.decode_freeze_estimates(ans[READS.index(FD05)])}
        assert 0.0 < rows["P0507"]["valve_bias_pct"] < VALVE and rows["P0507"]["map_bias_kpa"] == 0.0, (name, rows)
        assert abs(rows["P0106"]["map_bias_kpa"] - MAP) < 0.05 * MAP, (name, rows)
        tests = {(t["mid"], t["tid"]): t for t in oc.decode_mode6(ans[READS.index(E1)]) +
                 oc.decode_mode6(ans[READS.index(E2)])}  # fmt: skip
        fv, fp = tests[("E1", "84")], tests[("E2", "81")]
        assert abs(fv["value"] - VALVE) < 0.15 * VALVE and not fv["passed"], (name, fv)
        assert abs(fp["value"] - MAP) < 0.05 * MAP and not fp["passed"], (name, fp)
