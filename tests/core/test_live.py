"""The live-value arrays: the interface between the monitor step and the OBD handler."""

import math

import numpy as np
from idlemon.firmware.core import live, obd_service


def test_supervision_counters_in_the_did_order():
    names = [e.name for e in live.LIVE_I.entries[live.I_SUP0 : live.I_SUP0 + len(obd_service.SUPERVISION_FIELDS)]]
    assert names == ["sup_" + n for n in obd_service.SUPERVISION_FIELDS]


def test_fresh_arrays_have_nothing_available():
    lf, li = live.make(np.float32)
    assert lf.dtype == np.float32 and li.dtype == np.int32
    assert math.isnan(lf[live.L_MAP_KPA]) and math.isnan(lf[live.L_RPM]) and lf[live.L_SPEED_KPH] == 0.0
    assert not li.any() and li.size == live.NLI
