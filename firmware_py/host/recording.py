"""Host layer: the monitor's rerun recording, logged in column batches.

Per frame the host appends one row of numbers (measured signals, ground truth, observer estimates, residuals,
CUSUM statistics and thresholds, LDA projection, decisions, supervision counters) into a preallocated buffer; every
`batch` rows one `send_columns` per channel writes them (about 0.2 us per value, against 50-80 us for one `rr.log`
per scalar). Rare events (DTC status changes, MIL, timeouts) are `TextLog` entries at their time.

All on the timeline ``sim_time`` (seconds of simulated engine time). The default blueprint groups the channels
like the paper's figures: 3 (measured signals), 8 (T_fri+dist estimate vs truth), 9 (SMO estimates vs
measurements), 10 (residuals), the CUSUM statistics against their thresholds, the LDA projection, decisions and
the frame supervision counters.
"""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

TIMELINE = "sim_time"

# (view title, entity paths); the figure each view follows is in its title
VIEWS = (
    ("Fig. 3 - measured signals", ("signals/y1_kpa", "signals/y2_rpm", "signals/theta_cmd_pct")),
    ("Fig. 8 - T_fri+dist: UIO estimate vs truth", ("model/tfd_hat_nm", "truth/tfd_nm", "truth/load_nm")),
    ("Fig. 9 - SMO estimates vs measurements",
     ("model/pm_hat_kpa", "signals/y1_kpa", "model/n_hat_rpm", "signals/y2_rpm")),
    ("Fig. 10 - residuals (r_p, r_N; r_pb, r_v feed the CUSUMs)",
     ("model/r_p_kpa", "model/r_n_rpm", "model/r_pb_kpa", "model/r_v_rpm")),
    ("model-based CUSUM", ("model/cusum_valve", "model/h_valve", "model/cusum_pressure", "model/h_pressure")),
    ("data-driven: LDA projection and CUSUM", ("lda/projection", "lda/projection_2", "lda/cusum_fault",
                                                "lda/h_valve", "lda/cusum_isolate_valve",
                                                "lda/cusum_isolate_pressure", "lda/h_isolate")),
    ("decisions and ground truth", ("decisions/model_valve", "decisions/model_pressure", "decisions/lda_valve",
                                    "decisions/lda_pressure", "decisions/dtc_valve", "decisions/dtc_pressure",
                                    "truth/valve_fault", "truth/pressure_fault", "dtc/mil")),
    ("frame supervision", ("supervision/",)),
)  # fmt: skip


def blueprint() -> rrb.Blueprint:
    views = []
    for title, paths in VIEWS:
        contents = [f"/{p}**" if p.endswith("/") else f"/{p}" for p in paths]
        views.append(rrb.TimeSeriesView(name=title, origin="/", contents=contents))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Grid(*views), rrb.TextLogView(name="events", origin="/events"), column_shares=[4, 1]),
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
        bp = blueprint()
        if path is not None:
            self.rec.save(str(path), default_blueprint=bp)
        elif spawn:
            self.rec.spawn(default_blueprint=bp)
        elif connect is not None:
            self.rec.connect_grpc(connect, default_blueprint=bp)
        else:
            raise ValueError("a recording needs a path, spawn=True or a connect address")
        self._t = np.empty(batch)
        self._buf = np.full((batch, len(self.channels)), np.nan)
        self._n = 0
        self.rows = 0
        self.events = 0

    def row(self) -> np.ndarray:
        """The buffer row for the next frame, pre-filled with NaN (a channel left NaN is not logged)."""
        return self._buf[self._n]

    def commit(self, t_s: float) -> None:
        """Close the current row at simulated time t_s; flush when the batch is full."""
        self._t[self._n] = t_s
        self._n += 1
        self.rows += 1
        if self._n == self.batch:
            self.flush()

    def event(self, t_s: float, path: str, text: str, level: str = "INFO") -> None:
        self.rec.set_time(TIMELINE, duration=t_s)
        self.rec.log(f"events/{path}", rr.TextLog(text, level=level))
        self.events += 1

    def flush(self) -> None:
        n = self._n
        if n == 0:
            return
        t = self._t[:n]
        for i, name in enumerate(self.channels):
            col = self._buf[:n, i]
            ok = ~np.isnan(col)
            if not ok.any():
                continue
            self.rec.send_columns(
                name,
                indexes=[rr.TimeColumn(TIMELINE, duration=t[ok])],
                columns=rr.Scalars.columns(scalars=col[ok]),
            )
        self._buf[:n] = np.nan
        self._n = 0

    def close(self) -> None:
        self.flush()
        self.rec.flush()
        self.rec.disconnect()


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
