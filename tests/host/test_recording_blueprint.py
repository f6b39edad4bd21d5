"""The recording's blueprint, read back from the .rrd file: every plot shows the whole run, one quantity per y
axis with its unit in the title, distinct colours within a plot, thresholds drawn apart, decisions as lanes, and the
time selection on the DTC events. Screenshot: the rerun viewer draws the recording headless."""

from __future__ import annotations

import re

import numpy as np
import pytest
from idlemon.firmware.host import recording as R
from idlemon.firmware.host.monitor_ecu import CHANNELS
from rerun.chunk import RrdReader

UNIT = re.compile(r"_(kpa|rpm|pct|nm)$")


def _synthetic(path, n=600):
    """A short recording of every channel: sines, and the 0/1 channels stepping up half way."""
    rec = R.RerunLog(list(CHANNELS), path=path, batch=250)
    for k in range(n):
        row = rec.row()
        row[:] = np.sin(0.01 * k + np.arange(len(CHANNELS)))
        for c in CHANNELS:
            if c.startswith(("decisions/", "dtc/", "truth/valve", "truth/pressure")):
                row[rec.index[c]] = float(k >= n // 2)
        rec.commit(0.005 * k)
    rec.event(1.5, "dtc", "P0507: pending (status 0x27)", "INFO")
    rec.event(2.5, "dtc", "P0507: confirmed, MIL on (status 0xAF)", "WARN")
    rec.close()
    return rec


def _blueprints(path) -> list[dict[str, dict]]:
    """Every blueprint in the file (the default one written first, the one sent at close with the time
    selection): [{entity path: {component: value}}], each value the component's list of instances."""
    reader = RrdReader(str(path))
    out = []
    for store in reader.blueprints():
        bp: dict[str, dict] = {}
        for chunk in reader.stream(store=store):
            rb = chunk.to_record_batch()
            if rb.num_rows == 0:
                continue
            d = bp.setdefault(chunk.entity_path, {})
            for name in rb.schema.names:
                if ":" in name:
                    d[name] = rb.column(name).to_pylist()[-1]
        out.append(bp)
    return out


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    path = tmp_path_factory.mktemp("bp") / "synthetic.rrd"
    _synthetic(path)
    return path


@pytest.fixture(scope="module")
def blueprints(rrd):
    bps = _blueprints(rrd)
    assert len(bps) == 2  # the default one, and the one sent at close with the time selection
    return bps


def _final(bps):
    (bp,) = [b for b in bps if "TimePanelBlueprint:time_selection" in b.get("/time_panel", {})]
    return bp


def _views(bp, kind):
    return {p: d for p, d in bp.items() if re.fullmatch(r"/view/[0-9a-f-]+", p)
            and d.get("ViewBlueprint:class_identifier") == [kind]}  # fmt: skip


@pytest.mark.parametrize("which", [0, 1])
def test_every_plot_shows_the_whole_run_with_one_quantity_and_distinct_colours(blueprints, which):
    bp = blueprints[which]
    views = _views(bp, "TimeSeries")
    assert len(views) == len(R.PLOTS) + len(R.LANE_GROUPS)  # the plots and the decision lanes
    for vp, v in views.items():
        title = v["ViewBlueprint:display_name"][0]
        # the whole run on both bounds, whatever the cursor: queried and shown
        assert bp[f"{vp}/VisibleTimeRanges"]["VisibleTimeRanges:ranges"] == [
            {"timeline": R.TIMELINE, "range": {"start": None, "end": None}}], title
        assert bp[f"{vp}/TimeAxis"]["TimeAxis:view_range"] == [{"start": None, "end": None}], title
        contents = bp[f"{vp}/ViewContents"]["ViewContents:query"]
        assert contents and all(not c.endswith("**") for c in contents), title
        # one physical quantity per y axis: one unit among the channels' names, and the unit in the title
        units = {m.group(1) for c in contents if (m := UNIT.search(c))}
        assert len(units) <= 1, (title, units)
        assert re.search(r"\[[^\]]+\]$", title) or title.startswith("decisions"), title
        styles = {c: bp[p] for c in contents for p in bp
                  if p.startswith(f"{vp}/ViewContents/overrides{c}/visualizers/") and "SeriesLines:colors" in bp[p]}
        assert set(styles) == set(contents), title  # every series has an explicit style
        rgb = [s["SeriesLines:colors"][0] >> 8 for s in styles.values()]
        thresholds = [c for c in contents if "/h_" in c]
        series = [c for c in contents if c not in thresholds]
        assert len(set(rgb)) == len(rgb), (title, [hex(x) for x in rgb])
        for h in thresholds:  # a threshold is wider than every statistic beside it
            assert all(styles[h]["SeriesLines:widths"][0] > styles[c]["SeriesLines:widths"][0] for c in series)
        assert len({s["SeriesLines:names"][0] for s in styles.values()}) == len(styles), title
        assert bp[f"{vp}/PlotLegend"]["PlotLegend:corner"] is not None, title


def test_every_channel_is_shown(blueprints):
    bp = _final(blueprints)
    shown = {c.lstrip("/") for vp in _views(bp, "TimeSeries") for c in bp[f"{vp}/ViewContents"]["ViewContents:query"]}
    lanes = {R.lane_path(i, ln.channel): ln.channel for i, ln in enumerate(R.LANES)}
    unshown = [c for c in CHANNELS if c not in shown and c not in {lanes[p] for p in shown if p in lanes}]
    assert unshown == []


def test_decisions_are_lanes_that_step_where_the_decision_changes(rrd, blueprints):
    bp = _final(blueprints)
    views = {v["ViewBlueprint:display_name"][0]: p for p, v in _views(bp, "TimeSeries").items()}
    lane_views = [p for t, p in views.items() if t.startswith("decisions")]
    assert len(lane_views) == len(R.LANE_GROUPS)
    data = R.read_scalars(rrd)
    placed = []
    for vp in lane_views:
        contents = [c.lstrip("/") for c in bp[f"{vp}/ViewContents"]["ViewContents:query"]]
        ((lo, hi),) = bp[f"{vp}/ScalarAxis"]["ScalarAxis:range"]
        levels = []
        for i, ln in enumerate(R.LANES):
            if R.lane_path(i, ln.channel) not in contents:
                continue
            placed.append(i)
            t, v = data[R.lane_path(i, ln.channel)]
            # each lane in its own band, logged at the start, where it changes and at the end
            assert np.allclose(v, [ln.level, ln.level + R.LANE_HEIGHT, ln.level + R.LANE_HEIGHT]), (ln, v)
            assert np.allclose(t, [0.0, 1.5, 0.005 * 599]), (ln, t)
            assert lo <= ln.level and ln.level + R.LANE_HEIGHT <= hi
            levels.append(ln.level)
        assert sorted(levels) == list(range(len(contents)))  # one band per lane, no two on one level
    assert sorted(placed) == list(range(len(R.LANES)))  # every lane in one plot
    assert all(c not in data for c in R.LANE_ONLY)  # the DTC states are written as lanes only


def test_time_panel_selects_the_dtc_events_and_the_log_shows_level_and_body(blueprints):
    bp = _final(blueprints)
    tp = bp["/time_panel"]
    (sel,) = tp["TimePanelBlueprint:time_selection"]
    assert sel["min"] <= 1.5e9 and sel["max"] >= 2.5e9 and sel["max"] - sel["min"] <= 10e9
    assert tp["TimePanelBlueprint:timeline"] == [R.TIMELINE]
    (vp,) = _views(bp, "TextLog")
    cols = bp[f"{vp}/TextLogColumns"]["TextLogColumns:text_log_columns"]
    assert {c["kind"]: c["visible"] for c in cols} == {1: False, 2: True, 3: True}  # path hidden; level, body


def test_screenshot_of_the_recording(rrd, tmp_path):
    why = R.screenshot_tools()
    if why is not None:
        pytest.skip(f"no headless viewer here: missing {why}")
    png = R.screenshot(rrd, tmp_path / "shot.png", size="1000x640", timeout_s=240)
    from PIL import Image

    with Image.open(png) as im:
        assert im.size[0] >= 1000 and im.size[1] >= 640
        px = np.asarray(im.convert("RGB"), dtype=float)
    assert px.std() > 10  # the viewer drew plots, not a blank window
