"""Block-level vector files for the C port's runner (firmware_c/target/vecrun.c) and what the Python core gives
for them (used by tests/cport/test_target.py and target_figures.py): a seeded drive of sensor frames (good,
corrupted, short, repeated, lost, late, a silence) through the frame codec, supervision and the input check, a
residual series through a CUSUM, DTC memory calls (reports, operation cycles, mode 06 results, a clear) with
the NVM image after each, and OBD requests through the diagnostic dispatcher (every service, a clear by 04)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
from idlemon.firmware.core import cusum, dtc, lda_detector, live, model_fdi, obd_service, uds_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import input_check as IC
from idlemon.firmware.core import monitor as M
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host import c_core, lda_cal


def u32view(arr: np.ndarray) -> np.ndarray:
    """An int64 state array as the 32-bit words the C struct holds."""
    return (np.asarray(arr, dtype=np.int64) & 0xFFFFFFFF).astype(np.uint32)

OP_UNPACK, OP_SUP_FRAME, OP_SUP_TIME, OP_SUP_IGN, OP_IC, OP_CUSUM_CAL, OP_CUSUM = 1, 2, 3, 4, 5, 6, 7
OP_DTC_REPORT, OP_DTC_START, OP_DTC_END, OP_DTC_CLEAR, OP_DTC_MON, OP_CALIBRATE = 8, 9, 10, 11, 12, 13
OP_MFDI, OP_MFDI_RESET, OP_LDA = 14, 15, 16
OP_NAMES = {1: "frame unpack (scaled)", 2: "supervision frame", 3: "supervision time", 5: "input check",
            7: "cusum", 8: "dtc report (scaled)", 9: "dtc cycle start", 10: "dtc cycle end",
            12: "dtc mode 06 (scaled)",
            14: "model-based detector", 16: "data-driven detector"}  # fmt: skip
OP_OBD = 20
OP_NAMES[OP_OBD] = "OBD request"
# the whole monitor: init with its own calibration, a frame, a watchdog tick, an OBD request on its memory, a dump
OP_MON_INIT, OP_MON_STEP, OP_MON_TICK, OP_MON_OBD, OP_MON_STATE = 30, 31, 32, 33, 34
OP_N = 35  # the runner counts the monitor's steps also per frame kind: OP_N + out.kind, OP_N + 4 (it reported)
OP_NAMES.update({OP_MON_STEP: "monitor step (any frame)", OP_MON_TICK: "monitor tick",
                 OP_MON_OBD: "monitor OBD request", OP_N + M.K_SENSOR: "  sensor frame",
                 OP_N + M.K_STATUS: "  status frame", OP_N + M.K_UNKNOWN: "  other ID",
                 OP_N + 4: "  sensor frame, reports due"})  # fmt: skip
# the OBD requests of the drive, one every 80 frames in turn: every service, positive and negative answers
OBD_REQUESTS = (b"\x01\x00\x0c\x05\x0b\x4c\x0d", b"\x03", b"\x07", b"\x02\x02\x00\x0c\x00\x05\x00", b"\x0a",
                b"\x06\x00", b"\x06\xe1", b"\x09\x02", b"\x09\x06", b"\x19\x02\xff", b"\x19\x04\x05\x07\x00\xff",
                b"\x19\x06\x05\x07\x00\xff", b"\x22\xfd\x00\xfd\x01\xfd\x02", b"\x22\xf4\x0c\xf6\xe1\xf8\x0a",
                b"\x10\x01", b"\x3e\x00", b"\x19\x42\x33\xff\xff", b"\x27\x01", b"\x01")  # fmt: skip


class Writer:
    """Runs each record through the Python core while writing it: ``inp`` the vector file, ``out`` the expected
    results (the runner's format)."""

    def __init__(self):
        self.inp = bytearray()
        self.out = bytearray()
        self.sup_cal = SV.make_cal()
        self.sup = SV.init()
        self.ic_cal = IC.make_cal(np.float32)
        self.ic = IC.make_state()
        self.ccal = np.array([0.0, 0.0, 1.0, 2.0], dtype=np.float32)
        self.cs = np.zeros(1, dtype=np.float32)
        cusum.init(self.cs, self.ccal)
        self.dcal = dtc.make_cal()
        self.dm = dtc.init(self.dcal)
        self.mcal = model_fdi.make_cal(np.float32)
        self.mcali = model_fdi.make_cal_i()
        self.mst, self.mist = model_fdi.make_state(np.float32)
        self.lcal = lda_cal.load_array(dtype=np.float32)
        self.lsf, self.lsi = lda_detector.new_state(np.float32)
        self.lcali = lda_detector.make_cal_i()
        lda_detector.init(self.lsf, self.lsi, self.lcal, self.lcali)
        self.lic = IC.make_state()

    def _w(self, fmt, *v):
        self.out += struct.pack("<" + fmt, *v)

    def _words(self, arr):
        self.out += u32view(arr).astype("<u4").tobytes()

    def _dtc(self):
        self.out += c_core.dtc_words(self.dm.d, self.dm.g, self.dm.m).tobytes()
        self.out += dtc.to_image(self.dm)

    def unpack(self, data: bytes) -> F.Sensors:
        self.inp += struct.pack("<BB", OP_UNPACK, len(data)) + (data + bytes(8))[:8]
        s = F.unpack_sensors(data)
        self._w("iiiddd", s.status, s.counter, s.range_flags, s.map_kpa, s.speed_rpm, s.iac_pct)
        return s

    def sup_frame(self, now, e2e, counter, flags) -> int:
        self.inp += struct.pack("<BIiii", OP_SUP_FRAME, now & 0xFFFFFFFF, e2e, counter, flags)
        v = SV.step_frame(self.sup, self.sup_cal, now & 0xFFFFFFFF, e2e, counter, flags)
        self._w("i", v)
        self._words(self.sup)
        return v

    def sup_time(self, now) -> int:
        self.inp += struct.pack("<BI", OP_SUP_TIME, now & 0xFFFFFFFF)
        v = SV.step_time(self.sup, self.sup_cal, now & 0xFFFFFFFF)
        self._w("i", v)
        self._words(self.sup)
        return v

    def sup_ignition(self, on: bool):
        self.inp += struct.pack("<BB", OP_SUP_IGN, int(on))
        SV.set_ignition(self.sup, on, 0)
        self._words(self.sup)

    def ic_step(self, y1, y2, th, tick) -> int:
        y1, y2, th = np.float32(y1), np.float32(y2), np.float32(th)
        self.inp += struct.pack("<Bfffi", OP_IC, y1, y2, th, tick)
        v = IC.step(self.ic, self.ic_cal, y1, y2, th, tick)
        self._w("i", v)
        self._words(self.ic)
        return v

    def mfdi(self, y1, y2, th, tick) -> int:
        y1, y2, th = np.float32(y1), np.float32(y2), np.float32(th)
        self.inp += struct.pack("<Bfffi", OP_MFDI, y1, y2, th, tick)
        v = model_fdi.step(self.mst, self.mist, self.mcal, self.mcali, y1, y2, th, tick)
        self._w("i", v)
        self.out += self.mst.astype("<f4").tobytes()
        self._words(self.mist)
        return v

    def lda(self, y1, y2, th, tick) -> int:
        y1, y2, th = np.float32(y1), np.float32(y2), np.float32(th)
        self.inp += struct.pack("<Bfffi", OP_LDA, y1, y2, th, tick)
        v = lda_detector.step(self.lsf, self.lsi, self.lcal, self.lcali, self.lic, self.ic_cal, y1, y2, th, tick)
        self._w("i", v)
        self.out += self.lsf.astype("<f4").tobytes()
        self._words(self.lsi)
        self._words(self.lic)
        return v

    def mfdi_reset(self):
        self.inp += struct.pack("<B", OP_MFDI_RESET)
        model_fdi.reset(self.mst, self.mist)
        self.out += self.mst.astype("<f4").tobytes()
        self._words(self.mist)

    def cusum_cal(self, gain, mid, h, smax):
        self.ccal[:] = (gain, mid, h, smax)
        self.inp += struct.pack("<B4f", OP_CUSUM_CAL, *self.ccal)
        cusum.init(self.cs, self.ccal)
        self.out += self.cs.astype("<f4").tobytes()

    def cusum(self, r):
        r = np.float32(r)
        self.inp += struct.pack("<Bf", OP_CUSUM, r)
        a = bool(cusum.step(self.cs, self.ccal, r))
        self._w("i", int(a))
        self.out += self.cs.astype("<f4").tobytes()

    def report(self, idx, failed, tick, *ff):
        self.inp += struct.pack("<BiBI7d", OP_DTC_REPORT, idx, int(failed), tick & 0xFFFFFFFF, *ff)
        self._w("I", dtc.report(self.dm, idx, failed, tick & 0xFFFFFFFF, *ff))
        self._dtc()

    def cycle_start(self, cid):
        self.inp += struct.pack("<BI", OP_DTC_START, dtc.NO_CYCLE_ID if cid is None else cid)
        self._w("4I", *dtc.operation_cycle_start(self.dm, cid).tolist())
        self._dtc()

    def cycle_end(self, warm):
        self.inp += struct.pack("<BB", OP_DTC_END, int(warm))
        self._w("4I", *dtc.operation_cycle_end(self.dm, warm).tolist())
        self._dtc()

    def clear(self):
        self.inp += struct.pack("<B", OP_DTC_CLEAR)
        dtc.clear(self.dm)
        self._dtc()

    def obd(self, req: bytes, functional: bool, lv: obd_service.Live) -> bytes:
        """One request through the dispatcher on this memory (04 / 14 clear it) with the default calibration."""
        lf, li = live.make(np.float32)
        obd_service.fill_live(lv, lf, li)
        self.inp += struct.pack("<BB", OP_OBD, int(functional)) + lf.astype("<f4").tobytes()
        self.inp += li.astype("<i4").tobytes() + struct.pack("<H", len(req)) + req
        ci, cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
        out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        r = np.frombuffer(req, dtype=np.uint8).copy()
        st = self.dm
        k = uds_service.handle_k(r, r.size, functional, st.d, st.g, st.m, st.cal.c, st.cal.mon, lf, li, ci, cb, out)
        self._w("I", k)
        self.out += bytes(out[:k])
        self._dtc()
        return bytes(out[:k])

    # ---- the whole monitor (a float32 MonitorCore with the C port's default block calibrations) ----
    def mon_init(self) -> None:
        self.mc = M.MonitorCore(self.lcal, dtype=np.float32)
        self.inp += struct.pack("<B", OP_MON_INIT) + c_core.own_cal_bytes(self.mc)
        self._mon_result(0)

    def _mon_state(self) -> bytes:
        """The monitor's state blocks as the runner writes them (vecrun.c ``mon_blocks``)."""
        c, si = self.mc, self.mc.si
        mem = c.dtc
        mi = np.frombuffer(c_core.mi_bytes(si[M.SI_MON:M.SI_MON + M.NMI]), np.uint8)  # idm_mon_i_t's widths
        blocks = (mi, u32view(c.sup), u32view(c.ic), c.m_st.astype("<f4"), u32view(c.m_ist), c.l_sf.astype("<f4"),
                  u32view(c.l_si), c_core.dtc_words(mem.d, mem.g, mem.m), c.learned.astype("<f4"),
                  c.lda_learned.astype("<f4"), np.asarray(c.lf, dtype="<f4"), u32view(c.li))  # fmt: skip
        return b"".join(np.ascontiguousarray(b).tobytes() for b in blocks)

    def _mon_result(self, ev: int) -> None:
        o = self.mc.out
        self._w("I", ev & 0xFFFFFFFF)
        self._w("iii3f8i", *(int(o[k]) for k in (M.O_KIND, M.O_VERDICT, M.O_TICK)),
                *(float(o[k]) for k in (M.O_Y1, M.O_Y2, M.O_THETA)),
                *(int(o[k]) for k in (M.O_MODEL_BITS, M.O_LDA_BITS, M.O_DEC_BITS, M.O_VALVE, M.O_PRESSURE,
                                      M.O_VALVE_LOW, M.O_VALVE_SUSP, M.O_EVENTS)))  # fmt: skip
        self._w("I", zlib.crc32(self._mon_state()))

    def mon_step(self, fid: int, data: bytes, now: int) -> int:
        now &= 0xFFFFFFFF
        self.inp += struct.pack("<BIB", OP_MON_STEP, fid, len(data)) + (bytes(data[:8]) + bytes(8))[:8]
        self.inp += struct.pack("<I", now)
        ev = self.mc.step(fid, data, now)
        self._mon_result(ev)
        return ev

    def mon_tick(self, now: int) -> int:
        now &= 0xFFFFFFFF
        self.inp += struct.pack("<BI", OP_MON_TICK, now)
        ev = self.mc.on_time(now)
        self._mon_result(ev)
        return ev

    def mon_obd(self, req: bytes, functional: bool) -> bytes:
        self.inp += struct.pack("<BBH", OP_MON_OBD, int(functional), len(req)) + req
        ci, cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
        out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        r = np.frombuffer(req, dtype=np.uint8).copy()
        c, mem = self.mc, self.mc.dtc
        k = uds_service.handle_k(r, r.size, functional, mem.d, mem.g, mem.m, mem.cal.c, mem.cal.mon, c.lf, c.li, ci,
                                 cb, out)  # fmt: skip
        self._w("I", k)
        self.out += bytes(out[:k])
        self._mon_result(c.poll_clear())
        return bytes(out[:k])

    def mon_dump(self) -> None:
        self.inp += struct.pack("<B", OP_MON_STATE)
        self.out += self._mon_state()
        mem = self.mc.dtc
        self.out += c_core.dtc_words(mem.d, mem.g, mem.m).tobytes()
        self.out += dtc.to_image(mem)

    def mon(self, mid, tid, v, lo, hi):
        self.inp += struct.pack("<Bii3d", OP_DTC_MON, mid, tid, v, lo, hi)
        self._w("i", dtc.set_monitor_result(self.dm, mid, tid, v, lo, hi))
        self._dtc()


def drive(seed: int = 0, n_frames: int = 1500, t0: int = 2**32 - 3000) -> Writer:
    """The vector scenario (deterministic for a seed); the clock starts 3 s before the 32-bit wrap."""
    rng = np.random.default_rng(seed)
    w = Writer()
    w.cusum_cal(np.float32((36.1 - 0.54) / 5.02**2), np.float32(18.3), np.float32(37.17), np.float32(74.34))
    now = t0
    counter = 0
    cycle = 0
    w.cycle_start(cycle)
    for k in range(n_frames):
        dt = 5
        ev = rng.random()
        if ev < 0.01:
            dt = int(rng.choice([0, -7, 40, 85, 400]))  # backwards, late, lost, wraps
        if k == n_frames // 2:
            dt = 1600  # a silence: step_time notices it first
            w.sup_time(now + 1300)
        now += dt
        counter = (counter + (1 if rng.random() > 0.02 else int(rng.integers(2, 6)))) % 16
        fault = k > n_frames // 3
        y1 = 22.4 + rng.normal(0, 0.05) + (1.8 if fault else 0.0)
        y2 = 800 + rng.normal(0, 4) + (2000 if rng.random() < 0.005 else 0)
        th = 4.93 + rng.normal(0, 0.2)
        data, _ = F.pack_sensors(counter, y1, y2, th)
        if rng.random() < 0.02:
            data = bytes([data[0] ^ 0x5A]) + data[1:]
        if rng.random() < 0.01:
            data = data[:6]
        w.sup_time(now)
        s = w.unpack(data)
        v = w.sup_frame(now, s.status, s.counter, s.range_flags)
        if v <= SV.V_RESYNC:
            tick = int(w.sup[SV.S_TICK])
            w.ic_step(s.map_kpa, s.speed_rpm, s.iac_pct, tick)
            w.mfdi(s.map_kpa, s.speed_rpm, s.iac_pct, tick)
            w.lda(s.map_kpa, s.speed_rpm, s.iac_pct, tick)
            r = (s.speed_rpm - 800.0) * 5.0 + rng.normal(0, 5) + (30.0 if fault else 0.0)
            w.cusum(r if rng.random() > 0.003 else float("nan"))
        if k % 10 == 0:
            ratio = float(w.cs[0]) / 37.17
            w.mon(0xE1, 0x80, ratio, 0.0, 1.0)
            w.report(dtc.VALVE, ratio >= 1.0, now, s.map_kpa, s.speed_rpm, 0.0, s.iac_pct, 85.0, 0.2194, -0.005)
            w.report(dtc.LOST_COMM, bool(w.sup[SV.S_TIMED_OUT]), now, float("nan"), 800.125, 0.0, 4.5, 22.5,
                     float("nan"), 1.7968)
        if k % 80 == 40:
            req = OBD_REQUESTS[(k // 80) % len(OBD_REQUESTS)]
            lv = obd_service.Live(s.map_kpa, s.speed_rpm, 0.0, 85.0, s.iac_pct, bool(k % 160 == 40), k, k // 50,
                                  int(w.sup[SV.S_N_LATE]), 0, tuple(range(k, k + 10)), (k, 3))  # fmt: skip
            w.obd(req, bool(k % 240 == 120), lv)
        if k == n_frames - 60:
            w.obd(b"\x04", False, obd_service.Live())
        if k % 300 == 299:
            w.mfdi_reset()
            w.cycle_end(bool(cycle % 2))
            w.sup_ignition(False)
            w.sup_ignition(True)
            cycle += 1
            w.cycle_start(cycle)
        if k == n_frames - 50:
            w.clear()
    w.cycle_end(True)
    return w


def monitor_drive(w: Writer | None = None, seconds: float = 60.0, t0: int = 2**32 - 30_000) -> Writer:
    """The whole monitor over the recorded faulty two-cycle drive of the step benchmark (simbench/monitor_stream.py:
    frames as the simulator ECU encodes them, bad frames, foreign IDs, a sensor silence, watchdog ticks), the clock
    crossing the 32-bit wrap 30 s into it, an OBD request every 500 calls (every service in turn, a clear by 04
    in the second cycle), the whole state dumped every 2,000 calls and at the end."""
    from idlemon.simbench import monitor_stream as MS

    w = w if w is not None else Writer()
    s = MS.faulty_two_cycles(seconds=seconds, t0_ms=0)
    w.mon_init()
    n_req = 0
    for k in range(s.n):
        now = int(s.now_ms[k]) + t0
        if s.ids[k] == MS.TICK:
            w.mon_tick(now)
        else:
            w.mon_step(int(s.ids[k]), bytes(s.data[k, :s.dlcs[k]]), now)
        if k % 500 == 250:
            req = b"\x04" if k == (3 * s.n) // 4 // 500 * 500 + 250 else OBD_REQUESTS[n_req % len(OBD_REQUESTS)]
            w.mon_obd(req, n_req % 3 == 1)
            n_req += 1
        if k % 2000 == 1999:
            w.mon_dump()
    w.mon_dump()
    return w


# the golden vectors of the whole monitor (tests/vectors/monitor_f32.txt.gz) through the runner: a calibration
# record (the monitor's own values and its block calibrations), an NVM image and learned values restored after
# init, the OBD handler's calibration
OP_MON_CAL, OP_MON_IMAGE, OP_MON_LEARNED, OP_MON_OBD_CAL = 21, 22, 23, 24
# the scenarios a target build without the fault estimator cannot run (they switch it on)
NEEDS_ESTIMATOR = ("estimator", "estimator_keyon")


def _block(arr: np.ndarray, dtype: str) -> bytes:
    b = np.ascontiguousarray(arr, dtype=dtype).tobytes()
    return struct.pack("<I", len(b)) + b


def golden_drive(only: tuple[str, ...] | None = None, path=None) -> Writer:
    """The float32 golden vectors' calls (every scenario from a fresh monitor with the file's calibration, its
    restores and its calibration changes; the scenarios that switch the fault estimator on left out) as runner
    records, and what the Python float32 monitor gives for them (the file's own calls, so the target replays what
    the file holds). OBD requests go through the runner's handler on the monitor's memory with the file's OBD
    calibration. ``only``: these scenarios alone."""
    from pathlib import Path

    from idlemon.tools import golden

    v = golden.parse(golden.read(path or Path(__file__).resolve().parents[2] / "tests" / "vectors" /
                                 "monitor_f32.txt.gz"))  # fmt: skip
    w = Writer()
    w.inp.clear()
    w.out.clear()
    lcal = lda_cal.load_array(dtype=np.float32)

    def cal_record(c: M.MonitorCore) -> bytes:
        return (struct.pack("<B", OP_MON_CAL) + c_core.own_cal_bytes(c) + _block(c.sup_cal, "<i4")
                + _block(c.ic_cal, "<f4") + _block(c.m_cal, "<f4") + _block(c.l_cal, "<f4")
                + _block(c.m_cali, "<i4") + _block(c.l_cali, "<i4"))  # fmt: skip

    def obd_record(oci: np.ndarray, ocb: np.ndarray) -> bytes:
        b = np.asarray(oci, dtype="<i4").tobytes() + np.asarray(ocb, dtype=np.uint8).tobytes()
        b += bytes(-len(b) % 4)  # the struct's padding
        return struct.pack("<BI", OP_MON_OBD_CAL, len(b)) + b

    for sc in v.scenarios:
        if (only and sc.name not in only) or sc.name in NEEDS_ESTIMATOR:
            continue
        img = sc.restore.get("dtc")
        learned = golden.to_array(sc.restore["learned"], "f32") if "learned" in sc.restore else None

        def core(restored: bool) -> M.MonitorCore:
            # the recorder's fresh core (restored: with the scenario's NVM image and learned values, as it restores
            # them), the file's calibration in it
            k = M.MonitorCore(lcal, dtype=np.float32, dtc_state=dtc.from_image(img, dtc.make_cal())[0]
                              if restored and img is not None else None, learned=learned if restored else None)
            k.ci[:] = golden.to_array(v.calib["ci"], v.arrays["ci"][1])
            k.cf[:] = golden.to_array(v.calib["cf"], v.arrays["cf"][1])
            return k

        c = w.mc = core(False)  # the state after init, before the restores (as a host restores after init)
        oci = golden.to_array(v.calib["obd_ci"], "w32").astype(np.int32)  # the int32 words the handler is compiled for
        ocb = golden.to_array(v.calib["obd_cb"], "u8")
        w.inp += cal_record(c) + obd_record(oci, ocb)
        w.inp += struct.pack("<B", OP_MON_INIT) + c_core.own_cal_bytes(c)
        w._mon_result(0)
        if img is not None:
            w.inp += struct.pack("<BI", OP_MON_IMAGE, len(img)) + img
        if learned is not None:
            w.inp += struct.pack("<B", OP_MON_LEARNED) + _block(learned, "<f4")
        c = w.mc = core(True)
        for call in sc.calls:
            ch = call.cal_changes
            for a in ("ci", "cf"):
                for i, x in ch.get(a, {}).items():
                    arr = c.ci if a == "ci" else c.cf
                    arr[i] = golden.to_array([x], v.arrays[a][1])[0]
            if ch.get("ci") or ch.get("cf"):
                w.inp += cal_record(c)
            if ch.get("obd_ci"):
                for i, x in ch["obd_ci"].items():
                    oci[i] = golden.to_array([x], "w32")[0]
                w.inp += obd_record(oci, ocb)
            if call.kind == "R":
                data = call.data[:call.dlc] if call.dlc <= 8 else call.data + bytes(call.dlc - 8)
                w.inp += struct.pack("<BIB", OP_MON_STEP, call.frame_id, call.dlc & 0xFF) + call.data
                w.inp += struct.pack("<I", call.now)
                w._mon_result(c.step(call.frame_id, data, call.now))
            elif call.kind == "T":
                w.mon_tick(call.now)
            else:
                req = call.request
                w.inp += struct.pack("<BBH", OP_MON_OBD, int(call.functional), len(req)) + req
                out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
                r = np.frombuffer(req, dtype=np.uint8).copy() if req else np.zeros(1, np.uint8)
                mem = c.dtc
                k = uds_service.handle_k(r, len(req), call.functional, mem.d, mem.g, mem.m, mem.cal.c, mem.cal.mon,
                                         c.lf, c.li, oci, ocb, out)  # fmt: skip
                w._w("I", k)
                w.out += bytes(out[:k])
                w._mon_result(c.poll_clear())
        w.mon_dump()
    return w


def main(argv=None) -> int:
    """Write the vector file and the results the Python core gives for it into a directory: for a run of
    target/vecrun.c on your own target (its results.bin must equal expected.bin byte for byte)."""
    import argparse
    from pathlib import Path

    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("--out", required=True, metavar="DIR", help="directory for vectors.bin and expected.bin")
    p.add_argument("--seed", type=int, default=0, help="the drive's seed (default 0, the tests' file)")
    args = p.parse_args(argv)
    d = Path(args.out)
    d.mkdir(parents=True, exist_ok=True)
    w = drive(seed=args.seed)
    (d / "vectors.bin").write_bytes(bytes(w.inp))
    (d / "expected.bin").write_bytes(bytes(w.out))
    print(f"{d / 'vectors.bin'}: {len(w.inp)} bytes; {d / 'expected.bin'}: {len(w.out)} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
