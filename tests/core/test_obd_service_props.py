"""Property tests of the service handler: any request, any memory state -> a well-formed answer or silence."""

from hypothesis import given, settings
from hypothesis import strategies as hst
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.core.calibration import TABLE

CAL = dtc.make_cal(TABLE)
OBD_CAL = obd_service.make_cal(TABLE)
floats = hst.floats(allow_nan=True, allow_infinity=False, width=32)


def state_from(ops):
    st = dtc.init(CAL)
    for t, (kind, idx, flag) in enumerate(ops):
        if kind == 0:
            dtc.report(st, idx, flag, 1000 * t, 22.0, 800.0, 0.0, 4.9, 80.0)
        elif kind == 1:
            dtc.operation_cycle_end(st, flag)
        else:
            dtc.operation_cycle_start(st)
    return st


ops = hst.lists(hst.tuples(hst.integers(0, 2), hst.integers(0, 2), hst.booleans()), max_size=30)
requests = hst.one_of(
    hst.binary(max_size=12),
    hst.tuples(hst.sampled_from([1, 2, 3, 4, 6, 7, 9, 10, 0x22]), hst.binary(max_size=8)).map(
        lambda t: bytes([t[0]]) + t[1]
    ),
)


@settings(max_examples=400, deadline=None)
@given(requests, hst.booleans(), ops, floats, floats, floats)
def test_answers_are_well_formed(req, functional, history, map_kpa, rpm, coolant):
    st = state_from(history)
    before = dtc.to_image(st)
    live = obd_service.Live(map_kpa=map_kpa, rpm=rpm, coolant_c=coolant, iac_pct=map_kpa)
    ans = obd_service.handle(req, functional, st, live, OBD_CAL)
    if ans is None:
        return
    assert isinstance(ans, bytes) and 1 <= len(ans) <= 4095
    if ans[0] == 0x7F:
        assert len(ans) == 3 and ans[1] == req[0]
        assert not functional or ans[2] in ((0x13, 0x14, 0x22) if req[0] == 0x22 else (0x22,))
        assert ans[2] in ((0x11, 0x13, 0x14, 0x22, 0x31) if req[0] not in obd_service.SERVICES or req[0] == 0x22
                          else obd_service.NRCS_15031)  # services 01-0A: ISO 15031-5's codes only
        assert dtc.to_image(st) == before  # a refused request changes nothing
    else:
        assert ans[0] == req[0] + 0x40
    if req[0] in (3, 7, 10) and ans[0] != 0x7F:
        assert len(ans) == 2 + 2 * ans[1]  # count byte, then two bytes per DTC: always even
    if req[0] != 4:
        assert dtc.to_image(st) == before  # only service 04 writes


@settings(max_examples=100, deadline=None)
@given(hst.lists(hst.sampled_from(obd_service.PIDS_01), min_size=1, max_size=6))
def test_service_01_answers_every_supported_pid_in_order(pids):
    st = dtc.init(CAL)
    live = obd_service.Live(map_kpa=22.0, rpm=800.0, coolant_c=80.0, iac_pct=4.9)
    ans = obd_service.handle(bytes([1] + pids), True, st, live, OBD_CAL)
    lengths = {0x00: 4, 0x20: 4, 0x40: 4, 0x01: 4, 0x41: 4, 0x0C: 2}
    pos, seen = 1, []
    while pos < len(ans):
        seen.append(ans[pos])
        pos += 1 + lengths.get(ans[pos], 1)
    assert seen == pids and pos == len(ans)
