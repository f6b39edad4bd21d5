"""The rerun recording with the fault estimator enabled: its estimates beside the true fault sizes (the SimTruth
frame's active bits times the sizes the host is given), read back with rerun's reader; the estimates end near the
true sizes and the truth channels step at the onsets."""

from __future__ import annotations

import can
import numpy as np
import pytest
from idlemon.firmware.core import fault_estimator as FE
from idlemon.firmware.host.monitor_ecu import CHANNELS, MonitorEcu
from idlemon.firmware.host.recording import PLOTS, RerunLog, blueprint, read_scalars
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu

from ..buses import unique_channel

pytestmark = pytest.mark.usefixtures("no_bus_leaks")


def test_estimates_recorded_against_the_true_sizes(tmp_path):
    rrd = tmp_path / "est.rrd"
    ch = unique_channel("rec_est")
    ecu_bus, mon_bus = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    row = S.from_args(seed=2, cold=0.0, valve_fault_at=4.0, pressure_fault_at=12.0, duration=20.0).table[0]
    sizes = (float(row[S.COL_F_VALVE]), float(row[S.COL_F_PRESS]))
    mon = MonitorEcu(mon_bus, recording=RerunLog(list(CHANNELS), path=rrd, batch=700), clock="sim",
                     serve_obd=False, truth_sizes=sizes)  # fmt: skip
    mon.core.estimator_enabled = True
    try:
        mon.start()
        n = SimulatorEcu(ecu_bus, [row], realtime=False, off_time_s=0.5).run().sent[0x100]
        mon.wait_received(n)
    finally:
        mon.stop()
        ecu_bus.shutdown()
        mon_bus.shutdown()
    got = read_scalars(rrd)
    t, fv = got["estimator/fv_hat_pct"]
    tt, true_v = got["truth/valve_bias_pct"]  # from the first SimTruth frame on
    _, fp = got["estimator/fp_hat_kpa"]
    _, true_p = got["truth/map_bias_kpa"]
    assert t.size == n and np.isfinite(fv).all() and np.isfinite(fp).all() and tt.size >= n - 2
    assert true_v[tt < 3.9].max() == 0.0 and true_v[tt > 4.1].min() == sizes[0]  # the truth steps at the onset
    assert true_p[tt < 11.9].max() == 0.0 and true_p[tt > 12.1].min() == sizes[1]
    late = t > 19.0  # 15 s after the valve onset, 7 s after the MAP onset: the estimates are the sizes
    assert np.abs(fv[late] - sizes[0]).max() < 0.1 * sizes[0] and np.abs(fp[late] - sizes[1]).max() < 0.05 * sizes[1]
    assert np.abs(fp[(t > 1.0) & (t < 11.9)]).max() < 0.05  # no MAP bias taken before its onset
    assert got["decisions/est_valve"][1].max() == 1.0 and got["decisions/est_pressure"][1].max() == 1.0
    assert int(mon.core.e_ist[FE.I_FIRST_V]) > 0


def test_blueprint_has_the_estimator_tab():
    paths = {s.path for k in ("est_v", "est_p", "est_cv", "est_cp", "est_t") for s in PLOTS[k].series}
    assert paths <= set(CHANNELS)
    assert blueprint(CHANNELS) is not None
