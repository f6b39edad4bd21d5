"""The C fixed-point monitor (firmware_c/fixed/monitor_q.c) is bit-identical to the Python fixed-point monitor: over
a faulty two-cycle drive (bad frames, foreign IDs, a silence, ticks) every call's events, every state word, the
output and the DTC memory's NVM image agree; and so on random frame streams (hypothesis: random bytes and
lengths, valid frames with random values, status frames, time jumps and clock wraps). A clear answered by the host's
OBD handler reaches the C memory and the learned values go as in the Python core."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import dtc
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core.fixed import monitor_q as Q
from idlemon.simbench import monitor_stream as MS

_BLOCKS = ("sup", "ic", "m_q", "m_ist", "l_q", "l_si", "learned_q", "lda_learned_q")


@pytest.fixture(scope="module")
def cq(qlib):
    from idlemon.firmware.host.c_qmonitor import CQMonitorCore

    return lambda: CQMonitorCore(dll=qlib)


def _same_state(c, q) -> None:
    assert np.array_equal(c._mi.astype(np.int64) & 0xFFFFFFFF, q.si[:M.NMI] & 0xFFFFFFFF)
    for name in _BLOCKS:
        a, b = getattr(c, name), getattr(q, name)
        assert np.array_equal(a.astype(np.int64) & 0xFFFFFFFF, b & 0xFFFFFFFF), name
    assert c.dtc_image() == dtc.to_image(q.dtc)
    Q.out_floats(q.qout, q.out)
    assert np.array_equal(c.out, q.out, equal_nan=True)


def test_faulty_two_cycles_bit_identical(cq):
    s = MS.faulty_two_cycles(seconds=120.0)
    q = Q.MonitorQCore()
    ev = np.zeros(s.n, np.int64)
    Q.run_frames(*q.args, s.ids, s.dlcs, s.data, s.now_ms, ev)
    c = cq()
    assert np.array_equal(c.run_frames(s.ids, s.dlcs, s.data, s.now_ms), ev)
    _same_state(c, q)
    assert dtc.codes_with(q.dtc, dtc.CONFIRMED) == [0x0507, 0x0106] and q.alarms > 0
    lf_c, li_c = c.live_arrays()
    lf_q, li_q = q.live_arrays()
    assert np.array_equal(lf_c, lf_q, equal_nan=True) and np.array_equal(li_c, li_q)


def test_faulty_two_cycles_with_the_estimator_as_source_bit_identical(cq):
    """The build with the fault estimator (the host library): the estimator as the source of every DTC, its state
    and learned values attached to the C monitor: every word the Python fixed-point monitor's."""
    s = MS.faulty_two_cycles(seconds=120.0)
    q, c = Q.MonitorQCore(), cq()
    for core in (q, c):
        core.estimator_enabled = True
    for arr in (q.ci, c._mon):
        arr[M.MC_SRC_VALVE] = arr[M.MC_SRC_PRESSURE] = M.SRC_EST
    ev = np.zeros(s.n, np.int64)
    Q.run_frames(*q.args, s.ids, s.dlcs, s.data, s.now_ms, ev)
    assert np.array_equal(c.run_frames(s.ids, s.dlcs, s.data, s.now_ms), ev)
    _same_state(c, q)
    for name in ("e_q", "e_ist", "e_learned_q"):
        assert np.array_equal(getattr(c, name).astype(np.int64), getattr(q, name)), name
    assert dtc.codes_with(q.dtc, dtc.CONFIRMED) == [0x0507, 0x0106] and q.e_ist[Q.EQ.I_N_SAT] == 0
    assert q.e_ist[M.FE.I_FIRST_V] >= 0 and q.e_learned_q[M.FE.L_VALID] == 1
    assert all(q.dtc.d[i, dtc.D_FF_FV] != dtc.FF_NA for i in (dtc.VALVE, dtc.PRESSURE))


def test_a_clear_by_the_host_handler_reaches_the_c_memory(cq):
    s = MS.faulty_two_cycles(seconds=60.0, bad=False)
    q, c = Q.MonitorQCore(), cq()
    Q.run_frames(*q.args, s.ids, s.dlcs, s.data, s.now_ms, np.zeros(s.n, np.int64))
    c.run_frames(s.ids, s.dlcs, s.data, s.now_ms)
    assert dtc.codes_with(c.dtc, dtc.CONFIRMED) and c.learned_gen == q.learned_gen > 0
    ans, changed = c.obd_request(b"\x04", False)
    assert ans == b"\x44" and changed and not dtc.codes_with(c.dtc, dtc.CONFIRMED)
    dtc.clear(q.dtc)  # the Python core's memory cleared as its OBD handler clears it
    assert c.poll_clear() == Q.poll_clear(*q.args) == M.EV_LEARNED
    assert c.learned_gen == q.learned_gen and not c.learned_q.any()
    _same_state(c, q)


_STATUS = F.pack_status(0, True, True, False, 1, 80.0, 0.0)[0]
_FRAME = st.one_of(
    st.tuples(st.just(0), st.integers(0, 2**16 - 1), st.integers(-(2**15), 2**15 - 1), st.integers(0, 2**16 - 1),
              st.sampled_from([1, 1, 1, 1, 2, 0, 7]), st.integers(0, 40)),  # a valid sensor frame (counter step, dt)
    st.tuples(st.just(1), st.integers(0, 3), st.booleans(), st.integers(-400, 1500), st.just(0),
              st.integers(0, 2000)),  # a status frame: cycle, ignition, coolant
    st.tuples(st.just(2), st.sampled_from([F.SENSOR_ID, F.STATUS_ID, 0x7DF, 0x7E0]), st.binary(min_size=0, max_size=9),
              st.just(0), st.just(0), st.integers(0, 3000)),  # random bytes and lengths
    st.tuples(st.just(3), st.just(0), st.just(0), st.just(0), st.just(0), st.integers(0, 5000)),  # a tick
)


def _stream(items, t0):
    ids, dlcs, data, now = [], [], [], []
    t = t0
    counter = 0
    for kind, a, b, c, d, dt in items:
        t = (t + dt) & 0xFFFFFFFF
        if kind == 0:
            ids.append(F.SENSOR_ID)
            dlcs.append(8)
            counter = (counter + d) % 16
            data.append(F.pack_sensors_raw(counter, 0, a, b, c))
        elif kind == 1:
            buf = F.pack_status(d, b, True, False, a, c / 10.0, 0.0)[0]
            ids.append(F.STATUS_ID)
            dlcs.append(8)
            data.append(bytes(buf))
        elif kind == 2:
            ids.append(a)
            dlcs.append(len(b))
            data.append(bytes(b[:8]).ljust(8, b"\0"))
        else:
            ids.append(-1)
            dlcs.append(0)
            data.append(bytes(8))
        now.append(t)
    d8 = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(-1, 8) if data else np.zeros((0, 8), np.uint8)
    # d8 copied: writable, as every other caller's (a read-only array is another signature, compiled again)
    return (np.array(ids, np.int64), np.array(dlcs, np.int64), d8.copy(),
            np.array(now, np.int64))  # fmt: skip


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.lists(_FRAME, min_size=1, max_size=300), st.sampled_from([0, 2**32 - 20_000]))
def test_random_streams_bit_identical(cq, items, t0):
    ids, dlcs, data, now = _stream(items, t0)
    q, c = Q.MonitorQCore(), cq()
    q.step(F.STATUS_ID, _STATUS, t0)  # a cycle open: the detectors run
    c.step(F.STATUS_ID, _STATUS, t0)
    ev = np.zeros(len(ids), np.int64)
    Q.run_frames(*q.args, ids, dlcs, data, now, ev)
    assert np.array_equal(c.run_frames(ids, dlcs, data, now), ev)
    _same_state(c, q)


def test_the_generated_calibration_is_the_python_cores():
    from .cbind import gen_module

    gen = gen_module("gen_qcal")
    assert gen.OUT.read_text() == gen.text(), "firmware_c/fixed/qcal_default.c is stale: run firmware_c/gen/gen_qcal.py"
