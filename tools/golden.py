"""Golden vectors of the whole monitor step (``idlemon vectors``): scenarios through ``MonitorCore``, recorded call
by call in a line-oriented text format (docs/porting.md, "Golden vectors of the monitor step").

One file per float type (``monitor_f64.txt.gz``, ``monitor_f32.txt.gz``). Every scenario starts from a fresh core
(``MonitorCore`` of the calibration table and the shipped LDA calibration file) and records, for every call (a
received frame, a watchdog tick, an OBD request followed by ``poll_clear`` as the host does): the raw inputs, the
returned event bits, the OBD answer, every state, output and live-value word that changed (the first dump of a
scenario is complete), and the DTC memory's NVM image whenever it changed. Floats are their IEEE bit patterns in hex.
The arrays and their word types come from the core's declared layouts (``monitor.SI``, ``SF``, ... and the blocks'
``Layout``s): a layout that grows or changes type changes the files, not this code.

``generate(dtype)`` returns the text; ``parse(text)`` reads it back (the tests' and the C replay's reader);
``coverage_report()`` runs the generator under coverage.py with ``NUMBA_DISABLE_JIT=1`` and prints the branch
coverage of the core's jitted functions.
"""

from __future__ import annotations

import gzip
import math
from dataclasses import dataclass, field

import numpy as np

FORMAT = "IDMV 1"
T0 = 1000  # the clock (ms) at the first call of most scenarios


# ---- words ---------------------------------------------------------------------------------------------------------
def word_type(arr: np.ndarray) -> str:
    """The word type of an array in the files: w32 (an integer entry as a 32-bit two's complement word), f64, f32
    (IEEE bits), u8."""
    if arr.dtype == np.float64:
        return "f64"
    if arr.dtype == np.float32:
        return "f32"
    if arr.dtype == np.uint8:
        return "u8"
    return "w32"


def words(arr: np.ndarray) -> list[str]:
    """The array's entries as hex words of its word type."""
    t = word_type(arr)
    a = np.ascontiguousarray(arr)
    if t == "f64":
        h, n = a.view(np.uint64).astype(">u8").tobytes().hex(), 16
    elif t == "f32":
        h, n = a.view(np.uint32).astype(">u4").tobytes().hex(), 8
    elif t == "u8":
        h, n = a.tobytes().hex(), 2
    else:
        a = np.asarray(a, dtype=np.int64)
        if a.size and (a.min() < -(2**31) or a.max() > 2**32 - 1):
            raise ValueError("an integer entry does not fit 32 bits")
        h, n = (a & 0xFFFFFFFF).astype(">u4").tobytes().hex(), 8
    return [h[i:i + n] for i in range(0, len(h), n)]


def _bits(arr: np.ndarray) -> np.ndarray:
    """A copy of the array's bit patterns (NaN compares equal to itself, -0.0 differs from 0.0)."""
    if arr.dtype == np.float64:
        return arr.view(np.uint64).copy()
    if arr.dtype == np.float32:
        return arr.view(np.uint32).copy()
    return np.array(arr, copy=True)


def region_names(reg, own, lays: dict) -> list[str]:
    """The word names of a packed array (monitor.Regions ``reg``): region.entry where the region's layout is
    declared (``own`` for the monitor's own region "mon", ``lays`` by region name), the DTC memory's per-entry
    arrays by entry, region[k] otherwise."""
    from idlemon.firmware.core import dtc

    names = []
    for nm, _off, n, _doc in reg.regions:
        lay = own if nm == "mon" else lays.get(nm)
        if lay is not None and lay.size == n:
            names += [f"{nm}.{e.name}" for e in lay.entries]
        elif nm in ("dtc_d", "dtc_c"):
            per = dtc.D_N if nm == "dtc_d" else dtc.C_N
            names += [f"{nm}[{dtc.ENTRY_NAMES[k // per]}][{k % per}]" for k in range(n)]
        else:
            names += [f"{nm}[{k}]" for k in range(n)]
    return names


def entry_names(core) -> dict[str, list[str]]:
    """Names of every word of the recorded arrays: region.entry from the declared layouts (region[k] where a block's
    region has no per-entry declaration)."""
    from idlemon.firmware.core import input_check as IC
    from idlemon.firmware.core import lda_detector as LD
    from idlemon.firmware.core import live, model_fdi, obd_service
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.core import supervision as SV

    lays = {"mon": None, "sup": SV.STATE, "ic": IC.STATE, "m_ist": model_fdi.ISTATE, "l_si": LD.ISTATE,
            "m_st": model_fdi.STATE, "l_sf": LD.STATE, "sup_cal": SV.CALIB, "ic_cal": IC.CALIB,
            "m_cal": model_fdi.CALIB, "l_cal": LD.CALIB, "m_cali": model_fdi.CALIB_I, "l_cali": LD.CALIB_I}  # fmt: skip
    own = {"si": M.MON_I, "ci": M.MON_CI, "cf": M.MON_CF}

    return {"si": region_names(M.SI, own["si"], lays), "sf": region_names(M.SF, None, lays),
            "lf": [f"live.{e.name}" for e in live.LIVE_F.entries],
            "li": [f"live.{e.name}" for e in live.LIVE_I.entries],
            "out": [f"out.{e.name}" for e in M.OUT.entries], "ci": region_names(M.CI, own["ci"], lays),
            "cf": region_names(M.CF, own["cf"], lays),
            "obd_ci": [f"obd.{e.name}" for e in obd_service.CAL_I.entries],
            "obd_cb": [f"obd_cb[{k}]" for k in range(obd_service.NCB)]}  # fmt: skip


STATE = ("si", "sf", "lf", "li", "out")  # recorded after every call
CALIB = ("ci", "cf", "obd_ci", "obd_cb")  # recorded once, in the header


def dtc_n_mon() -> int:
    from idlemon.firmware.core import dtc

    return dtc.N_MON * dtc.M_N


# ---- the recorder: one core, every call written ----------------------------------------------------------------
class Recorder:
    """The recorder of the float sets; golden_fixed.QRecorder changes its arrays and the hooks below."""

    state, calib = STATE, CALIB  # the arrays recorded after every call, and once in the header

    def __init__(self, dtype):
        from idlemon.firmware.core import monitor as M
        from idlemon.firmware.core import obd_service, uds_service
        from idlemon.firmware.host import lda_cal

        self.dtype = dtype
        self.lines: list[str] = []
        self._lda = (lda_cal.load_array(dtype=np.float64), lda_cal.cal_int(lda_cal.load()))
        self.oci, self.ocb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
        self.out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
        self._M = M
        self._mem = (M.SI_DTC_D, M.SI_DTC_M + dtc_n_mon())
        self.core = None
        self.calls = 0

    def arrays(self) -> dict[str, np.ndarray]:
        c = self.core
        return {"si": c.si, "sf": c.sf, "lf": c.lf, "li": c.li, "out": c.out, "ci": c.ci, "cf": c.cf,
                "obd_ci": self.oci, "obd_cb": self.ocb}  # fmt: skip

    def _float_word(self) -> str:
        return word_type(self.core.sf)

    def _entry_names(self) -> dict[str, list[str]]:
        return entry_names(self.core)

    def _learned_words(self) -> list[str]:
        return words(self.core.learned)

    def _live(self) -> tuple[np.ndarray, np.ndarray]:
        return self.core.lf, self.core.li

    def _new_core(self, image: bytes | None = None, learned=None):
        from idlemon.firmware.core import dtc

        state = None if image is None else dtc.from_image(image, dtc.make_cal())[0]
        return self._M.MonitorCore(self._lda[0], dtype=self.dtype, lda_cal_i=self._lda[1], dtc_state=state,
                                   learned=learned)  # fmt: skip

    def header(self) -> None:
        from idlemon.firmware.core import dtc

        self.core = self._new_core()
        arrs = self.arrays()
        names = self._entry_names()
        self.lines += [FORMAT, f"FLOAT {self._float_word()}"]
        for a in self.state + self.calib:
            self.lines.append(f"ARRAY {a} {arrs[a].size} {word_type(arrs[a])}")
        for a in self.state + self.calib:
            self.lines += [f"NAME {a} {k} {n}" for k, n in enumerate(names[a])]
        for a in self.calib:
            self.lines.append(f"C {a} " + " ".join(words(arrs[a])))
        self.lines.append(f"IMAGE_BYTES {dtc.image_size(self.core.dtc.cal)}")

    def scenario(self, name: str, doc: str, image: bytes | None = None, learned=None) -> None:
        """A fresh core; with ``image`` / ``learned`` restored from an NVM image and learned values, as the host
        restores them at power-on (recorded: I)."""
        from idlemon.firmware.core import dtc

        self.core = self._new_core(image, learned)
        self.lines.append(f"S {name} {doc}")
        if image is not None:
            self.lines.append("I dtc " + image.hex())
        if learned is not None:
            self.lines.append("I learned " + " ".join(self._learned_words()))
        arrs = self.arrays()
        self._prev = {a: _bits(arrs[a]) for a in self.state}
        for a in self.state:
            self.lines.append(f"D {a} " + " ".join(words(arrs[a])))
        self._image = dtc.to_image(self.core.dtc)
        self.lines.append("N " + self._image.hex())

    def _after(self, ev: int, answer: bytes | None = None) -> int:
        from idlemon.firmware.core import dtc

        self.calls += 1
        self.lines.append(f"E {ev}")
        if answer is not None:
            self.lines.append("A " + (answer.hex() if answer else "-"))
        mem_changed = False
        arrs = self.arrays()
        for a in self.state:
            arr = arrs[a]
            bits = _bits(arr)
            idx = np.nonzero(bits != self._prev[a])[0]
            if idx.size:
                w = words(arr[idx])
                self.lines.append(f"W {a} " + " ".join(f"{k}:{x}" for k, x in zip(idx.tolist(), w, strict=True)))
                self._prev[a] = bits
                if a == "si":  # the image is the DTC memory's (entries, globals, mode 06 results)
                    mem_changed = bool(((idx >= self._mem[0]) & (idx < self._mem[1])).any())
        if mem_changed:
            img = dtc.to_image(self.core.dtc)
            if img != self._image:
                self.lines.append("N " + img.hex())
                self._image = img
        return ev

    def set_cal(self, array: str, index: int, value) -> None:
        """Change one calibration entry (ci, cf of the core, obd_ci of the OBD handler) before the next call
        (recorded: K)."""
        arr = self.arrays()[array]
        arr[index] = value
        self.lines.append(f"K {array} {index}:{words(arr[index:index + 1])[0]}")

    def set_obd(self, index: int, value: int) -> None:
        self.set_cal("obd_ci", index, value)

    def frame(self, frame_id: int, data: bytes, now: int) -> int:
        """One received frame as the host hands it: ``data`` as received (its length is the dlc), the 8 bytes the
        step reads are recorded (the tail past the dlc is what the host's buffer held)."""
        now &= 0xFFFFFFFF
        ev = self.core.step(frame_id, data, now)
        self.lines.append(f"R {frame_id:x} {len(data)} {bytes(self.core._buf).hex()} {now}")
        return self._after(ev)

    def tick(self, now: int) -> int:
        now &= 0xFFFFFFFF
        self.lines.append(f"T {now}")
        return self._after(self.core.on_time(now))

    def request(self, req: bytes, functional: bool = False) -> bytes:
        """An OBD request through the dispatcher (uds_service.handle_k) on the core's DTC memory and live arrays,
        then poll_clear (the host's order after every request)."""
        from idlemon.firmware.core import obd_service, uds_service

        self.lines.append(f"Q {int(functional)} {req.hex() if req else '-'}")
        c, mem = self.core, self.core.dtc
        lf, li = self._live()
        r = obd_service.request_array(req) if req else np.zeros(1, np.uint8)
        n = uds_service.handle_k(r, len(req), functional, mem.d, mem.g, mem.m, mem.cal.c, mem.cal.mon, lf, li,
                                 self.oci, self.ocb, self.out)  # fmt: skip
        ans = bytes(self.out[:n])
        self._after(c.poll_clear(), ans)
        return ans


# ---- scenario helpers -----------------------------------------------------------------------------------------------
class Drive:
    """Sensor frames at 5 ms from plant samples (or given values), status frames every 100 ms."""

    def __init__(self, rec: Recorder, now: int = T0):
        self.rec, self.now, self.cnt, self.scnt, self.cycle, self.coolant = rec, now, 0, 0, 1, 20.0
        self.ign = False
        self.k = 0

    def status(self, ign: bool, cycle: int | None = None, coolant: float | None = None, bad: str = "") -> int:
        from idlemon.firmware.core import frames as F

        if cycle is not None:
            self.cycle = cycle
        if coolant is not None:
            self.coolant = coolant
        self.ign = ign
        self.scnt = (self.scnt + 1) % 16
        data = bytearray(F.pack_status(self.scnt, ign, ign, False, self.cycle, self.coolant, 1.0)[0])
        if bad == "crc":
            data[3] ^= 0x04
        elif bad == "dlc":
            data = data[:5]
        return self.rec.frame(F.STATUS_ID, bytes(data), self.now)

    def sensor(self, y1: float, y2: float, th: float, bad: str = "", dt: int = 5) -> int:
        from idlemon.firmware.core import frames as F

        self.now += dt
        self.k += 1
        self.cnt = (self.cnt + 1) % 16
        data = bytearray(F.pack_sensors(self.cnt, y1, y2, th)[0])
        if bad == "crc":
            data[5] ^= 0x10
        elif bad == "dlc":
            data = data[:7]
        elif bad == "long":
            data = data + b"\x00"
        elif bad == "repeat":
            self.cnt = (self.cnt - 1) % 16
            data = bytearray(F.pack_sensors(self.cnt, y1, y2, th)[0])
        elif bad.startswith("skip"):
            self.cnt = (self.cnt + int(bad[4:])) % 16
            data = bytearray(F.pack_sensors(self.cnt, y1, y2, th)[0])
        ev = self.rec.frame(F.SENSOR_ID, bytes(data), self.now)
        if self.ign and self.k % 20 == 0:
            self.status(True)
        return ev

    def run(self, y1, y2, th, bad: dict | None = None) -> None:
        bad = bad or {}
        for k in range(len(y1)):
            self.sensor(float(y1[k]), float(y2[k]), float(th[k]), bad.get(k, ""))

    def silence(self, ms: int, tick_every: int = 250) -> None:
        end = self.now + ms
        t = self.now
        while t + tick_every < end:
            t += tick_every
            self.rec.tick(t)
        self.now = end


def plant_run(seed: int, duration: float, cold: float = 0.3, **faults) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plant samples (5 ms) from key-on (the simulator ECU's signals)."""
    from idlemon.simbench import plant
    from idlemon.simbench import scenarios as S

    b = plant.simulate_batch(S.from_args(seed=seed, cold=cold, duration=duration, **faults).table, t_keep=0.0)
    return b.y1[0], b.y2[0], b.theta[0]


def _cycle(d: Drive, cycle: int, samples, coolant=(20.0, 90.0), bad=None) -> None:
    d.status(True, cycle, coolant[0])
    d.run(*samples, bad=bad)
    d.coolant = coolant[1]
    d.status(True)
    d.status(False)


OBD_DRIVE = (b"\x01\x00", b"\x01\x01", b"\x03", b"\x07", b"\x0a", b"\x06\x00", b"\x06\xe1", b"\x02\x02\x00",
             b"\x22\xfd\x00", b"\x19\x02\xff", b"\x01\x0c\x0b\x05\x0d\x41")  # fmt: skip


# ---- the scenarios -------------------------------------------------------------------------------------------------
def sc_faulty_two_cycles(r: Recorder) -> None:
    """The paper's faulty case in short: valve fault at 1.0 s and MAP sensor fault at 2.2 s in cycle 1 (pending),
    both present from key-on in cycle 2 (confirmed, MIL on), OBD requests between the cycles."""
    d = Drive(r)
    _cycle(d, 1, plant_run(3, 3.5, valve_fault_at=1.0, pressure_fault_at=2.2))
    for q in OBD_DRIVE:
        r.request(q)
    d.now += 2000
    _cycle(d, 2, plant_run(4, 3.0, valve_fault_at=0.0, pressure_fault_at=0.0))
    for q in OBD_DRIVE:
        r.request(q, functional=True)


def sc_gaps(r: Recorder) -> None:
    """Short gaps (lost frames bridged by the counter, skipped ticks: resync and hold), a long gap past gap_reset
    (the observers restart), frames late, a counter jump (wrong sequence)."""
    d = Drive(r)
    y1, y2, th = plant_run(5, 3.0, cold=0.0)
    d.status(True, 1, 60.0)
    d.run(y1[:150], y2[:150], th[:150])
    d.sensor(y1[150], y2[150], th[150], "skip2", dt=15)  # two frames lost: bridged
    d.sensor(y1[151], y2[151], th[151], "skip3", dt=20)
    d.sensor(y1[152], y2[152], th[152], dt=30)  # late (above the 20 ms timeout)
    d.sensor(y1[153], y2[153], th[153], "skip6")  # a wrong sequence
    d.run(y1[154:250], y2[154:250], th[154:250])
    d.now += 400  # a long gap (80 ticks > gap_reset)
    d.run(y1[330:480], y2[330:480], th[330:480])
    d.sensor(y1[480], y2[480], th[480], dt=10)  # one frame missing
    d.run(y1[481:560], y2[481:560], th[481:560])


def sc_clock(r: Recorder) -> None:
    """The 32-bit clock: frames across the wrap, then a step backwards, then far forward."""
    d = Drive(r, now=2**32 - 600)
    y1, y2, th = plant_run(6, 2.5, cold=0.0)
    d.status(True, 1, 60.0)
    d.run(y1[:240], y2[:240], th[:240])  # crosses 2**32
    d.now -= 1000  # backwards
    d.run(y1[240:300], y2[240:300], th[240:300])
    r.tick(d.now - 5000)  # a tick from the past
    d.now += 2**31 - 10  # nearly half the clock forward
    d.run(y1[300:340], y2[300:340], th[300:340])


def sc_bad_frames(r: Recorder) -> None:
    """Wrong length (short, long), bad CRC, repeated counter, frames of other IDs, bad status frames."""
    from idlemon.firmware.core import frames as F

    d = Drive(r)
    y1, y2, th = plant_run(7, 2.1, cold=0.0)
    d.status(True, 1, 60.0)
    bad = {120: "crc", 121: "dlc", 122: "long", 140: "repeat", 141: "repeat", 160: "crc", 161: "crc", 162: "crc"}
    d.run(y1[:250], y2[:250], th[:250], bad=bad)
    r.frame(0x123, bytes(8), d.now)
    r.frame(0x7E8, b"\x02\x41\x00", d.now)
    r.frame(F.SENSOR_ID, b"", d.now + 1)
    d.status(True, bad="crc")
    d.status(True, bad="dlc")
    d.run(y1[250:300], y2[250:300], th[250:300])


def sc_out_of_range(r: Recorder) -> None:
    """Values outside the bus's range (flagged, saturated) and outside the input check's accepted range."""
    d = Drive(r)
    y1, y2, th = plant_run(8, 2.1, cold=0.0)
    d.status(True, 1, 60.0)
    d.run(y1[:150], y2[:150], th[:150])
    for y, n, t in ((5.0, 800.0, 4.9), (120.0, 800.0, 4.9), (22.5, 250.0, 4.9), (22.5, 2500.0, 4.9),
                    (22.5, 800.0, 16.0), (700.0, 800.0, 4.9), (22.5, 9000.0, 4.9), (22.5, 800.0, 70.0),
                    (22.5, -20.0, 4.9), (-3.0, 800.0, -1.0), (math.nan, 800.0, 4.9)):  # fmt: skip
        d.sensor(y, n, t)
    d.cnt = (d.cnt + 2) % 16  # two frames lost before a flagged one
    d.sensor(700.0, 800.0, 4.9)
    d.run(y1[150:260], y2[150:260], th[150:260])


def sc_saturation(r: Recorder) -> None:
    """The observers driven to their saturations: speed held at 1990 rpm, an IAC step to 15 %, a MAP step to 99 kPa,
    a MAP sawtooth (b_hat to its limit), speed alternating 1990 / 310 rpm."""
    d = Drive(r)
    d.status(True, 1, 60.0)
    for _ in range(130):
        d.sensor(22.46, 800.0, 4.93)
    for _ in range(60):
        d.sensor(22.46, 1990.0, 4.93)
    for _ in range(60):
        d.sensor(22.46, 800.0, 15.0)
    for _ in range(40):
        d.sensor(99.0, 800.0, 4.93)
    for k in range(160):
        d.sensor(22.46 - 0.4 * (k % 8), 800.0, 4.93)
    for k in range(40):
        d.sensor(22.46, 1990.0 if k % 2 else 310.0, 4.93)
    for _ in range(60):  # the valve nearly closed: below the flow model's lower end
        d.sensor(18.0, 700.0, 1.0)


def sc_jumps(r: Recorder) -> None:
    """MAP sensor steps of either sign (accommodated into b_hat): +2 kPa, then -4 kPa (a negative bias, the lower
    pressure test), with a load transient (the valve test suspended)."""
    d = Drive(r)
    y1, y2, th = plant_run(9, 4.0, cold=0.0, load_pulses=[(2.6, 3.2)])
    off = np.zeros_like(y1)
    off[300:] += 2.0
    off[520:] -= 4.0
    d.status(True, 1, 60.0)
    d.run(y1 + off, y2, th)


def sc_keyon_bias_gone(r: Recorder) -> None:
    """A MAP sensor bias learned in cycle 1 with a valid baseline, gone at the next key-on: the key-on check takes it
    out; a valve fault from key-on against the learned baseline; after a clear, a bias learned without a valid
    baseline (too short a cycle), gone at the next key-on (the check against the offset learned so far)."""
    d = Drive(r)
    _cycle(d, 1, plant_run(10, 12.0, cold=0.0, pressure_fault_at=0.0))
    _cycle(d, 2, _cut(plant_run(11, 2.1, cold=0.0), 300))
    _cycle(d, 3, _cut(plant_run(13, 2.5, cold=0.0, valve_fault_at=0.0), 400))
    d.status(True, 5, 60.0)  # a new cycle number without the ignition-off frame
    r.request(b"\x04")
    _cycle(d, 6, _cut(plant_run(15, 2.5, cold=0.0, pressure_fault_at=0.0), 400))
    _cycle(d, 7, _cut(plant_run(16, 2.1, cold=0.0), 300))


def _cut(samples, n: int):
    return tuple(a[:n] for a in samples)


def sc_dtc_life(r: Recorder) -> None:
    """Three operation cycles through confirm (pending, confirmed, MIL), three passing cycles (MIL off), then 40
    warm-up cycles (the DTC erased), service 04 clears with DTCs and learned values present, a permanent DTC."""
    d = Drive(r)
    for c in (1, 2, 3):
        _cycle(d, c, _cut(plant_run(20 + c, 2.1, cold=0.0, pressure_fault_at=0.5), 300))
    r.request(b"\x0a")
    for c in (4, 5, 6):
        _cycle(d, c, _cut(plant_run(30 + c, 2.5, cold=0.0), 460), coolant=(30.0, 95.0))
    r.request(b"\x03")
    r.request(b"\x0a")
    for c in range(7, 48):  # warm-up cycles (coolant 20 -> 90), no test run
        d.status(True, c, 20.0)
        d.coolant = 90.0
        d.status(True)
        d.status(False)
    r.request(b"\x03")
    _cycle(d, 48, _cut(plant_run(50, 2.5, cold=0.0, valve_fault_at=0.5), 360))
    r.request(b"\x04", functional=True)  # service 04: DTCs and learned values cleared
    r.request(b"\x03")
    _cycle(d, 49, _cut(plant_run(51, 2.1, cold=0.0, valve_fault_at=0.0), 300))
    r.request(b"\x14\xff\xff\xff")


def sc_lost_comm(r: Recorder) -> None:
    """U0100: the sensor stream silent with the ignition on (ticks: timed out, failing, pending), frames back
    (resync, passing), silence again in a second cycle (confirmed), a silence after ignition off (not a failure)."""
    d = Drive(r)
    y1, y2, th = plant_run(14, 3.0, cold=0.0)
    d.status(True, 1, 60.0)
    d.run(y1[:150], y2[:150], th[:150])
    d.silence(2600)
    d.status(True)
    d.run(y1[150:400], y2[150:400], th[150:400])
    d.status(False)
    d.status(True, 2, 60.0)
    d.run(y1[400:500], y2[400:500], th[400:500])
    d.silence(2600)
    r.request(b"\x03")
    r.request(b"\x06\xe3")
    d.status(False)
    d.silence(3000)
    r.request(b"\x01\x0c")


def sc_silence_end(r: Recorder) -> None:
    """U0100's failing report that the frame ending a silence owes: made by a tick, by the next sensor frame, by a
    status frame before it ends the cycle (ignition off right after the frame); made on the frame itself when a bad
    CRC or a repeated counter keeps the silence going; silences without ticks (the frames alone fail U0100), back to
    back with one frame between (the owed report made first on the frame that ends the second)."""
    d = Drive(r)
    y1, y2, th = plant_run(17, 3.0, cold=0.0)
    d.status(True, 1, 60.0)
    d.run(y1[:120], y2[:120], th[:120])
    d.silence(2600)
    d.sensor(float(y1[120]), float(y2[120]), float(th[120]), "repeat")  # rejected after all: the silence goes on
    d.sensor(float(y1[120]), float(y2[120]), float(th[120]), "crc")  # rejected: U0100 failing on the frame
    d.sensor(float(y1[121]), float(y2[121]), float(th[121]))  # ends the silence
    r.tick(d.now + 2)  # makes the owed report
    d.run(y1[122:220], y2[122:220], th[122:220])
    d.silence(2600)
    d.sensor(float(y1[220]), float(y2[220]), float(th[220]))  # ends the silence
    d.status(False)  # the owed report first, in the cycle it belongs to
    d.status(True, 2, 60.0)
    d.run(y1[221:320], y2[221:320], th[221:320])
    for _ in range(3):  # no watchdog: silences that only the frames notice
        d.silence(1400, tick_every=1 << 20)
        d.sensor(float(y1[320]), float(y2[320]), float(th[320]))
    d.run(y1[321:420], y2[321:420], th[321:420])
    r.request(b"\x03")
    r.request(b"\x06\xe3")
    d.status(False)


def obd_requests() -> list[tuple[bytes, bool]]:
    """Requests over every service and answer path of the dispatcher (supported and unsupported parameters, lengths
    wrong by one, functional and physical)."""
    from idlemon.firmware.core import obd_service as O

    reqs: list[bytes] = [b""]
    for pid in list(range(0x00, 0x60, 1)) + [0x80, 0xA0, 0xC0, 0xE0]:
        reqs.append(bytes([0x01, pid]))
    reqs += [b"\x01", b"\x01\x00\x20\x40\x60\x80\xa0", b"\x01\x00\x20\x40\x60\x80\xa0\xc0",
             b"\x01\x0c\x0b\x0d\x05\x41\x4c", b"\x01\x0c\x0b\x0d\x05\x41\x4c\x1c", b"\x01\x99\x98"]  # fmt: skip
    for pid in list(O.PIDS_02) + [0x03, 0x99]:
        for fr in (0, 1):
            reqs.append(bytes([0x02, pid, fr]))
    reqs += [b"\x02", b"\x02\x02", b"\x02\x0c\x00\x0d\x00", b"\x02\x0c\x00\x0d"]
    reqs += [b"\x03", b"\x03\x00", b"\x07", b"\x07\x00", b"\x0a", b"\x0a\x00", b"\x04\x00"]
    for mid in (0x00, 0x20, 0xC0, 0xE0, 0xE1, 0xE2, 0xE3, 0xE4, 0x01, 0xFF):
        reqs.append(bytes([0x06, mid]))
    reqs += [b"\x06", b"\x06\xe1\xe2", b"\x06\x00\x20"]
    for it in (0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x0A, 0x0B, 0x0D, 0x20, 0xFF):
        reqs.append(bytes([0x09, it]))
    reqs += [b"\x09", b"\x09\x02\x04", b"\x05\x00", b"\x08\x00", b"\x0b", b"\x31\x01", b"\x2e\xf1\x90\x00"]
    dids = [0xFD00, 0xFD01, 0xFD02, 0xFD03, 0xFD04, 0xFD05, 0xF400, 0xF40C, 0xF40B, 0xF40D, 0xF405, 0xF41C, 0xF441,
            0xF44C, 0xF420, 0xF499, 0xF600, 0xF6E1, 0xF6E3, 0xF6FF, 0xF800, 0xF802, 0xF804, 0xF80A, 0xF8FF, 0xF190,
            0x1234]  # fmt: skip
    for did in dids:
        reqs.append(bytes([0x22, did >> 8, did & 0xFF]))
    reqs += [b"\x22", b"\x22\xfd", b"\x22\xfd\x00\xfd\x01\xfd\x02", b"\x22" + b"\xf4\x0c" * 7,
             b"\x22\xfd\x02\xfd\x02\xfd\x02\xfd\x02\xfd\x02\xfd\x02", b"\x22\x12\x34\x56\x78"]  # fmt: skip
    for sub in (0x01, 0x02, 0x04, 0x06, 0x0A, 0x42, 0x55, 0x56, 0x03, 0x14):
        reqs.append(bytes([0x19, sub, 0xFF]))
    reqs += [b"\x19", b"\x19\x42\x33\xff\xff", b"\x19\x42\x33\x08\xff", b"\x19\x42\x34\xff\xff", b"\x19\x42\x33",
             b"\x19\x55\x33", b"\x19\x55\x33\x00", b"\x19\x04\x05\x07\x00\xff", b"\x19\x04\x01\x06\x00\x01",
             b"\x19\x04\x05\x07\x00\x02", b"\x19\x06\x05\x07\x00\xff", b"\x19\x06\x01\x06\x00\x92",
             b"\x19\x02\x08", b"\x19\x01\xff", b"\x19\x0a", b"\x19\x02", b"\x19\x04\x05\x07\x00",
             b"\x10\x01", b"\x10\x03", b"\x10", b"\x10\x81", b"\x3e\x00", b"\x3e\x80", b"\x3e", b"\x3e\x01",
             b"\x10\x01\x00", b"\x3e\x00\x00", b"\x06\xe3\xe1", b"\x06\xf0", b"\x19\x03", b"\x19\x01\x00",
             b"\x19\x04\xc1\x00\x00\xff", b"\x19\x06\x01\x06\x00\x02", b"\x19\x04\x12\x34\x56\xff",
             b"\x14\xff\xff\x33", b"\x14\xff\xff", b"\x14\x00\x01\x02", b"\x14\xff\xff\xff\x00", b"\x27\x01",
             b"\x11\x01", b"\x41\x00", b"\x7f\x01\x12", b"\x62\xfd\x00", b"\x59\x02"]  # fmt: skip
    out = [(q, False) for q in reqs] + [(q, True) for q in reqs]
    return out


def sc_obd(r: Recorder) -> None:
    """Every OBD service on a memory with DTCs (confirmed, pending, freeze frames, mode 06 results), physical and
    functional, then with the engine off and the live values stale, then the same under each protocol setting."""
    from idlemon.firmware.core import obd_service as O

    d = Drive(r)
    _cycle(d, 1, plant_run(40, 2.5, cold=0.0, valve_fault_at=0.3, pressure_fault_at=1.2))
    _cycle(d, 2, plant_run(41, 2.1, cold=0.0, valve_fault_at=0.0, pressure_fault_at=0.0))
    d.status(True, 3, 80.0)
    y1, y2, th = plant_run(42, 2.1, cold=0.0)
    d.run(y1[:120], y2[:120], th[:120])
    for q, f in obd_requests():
        r.request(q, f)
    d.status(False)
    d.now += 3000
    r.tick(d.now)
    for q, f in obd_requests()[::3]:
        r.request(q, f)
    for proto in (0, 1):  # J1979 only, then OBD on UDS only
        r.set_obd(O.C_PROTOCOL, proto)
        for q, f in obd_requests()[::2]:
            r.request(q, f)
    r.set_obd(O.C_PROTOCOL, 2)
    r.set_obd(O.C_REFUSE_CLEAR, 1)
    d.status(True, 4, 80.0)
    r.request(b"\x04")
    r.request(b"\x04", functional=True)
    r.request(b"\x14\xff\xff\xff")
    r.set_obd(O.C_REFUSE_CLEAR, 0)
    r.request(b"\x04")


def sc_sources(r: Recorder) -> None:
    """The decision-to-DTC mapping under every source setting (model, lda, either, both for P0507 / P0506 and
    P0106, changed between cycles) on drives where both detectors name both faults (the last one's MAP fault 2/3
    of the trained size), and learned values not kept."""
    M = r._M
    ci = M.CI_MON
    d = Drive(r)
    cyc = 0
    for sv, sp in ((M.SRC_LDA, M.SRC_LDA), (M.SRC_EITHER, M.SRC_BOTH), (M.SRC_BOTH, M.SRC_EITHER)):
        r.set_cal("ci", ci + M.MC_SRC_VALVE, sv)
        r.set_cal("ci", ci + M.MC_SRC_PRESSURE, sp)
        cyc += 1
        # the last: a MAP fault 2/3 of the trained size (the data-driven detector's second-fault statistic
        # between zero and its threshold)
        weak = {"pressure_fault_size": 1.2} if cyc == 3 else {}
        _cycle(d, cyc, plant_run(60 + cyc, 4.5, cold=0.0, valve_fault_at=0.8, pressure_fault_at=2.6, **weak))
        r.request(b"\x06\xe1")
        r.request(b"\x06\xe2")
    r.set_cal("ci", ci + M.MC_KEEP_LEARNED, 0)
    cyc += 1
    _cycle(d, cyc, _cut(plant_run(70, 2.5, cold=0.0, valve_fault_at=0.0), 300))
    r.request(b"\x04")
    cyc += 1
    _cycle(d, cyc, _cut(plant_run(71, 2.5, cold=0.0, pressure_fault_at=0.0), 300))


def sc_variants(r: Recorder) -> None:
    """Calibration variants the table allows: the observers on the paper's linear manifold model (a load transient
    in the warm-up, a valve fault less air than commanded), the data-driven detector with the paper's fixed
    reference and no speed gate, a MAP sensor fault first (then the valve fault)."""
    from idlemon.firmware.core import lda_detector as LD
    from idlemon.firmware.core import model_fdi as MF

    M = r._M
    lin = MF.make_cal(r.dtype, manifold_model="linear")
    for k in np.nonzero(_bits(lin) != _bits(r.core.m_cal))[0]:
        r.set_cal("cf", M.CF_MCAL + int(k), lin[k])
    d = Drive(r)
    _cycle(d, 1, plant_run(80, 3.0, cold=0.3, load_pulses=[(0.2, 0.9)], valve_fault_at=1.6, valve_fault_size=-0.4))
    r.set_cal("cf", M.CF_LCAL + LD.K_ALPHA, 0.0)
    r.set_cal("cf", M.CF_LCAL + LD.K_N_GATE, 0.0)
    r.set_cal("ci", M.CI_LCALI + LD.KI_N_INIT, 0)
    _cycle(d, 2, plant_run(81, 5.5, cold=0.0, pressure_fault_at=0.8, valve_fault_at=3.0))
    r.set_cal("cf", M.CF_LCAL + LD.K_ALPHA, r.core.l_cal.dtype.type(0.1))
    r.set_cal("ci", M.CI_LCALI + LD.KI_N_INIT, 3)  # the initial reference from three half-frames
    _cycle(d, 3, _cut(plant_run(82, 2.5, cold=0.0), 300))


def restart_state(dtype) -> tuple[bytes, np.ndarray]:
    """What a monitor restarted mid-drive restores: the NVM image of a memory in operation cycle 5 (P0507 and P0106
    confirmed, the cycle open) and learned values outside their restore limits (a keep-alive memory gone bad)."""
    from idlemon.firmware.core import dtc

    r = Recorder(dtype)  # a run of its own, not recorded in the file
    r.scenario("prior", "")
    d = Drive(r)
    for c in (4, 5):
        d.status(True, c, 60.0)
        d.run(*_cut(plant_run(90 + c, 2.1, cold=0.0, valve_fault_at=0.0, pressure_fault_at=0.5), 300))
        if c == 4:
            d.status(False)
    return dtc.to_image(r.core.dtc), np.array([500.0, 0.1, 99.0, 1.0, 9.0])


def sc_restart(r: Recorder) -> None:
    """A monitor restarted mid-drive: the DTC memory restored from its NVM image with operation cycle 5 open and
    learned values out of range restored; the engine ECU's status frames resume cycle 5 (no new cycle), then cycle
    6 and a passing cycle 7."""
    d = Drive(r)
    d.cycle = 5
    d.status(True, 5, 60.0)
    d.run(*_cut(plant_run(96, 2.1, cold=0.0, valve_fault_at=0.0), 300))
    d.status(False)
    _cycle(d, 6, _cut(plant_run(97, 2.1, cold=0.0), 300))
    r.request(b"\x03")


EST_OBD = (b"\x06\xe1", b"\x06\xe2", b"\x06\xe3", b"\x06\xe4", b"\x22\xfd\x05", b"\x22\xfd\x02",
           b"\x19\x04\x05\x07\x00\xff", b"\x19\x04\x01\x06\x00\xff", b"\x02\x02\x00", b"\x03", b"\x07")  # fmt: skip


def sc_estimator(r: Recorder) -> None:
    """The fault estimator enabled (monitor.estimator_enabled = 1) beside the paper's detectors: a valve fault more
    air and a MAP sensor step (its jump test) with a load transient; then the estimator as the source of every DTC:
    a valve fault less air, a small MAP step low (its step test), frames lost (re-anchored), out of range
    (rejected), a long gap (the observer restarts, the estimates kept); its mode 06 tests, freeze-frame estimates."""
    M = r._M
    ci = M.CI_MON
    r.set_cal("ci", ci + M.MC_EST, 1)
    d = Drive(r)
    _cycle(d, 1, plant_run(100, 5.0, cold=0.0, valve_fault_at=1.2, pressure_fault_at=3.0, load_pulses=[(3.8, 4.4)]))
    for q in EST_OBD:
        r.request(q)
    r.set_cal("ci", ci + M.MC_SRC_VALVE, M.SRC_EST)
    r.set_cal("ci", ci + M.MC_SRC_PRESSURE, M.SRC_EST)
    y1, y2, th = plant_run(101, 5.0, cold=0.0, valve_fault_at=1.0, valve_fault_size=-0.4, pressure_fault_at=3.0,
                           pressure_fault_size=-0.5)  # fmt: skip
    d.status(True, 2, 60.0)
    bad = {150: "skip2", 151: "skip3"}
    d.run(y1[:400], y2[:400], th[:400], bad=bad)
    d.sensor(5.0, 800.0, 4.9)  # rejected
    d.now += 400  # a long gap (80 ticks > gap_reset): a speed off the set point in the restart's warm-up
    d.run(y1[480:490], y2[480:490] + 200.0, th[480:490])
    d.run(y1[490:], y2[490:], th[490:])
    for _ in range(20):  # the valve commanded shut with the estimate less air: below the valve's range
        d.sensor(float(y1[-1]), float(y2[-1]), 0.0)
    d.status(True)
    d.status(False)
    for q in EST_OBD:
        r.request(q)
    # a load at key-on (a transient inside the flow balance and the warm-up), a MAP step below the jump gate (the
    # step test takes it), the IAC valve commanded wide open at a low speed (above the valve's range)
    y1, y2, th = plant_run(102, 3.0, cold=0.0, load_pulses=[(0.05, 0.5)])
    k = np.arange(y1.size)
    _cycle(d, 3, (y1 + np.where((k >= 470) & (k < 580), 0.2, 0.0), y2, th))  # on, then off: two window phases
    y1, y2, th = plant_run(103, 3.0, cold=0.0)
    off = np.zeros_like(y1)
    off[8:] += 60.0  # a MAP step in the flow balance, beyond the innovation's and the estimate's limits
    off[200:] -= 60.0
    d.status(True, 4, 60.0)
    d.run(y1 + off, y2, th)
    for k in range(40):
        d.sensor(22.46, 1990.0 if k % 2 else 310.0, 4.93)
    for _ in range(60):
        d.sensor(60.0, 310.0, 15.0)
    d.status(False)


def sc_estimator_keyon(r: Recorder) -> None:
    """The fault estimator as the source of every DTC through its learned values and key-on check: a valve fault
    and a MAP fault learned in cycle 1 (tested healthy long enough), both kept at the next key-on (the check keeps
    both), the valve repaired with the MAP fault kept (the check undecided: 'valve kept, sensor replaced' fits as
    well; the tests held, the values handed on), the MAP sensor replaced too (the check drops both), a healthy
    cycle (nothing kept to check), a clear (the learned values forgotten), then with keep_learned = 0 (cold) a valve
    bias that changes sign (less air, then more air: two valve alarms, the flow factor captured at the first)."""
    M = r._M
    ci = M.CI_MON
    r.set_cal("ci", ci + M.MC_EST, 1)
    r.set_cal("ci", ci + M.MC_SRC_VALVE, M.SRC_EST)
    r.set_cal("ci", ci + M.MC_SRC_PRESSURE, M.SRC_EST)
    d = Drive(r)
    _cycle(d, 1, plant_run(130, 4.5, cold=0.0, valve_fault_at=2.4, pressure_fault_at=3.2))
    _cycle(d, 2, _cut(plant_run(131, 2.1, cold=0.0, valve_fault_at=0.0, pressure_fault_at=0.0), 200))
    _cycle(d, 3, _cut(plant_run(132, 2.1, cold=0.0, pressure_fault_at=0.0), 200))
    _cycle(d, 4, _cut(plant_run(133, 2.1, cold=0.0), 200))
    _cycle(d, 5, _cut(plant_run(134, 2.1, cold=0.0), 100))
    r.request(b"\x04")
    r.set_cal("ci", ci + M.MC_KEEP_LEARNED, 0)
    a = plant_run(135, 2.1, cold=0.0, valve_fault_at=0.3, valve_fault_size=-0.6)
    b = plant_run(136, 2.1, cold=0.0, valve_fault_at=0.0, valve_fault_size=0.6)
    _cycle(d, 6, tuple(np.concatenate([x[:300], y[300:420]]) for x, y in zip(a, b, strict=True)))  # less, more air


def _status_raw(d: Drive, ign: bool, coolant_raw: int) -> int:
    """A status frame with a raw coolant word the sender's scaling would have saturated (valid: CRC, counter)."""
    from idlemon.firmware.core import frames as F

    d.ign = ign
    d.scnt = (d.scnt + 1) % 16
    b1 = d.scnt | (int(ign) << 4) | (int(ign) << 5)
    body = bytearray(F._STATUS.pack(0, b1, d.cycle & 0xFFFF, coolant_raw, 10))
    body[0] = F.e2e_crc(F.STATUS_ID, body)
    return d.rec.frame(F.STATUS_ID, bytes(body), d.now)


def sc_corners(r: Recorder) -> None:
    """Edge paths of the composition: ignition off as the first status frames (no cycle open), a cycle whose sensor
    frames never come (no U0100), a coolant word above the PID's range (PID 05 saturated), a cycle at -40 C (the
    freeze frame's coolant at its end) whose silence passes the 16-bit gap test with the test's upper limit at
    the unit's end (its result refused), the speed off the set point in the model-based warm-up (the cold flow
    factor again), cold starts at steady points far off the model (the flow factor at its limit, both signs)."""
    from idlemon.firmware.core import dtc

    M = r._M
    d = Drive(r)
    d.status(False, 1, 20.0)
    d.status(False)
    r.set_cal("ci", M.CI_MON + M.MC_LIM0 + 2 * dtc.LOST_COMM + 1, 65535)
    d.status(True, 1, 20.0)
    d.silence(3000)  # no sensor frame yet: not a silence
    _status_raw(d, True, 3000)  # 300 C
    r.request(b"\x01\x05")
    d.status(False)
    y1, y2, th = _cut(plant_run(110, 2.1, cold=0.0), 300)
    off = np.zeros_like(y2)
    off[4:16] = 200.0
    d.status(True, 2, -40.0)
    d.run(y1, y2 + off, th)
    d.silence(67000, tick_every=500)  # U0100 failing past the gap test's 16-bit range
    r.request(b"\x06\xe3")
    d.status(False)
    for c, (y, n, t) in ((3, (36.0, 800.0, 4.9)), (4, (16.0, 800.0, 7.0))):  # more, less air than modelled
        d.status(True, c, 60.0)
        for _ in range(120):
            d.sensor(y, n, t)
        d.status(False)


def sc_restart_new_cycle(r: Recorder) -> None:
    """The restart's NVM image (operation cycle 5 open) with the status frames of cycle 6 (the open cycle ended
    at the start of the next), learned values with a valid baseline and a flow factor beyond its restore limit."""
    d = Drive(r)
    _cycle(d, 6, _cut(plant_run(98, 2.1, cold=0.0), 150))


def sc_learned_offset(r: Recorder) -> None:
    """Learned values without a valid baseline (a sensor offset only) and a flow factor beyond its restore limit."""
    d = Drive(r)
    _cycle(d, 1, _cut(plant_run(99, 2.1, cold=0.0), 150))


def dtc_return_state(dtype) -> tuple[bytes, None]:
    """The NVM image of a memory whose P0106 was confirmed (three failing cycles) and then passed three cycles (the
    MIL off, the DTC still confirmed): a run of its own, not recorded."""
    from idlemon.firmware.core import dtc

    r = Recorder(dtype)
    r.scenario("prior", "")
    d = Drive(r)
    for c in (1, 2, 3):
        _cycle(d, c, _cut(plant_run(20 + c, 2.1, cold=0.0, pressure_fault_at=0.5), 300))
    for c in (4, 5, 6):
        _cycle(d, c, _cut(plant_run(30 + c, 2.5, cold=0.0), 460), coolant=(30.0, 95.0))
    return dtc.to_image(r.core.dtc), None


def sc_dtc_return(r: Recorder) -> None:
    """A confirmed DTC with the MIL off (restored) failing again: pending, then confirmed again with the MIL on."""
    d = Drive(r)
    d.cycle = 6
    _cycle(d, 7, _cut(plant_run(120, 2.1, cold=0.0, pressure_fault_at=0.5), 300))
    _cycle(d, 8, _cut(plant_run(121, 2.1, cold=0.0, pressure_fault_at=0.5), 300))
    r.request(b"\x03")
    r.request(b"\x0a")


def _lda_short_frames(r: Recorder) -> Drive:
    """The data-driven detector on the shortest half-frames the declared ranges allow (MIN_HALF_LOW samples, the
    integer calibration's low end: a frame every MIN_HALF_LOW samples) with a fixed reference, the ignition on and
    20 half-frames at the nominal point."""
    from idlemon.firmware.core import lda_detector as LD

    M = r._M
    n = LD.MIN_HALF_LOW
    for k, v in ((LD.KI_HALF, n), (LD.KI_MIN_HALF, n), (LD.KI_N_INIT, 1)):
        r.set_cal("ci", M.CI_LCALI + k, v)
    r.set_cal("cf", M.CF_LCAL + LD.K_ALPHA, 0.0)
    d = Drive(r)
    d.status(True, 1, 60.0)
    for _ in range(20 * n):
        d.sensor(22.46, 800.0, 4.93)
    return d


def lda_midway_steps() -> tuple[int, int]:
    """The MAP and IAC steps (bus bits: 0.01 kPa, 0.001 %) that move the data-driven detector's frame mean from
    its reference to the midpoint of the valve and the pressure class after ``_lda_short_frames``: from a float64
    run of its own, so that every vector set gets the same readings."""
    from idlemon.firmware.core import lda_detector as LD

    r = Recorder(np.float64)
    r.scenario("prior", "")
    _lda_short_frames(r)
    lcal, lsf = r.core.l_cal, r.core.l_sf
    want = 0.5 * float(lcal[LD.K_DV1] + lcal[LD.K_DP1]) - (float(lsf[LD.F_Z1]) - float(lsf[LD.F_R1]))
    w1, w2 = 0.01 * float(lcal[LD.K_W11]), 0.001 * float(lcal[LD.K_W12])  # z1 per bus bit of MAP and of IAC
    return min(((i, round((want - w1 * i) / w2)) for i in range(-400, 401)),
               key=lambda ij: abs(w1 * ij[0] + w2 * ij[1] - want))  # fmt: skip


def sc_lda_saturation(r: Recorder) -> None:
    """The data-driven detector's stage-1 statistic held at s_max: the shortest half-frames (its integer
    calibration at the low end of the declared ranges), a fixed reference, and MAP readings that put the frame
    means midway between the valve and the pressure class (a fault detected, never isolated)."""
    from idlemon.firmware.core import lda_detector as LD

    d = _lda_short_frames(r)
    i, j = lda_midway_steps()
    for _ in range(150 * LD.MIN_HALF_LOW):
        d.sensor(22.46 + 0.01 * i, 800.0, 4.93 + 0.001 * j)
    d.status(False)


def sc_report_suspended(r: Recorder) -> None:
    """A valve decision that changes while the valve test is suspended: P0507 from both detectors ("both"), the
    model-based one first, the data-driven one during a load transient that suspends the valve test (the frames
    that see the change make no report), reported once the test resumes."""
    M = r._M
    r.set_cal("ci", M.CI_MON + M.MC_SRC_VALVE, M.SRC_BOTH)
    d = Drive(r)
    _cycle(d, 1, plant_run(62, 4.5, cold=0.0, valve_fault_at=0.8, load_pulses=[(2.2, 2.8)]), coolant=(60.0, 90.0))


SCENARIOS = {
    "faulty_two_cycles": sc_faulty_two_cycles,
    "gaps": sc_gaps,
    "clock": sc_clock,
    "bad_frames": sc_bad_frames,
    "out_of_range": sc_out_of_range,
    "saturation": sc_saturation,
    "jumps": sc_jumps,
    "keyon_bias_gone": sc_keyon_bias_gone,
    "dtc_life": sc_dtc_life,
    "lost_comm": sc_lost_comm,
    "silence_end": sc_silence_end,
    "obd": sc_obd,
    "sources": sc_sources,
    "variants": sc_variants,
    "restart": sc_restart,
    "estimator": sc_estimator,
    "estimator_keyon": sc_estimator_keyon,
    "corners": sc_corners,
    "restart_new_cycle": sc_restart_new_cycle,
    "learned_offset": sc_learned_offset,
    "dtc_return": sc_dtc_return,
    "lda_saturation": sc_lda_saturation,
    "report_suspended": sc_report_suspended,
}
RESTORED = {"restart": restart_state,  # scenarios that start from a restored NVM image and learned values
            "restart_new_cycle": lambda dtype: (restart_state(dtype)[0], np.array([5.0, 0.1, 1.0, 1.0, 0.9])),
            "learned_offset": lambda dtype: (None, np.array([5.0, 0.1, 1.0, 0.0, -0.9])),
            "dtc_return": dtc_return_state}  # fmt: skip


@dataclass(frozen=True)
class ScenarioDef:
    """One scenario as data: its name, its description (the S record's), the function that drives a recorder
    (``frame``, ``tick``, ``request``, ``set_cal``, ``set_obd`` and the recorder's monitor module ``_M``), and the
    function of the float type that gives the (NVM image, learned values) restored before it, or None (a fresh
    memory, no learned values)."""

    name: str
    doc: str
    drive: object
    restore: object = None


def scenarios() -> list[ScenarioDef]:
    """Every scenario in file order: what another vector set (another type of the same monitor) replays on its own
    recorder. A drive reads its recorder's core only for calibration (``variants``: ``core.m_cal`` and the type of
    ``core.l_cal``); the restore functions and ``lda_midway_steps`` run float64 recorders of their own."""
    return [ScenarioDef(name, " ".join((fn.__doc__ or "").split()), fn, RESTORED.get(name))
            for name, fn in SCENARIOS.items()]  # fmt: skip


def generate(dtype, only: tuple[str, ...] | None = None) -> str:
    """The vector file's text for one float type (np.float64 or np.float32)."""
    r = Recorder(dtype)
    r.header()
    for sd in scenarios():
        if only and sd.name not in only:
            continue
        restored = sd.restore(dtype) if sd.restore is not None else (None, None)
        r.scenario(sd.name, sd.doc, *restored)
        sd.drive(r)
    r.lines.append("END")
    return "\n".join(r.lines) + "\n"


def write(path, text: str) -> None:
    """Gzip with a fixed header (no name, mtime 0): the same text gives the same bytes."""
    with open(path, "wb") as f, gzip.GzipFile(fileobj=f, mode="wb", filename="", mtime=0, compresslevel=9) as g:
        g.write(text.encode("ascii"))


def read(path) -> str:
    with gzip.open(path, "rb") as f:
        return f.read().decode("ascii")


# ---- the reader ----------------------------------------------------------------------------------------------------
@dataclass
class Call:
    kind: str  # "R" frame, "T" tick, "Q" OBD request
    frame_id: int = 0
    dlc: int = 0
    data: bytes = b""
    now: int = 0
    functional: bool = False
    request: bytes = b""
    events: int = 0
    answer: bytes | None = None
    changes: dict = field(default_factory=dict)  # array -> {index: hex word}
    image: bytes | None = None
    cal_changes: dict = field(default_factory=dict)  # calibration array -> {index: hex word}, before the call


@dataclass
class Scenario:
    name: str
    doc: str
    dump: dict  # array -> [hex words] after init
    image: bytes
    calls: list
    restore: dict  # "dtc": NVM image bytes, "learned": [hex words] restored before init (record I)


@dataclass
class Vectors:
    float_type: str
    arrays: dict  # name -> (size, word type)
    names: dict  # name -> [entry names]
    calib: dict  # name -> [hex words]
    image_bytes: int
    scenarios: list


def parse(text: str) -> Vectors:
    lines = text.splitlines()
    if lines[0] != FORMAT:
        raise ValueError(f"not a {FORMAT} file: {lines[0][:20]!r}")
    v = Vectors("", {}, {}, {}, 0, [])
    cur: Call | None = None
    sc: Scenario | None = None
    pending: dict = {}
    for ln in lines[1:]:
        tag, _, rest = ln.partition(" ")
        if tag == "FLOAT":
            v.float_type = rest
        elif tag == "ARRAY":
            a, n, t = rest.split()
            v.arrays[a] = (int(n), t)
            v.names[a] = [""] * int(n)
        elif tag == "NAME":
            a, k, nm = rest.split(" ", 2)
            v.names[a][int(k)] = nm
        elif tag == "C":
            a, _, ws = rest.partition(" ")
            v.calib[a] = ws.split()
        elif tag == "IMAGE_BYTES":
            v.image_bytes = int(rest)
        elif tag == "S":
            name, _, doc = rest.partition(" ")
            sc = Scenario(name, doc, {}, b"", [], {})
            v.scenarios.append(sc)
            cur = None
        elif tag == "I":
            what, _, val = rest.partition(" ")
            sc.restore[what] = bytes.fromhex(val) if what == "dtc" else val.split()
        elif tag == "D":
            a, _, ws = rest.partition(" ")
            sc.dump[a] = ws.split()
        elif tag == "N":
            img = bytes.fromhex(rest)
            if cur is None:
                sc.image = img
            else:
                cur.image = img
        elif tag == "K":
            a, _, ch = rest.partition(" ")
            pending.setdefault(a, {}).update({int(k): w for k, w in (x.split(":") for x in ch.split())})
        elif tag in ("R", "T", "Q"):
            if tag == "R":
                fid, dlc, data, now = rest.split()
                cur = Call("R", frame_id=int(fid, 16), dlc=int(dlc), data=bytes.fromhex(data), now=int(now))
            elif tag == "T":
                cur = Call("T", now=int(rest))
            else:
                f, q = rest.split()
                cur = Call("Q", functional=f == "1", request=b"" if q == "-" else bytes.fromhex(q))
            cur.cal_changes, pending = pending, {}
            sc.calls.append(cur)
        elif tag == "E":
            cur.events = int(rest)
        elif tag == "A":
            cur.answer = b"" if rest == "-" else bytes.fromhex(rest)
        elif tag == "W":
            a, _, ch = rest.partition(" ")
            cur.changes[a] = {int(k): w for k, w in (x.split(":") for x in ch.split())}
        elif tag == "END":
            break
        else:
            raise ValueError(f"unknown record {tag!r}")
    return v


def to_array(hexwords: list[str], wtype: str, like: np.ndarray | None = None) -> np.ndarray:
    """Hex words back to an array (w32 as int64 of the signed or unsigned value as ``like`` holds it)."""
    if wtype == "f64":
        return np.array([int(w, 16) for w in hexwords], dtype=np.uint64).view(np.float64)
    if wtype == "f32":
        return np.array([int(w, 16) for w in hexwords], dtype=np.uint32).view(np.float32)
    if wtype == "u8":
        return np.array([int(w, 16) for w in hexwords], dtype=np.uint8)
    return np.array([int(w, 16) for w in hexwords], dtype=np.uint32).view(np.int32).astype(np.int64)


# ---- branch coverage of the core under the vector run ---------------------------------------------------------------
# The calls a port makes at run time (docs/porting.md, "The monitor step (API)"): the monitor's init (the blocks'
# resets), step, tick, poll_clear and the live values, the diagnostic dispatcher, and the J1979 handler that it calls
# and that a J1979-only host calls alone. Counted: every jitted function
# of the core that these reach through calls (a static call graph of the module sources), so that the batch
# drivers, the telemetry writers, the block views of counted drivers, the jitted frame encoder of simulators and the
# host-side wrappers (dtc.set_mon, the float freeze-frame report, the test view ``monitor.ratio``) are left out
# because nothing a port runs calls them, not by a list of names.
ENTRIES = (("monitor", "step"), ("monitor", "tick"), ("monitor", "poll_clear"), ("monitor", "refresh_live"),
           ("uds_service", "handle_k"), ("supervision", "reset"), ("input_check", "reset"), ("model_fdi", "reset"),
           ("lda_detector", "init"), ("fault_estimator", "reset"),
           ("obd_service", "j1979_k"))  # fmt: skip  # the J1979 handler: also the entry of a J1979-only host


def core_modules() -> list:
    """The core modules the monitor step and the OBD dispatcher import (directly or not; fixed/ is not imported:
    the fixed-point models are a separate build with vectors of their own)."""
    import sys

    from idlemon.firmware.core import monitor, uds_service  # noqa: F401

    return sorted((m for n, m in list(sys.modules.items()) if n.startswith("idlemon.firmware.core.")
                   and not n.startswith("idlemon.firmware.core.fixed") and getattr(m, "__file__", None)),
                  key=lambda m: m.__name__)  # fmt: skip


def jitted_functions(path: str) -> list[tuple[str, int, int]]:
    """(name, first line, last line) of every numba-jitted function of a module file."""
    import ast

    tree = ast.parse(open(path).read())
    out = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and any("njit" in ast.unparse(d) for d in node.decorator_list):
            out.append((node.name, node.lineno, node.end_lineno))
    return out


def reached_functions(mods=None) -> set[tuple[str, str]]:
    """(module, function) of every function of the core that the run-time entries (ENTRIES) call, directly or
    through other core functions: calls by name within a module, by an imported name, or as module.function."""
    import ast

    mods = mods if mods is not None else core_modules()
    funcs, alias = {}, {}
    for m in mods:
        mn = m.__name__.rsplit(".", 1)[1]
        al = {}
        for node in ast.parse(open(m.__file__).read()).body:
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("idlemon.firmware.core"):
                sub = node.module[len("idlemon.firmware.core"):].lstrip(".")
                for a in node.names:
                    al[a.asname or a.name] = ("mod", a.name) if not sub else ("fn", sub.rsplit(".", 1)[-1], a.name)
            elif isinstance(node, ast.FunctionDef):
                funcs[(mn, node.name)] = node
        alias[mn] = al

    def callees(mn, node):
        for n in ast.walk(node):
            if not isinstance(n, ast.Call):
                continue
            f = n.func
            if isinstance(f, ast.Name):
                if (mn, f.id) in funcs:
                    yield (mn, f.id)
                elif alias[mn].get(f.id, ("",))[0] == "fn":
                    yield alias[mn][f.id][1:]
            elif isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
                a = alias[mn].get(f.value.id)
                if a and a[0] == "mod":
                    yield (a[1], f.attr)

    seen: set = set()
    todo = list(ENTRIES)
    while todo:
        k = todo.pop()
        if k in seen or k not in funcs:
            continue
        seen.add(k)
        todo += callees(k[0], funcs[k])
    return seen


def coverage_report(float_types=("f64", "blocks"), out=None, only: tuple[str, ...] | None = None) -> float:
    """Run the vector generators under coverage.py with NUMBA_DISABLE_JIT=1 (a subprocess that also checks that the
    plain-Python run writes the shipped files: ``float_types`` names the sets, f64 / f32 the monitor step's
    scenarios, blocks the per-block files of tools/commands/vectors.py) and print the branch coverage of the core's
    jitted functions that the run-time entries reach (``reached_functions``), per module, and every branch not
    taken. Returns the share of branches taken, %. ``only``: these scenarios alone (no comparison with the shipped
    files; the per-block set is then left out)."""
    import os
    import subprocess
    import sys
    import tempfile

    import coverage

    out = out or sys.stdout
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "cov.data")
        env = dict(os.environ, NUMBA_DISABLE_JIT="1")
        subprocess.run([sys.executable, "-m", "coverage", "run", "--branch", f"--data-file={data}", "-m",
                        "idlemon.tools.golden", *(t for t in float_types if not (only and t == "blocks")),
                        *([f"--only={','.join(only)}"] if only else [])],
                       check=True, env=env)  # fmt: skip
        cov = coverage.Coverage(data_file=data, branch=True)
        cov.load()
        total = taken = 0
        lines = []
        mods = core_modules()
        reached = reached_functions(mods)
        for mod in mods:
            path = mod.__file__
            mn = mod.__name__.rsplit(".", 1)[1]
            funcs = [f for f in jitted_functions(path) if (mn, f[0]) in reached]
            an = cov._analyze(path)
            stats = an.branch_stats()  # line -> (exits, exits taken)
            missing = an.missing_branch_arcs()
            n = k = 0
            miss = []
            for name, a, b in funcs:
                for ln, (ex, tk) in sorted(stats.items()):
                    if a <= ln <= b:
                        n += ex
                        k += tk
                        for dest in sorted(missing.get(ln, ())):
                            miss.append(f"    {name}: line {ln} -> {dest if dest > 0 else 'exit'}")
            if n:
                lines.append(f"{mn:<16} {k:>5} / {n:<5} {100.0 * k / n:6.1f} %")
                lines += miss
            total += n
            taken += k
        pct = 100.0 * taken / total if total else 0.0
        print(f"branch coverage of the core's jitted functions that the run-time entries reach, under the vector "
              f"run ({', '.join(float_types)}; NUMBA_DISABLE_JIT=1)", file=out)  # fmt: skip
        print("\n".join(lines), file=out)
        print(f"{'total':<16} {taken:>5} / {total:<5} {pct:6.1f} %", file=out)
        return pct


def block_vectors_same(shipped_dir) -> tuple[bool, list[str]]:
    """Write the per-block vector files (tools/commands/vectors.py ``generate(monitor=False)``) into a temporary
    folder and compare each with the shipped file of the same name byte for byte; returns (all the same, names)."""
    import tempfile
    from pathlib import Path

    from idlemon.tools.commands import vectors as cmd_vectors

    with tempfile.TemporaryDirectory() as tmp:
        files = [f for f in cmd_vectors.generate(Path(tmp), monitor=False) if f.name != "README.md"]
        differ = [f.name for f in files if not (Path(shipped_dir) / f.name).exists()
                  or (Path(shipped_dir) / f.name).read_bytes() != f.read_bytes()]  # fmt: skip
    return not differ, differ


if __name__ == "__main__":  # the coverage run's subprocess: generate the named sets (f64, f32, blocks), write nothing
    import sys
    from pathlib import Path

    only = tuple(a.split("=", 1)[1].split(",") for a in sys.argv[1:] if a.startswith("--only="))
    if "blocks" in sys.argv[1:]:
        same, differ = block_vectors_same(Path(__file__).resolve().parent.parent / "tests" / "vectors")
        print(f"the plain-Python run's per-block vectors are "
              f"{'the shipped ones' if same else 'NOT the shipped ones: ' + ', '.join(differ)}")  # fmt: skip
    for t in (a for a in sys.argv[1:] if not a.startswith("--") and a != "blocks"):
        text = generate({"f64": np.float64, "f32": np.float32}[t], only[0] if only else None)
        if only:
            continue
        shipped = Path(__file__).resolve().parent.parent / "tests" / "vectors" / f"monitor_{t}.txt.gz"
        same = shipped.exists() and read(shipped) == text
        print(f"the plain-Python run's {t} vectors are {'the shipped ones' if same else 'NOT the shipped ones'}")
