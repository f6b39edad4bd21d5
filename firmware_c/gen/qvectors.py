"""Vector files of the fixed-point cores for their C runner (firmware_c/fixed/target/qvecrun.c) and what the
Python fixed-point models give for them (tests/cport/test_fixed_target.py, target_figures.py): the shipped fixed
golden vectors (tests/vectors/model_fdi_fixed.csv, lda_fixed.csv: one run's raw frames with out-of-range frames,
skipped and repeated ticks) and, for the figures, longer raw runs."""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core.fixed import lda_q as LQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ

ROOT = Path(__file__).resolve().parents[2]
OP_MCAL, OP_LCAL, OP_MRESET, OP_MSTEP, OP_LINIT, OP_LSTEP, OP_CALIBRATE = 1, 2, 3, 4, 5, 6, 7
OP_NAMES = {OP_MSTEP: "model-based detector (fixed)", OP_LSTEP: "data-driven detector (fixed)"}


def _words(a) -> bytes:
    return struct.pack(f"<{len(a)}i", *(int(x) for x in np.asarray(a, dtype=np.int64)))


def _u32words(a) -> bytes:
    return struct.pack(f"<{len(a)}I", *(int(x) & 0xFFFFFFFF for x in np.asarray(a, dtype=np.int64)))


class Writer:
    """Runs each record through the Python fixed-point models while writing it: ``inp`` the vector file, ``out``
    the expected results (the runner's format)."""

    def __init__(self, mqc: np.ndarray | None = None, lqc: np.ndarray | None = None):
        self.inp = bytearray()
        self.out = bytearray()
        self.mqc = MQ.make_cal() if mqc is None else mqc
        self.lqc = LQ.make_cal() if lqc is None else lqc
        self.inp += bytes([OP_MCAL]) + _words(self.mqc) + bytes([OP_LCAL]) + _words(self.lqc)
        self.qs, self.ist = MQ.make_state()
        self.qf, self.si, self.lic = LQ.new_state()

    def model_run(self, y1, y2, th, ticks) -> None:
        self.inp.append(OP_MRESET)
        MQ.reset(self.qs, self.ist)
        for k in range(len(y1)):
            a = (int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
            self.inp += bytes([OP_MSTEP]) + _words(a)
            d = MQ.step(self.qs, self.ist, self.mqc, *a)
            self.out += _words([d]) + _u32words(self.qs) + _u32words(self.ist)

    def lda_run(self, y1, y2, th, ticks) -> None:
        self.inp.append(OP_LINIT)
        LQ.init(self.qf, self.si, self.lqc)
        IC.reset(self.lic)
        for k in range(len(y1)):
            a = (int(y1[k]), int(y2[k]), int(th[k]), int(ticks[k]))
            self.inp += bytes([OP_LSTEP]) + _words(a)
            s = LQ.step(self.qf, self.si, self.lqc, self.lic, *a)
            self.out += _words([s]) + _u32words(self.qf) + _u32words(self.si) + _u32words(self.lic)

    def calibrate(self, turns: int) -> None:
        self.inp += bytes([OP_CALIBRATE]) + _words([turns])


def golden_frames() -> tuple[np.ndarray, ...]:
    """The raw frames of the shipped fixed golden vectors: y1, y2, theta, tick (int64)."""
    with open(ROOT / "tests" / "vectors" / "model_fdi_fixed.csv", newline="") as f:
        rows = list(csv.reader(f))[1:]
    a = np.array([[int(r[2]), int(r[3]), int(r[4]), int(r[1])] for r in rows], dtype=np.int64)
    return a[:, 0], a[:, 1], a[:, 2], a[:, 3]


def drive(long_runs: int = 0) -> Writer:
    """The golden frames through both detectors, then ``long_runs`` simulated paper-protocol runs (faults, loads;
    23,600 frames each) through both."""
    w = Writer()
    g = golden_frames()
    w.model_run(*g)
    w.lda_run(*g)
    if long_runs:
        from idlemon.simbench import plant
        from idlemon.simbench import scenarios as S

        b = plant.simulate_batch(S.paper_runs(np.random.default_rng(5), long_runs))
        r1, r2, r3 = MQ.raw_inputs(b.y1, b.y2, b.theta)
        ticks = np.arange(r1.shape[1], dtype=np.int64)
        for i in range(long_runs):
            w.model_run(r1[i], r2[i], r3[i], ticks)
            w.lda_run(r1[i], r2[i], r3[i], ticks + 400)
    return w


# ---- the whole fixed-point monitor: the fixed golden vectors (tests/vectors/monitor_q.txt.gz) ----
OP_QCAL, OP_QINIT, OP_QIMAGE, OP_QLEARNED, OP_QSTEP, OP_QTICK, OP_QCLEARED, OP_QPOLL, OP_QSTEP_OTHER = range(8, 17)
OP_NAMES.update({OP_QSTEP: "monitor step, sensor frame", OP_QSTEP_OTHER: "monitor step, other frame",
                 OP_QTICK: "monitor tick", OP_QPOLL: "monitor poll_clear"})  # fmt: skip
_MON_BLOCKS = ("sup", "ic", "m_q", "m_ist", "l_q", "l_si", "learned", "lda_learned")  # the C state's order


def _mon_result(core, ev: int, estimator: bool = False) -> bytes:
    """What the runner writes after a monitor call: events, the output struct, the CRC-32 of the state words and
    the DTC memory's image (the Python fixed-point core's); ``estimator``: the runner of the build with the fault
    estimator, whose CRC covers its state words too (after the learned values)."""
    from idlemon.firmware.core import dtc
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.core.fixed import monitor_q as Q

    o = core.qout
    out = struct.pack("<4i2b10B", int(o[M.O_TICK]), int(o[M.O_Y1]), int(o[M.O_Y2]), int(o[M.O_THETA]),
                      int(o[M.O_KIND]), int(o[M.O_VERDICT]),
                      *(int(o[i]) for i in (M.O_MODEL_BITS, M.O_LDA_BITS, M.O_DEC_BITS, M.O_VALVE, M.O_PRESSURE,
                                            M.O_VALVE_LOW, M.O_VALVE_SUSP, M.O_EVENTS, M.O_EST_BITS)), 0)  # fmt: skip
    body = _u32words(core.si[:M.NMI]) + b"".join(_u32words(Q.SI.view(core.si, b)) for b in _MON_BLOCKS)
    if estimator:
        body += b"".join(_u32words(Q.SE.view(core.se, b)) for b in ("e_q", "e_ist", "e_learned"))
    crc = dtc.crc32(dtc.to_image(core.dtc), dtc.crc32(body))
    return struct.pack("<I", ev) + out + struct.pack("<I", crc)


def monitor_drive(path: Path | None = None, only: tuple[str, ...] | None = None) -> Writer:
    """The fixed-point golden vectors' calls (every scenario from a fresh monitor, its restores, its calibration
    changes) as runner records, and what the Python fixed-point monitor gives for them. OBD requests are answered
    by the Python dispatcher on the Python core's memory (the host's, as for `--core c-fixed`): a request that
    changed the memory becomes a "cleared" record with the new image; then the poll for a clear. ``only``: these
    scenarios alone."""
    from idlemon.firmware.core import dtc, obd_service, uds_service
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.core.fixed import monitor_q as Q
    from idlemon.tools import golden, golden_fixed

    v = golden.parse(golden.read(path or ROOT / "tests" / "vectors" / golden_fixed.FILE))
    w = Writer()
    w.inp.clear()
    w.out.clear()
    ci0 = golden.to_array(v.calib["ci"], "w32")
    oci = golden.to_array(v.calib["obd_ci"], "w32").astype(np.int32)  # the int32 words the handler is compiled for
    ocb = golden.to_array(v.calib["obd_cb"], "u8")
    ans = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)

    def cal_record(ci):
        mon = np.concatenate([ci[Q.CI_MON:Q.CI_MON + M.NMCI], Q.CI.view(ci, "mon_q")])
        return bytes([OP_QCAL]) + _words(mon) + _words(Q.CI.view(ci, "m_qc")) + _words(Q.CI.view(ci, "l_qc"))

    for sc in v.scenarios:
        if only and sc.name not in only:
            continue
        ci = ci0.copy()
        core = Q.MonitorQCore()
        core.ci[:] = ci
        w.inp += cal_record(ci) + bytes([OP_QINIT])
        if "dtc" in sc.restore:
            img = sc.restore["dtc"]
            w.inp += bytes([OP_QIMAGE]) + _words([len(img)]) + img
            core.dtc = dtc.from_image(img, core.dtc_cal)[0]
        if "learned" in sc.restore:
            q = golden.to_array(sc.restore["learned"], "w32")
            w.inp += bytes([OP_QLEARNED]) + _words(q)
            core.learned_q[:] = q
        for call in sc.calls:
            if call.cal_changes.get("ci"):
                ch = call.cal_changes["ci"]
                ci[list(ch)] = golden.to_array(list(ch.values()), "w32")
                core.ci[:] = ci
                w.inp += cal_record(ci)
            for i, x in call.cal_changes.get("obd_ci", {}).items():
                oci[i] = golden.to_array([x], "w32")[0]
            if call.kind == "R":
                data = call.data[:call.dlc] if call.dlc <= 8 else call.data + bytes(call.dlc - 8)
                ev = core.step(call.frame_id, data, call.now)
                w.inp += bytes([OP_QSTEP]) + _u32words([call.frame_id, call.dlc]) + call.data + _u32words([call.now])
            elif call.kind == "T":
                ev = core.on_time(call.now)
                w.inp += bytes([OP_QTICK]) + _u32words([call.now])
            else:
                mem = core.dtc
                lf, li = core.live_arrays()
                r = obd_service.request_array(call.request) if call.request else np.zeros(1, np.uint8)
                gen = mem.generation
                uds_service.handle_k(r, len(call.request), call.functional, mem.d, mem.g, mem.m, mem.cal.c,
                                     mem.cal.mon, lf, li, oci, ocb, ans)  # fmt: skip
                if mem.generation != gen:
                    img = dtc.to_image(mem)
                    w.inp += bytes([OP_QCLEARED]) + _words([len(img)]) + img
                ev = core.poll_clear()
                w.inp += bytes([OP_QPOLL])
            w.out += _mon_result(core, ev)
    return w


def monitor_stream_drive(estimator: bool = False) -> Writer:
    """The step benchmark's faulty two-cycle drive (simbench/monitor_stream.py: bad CRCs, short frames, repeats,
    foreign IDs, a sensor silence, the watchdog's ticks) through the fixed-point monitor: the drive the float
    build's whole-monitor figures come from. ``estimator``: with the fault estimator enabled as the source of every
    DTC (the runner of the build with it: its calibration record, its state attached at init and in every result's
    CRC)."""
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.core.fixed import monitor_q as Q
    from idlemon.simbench import monitor_stream as MS

    s = MS.faulty_two_cycles()
    w = Writer()
    w.inp.clear()
    w.out.clear()
    core = Q.MonitorQCore()
    if estimator:
        core.estimator_enabled = True
        core.ci[M.MC_SRC_VALVE] = core.ci[M.MC_SRC_PRESSURE] = M.SRC_EST
    ci = core.ci
    mon = np.concatenate([ci[Q.CI_MON:Q.CI_MON + M.NMCI], Q.CI.view(ci, "mon_q")])
    w.inp += bytes([OP_QCAL]) + _words(mon) + _words(Q.CI.view(ci, "m_qc")) + _words(Q.CI.view(ci, "l_qc"))
    if estimator:
        w.inp += bytes([OP_QECAL]) + _words(core.e_qc) + _words(Q.CE.view(core.ce, "mon_qe"))
    w.inp += bytes([OP_QINIT])
    for fid, dlc, d, t in zip(s.ids, s.dlcs, s.data, s.now_ms, strict=True):
        if fid < 0:
            ev = core.on_time(int(t))
            w.inp += bytes([OP_QTICK]) + _u32words([t])
        else:
            ev = core.step(int(fid), bytes(d[:dlc]), int(t))
            w.inp += bytes([OP_QSTEP]) + _u32words([fid, dlc]) + bytes(d[:8]) + _u32words([t])
        w.out += _mon_result(core, ev, estimator=estimator)
    return w


# ---- the build with the fault estimator (build/m3e/, IDQ_WITH_ESTIMATOR): its runner's records ----
OP_ECAL, OP_ERESET, OP_ESTEP, OP_ERESTORE, OP_QECAL = range(17, 22)
OP_NAMES[OP_ESTEP] = "fault estimator (fixed)"


def estimator_drive(long_runs: int = 0) -> Writer:
    """The fixed-point fault estimator's golden vectors (tests/vectors/estimator_fixed.csv: two cycles, the second
    from the first's learned values through the key-on check, with its calibration file's words) and then
    ``long_runs`` simulated paper-protocol runs (the detectors' runs of ``drive``, from a reset at the default
    calibration), as runner records, and what the Python model gives for them."""
    from idlemon.firmware.core import fault_estimator as FE
    from idlemon.firmware.core.fixed import estimator_q as EQ

    w = Writer()
    w.inp.clear()
    w.out.clear()
    vec = ROOT / "tests" / "vectors"
    with open(vec / "estimator_fixed_cal.csv", newline="") as f:
        qc = np.array([int(r[2]) for r in list(csv.reader(f))[1:]], dtype=np.int64)
    with open(vec / "estimator_fixed.csv", newline="") as f:
        rows = list(csv.reader(f))[1:]
    qs, ist = EQ.make_state()

    def run(qc, frames):
        for a in frames:
            w.inp += bytes([OP_ESTEP]) + _words(a)
            d = EQ.step(qs, ist, qc, *a)
            w.out += _words([d]) + _u32words(qs) + _u32words(ist)

    w.inp += bytes([OP_ECAL]) + _words(qc) + bytes([OP_ERESET])
    EQ.reset(qs, ist)
    cycle = int(rows[0][0])
    for r in rows:
        if int(r[0]) != cycle:  # a new cycle from the learned values, as the vectors' second cycle
            cycle = int(r[0])
            w.inp.append(OP_ERESTORE)
            lv = np.zeros(FE.NL, dtype=np.int64)
            EQ.learned(qs, ist, qc, lv)
            lv[FE.L_VALID] = 1
            EQ.reset_learned(qs, ist, qc, lv)
        run(qc, [(int(r[3]), int(r[4]), int(r[5]), int(r[2]))])
    if long_runs:
        from idlemon.simbench import plant
        from idlemon.simbench import scenarios as S

        qc = EQ.make_cal()
        w.inp += bytes([OP_ECAL]) + _words(qc)
        b = plant.simulate_batch(S.paper_runs(np.random.default_rng(5), long_runs))
        r1, r2, r3 = MQ.raw_inputs(b.y1, b.y2, b.theta)
        for i in range(long_runs):
            w.inp.append(OP_ERESET)
            EQ.reset(qs, ist)
            run(qc, [(int(r1[i, k]), int(r2[i, k]), int(r3[i, k]), k) for k in range(r1.shape[1])])
    return w


