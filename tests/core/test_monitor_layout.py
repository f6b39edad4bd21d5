"""The monitor step's layouts: declared once, packed without overlap, printed in docs/porting.md."""

from pathlib import Path

from idlemon.firmware.core import dtc, lda_detector, model_fdi, monitor
from idlemon.firmware.core import supervision as SV


def test_regions_tile_the_arrays_in_declaration_order():
    for reg in (monitor.SI, monitor.SF, monitor.CI, monitor.CF, monitor.CD):
        end = 0
        for _name, off, n, _doc in reg.regions:
            assert off == end and n > 0
            end += n
        assert end == reg.size


def test_the_views_are_the_blocks_arrays():
    core = monitor.MonitorCore(monitor.np.zeros(lda_detector.NCAL))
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
    """monitor.views (for counted batch drivers) returns what monitor._views (the step's own) does."""
    import inspect

    def body(f):
        src = inspect.getsource(f.py_func)
        return src[src.index("return ("):]

    assert body(monitor.views) == body(monitor._views)
    core = monitor.MonitorCore(monitor.np.zeros(lda_detector.NCAL))
    v = monitor.views(core.si, core.sf, core.ci, core.cf, core.cd)
    assert v[monitor.V_SUP].ctypes.data == core.sup.ctypes.data and v[monitor.V_D].shape == (dtc.N_DTC, dtc.D_N)
    assert v[monitor.V_LCAL].ctypes.data == core.l_cal.ctypes.data
