"""The rerun recording holds what the monitor computed: read back with rerun's own reader and compared."""

from __future__ import annotations

import can
import numpy as np
import pytest
from idlemon.firmware.core import model_fdi
from idlemon.firmware.host.monitor_ecu import CHANNELS, MonitorEcu
from idlemon.firmware.host.recording import LANES, RerunLog, lane_path, read_scalars
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")


class Tap:
    """Records, per sensor frame the monitor used, the residuals and decisions it computed."""

    def __init__(self, mon):
        self.mon = mon
        self.rows = []
        orig = mon._record if mon.recording is not None else None

        def record(now_ms, out):
            st = mon.core.m_st
            self.rows.append((now_ms / 1000.0, st[model_fdi.F_RP], st[model_fdi.F_RN],
                              float(bool(out.model_bits & model_fdi.D_VALVE)), float(out.valve)))  # fmt: skip
            if orig is not None:
                orig(now_ms, out)

        mon._record = record


def test_recording_equals_what_the_monitor_computed(tmp_path):
    rrd = tmp_path / "run.rrd"
    ch = unique_channel("rec")
    ecu_bus, mon_bus = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    mon = MonitorEcu(mon_bus, recording=RerunLog(list(CHANNELS), path=rrd, batch=700), clock="sim",
                     serve_obd=False)  # fmt: skip
    tap = Tap(mon)
    row = S.from_args(seed=1, cold=0.5, valve_fault_at=8.0, pressure_fault_at=14.0, duration=20.0).table[0]
    try:
        mon.start()
        counters = SimulatorEcu(ecu_bus, [row], realtime=False, off_time_s=0.5).run()
        n = counters.sent[0x100]
        mon.wait_received(n)
    finally:
        mon.stop()  # flushes and closes the recording
        mon_events = list(mon.events)
        ecu_bus.shutdown()
        mon_bus.shutdown()
    assert len(tap.rows) == n == 4000
    ref = np.array(tap.rows)
    got = read_scalars(rrd)
    for col, path in ((1, "model/r_p_kpa"), (2, "model/r_n_rpm"), (3, "decisions/model_valve"),
                      (4, "decisions/dtc_valve")):  # fmt: skip
        t, v = got[path]
        assert t.size == n, path
        np.testing.assert_allclose(t, ref[:, 0], atol=1e-9)
        np.testing.assert_array_equal(v, ref[:, col])
    assert ref[:, 3].max() == 1.0  # the valve fault was detected, so the decisions are not all zero
    # the blueprint's other groups are there too: measured signals, truth, CUSUMs, LDA, supervision
    for path in ("signals/y1_kpa", "truth/tfd_nm", "model/tfd_hat_nm", "model/cusum_valve", "lda/projection",
                 "supervision/rx", "dtc/mil"):  # fmt: skip
        assert path in got and np.isfinite(got[path][1]).all(), path
    # the P0507 pending lane steps up at the pending event, which is an INFO entry of events/dtc
    (i,) = [i for i, ln in enumerate(LANES) if ln.channel == "dtc/valve_pending"]
    t, v = got[lane_path(i, "dtc/valve_pending")]
    (t_pending,) = [e for e, text in mon_events if text.startswith("P0507: pending")]
    assert t[np.argmax(v > v[0])] == pytest.approx(t_pending)
    levels = _event_levels(rrd)
    assert levels["P0507: pending"] == "INFO" and "WARN" not in levels.values()  # confirmed only in a 2nd cycle


def _event_levels(path) -> dict[str, str]:
    """{text up to the status: level} of the recording's events/dtc entries."""
    from rerun.chunk import RrdReader

    out = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == "/events/dtc":
            rb = chunk.to_record_batch()
            for text, level in zip(rb.column("TextLog:text").to_pylist(), rb.column("TextLog:level").to_pylist(),
                                   strict=True):  # fmt: skip
                out[text[0].split(" (status")[0]] = level[0]
    return out
