"""Host layer: the monitor's rerun recording, logged in column batches, and the blueprint a person reads it with.

Per frame the host appends one row of numbers (measured signals, ground truth, observer estimates, residuals,
CUSUM statistics and thresholds, LDA projection, decisions, DTC states, supervision counters) into a preallocated
buffer; every `batch` rows one `send_columns` per channel writes them (about 0.2 us per value, against 50-80 us for
one `rr.log` per scalar). The 0/1 decision channels are also written as *lanes* (``lanes/NN_<channel>``): one level
per decision, logged only where it changes and drawn as steps, so one plot per chain shows which detector, DTC state
or the MIL changed when (the DTC states, `LANE_ONLY`, are written as lanes only). Rare events (DTC status changes,
alarms, cycles, gaps) are `TextLog` entries at their time, with levels that mean something: a confirmed DTC or the
MIL on is WARN, a pending DTC or an alarm INFO, a gap DEBUG.

All on the timeline ``sim_time`` (seconds of simulated engine time). The blueprint is data: `PLOTS` (one plot
per physical quantity, each series with its name and colour, thresholds drawn wide and pale beside their
statistic), `LANE_SPEC` (the decisions, in plots by chain, top to bottom) and `LAYOUT_LEFT` / `LAYOUT_TABS` (which
plots go where). A new channel is one line in `PLOTS` or `LANE_SPEC`. Every plot shows the whole recorded run
whatever the time cursor; at close the blueprint is sent again with the time panel's selection on the stretch from
the first DTC event to the last warning. `screenshot` has the rerun viewer draw a recording into a PNG.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from idlemon.firmware.core import dtc

TIMELINE = "sim_time"

# colours (0xRRGGBB), chosen to differ in hue and lightness on the viewer's dark background
BLUE, ORANGE, GREEN, RED, PURPLE, BROWN = 0x4C9BE8, 0xF28E2B, 0x59C95A, 0xE8474C, 0xB07AE0, 0xB8875F
PINK, YELLOW, CYAN, OLIVE, SALMON, TEAL = 0xF07DC6, 0xEDD54A, 0x3FD2E0, 0xA6B83A, 0xF7A58F, 0x2FA58C
WHITE, LIME, VIOLET, GOLD, SKY, ROSE = 0xF2F2F2, 0xB6F25C, 0x8C6BE8, 0xD9A21B, 0x9CC9F5, 0xD9637E
THRESHOLD = 0xD0D0D0  # thresholds: one neutral colour, drawn wide and half-transparent
THRESHOLD_WIDTH, SERIES_WIDTH = 3.5, 1.25


@dataclass(frozen=True)
class Series:
    path: str  # entity path (a recording channel)
    name: str  # legend name
    color: int  # 0xRRGGBB
    threshold: bool = False  # drawn as a threshold (wide, pale) beside its statistic

    def style(self) -> rr.SeriesLines:
        return rr.SeriesLines(colors=[rgba(self.color, 0x99 if self.threshold else 0xFF)], names=[self.name],
                              widths=[THRESHOLD_WIDTH if self.threshold else SERIES_WIDTH])  # fmt: skip


@dataclass(frozen=True)
class Plot:
    title: str  # the quantity and its unit: one physical quantity per plot (one y axis)
    unit: str
    series: tuple[Series, ...]
    legend: str = "LeftTop"  # the corner of the legend (where the data leave room)


def _s(path, name, color):
    return Series(path, name, color)


def _h(path, name):
    return Series(path, name, THRESHOLD, threshold=True)


# One line per series. The figure each plot follows is in its title.
PLOTS = {
    "y1": Plot("Fig. 3 · manifold pressure y1 [kPa]", "kPa", (_s("signals/y1_kpa", "y1 measured MAP", BLUE),)),
    "theta": Plot("Fig. 3 · IAC command θ_cmd [%]", "%", (_s("signals/theta_cmd_pct", "θ_cmd", ORANGE),)),
    "y2": Plot("Fig. 3 · engine speed y2 [rpm]", "rpm", (_s("signals/y2_rpm", "y2 measured speed", GREEN),)),
    "tfd": Plot("Fig. 8 · T_fri+dist: UIO estimate vs truth [Nm]", "Nm", (
        _s("model/tfd_hat_nm", "UIO estimate", BLUE), _s("truth/tfd_nm", "true T_fri+dist", RED),
        _s("truth/load_nm", "true accessory load", YELLOW))),
    "smo_p": Plot("Fig. 9 · manifold pressure: SMO estimate vs measured [kPa]", "kPa", (
        _s("signals/y1_kpa", "y1 measured", SKY), _s("model/pm_hat_kpa", "SMO Pm_hat", ORANGE))),
    "smo_n": Plot("Fig. 9 · speed: SMO estimate vs measured [rpm]", "rpm", (
        _s("signals/y2_rpm", "y2 measured", LIME), _s("model/n_hat_rpm", "SMO N_hat", PURPLE))),
    "r_kpa": Plot("Fig. 10 · pressure residuals [kPa]", "kPa", (
        _s("model/r_p_kpa", "r_p", BLUE), _s("model/r_pb_kpa", "r_pb (bias-removed, feeds the CUSUM)", ORANGE))),
    "r_rpm": Plot("Fig. 10 · speed residuals [rpm]", "rpm", (
        _s("model/r_n_rpm", "r_N", GREEN), _s("model/r_v_rpm", "r_v (baseline-removed, feeds the CUSUM)", PINK))),
    "cusum_v": Plot("model-based CUSUM, valve test [log-likelihood ratio]", "1", (
        _s("model/cusum_valve", "valve CUSUM, more air (P0507)", PURPLE),
        _s("model/cusum_valve_low", "valve CUSUM, less air (P0506)", GOLD), _h("model/h_valve", "threshold h_valve"))),
    "cusum_p": Plot("model-based CUSUM, pressure test [log-likelihood ratio]", "1", (
        _s("model/cusum_pressure", "pressure CUSUM", CYAN), _h("model/h_pressure", "threshold h_pressure"))),
    "lda_z": Plot("data-driven · LDA projection of the frame means [1]", "1", (
        _s("lda/projection", "z1", BLUE), _s("lda/projection_2", "z2", ORANGE))),
    "lda_c1": Plot("data-driven · stage-1 CUSUM: fault or not [log-likelihood ratio]", "1", (
        _s("lda/cusum_fault", "fault CUSUM", GREEN), _h("lda/h_valve", "threshold h_valve"))),
    "lda_c2": Plot("data-driven · stage-2 CUSUMs: which fault [log-likelihood ratio]", "1", (
        _s("lda/cusum_isolate_valve", "valve CUSUM", PURPLE), _s("lda/cusum_isolate_pressure", "pressure CUSUM", CYAN),
        _h("lda/h_isolate", "threshold h_isolate"))),
    "est_v": Plot("fault estimator · valve bias: estimate vs true size [% opening]", "%", (
        _s("estimator/fv_hat_pct", "valve bias estimate f_v_hat", PURPLE),
        _s("truth/valve_bias_pct", "true valve bias", RED))),
    "est_p": Plot("fault estimator · MAP sensor bias: estimate vs true size [kPa]", "kPa", (
        _s("estimator/fp_hat_kpa", "MAP bias estimate f_p_hat", CYAN),
        _s("truth/map_bias_kpa", "true MAP bias", RED), _s("estimator/glr_step_kpa", "step GLR estimate", SKY),
        _s("estimator/innovation_kpa", "innovation e (MAP - bias - model)", GREEN))),
    "est_cv": Plot("fault estimator · valve CUSUM on the valve estimate [log-likelihood ratio]", "1", (
        _s("estimator/cusum_valve", "valve CUSUM (the larger side)", PURPLE),
        _h("estimator/h_valve", "threshold h_valve"))),
    "est_cp": Plot("fault estimator · MAP CUSUM on the MAP estimate [log-likelihood ratio]", "1", (
        _s("estimator/cusum_pressure", "MAP CUSUM (the larger side)", CYAN),
        _h("estimator/h_pressure", "threshold h_pressure"))),
    "est_t": Plot("fault estimator · load/friction torque estimate vs truth [Nm]", "Nm", (
        _s("estimator/t_hat_nm", "torque estimate (low-passed)", ORANGE), _s("truth/tfd_nm", "true T_fri+dist", RED))),
    "frames": Plot("frames received and used [frames]", "frames", (
        _s("supervision/rx", "received", BLUE), _s("supervision/used", "used", GREEN))),
    "faults": Plot("frame faults and gaps [count]", "count", (
        _s("supervision/rejected", "rejected", RED), _s("supervision/lost_frames", "lost", ORANGE),
        _s("supervision/late", "late", YELLOW), _s("supervision/timeouts", "timeouts", PURPLE),
        _s("supervision/resyncs", "re-synchronisations", CYAN))),
}  # fmt: skip


def _dtc_names() -> list[tuple[str, str]]:
    """(entry name, code text) of each DTC entry, from the calibration table."""
    cal = dtc.make_cal()
    return [(n, dtc.dtc_to_str(int(cal.c[i, dtc.C_CODE]))) for i, n in enumerate(dtc.ENTRY_NAMES)]


def dtc_state_channels() -> tuple[str, ...]:
    """The per-DTC state channels (0/1): pending and confirmed of each entry."""
    return tuple(f"dtc/{n}_{s}" for n, _ in _dtc_names() for s in ("pending", "confirmed"))


# The decisions, top to bottom: (channel, lane name, colour). One line per lane.
_LANE_COLORS = (RED, BLUE, CYAN, PURPLE, ORANGE, BROWN, ROSE, SKY, TEAL, VIOLET, GOLD, SALMON, GREEN, OLIVE, PINK,
                LIME, YELLOW, WHITE)  # fmt: skip


# The decisions as lanes: (group, channel, lane name; {entry} is that DTC entry's code), each group one plot, its
# lanes top to bottom. One line per lane; the states of a DTC entry not named here go to the group "other", after
# its named lanes, and the MIL comes last.
LANE_SPEC = (
    ("valve", "truth/valve_fault", "valve fault (true onset)"),
    ("valve", "decisions/model_valve", "model-based valve alarm"),
    ("valve", "decisions/lda_valve", "data-driven valve alarm"),
    ("valve", "decisions/est_valve", "fault estimator valve alarm"),
    ("valve", "decisions/dtc_valve", "{valve} test failing"),
    ("valve", "dtc/valve_pending", "{valve} pending"),
    ("valve", "dtc/valve_confirmed", "{valve} confirmed"),
    ("valve", "decisions/valve_suspended", "valve test suspended (enable conditions)"),
    ("valve", "decisions/model_valve_low", "model-based valve alarm, less air"),
    ("valve", "decisions/est_valve_low", "fault estimator valve alarm, less air"),
    ("valve", "decisions/dtc_valve_low", "{valve_low} test failing"),
    ("valve", "dtc/valve_low_pending", "{valve_low} pending"),
    ("valve", "dtc/valve_low_confirmed", "{valve_low} confirmed"),
    ("pressure", "truth/pressure_fault", "pressure fault (true onset)"),
    ("pressure", "decisions/model_pressure", "model-based pressure alarm"),
    ("pressure", "decisions/lda_pressure", "data-driven pressure alarm"),
    ("pressure", "decisions/est_pressure", "fault estimator pressure alarm"),
    ("pressure", "decisions/dtc_pressure", "{pressure} test failing"),
    ("pressure", "dtc/pressure_pending", "{pressure} pending"),
    ("pressure", "dtc/pressure_confirmed", "{pressure} confirmed"),
)
LANE_GROUPS = {"valve": "decisions · IAC valve: true fault, alarms, {valve}",
               "pressure": "decisions · MAP sensor: true fault, alarms, {pressure}",
               "other": "decisions · other DTCs and the MIL"}  # fmt: skip


@dataclass(frozen=True)
class Lane:
    channel: str
    name: str
    color: int
    group: str
    level: int  # the lane's zero within its plot (the lanes are 1 apart, the first one on top)


def _lanes() -> tuple[Lane, ...]:
    codes = dict(_dtc_names())
    rows = [(g, c, name.format(**codes)) for g, c, name in LANE_SPEC]
    named = {r[1] for r in rows}
    for n, code in codes.items():  # any other DTC entry: its states after the named ones
        for st in ("pending", "confirmed"):
            if f"dtc/{n}_{st}" not in named:
                rows.append(("other", f"dtc/{n}_{st}", f"{code} {st}"))
    rows.append(("other", "dtc/mil", "MIL on"))
    size = {g: sum(r[0] == g for r in rows) for g in LANE_GROUPS}
    seen = dict.fromkeys(LANE_GROUPS, 0)
    out = []
    for i, (g, c, name) in enumerate(rows):
        out.append(Lane(c, name, _LANE_COLORS[i % len(_LANE_COLORS)], g, size[g] - 1 - seen[g]))
        seen[g] += 1
    return tuple(out)


LANES = _lanes()
LANE_ONLY = dtc_state_channels()  # channels written only as their lanes (they change a few times a run)
LANE_HEIGHT = 0.7  # a lane's step height (lanes are 1 apart)

# (tab name, (plot keys...)) of the right-hand tabs; the left column is Figure 3 and the decision lanes
LAYOUT_LEFT = ("y1", "theta", "y2")
LAYOUT_TABS = (
    ("model-based: residuals and CUSUMs", ("r_kpa", "r_rpm", "cusum_v", "cusum_p")),
    ("model-based: Fig. 8, 9 estimates", ("tfd", "smo_p", "smo_n")),
    ("data-driven: LDA", ("lda_z", "lda_c1", "lda_c2")),
    ("fault estimator: estimates vs truth", ("est_v", "est_p", "est_cv", "est_cp", "est_t")),
    ("frame supervision", ("frames", "faults")),
)


def lane_path(i: int, channel: str) -> str:
    """The lane entity of LANES[i] (numbered so that the legend lists the lanes top to bottom)."""
    return f"lanes/{i:02d}_{channel.replace('/', '_')}"


# every plot queries and shows the whole run, wherever the time cursor is
WHOLE_RUN = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite())  # fmt: skip
WHOLE_AXIS = rrb.TimeAxis(link="Independent", view_range=rr.encodings.TimeRange(
    start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()))  # fmt: skip


def rgba(color: int, alpha: int = 0xFF) -> int:
    return (color << 8) | alpha


def _plot_view(p: Plot) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(name=p.title, origin="/", contents=[f"/{s.path}" for s in p.series],
                              overrides={f"/{s.path}": s.style() for s in p.series}, time_ranges=WHOLE_RUN,
                              axis_x=WHOLE_AXIS, plot_legend=rrb.PlotLegend(corner=p.legend))  # fmt: skip


def _lanes_views(channels=None) -> list[rrb.TimeSeriesView]:
    codes = dict(_dtc_names())
    views = []
    for g, title in LANE_GROUPS.items():
        lanes = [(i, ln) for i, ln in enumerate(LANES)
                 if ln.group == g and (channels is None or ln.channel in channels)]  # fmt: skip
        if not lanes:
            continue
        over = {f"/{lane_path(i, ln.channel)}": rr.SeriesLines(colors=[rgba(ln.color)], names=[ln.name], widths=[2.0],
                                                                interpolation_mode="StepAfter")
                for i, ln in lanes}  # fmt: skip
        top = max(ln.level for _, ln in lanes) + 1
        views.append(rrb.TimeSeriesView(
            name=title.format(**codes), origin="/", contents=[f"/{lane_path(i, ln.channel)}" for i, ln in lanes],
            overrides=over, time_ranges=WHOLE_RUN, axis_x=WHOLE_AXIS,
            axis_y=rrb.ScalarAxis(range=(-0.3, top + 0.1), zoom_lock=True),
            plot_legend=rrb.PlotLegend(corner="LeftTop")))  # fmt: skip
    return views


def _events_view() -> rrb.TextLogView:
    return rrb.TextLogView(
        name="events (WARN: DTC confirmed, MIL on; INFO: pending, alarms, cycles; DEBUG: gaps)", origin="/events",
        columns=rrb.TextLogColumns(
            timeline_columns=[rrb.encodings.TimelineColumn(TIMELINE), rrb.encodings.TimelineColumn("log_time",
                                                                                                 visible=False)],
            text_log_columns=[rrb.encodings.TextLogColumn("LogLevel"), rrb.encodings.TextLogColumn("Body"),
                              rrb.encodings.TextLogColumn("EntityPath", visible=False)]),
        format_options=rrb.TextLogFormat(monospace_body=False))  # fmt: skip


def blueprint(channels=None, selection: tuple[float, float] | None = None) -> rrb.Blueprint:
    """The default layout: Figure 3's three plots and the decision lanes on the left; tabs of the other figures
    above the events on the right. `channels`: the recorded ones (lanes of others are left out); `selection`:
    the time panel's selected stretch (s)."""
    lanes = _lanes_views(channels)
    # a lane plot tall enough for its legend: about a quarter of a Figure 3 plot per lane
    shares = [0.85] * len(LAYOUT_LEFT) + [0.3 + 0.23 * len(v.contents) for v in lanes]
    left = rrb.Vertical(*(_plot_view(PLOTS[k]) for k in LAYOUT_LEFT), *lanes, row_shares=shares)
    tabs = rrb.Tabs(*(rrb.Vertical(*(_plot_view(PLOTS[k]) for k in keys), name=name) for name, keys in LAYOUT_TABS),
                    active_tab=0)  # fmt: skip
    right = rrb.Vertical(tabs, _events_view(), row_shares=[2, 1.3])
    sel = None
    if selection is not None:
        sel = rrb.components.AbsoluteTimeRange(*(int(round(s * 1e9)) for s in selection))
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[1.15, 1]),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following", time_selection=sel),
        collapse_panels=True,
    )


class RerunLog:
    """A recording with named scalar channels, written in batches of `batch` rows."""

    def __init__(self, channels: list[str], *, path: str | Path | None = None, spawn: bool = False,
                 connect: str | None = None, batch: int = 2000, app_id: str = "idlemon",
                 recording_id: str | None = None):  # fmt: skip
        self.channels = list(channels)
        self.index = {c: i for i, c in enumerate(self.channels)}
        self.batch = batch
        self.rec = rr.RecordingStream(app_id, recording_id=recording_id or str(uuid.uuid4()))
        bp = blueprint(self.channels)
        if path is not None:
            self.rec.save(str(path), default_blueprint=bp)
        elif spawn:
            self.rec.connect_grpc(spawn_viewer(), default_blueprint=bp)
        elif connect is not None:
            self.rec.connect_grpc(connect, default_blueprint=bp)
        else:
            raise ValueError("a recording needs a path, spawn=True or a connect address")
        self._t = np.empty(batch)
        self._buf = np.full((batch, len(self.channels)), np.nan)
        self._n = 0
        self.rows = 0
        self.events = 0
        # lanes: (lane index, channel column, level of its zero); last value and time written per lane
        self._lanes = [(i, self.index[ln.channel], ln.level) for i, ln in enumerate(LANES) if ln.channel in self.index]
        self._lane_last = np.full(len(self._lanes), np.nan)
        self._lane_t = np.full(len(self._lanes), np.nan)
        self._dtc_t: list[float] = []  # times of DTC events (WARN or INFO), for the time selection
        self._warn_t: list[float] = []

    def row(self) -> np.ndarray:
        """The buffer row for the next frame, pre-filled with NaN (a channel left NaN is not logged)."""
        return self._buf[self._n]

    @property
    def buffer(self) -> np.ndarray:
        """The batch buffer (rows x channels, NaN = not logged); row ``pending`` is the next frame's (a jitted
        writer fills it in place: no row view per frame)."""
        return self._buf

    @property
    def pending(self) -> int:
        return self._n

    def commit(self, t_s: float) -> None:
        """Close the current row at simulated time t_s; flush when the batch is full."""
        self._t[self._n] = t_s
        self._n += 1
        self.rows += 1
        if self._n == self.batch:
            self.flush()

    def event(self, t_s: float, path: str, text: str, level: str = "INFO") -> None:
        """A TextLog entry at ``events/<path>`` (levels: WARN, INFO, DEBUG)."""
        self.rec.set_time(TIMELINE, duration=t_s)
        self.rec.log(f"events/{path}", rr.TextLog(text, level=level))
        self.events += 1
        if path == "dtc":
            self._dtc_t.append(t_s)
        if level == "WARN":
            self._warn_t.append(t_s)

    def flush(self) -> None:
        n = self._n
        if n == 0:
            return
        t = self._t[:n]
        for i, name in enumerate(self.channels):
            if name in LANE_ONLY:
                continue
            col = self._buf[:n, i]
            ok = ~np.isnan(col)
            if not ok.any():
                continue
            self._send(name, t[ok], col[ok])
        for k, (li, ci, level) in enumerate(self._lanes):
            col = self._buf[:n, ci]
            ok = ~np.isnan(col)
            if not ok.any():
                continue
            v, tv = col[ok], t[ok]
            change = np.empty(v.size, dtype=bool)
            change[0] = not v[0] == self._lane_last[k]
            change[1:] = v[1:] != v[:-1]
            if change.any():
                self._send(lane_path(li, self.channels[ci]), tv[change], level + LANE_HEIGHT * v[change])
            self._lane_last[k], self._lane_t[k] = v[-1], tv[-1]
        self._buf[:n] = np.nan
        self._n = 0

    def _send(self, entity: str, t: np.ndarray, v: np.ndarray) -> None:
        self.rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                              columns=rr.Scalars.columns(scalars=v))  # fmt: skip

    def close(self) -> None:
        self.flush()
        for k, (li, ci, level) in enumerate(self._lanes):  # each lane's step drawn to the end of the run
            if np.isfinite(self._lane_t[k]):
                self._send(lane_path(li, self.channels[ci]), self._lane_t[k:k + 1],
                           level + LANE_HEIGHT * self._lane_last[k:k + 1])  # fmt: skip
        sel = self.selection()
        if sel is not None:
            self.rec.send_blueprint(blueprint(self.channels, sel), make_active=True, make_default=True)
        self.rec.flush()
        self.rec.disconnect()

    def selection(self) -> tuple[float, float] | None:
        """The interesting stretch: from the first DTC event to the last warning (or DTC event), 2 s margins."""
        if not self._dtc_t:
            return None
        end = max(self._warn_t) if self._warn_t else max(self._dtc_t)
        return max(0.0, min(self._dtc_t) - 2.0), end + 2.0


def read_scalars(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read a recording back with rerun's own reader: {entity path: (sim_time s, values)}, sorted by time."""
    from rerun.chunk import RrdReader

    acc: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in RrdReader(str(path)).stream():
        rb = chunk.to_record_batch()
        names = rb.schema.names
        time_col = next((n for n in names if n == TIMELINE or n.endswith(f":{TIMELINE}")), None)
        scal = next((n for n in names if n.endswith("Scalars:scalars") or n.endswith("scalars")), None)
        if time_col is None or scal is None:
            continue
        ent = chunk.entity_path.lstrip("/")
        t = np.asarray(rb.column(time_col).to_numpy(zero_copy_only=False))
        if np.issubdtype(t.dtype, np.timedelta64):
            t = t.astype("timedelta64[ns]").astype(np.int64) / 1e9
        v = np.asarray([x[0] if x is not None and len(x) else np.nan for x in rb.column(scal).to_pylist()])
        acc.setdefault(ent, []).append((t.astype(float), v))
    out = {}
    for ent, parts in acc.items():
        t = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        order = np.argsort(t, kind="stable")
        out[ent] = (t[order], v[order])
    return out


class ScreenshotUnavailable(RuntimeError):
    """The viewer cannot draw here: no display and no Xvfb, or no Vulkan driver (the message says which)."""


def spawn_viewer(timeout_s: float = 20.0) -> str:
    """Start a rerun viewer listening on loopback on a free port (rerun's own spawn listens on 0.0.0.0:9876) and
    return its gRPC address once it accepts connections. Raises OSError when it does not start."""
    import shutil
    import socket
    import subprocess
    import sys
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    viewer = Path(sys.executable).with_name("rerun")
    exe = str(viewer) if viewer.exists() else (shutil.which("rerun") or "rerun")
    proc = subprocess.Popen([exe, "--bind", "127.0.0.1", "--port", str(port)], stdin=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise OSError(f"the rerun viewer exited with status {proc.returncode}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return f"rerun+http://127.0.0.1:{port}/proxy"
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise OSError(f"the rerun viewer did not listen on 127.0.0.1:{port} within {timeout_s:.0f} s")


def screenshot_tools() -> str | None:
    """None when `screenshot` can run here, else what is missing (Debian packages xvfb, mesa-vulkan-drivers)."""
    import os
    import shutil

    missing = []
    if not os.environ.get("DISPLAY") and shutil.which("xvfb-run") is None:
        missing.append("xvfb-run (Debian package xvfb)")
    icds = [d for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d") if os.path.isdir(d) and os.listdir(d)]
    if not icds:
        missing.append("a Vulkan driver (Debian package mesa-vulkan-drivers)")
    return ", ".join(missing) or None


def screenshot(rrd: str | Path, png: str | Path, *, size: str = "1600x1000", timeout_s: float = 300.0) -> Path:
    """The rerun viewer's own picture of a recording with its blueprint (`rerun --screenshot-to`), under Xvfb
    when there is no display. Raises ScreenshotUnavailable when the tools are missing or the viewer fails."""
    import os
    import shutil
    import subprocess
    import sys

    why = screenshot_tools()
    if why is not None:
        raise ScreenshotUnavailable(f"no screenshot: missing {why}")
    viewer = Path(sys.executable).with_name("rerun")
    # a viewer of its own on loopback: the default (0.0.0.0:9876) listens on every interface and, when another
    # viewer holds that port, hands the recording to it instead of drawing it
    cmd = [str(viewer) if viewer.exists() else (shutil.which("rerun") or "rerun"), str(rrd), "--screenshot-to",
           str(png), "--window-size", size, "--bind", "127.0.0.1", "--port", "auto"]  # fmt: skip
    if not os.environ.get("DISPLAY"):
        w, h = (int(x) for x in size.split("x"))
        # a screen twice the window: X puts the pointer in the screen's middle, outside the window, so no plot
        # shows a hover tooltip
        cmd = ["xvfb-run", "-a", "-s", f"-screen 0 {2 * w + 40}x{2 * h + 40}x24", *cmd]
    png = Path(png)
    png.unlink(missing_ok=True)
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        raise ScreenshotUnavailable(f"the viewer took more than {timeout_s:.0f} s") from exc
    if proc.returncode != 0 or not png.exists():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise ScreenshotUnavailable(f"the viewer wrote no screenshot (exit {proc.returncode}): {' | '.join(tail)}")
    return png
