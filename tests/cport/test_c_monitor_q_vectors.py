"""The fixed-point golden vectors (tests/vectors/monitor_q.txt.gz) replayed through the C fixed-point monitor
(firmware_c/fixed/monitor_q.c, through firmware_py/host/c_qmonitor.py; its OBD requests through the host's
dispatcher on the C memory, as `--core c-fixed` answers them): after every call of every scenario the file's event
bits and OBD answer, and every word of the monitor's own state, supervision, both detectors' Q and integer states,
the learned values, the output and the integer live values as the file says (its first dump and the changed words
of each call); the C memory's NVM image wherever the file records one, and the image of the file's DTC words after
every call. The same for monitor_q_est.txt.gz (the two scenarios with the fault estimator on), its state words
``se`` as well."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from idlemon.firmware.core import dtc
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core.fixed import monitor_q as Q
from idlemon.tools import golden, golden_fixed

VEC = Path(__file__).parent.parent / "vectors" / golden_fixed.FILE
VEC_EST = Path(__file__).parent.parent / "vectors" / golden_fixed.EST_FILE
_BLOCKS = ("sup", "ic", "m_q", "m_ist", "l_q", "l_si", "learned", "lda_learned")
_ATTR = {"learned": "learned_q", "lda_learned": "lda_learned_q"}
_OUT = (M.O_KIND, M.O_VERDICT, M.O_TICK, M.O_MODEL_BITS, M.O_LDA_BITS, M.O_DEC_BITS, M.O_VALVE, M.O_PRESSURE,
        M.O_VALVE_LOW, M.O_VALVE_SUSP, M.O_EVENTS, M.O_EST_BITS)  # fmt: skip


@pytest.fixture(scope="module")
def vectors():
    return golden.parse(golden.read(VEC))


@pytest.fixture(scope="module")
def vectors_est():
    return golden.parse(golden.read(VEC_EST))


def _u32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.int64) & 0xFFFFFFFF


def _check(c, exp, mem, where) -> None:
    si, li, qout = exp["si"], exp["li"], exp["out"]
    assert np.array_equal(_u32(c._mi), _u32(si[:M.NMI])), where
    for name in _BLOCKS:
        assert np.array_equal(_u32(getattr(c, _ATTR.get(name, name))), _u32(Q.SI.view(si, name))), (where, name)
    for i in _OUT:
        assert c.out[i] == qout[i], (where, M.OUT.entries[i].name)
    if qout[M.O_TICK] >= 0:
        raw = tuple(int(c._mi[k]) for k in (M.MI_MAP_RAW, M.MI_RPM_RAW, M.MI_IAC_RAW))  # the C output's raw sample
        assert raw == tuple(qout[[M.O_Y1, M.O_Y2, M.O_THETA]]), where
    _lf, c_li = c.live_arrays()
    assert np.array_equal(c_li, li), where
    assert c.dtc_image() == dtc.to_image(mem), where
    if "se" in exp:
        for name in ("e_q", "e_ist", "e_learned"):
            attr = "e_learned_q" if name == "e_learned" else name
            assert np.array_equal(_u32(getattr(c, attr)), _u32(Q.SE.view(exp["se"], name))), (where, name)


def test_the_c_fixed_monitor_replays_every_call(qlib, vectors):
    _replay(qlib, vectors, golden_fixed.STATE, 20_000)


def test_the_c_fixed_monitor_with_the_estimator_replays_every_call(qlib, vectors_est):
    _replay(qlib, vectors_est, golden_fixed.QERecorder.state, 5_000)


def _replay(qlib, v, state, n_min):
    from idlemon.firmware.host.c_qmonitor import CQMonitorCore

    types = {a: t for a, (_n, t) in v.arrays.items()}
    ci0 = golden.to_array(v.calib["ci"], "w32")
    oci = golden.to_array(v.calib["obd_ci"], "w32")  # the OBD handler's: changes carry over scenarios (as recorded)
    n_calls = 0
    for sc in v.scenarios:
        c = CQMonitorCore(dll=qlib)
        assert np.array_equal(golden.to_array(v.calib["obd_cb"], "u8"), c._obd_cb)
        ci = ci0.copy()
        c.set_ci(ci)
        if "ce" in v.calib:
            c.set_ce(golden.to_array(v.calib["ce"], "w32"))
        if "dtc" in sc.restore:
            assert c.load_dtc_image(sc.restore["dtc"])[1] == dtc.IMG_OK
        if "learned" in sc.restore:
            c.learned_q[:] = golden.to_array(sc.restore["learned"], "w32")
        exp = {a: golden.to_array(sc.dump[a], types[a]) for a in state}
        mem = dtc.DtcState(c.dtc_cal)  # the file's DTC words as a memory (its image is what C's must be)
        mem.d = Q.SI.view(exp["si"], "dtc_d").reshape(dtc.N_DTC, dtc.D_N)
        mem.g = Q.SI.view(exp["si"], "dtc_g")
        mem.m = Q.SI.view(exp["si"], "dtc_m").reshape(dtc.N_MON, dtc.M_N)
        _check(c, exp, mem, (sc.name, "dump"))
        assert c.dtc_image() == sc.image
        for k, call in enumerate(sc.calls):
            if call.cal_changes.get("ci"):
                ch = call.cal_changes["ci"]
                ci[list(ch)] = golden.to_array(list(ch.values()), "w32")
                c.set_ci(ci)
            for i, w in call.cal_changes.get("obd_ci", {}).items():
                oci[i] = golden.to_array([w], "w32")[0]
            c._obd_ci[:] = oci
            if call.kind == "R":
                ev = c.step(call.frame_id, call.data[:call.dlc] if call.dlc <= 8 else call.data + bytes(
                    call.dlc - 8), call.now)  # fmt: skip
            elif call.kind == "T":
                ev = c.on_time(call.now)
            else:
                ans, _changed = c.obd_request(call.request, call.functional)
                assert (ans or b"") == call.answer, (sc.name, k, call.request.hex())
                ev = c.poll_clear()
            assert ev == call.events, (sc.name, k)
            for a, ch in call.changes.items():
                exp[a][list(ch)] = golden.to_array(list(ch.values()), types[a])
            _check(c, exp, mem, (sc.name, k))
            if call.image is not None:
                assert c.dtc_image() == call.image, (sc.name, k)
            n_calls += 1
    assert n_calls > n_min
