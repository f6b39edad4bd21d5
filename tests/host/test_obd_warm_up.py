"""The OBD server's warm-up: one request of every kind, answered positively on a scratch memory, so a fresh
install compiles the service handler before a scan tool's first request (not during it, past its timeout)."""

from __future__ import annotations

from idlemon.firmware.core import dtc, obd_service, uds_service
from idlemon.firmware.host import obd_isotp


def test_every_warm_up_request_gets_a_positive_answer():
    cal, ucal = obd_service.make_cal(), uds_service.make_cal()
    st = dtc.init(dtc.make_cal())
    for cycle in (1, 2):
        dtc.operation_cycle_start(st, cycle)
        dtc.report(st, 0, True, cycle * 1000, 22.5, 800.0, 0.0, 5.0, 80.0)
        dtc.operation_cycle_end(st, True)
    assert dtc.mil_on(st)  # the scratch memory has a confirmed DTC, so the freeze-frame and DTC paths run
    live = obd_service.Live(22.5, 800.0, 0.0, 80.0, 5.0, True)
    for req in obd_isotp.WARM_UP_REQUESTS:
        ans = uds_service.handle(req, False, st, live, cal, ucal)
        assert ans is not None and ans[0] == req[0] + 0x40, (req.hex(" "), ans)


def test_warm_up_leaves_no_trace():
    before = dtc.to_image(dtc.init(dtc.make_cal()))
    obd_isotp.warm_up(obd_service.make_cal(), uds_service.make_cal())
    assert dtc.to_image(dtc.init(dtc.make_cal())) == before
