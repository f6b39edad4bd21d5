"""The monitor step's layouts: declared once, packed without overlap, printed in docs/porting.md."""

from pathlib import Path

from idlemon.firmware.core import dtc, lda_detector, model_fdi, monitor
from idlemon.firmware.core import supervision as SV


def test_regions_tile_the_arrays_in_declaration_order():
    for reg in (monitor.SI, monitor.SF, monitor.CI, monitor.CF):
        end = 0
        for _name, off, n, _doc in reg.regions:
            assert off == end and n > 0
            end += n
        assert end == reg.size


def test_the_views_are_the_blocks_arrays():
    from idlemon.firmware.host import lda_cal

    core = monitor.MonitorCore(lda_cal.load_array())
    assert core.sup.shape == (SV.NS,) and core.m_st.shape == (model_fdi.NF,) and core.l_si.shape == (lda_detector.NI,)
    assert core.dtc.d.shape == (dtc.N_DTC, dtc.D_N) and core.dtc.d.base is not None
    core.dtc.d[1, dtc.D_STATUS] = 0x2F  # a view: the packed array sees it
    assert core.si[monitor.SI_DTC_D + dtc.D_N + dtc.D_STATUS] == 0x2F
    core.sup[SV.S_N_RX] = 7
    assert core.si[monitor.SI_SUP + SV.S_N_RX] == 7


def test_porting_doc_prints_the_monitor_layouts():
    doc = (Path(__file__).parents[2] / "docs" / "porting.md").read_text()
    assert monitor.layouts_markdown() in doc


def test_the_counted_views_are_the_same_views():
    """monitor.views (for counted batch drivers) is monitor._views (the step's own) compiled from the one body with
    the other options, as a function of its own: its own numba cache entry, the same views."""
    counted, uncounted = monitor.views, monitor._views
    body = monitor._block_views.__code__.co_code
    assert counted.py_func.__code__.co_code == uncounted.py_func.__code__.co_code == body
    assert counted.targetoptions.get("_nrt", True) and uncounted.targetoptions["_nrt"] is False
    assert {counted.py_func.__qualname__, uncounted.py_func.__qualname__} == {"views", "_views"}
    assert counted._cache._impl.filename_base != uncounted._cache._impl.filename_base  # two cache entries
    from idlemon.firmware.host import lda_cal

    core = monitor.MonitorCore(lda_cal.load_array())
    args = (core.si, core.sf, core.ci, core.cf)
    v, p = counted(*args), monitor._block_views(*args)  # (the uncounted views are for jitted callers only)
    assert len(v) == len(p) == monitor.V_ELRN + 1  # the last views: the fault estimator's
    for a, b in zip(v, p, strict=True):
        assert a.ctypes.data == b.ctypes.data and a.shape == b.shape
    assert v[monitor.V_SUP].ctypes.data == core.sup.ctypes.data and v[monitor.V_D].shape == (dtc.N_DTC, dtc.D_N)
    assert v[monitor.V_LCAL].ctypes.data == core.l_cal.ctypes.data


def test_the_live_arrays_and_the_live_adapter_agree():
    """What the OBD handler's kernels read (the step's live arrays) is what a Live copied in gives them."""
    from idlemon.firmware.core import frames as F
    from idlemon.firmware.core import obd_service
    from idlemon.firmware.host import lda_cal

    core = monitor.MonitorCore(lda_cal.load_array())
    core.step(F.STATUS_ID, F.pack_status(0, True, True, False, 1, 85.0, 0.0)[0], 0)
    for k in range(40):
        core.step(F.SENSOR_ID, F.pack_sensors(k, 22.46, 800.25 + k, 4.935)[0], 5 * k)
    core.step(F.SENSOR_ID, b"\x00" * 5, 200)
    lf, li = obd_service.live_arrays(core.live_values())
    assert monitor.np.array_equal(lf, core.lf, equal_nan=True) and monitor.np.array_equal(li, core.li)
    assert core.live_values().rpm == 800.25 + 39 and core.live_values().frames_rejected == 1
    core.on_time(5000)  # silence: the sensor values are no longer available
    assert monitor.np.isnan(core.lf[monitor.live.L_RPM]) and core.live.rpm == 800.25 + 39
