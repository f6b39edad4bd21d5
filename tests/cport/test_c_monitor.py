"""The C monitor step (firmware_c/monitor.c) against the jitted float32 one (monitor.step / tick / poll_clear):
hypothesis-drawn drives (ignition and operation cycles by status frames, bad status frames, sensor frames around
idle with MAP and speed steps, wrong lengths, corrupted CRCs, repeated and skipped counters, range flags, frames of
other IDs, gaps and silences long enough for U0100, clock steps backwards and across the 32-bit wrap, watchdog
ticks, OBD requests with clears) through both cores: after every call the same event bits, the same output, every
state word of every block (the DTC memory's status bytes, freeze frames and mode 06 results with it), the learned
values and the live values bit for bit; at the end the same NVM image. A fault drive raises DTCs in both."""

from __future__ import annotations

import ctypes as C

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import dtc, obd_service, uds_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import monitor as M
from idlemon.firmware.host import c_core, lda_cal
from idlemon.simbench import robustness as R

from .mon_bind import Mon, differences
from .obd_bind import Obd

OBD_REQS = (b"\x01\x00", b"\x01\x0c\x0b\x05", b"\x03", b"\x07", b"\x0a", b"\x06\x00", b"\x06\xe1", b"\x02\x02\x00",
            b"\x19\x02\xff", b"\x19\x04\x05\x07\x00\xff", b"\x22\xfd\x00", b"\x04", b"\x14\xff\xff\xff")  # fmt: skip


class Pair:
    """Both cores side by side; every call goes to both and is compared."""

    def __init__(self, clib, estimator: bool = False):
        self.core = M.MonitorCore(lda_cal.load_array(dtype=np.float32), dtype=np.float32)
        if estimator:  # enabled and the source of every DTC: the C monitor gets an attached estimator state
            self.core.estimator_enabled = True
            self.core.src_valve = self.core.src_pressure = M.SRC_EST
        self.c = Mon(clib, self.core)
        self.obd = Obd(clib)
        self.oci, self.ocb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
        self.calls = 0
        self.check("init", 0, 0)

    def check(self, what: str, ev_py: int, ev_c: int) -> None:
        self.calls += 1
        bad = differences(self.c, self.core)
        assert ev_py == ev_c and not bad, f"call {self.calls} ({what}): events {ev_py} / {ev_c}, differ: {bad}"

    def frame(self, fid: int, data: bytes, now: int) -> int:
        ev = self.core.step(fid, data, now)
        self.check(f"frame {fid:03X} {data.hex()} at {now}", ev, self.c.on_frame(fid, data, now))
        return ev

    def tick(self, now: int) -> None:
        self.check(f"tick at {now}", self.core.on_time(now), self.c.on_tick(now))

    def request(self, req: bytes, functional: bool) -> None:
        core, cst = self.core, self.c.st
        out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        r = obd_service.request_array(req)
        mem = core.dtc
        k = uds_service.handle_k(r, r.size, functional, mem.d, mem.g, mem.m, mem.cal.c, mem.cal.mon, core.lf,
                                 core.li, self.oci, self.ocb, out)  # fmt: skip
        rq = (C.c_uint8 * len(req)).from_buffer_copy(req)
        cout = (C.c_uint8 * obd_service.MAX_ANSWER)()
        lv = c_core.live_of(self.c.clib.dll, cst, self.c.cal)  # computed on request, as a host does
        kc = self.obd.uds(rq, len(req), functional, C.addressof(cst.dtc), self.c.clib.dtc_cal_default,
                          C.addressof(lv.lf), C.addressof(lv.li), self.obd.cal_default, cout,
                          obd_service.MAX_ANSWER)  # fmt: skip
        assert bytes(out[:k]) == bytes(cout[:kc]), f"request {req.hex()}"
        self.check(f"poll after {req.hex()}", core.poll_clear(), self.c.poll_clear())

    def image(self) -> None:
        out = (C.c_uint8 * dtc.image_size(self.core.dtc.cal))()
        self.c.clib.dtc_to_image(C.addressof(self.c.st.dtc), self.c.clib.dtc_cal_default, out)
        assert bytes(out) == dtc.to_image(self.core.dtc)


def status(counter: int, ign: bool, cyc: int, coolant: float, bad: int = 0) -> bytes:
    data = bytearray(F.pack_status(counter, ign, ign, False, cyc, coolant, 1.0)[0])
    if bad == 1:
        data[0] ^= 0x20
    return bytes(data[:5]) if bad == 2 else bytes(data)


segment = st.fixed_dictionaries({
    "n": st.integers(1, 120),
    "map": st.floats(28.0, 60.0), "rpm": st.floats(600.0, 1100.0), "iac": st.floats(5.0, 40.0),
    "noise": st.floats(0.0, 2.0), "period": st.sampled_from([5, 5, 5, 4, 6, 10]),
    "gap": st.sampled_from([0, 0, 0, 12, 40, 300, 1300, 3000, -50, -(2**31), 2**31 + 5, 2**32 - 20]),
    "bad": st.lists(st.sampled_from(["dlc", "crc", "repeat", "skip", "range", "foreign", "tick", "obd"]), max_size=4),
    "status": st.sampled_from(["none", "none", "on", "off", "new", "badcrc", "badlen"]),
    "coolant": st.floats(-40.0, 110.0),
    "req": st.sampled_from(OBD_REQS), "functional": st.booleans(),
})  # fmt: skip


def drive(pair: Pair, segments, seed: int, t0: int) -> None:
    rng = np.random.default_rng(seed)
    now, counter, scnt, cyc = t0, 0, 0, 1
    pair.frame(F.STATUS_ID, status(scnt, True, cyc, 20.0), now)
    for s in segments:
        if 1300 <= s["gap"] <= 5000:  # the watchdog ticks through a silence (U0100's failing reports)
            for dt in range(250, s["gap"], 250):
                pair.tick((now + dt) % 2**32)
        now = (now + s["gap"]) % 2**32
        if s["status"] != "none":
            scnt += 1
            if s["status"] == "new":
                cyc += 1
            ign = s["status"] != "off"
            bad = {"badcrc": 1, "badlen": 2}.get(s["status"], 0)
            pair.frame(F.STATUS_ID, status(scnt, ign, cyc, s["coolant"], bad), now)
        for k in range(s["n"]):
            now = (now + s["period"]) % 2**32
            counter = (counter + 1) % 16
            e = rng.normal(size=3) * s["noise"]
            data = bytearray(F.pack_sensors(counter, s["map"] + e[0], s["rpm"] + 10 * e[1], s["iac"] + e[2])[0])
            kind = s["bad"][k % len(s["bad"])] if s["bad"] and k % 7 == 3 else None
            if kind == "dlc":
                data = data[:6]
            elif kind == "crc":
                data[3] ^= 0x01
            elif kind == "repeat":
                counter = (counter - 1) % 16
                data = bytearray(F.pack_sensors(counter, s["map"], s["rpm"], s["iac"])[0])
            elif kind == "skip":
                counter = (counter + 3) % 16
                data = bytearray(F.pack_sensors(counter, s["map"], s["rpm"], s["iac"])[0])
            elif kind == "range":
                data = bytearray(F.pack_sensors(counter, 900.0, s["rpm"], s["iac"])[0])
            elif kind == "foreign":
                pair.frame(0x123, bytes(data), now)
            elif kind == "tick":
                pair.tick(now)
            elif kind == "obd":
                pair.request(s["req"], s["functional"])
            pair.frame(F.SENSOR_ID, bytes(data), now)
    pair.image()


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment, min_size=1, max_size=8), st.integers(0, 2**16), st.sampled_from([0, 1000, 2**32 - 3000]))
def test_c_monitor_same_as_jitted(clib, segments, seed, t0):
    drive(Pair(clib), segments, seed, t0)


def test_c_monitor_fault_drive_raises_dtcs(clib):
    """A drive with a MAP step, a silence of 3 s (U0100 fails) and two cycles: the same pending DTC in both."""
    pair = Pair(clib)
    segs = [{"n": 400, "map": 35.0, "rpm": 800.0, "iac": 20.0, "noise": 0.3, "period": 5, "gap": 0, "bad": [],
             "status": "none", "coolant": 60.0, "req": b"\x03", "functional": False}]  # fmt: skip
    segs += [dict(segs[0], n=600, map=45.0, bad=["obd"], req=b"\x03")]
    segs += [dict(segs[0], n=50, gap=3000, status="on", coolant=90.0)]
    segs += [dict(segs[0], n=50, status="off", req=b"\x07"), dict(segs[0], n=200, status="new", map=46.0)]
    drive(pair, segs, 7, 0)
    codes = pair.core.dtc.d[:, dtc.D_STATUS]
    assert codes[dtc.LOST_COMM] & dtc.PENDING, codes


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment, min_size=1, max_size=6), st.integers(0, 2**16))
def test_c_monitor_with_the_estimator_same_as_jitted(clib, segments, seed):
    drive(Pair(clib, estimator=True), segments, seed, 0)


def test_c_monitor_with_the_estimator_on_a_faulty_cycle(clib):
    """The simulator's faulty cycles (valve fault from 3 s, MAP bias from 5 s) through both monitors with the
    estimator as the DTC source: every call identical (its state words too), and the DTCs and their freeze-frame
    estimates raised in both."""
    pair = Pair(clib, estimator=True)
    base = 0
    for cycle_id in (1, 2):
        r = R.row(seed=3, duration=7.0, cold=0.0, valve_at=3.0, pressure_at=5.0)
        frames_ = R.stream(r, first_cycle=cycle_id)
        for t, fid, data in frames_:
            pair.frame(fid, data, base + t)
        base += frames_[-1][0] + 1000
    pair.image()
    d = pair.core.dtc.d
    assert d[dtc.VALVE, dtc.D_STATUS] & dtc.CONFIRMED and d[dtc.PRESSURE, dtc.D_STATUS] & dtc.CONFIRMED
    assert d[dtc.VALVE, dtc.D_FF_FV] > 5 and abs(d[dtc.PRESSURE, dtc.D_FF_FP] - 180) < 30, d
