"""docs/porting.md prints the OBD handler's declared layouts (live values, calibration) as the code declares them."""

from pathlib import Path

from idlemon.firmware.core import live, obd_service


def test_porting_doc_prints_the_handlers_layouts():
    doc = (Path(__file__).parents[2] / "docs" / "porting.md").read_text()
    for lay in (live.LIVE_F, live.LIVE_I, obd_service.CAL_I):
        assert lay.markdown() in doc, lay.title
    for name, (off, n) in obd_service.CAL_B.items():
        assert f"| {off} | `{name}` | {n} |" in doc, name
    assert f"`obd_service.CAL_I`, {obd_service.NCI} entries, {obd_service.CAL_I.size_bytes()} bytes" in doc
