"""Mode 06 agrees with the DTC status: every test, read as a scan tool reads it (J1979: failed = value outside
[min, max]), fails exactly when its DTC has testFailed set, through whole faulty operation cycles of the monitor."""

import struct

import pytest
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core import frames as F
from idlemon.firmware.core.monitor import SRC_EST, MonitorCore
from idlemon.firmware.host import lda_cal
from idlemon.simbench import robustness as R


def decode_06(answer: bytes) -> dict[tuple[int, int], bool | None]:
    """(MID, TID) -> failed by J1979's rule, None = not completed (all zeros), from a raw 46 answer."""
    assert answer[0] == 0x46 and (len(answer) - 1) % 9 == 0
    out = {}
    for off in range(1, len(answer), 9):
        mid, tid, uasid, value, vmin, vmax = struct.unpack_from(">BBBHHH", answer, off)
        signed = dtc.UASID[uasid][0]
        v, lo, hi = ((x - 0x10000 if signed and x >= 0x8000 else x) for x in (value, vmin, vmax))
        out[(mid, tid)] = None if value == vmin == vmax == 0 else not lo <= v <= hi
    return out


def verdicts(st, deciding_only: bool = True) -> dict[int, bool | None]:
    """DTC entry -> the verdict of the test that decides it (deciding_only), else test index -> verdict of every
    test (its entry: dtc.MONITOR_TESTS), from the mode 06 answers."""
    got = {}
    for j, (_name, entry, _doc) in enumerate(dtc.MONITOR_TESTS):
        if deciding_only and j >= dtc.N_DECIDING:
            continue
        mid, tid = int(st.cal.mon[j, dtc.MC_MID]), int(st.cal.mon[j, dtc.MC_TID])
        got[entry if deciding_only else j] = decode_06(obd_service.handle(bytes((0x06, mid)), False, st))[(mid, tid)]
    return got


def disagreements(st, strict: bool, strict_all: bool = False) -> list[str]:
    """Where a test contradicts its DTC. strict: a deciding test completed since the clear must show its result
    too (strict_all: every test, the estimator's magnitudes with them)."""
    out = []
    for j, failed in verdicts(st, deciding_only=False).items():
        idx = dtc.MONITOR_TESTS[j][1]
        tf = bool(st.status(idx) & dtc.TF)
        completed = not st.status(idx) & dtc.TNCSLC
        name = f"{dtc.dtc_to_str(st.code(idx))} ({dtc.MONITOR_TESTS[j][0]})"
        if failed is None:
            if strict and completed and (strict_all or j < dtc.N_DECIDING):
                out.append(f"{name} status {st.status(idx):02X}: test shown not completed")
        elif failed != tf:
            out.append(f"{name} status {st.status(idx):02X}: mode 06 says failed={failed}")
    return out


def cycle(seed: int, cycle_id: int, gap=None) -> list[R.Frame]:
    """One faulty cycle (valve fault from 3 s, MAP sensor bias from 5 s); gap = (from, to) ms without sensor frames."""
    r = R.row(seed=seed, duration=7.0, cold=0.0, valve_at=3.0, pressure_at=5.0)
    out = []
    for t, fid, data in R.stream(r, first_cycle=cycle_id):
        if gap and fid == F.SENSOR_ID and gap[0] <= t < gap[1]:
            continue
        out.append(R.Frame(t, fid, data))
    return out


@pytest.mark.parametrize("source", ["model", "estimator"])
def test_monitor_mode06_agrees_with_every_dtc_through_two_faulty_cycles(source):
    """The default sources, and the fault estimator enabled as the source of both: then its magnitude tests
    (E1/84, E1/85, E2/81) must agree too and show their results."""
    core = MonitorCore(lda_cal.load_array())
    est = source == "estimator"
    if est:
        core.estimator_enabled = True
        core.src_valve = core.src_pressure = SRC_EST
    runner = R.CoreRunner(core)
    seen_failed, seen_passed, checks = set(), set(), 0
    base = 0
    confirmed = []
    for cycle_id, gap in ((1, None), (2, None), (3, (1500, 4500))):  # cycle 3: 3 s without sensor frames: U0100
        frames_ = cycle(0, cycle_id, gap)
        prev = None
        for k, fr in enumerate(frames_):
            fr = R.Frame(fr.t_ms + base, fr.fid, fr.data)
            if prev is not None and fr.t_ms - prev > 50:
                for t in range(prev + 50, fr.t_ms, 50):
                    runner.tick(t)
                    assert not disagreements(core.dtc, strict=True, strict_all=est), t
            prev = fr.t_ms
            runner.feed(fr)
            if k % 7 == 0:
                checks += 1
                assert not disagreements(core.dtc, strict=True, strict_all=est), (cycle_id, fr.t_ms)
                for idx, failed in verdicts(core.dtc).items():
                    if failed is not None:
                        (seen_failed if failed else seen_passed).add(idx)
        base = prev + 1000
        confirmed.append(dtc.codes_with(core.dtc, dtc.CONFIRMED))
    st = core.dtc
    assert confirmed[1] == [0x0507, 0x0106] and st.status(dtc.LOST_COMM) & dtc.PENDING
    assert seen_failed == {dtc.VALVE, dtc.PRESSURE, dtc.LOST_COMM}  # every test was seen failing ...
    assert seen_passed == {dtc.VALVE, dtc.PRESSURE, dtc.LOST_COMM, dtc.VALVE_LOW}  # ... and passing (P0506 too)
    assert core.mode06_refused == 0 and checks > 500
    shown = {j: v for j, v in verdicts(st, deciding_only=False).items() if j >= dtc.N_DECIDING}
    assert set(shown.values()) == ({False, True} if est else {None}), shown  # the magnitudes: only when enabled
    assert obd_service.handle(b"\x04", False, st) == b"\x44"
    assert set(verdicts(st).values()) == {None}  # cleared: every test "not completed"
    assert not disagreements(st, strict=True)


def test_scalings_fit_the_values():
    """The decision statistics are encoded as statistic / threshold (0.01 per bit, limit 1.00): a threshold of
    743.2 or 1018.9 no longer meets UASID 03's 0 .. 655.35, and the CUSUM clamp (2 h) reads 2.00, not FF FF."""
    st = dtc.init(dtc.make_cal())
    dtc.operation_cycle_start(st)
    dtc.report(st, dtc.VALVE, True, 0)
    assert dtc.set_monitor_result(st, 0xE1, 0x80, 1486.4 / 743.2, 0.0, 1.0) == dtc.MON_OK
    assert obd_service.handle(b"\x06\xe1", False, st).hex(" ").upper() == (
        "46 E1 80 03 00 C8 00 00 00 64 E1 81 03 00 00 00 00 00 00"  # P0506 not completed
        " E1 84 AF 00 00 00 00 00 00 E1 85 AF 00 00 00 00 00 00")  # the estimator's magnitudes: not completed


def test_random_memories_never_contradict_mode06():
    """Memories after random histories of reports, cycles and mode 06 results (the OBD fuzzing's): a test is
    either not completed or agrees with its DTC's testFailed bit."""
    for seed in range(300):
        st = R.random_dtc_state(seed)
        assert not disagreements(st, strict=False), seed
