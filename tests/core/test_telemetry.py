"""Each block's telemetry writes exactly its TELEMETRY values, at the offset given, from its own state."""

import numpy as np
from idlemon.firmware.core import cusum, lda_detector, model_fdi
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host import lda_cal


def _window(n, i0=3):
    return np.full(i0 + n + 2, np.nan), i0


def test_model_fdi_telemetry_is_its_state_and_thresholds():
    cal = model_fdi.make_cal()
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state()
    model_fdi.reset(st, ist)
    for k in range(50):
        model_fdi.step(st, ist, cal, cal_i, 22.46 + 0.01 * k, 800.0, 4.935, k)
    out, i0 = _window(len(model_fdi.TELEMETRY))
    model_fdi.telemetry(out, i0, st, cal)
    got = dict(zip(model_fdi.TELEMETRY, out[i0:i0 + len(model_fdi.TELEMETRY)], strict=True))
    assert got["pm_hat_kpa"] == st[model_fdi.F_PMHAT] and got["r_n_rpm"] == st[model_fdi.F_RN]
    assert got["cusum_valve"] == st[model_fdi.F_CV] and got["h_pressure"] == cal[model_fdi.K_CP + cusum.C_H]
    assert np.isnan(out[:i0]).all() and np.isnan(out[i0 + len(model_fdi.TELEMETRY):]).all()
    assert np.isfinite(out[i0:i0 + len(model_fdi.TELEMETRY)]).all()


def test_lda_and_supervision_telemetry_fill_their_window_only():
    c = lda_cal.load_array()
    sf, si = lda_detector.new_state()
    lda_detector.init(sf, si, c, lda_detector.make_cal_i())
    out, i0 = _window(len(lda_detector.TELEMETRY))
    lda_detector.telemetry(out, i0, sf, c)
    assert out[i0 + 3] == c[lda_detector.K_HV] and out[i0 + 6] == c[lda_detector.K_H2]
    assert np.isnan(out[:i0]).all() and np.isnan(out[i0 + len(lda_detector.TELEMETRY):]).all()
    dec, j0 = _window(len(lda_detector.DECISIONS))
    lda_detector.decisions(dec, j0, si)
    assert list(dec[j0:j0 + 2]) == [0.0, 0.0] and lda_detector.alarmed(si) == (False, False)

    sup = SV.init()
    sup[SV.S_N_RX], sup[SV.S_N_USED], sup[SV.S_N_CRC], sup[SV.S_N_RANGE] = 10, 7, 2, 1
    out, i0 = _window(len(SV.TELEMETRY))
    SV.telemetry(out, i0, sup)
    got = dict(zip(SV.TELEMETRY, out[i0:i0 + len(SV.TELEMETRY)], strict=True))
    assert (got["rx"], got["used"], got["rejected"]) == (10, 7, 3)
    assert SV.received(sup) == 10 and not SV.started(sup)
