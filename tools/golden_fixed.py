"""Golden vectors of the fixed-point monitor step (``idlemon vectors``: ``monitor_q.txt.gz``): the float sets'
scenarios (tools/golden.py ``scenarios()``, the same drives, requests and calibration changes; ``LEFT_OUT`` the two
that switch the fault estimator on, recorded apart in ``monitor_q_est.txt.gz`` with its arrays) through the
fixed-point core (firmware_py/core/fixed/monitor_q.py), in the
same record format (docs/porting.md, "Golden vectors of the monitor step").

What differs from the float sets: the state arrays are the fixed-point core's (``si``: the monitor's own words,
the integer blocks, both detectors' Q states and the learned values; ``li``; ``out`` int64 with the accepted
sample's raw values), every word a w32; there is no float state, float calibration or float live array (``FLOAT
q``); the calibration array is the fixed core's ``ci`` (its int32 detector calibrations and mode 06 gains). A
scenario's calibration change, written against the float core's arrays (``ci`` / ``cf`` offsets of monitor.CI /
CF), is applied to the float calibration the fixed core is built from and converted (``MonitorQCore.recalibrate``):
the K records name the fixed ``ci`` words that changed. An OBD request is answered by the Python dispatcher on the
core's DTC memory with the float live values made from the raw values on request (``live_arrays``), then
``poll_clear``.
"""

from __future__ import annotations

import numpy as np
from idlemon.tools import golden
from idlemon.tools.golden import words

FILE = "monitor_q.txt.gz"
STATE = ("si", "li", "out")
CALIB = ("ci", "obd_ci", "obd_cb")


def entry_names(core) -> dict[str, list[str]]:
    """region.entry names of every recorded word (region[k] where a region has no per-entry declaration)."""
    from idlemon.firmware.core import input_check as IC
    from idlemon.firmware.core import lda_detector as LD
    from idlemon.firmware.core import live, model_fdi, obd_service
    from idlemon.firmware.core import monitor as M
    from idlemon.firmware.core import supervision as SV
    from idlemon.firmware.core.fixed import monitor_q as Q
    from idlemon.firmware.core.fixed import qspec as QS

    lays = {"sup": SV.STATE, "ic": IC.STATE, "m_ist": model_fdi.ISTATE, "l_si": LD.ISTATE, "m_q": QS.QSTATE,
            "l_q": QS.QLSTATE, "sup_cal": SV.CALIB, "m_qc": QS.QCALIB, "l_qc": QS.QLCALIB,
            "mon_q": Q.MON_Q}  # fmt: skip
    own = {"si": M.MON_I, "ci": M.MON_CI}

    return {"si": golden.region_names(Q.SI, own["si"], lays), "li": [f"live.{e.name}" for e in live.LIVE_I.entries],
            "out": [f"out.{e.name}" for e in M.OUT.entries], "ci": golden.region_names(Q.CI, own["ci"], lays),
            "obd_ci": [f"obd.{e.name}" for e in obd_service.CAL_I.entries],
            "obd_cb": [f"obd_cb[{k}]" for k in range(obd_service.NCB)]}  # fmt: skip


class QRecorder(golden.Recorder):
    """golden.Recorder on the fixed-point core: the same scenario calls, the fixed core's arrays recorded."""

    def __init__(self):
        super().__init__(np.float64)  # the float calibration the scenarios change is float64 (converted once)
        from idlemon.firmware.core.fixed import monitor_q as Q

        self._Q = Q
        self._mem = (Q.SI_DTC_D, Q.SI_DTC_M + golden.dtc_n_mon())

    def arrays(self) -> dict[str, np.ndarray]:
        c = self.core
        return {"si": c.si, "li": c.li, "out": c.qout, "ci": c.ci, "obd_ci": self.oci, "obd_cb": self.ocb}

    def _new_core(self, image: bytes | None = None, learned=None):
        from idlemon.firmware.core import dtc

        state = None if image is None else dtc.from_image(image, dtc.make_cal())[0]
        return self._Q.MonitorQCore(self._lda[0], lda_cal_i=self._lda[1], dtc_state=state, learned=learned)

    state, calib = STATE, CALIB

    def _float_word(self) -> str:
        return "q"

    def _entry_names(self) -> dict[str, list[str]]:
        return entry_names(self.core)

    def _learned_words(self) -> list[str]:  # the host's learned values (engineering units) in their Q formats
        return words(self.core.learned_q)

    def _live(self) -> tuple[np.ndarray, np.ndarray]:
        return self.core.live_arrays()

    def set_cal(self, array: str, index: int, value) -> None:
        """A scenario's change of the float core's calibration (``ci`` / ``cf`` of monitor.CI / CF) or of the OBD
        handler's (``obd_ci``): the float arrays changed, the fixed calibration rebuilt; K records the changed
        fixed ``ci`` words (or the OBD word)."""
        if array == "obd_ci":
            return super().set_cal(array, index, value)
        from idlemon.firmware.core.errors import ConfigError

        ref = self.core._ref
        {"ci": ref.ci, "cf": ref.cf}[array][index] = value
        before = self.core.ci.copy()
        try:  # a change of several entries made one at a time may not convert half way (the UIO's manifold copy
            self.core.recalibrate()  # changed, the SMO's not yet): converted once the calibration is whole again
        except ConfigError as exc:
            self._cal_error = exc
            return None
        self._cal_error = None
        idx = np.nonzero(self.core.ci != before)[0]
        if idx.size:
            w = words(self.core.ci[idx])
            self.lines.append("K ci " + " ".join(f"{k}:{x}" for k, x in zip(idx.tolist(), w, strict=True)))
        return None

    _cal_error = None

    def _check_cal(self) -> None:
        if self._cal_error is not None:
            raise self._cal_error  # a scenario left the calibration in a state the fixed core cannot run

    def tick(self, now: int) -> int:
        self._check_cal()
        return super().tick(now)

    def frame(self, frame_id: int, data: bytes, now: int) -> int:
        self._check_cal()
        return super().frame(frame_id, data, now)

    def request(self, req: bytes, functional: bool = False) -> bytes:
        self._check_cal()
        return super().request(req, functional)


# the float sets' scenarios that switch the fault estimator on: left out of FILE (whose arrays are those of the
# build without it) and recorded in EST_FILE with the estimator's arrays (``se``, ``ce``) as well
LEFT_OUT = {"estimator": "switches the fault estimator on (in EST_FILE, with its arrays)",
            "estimator_keyon": "the fault estimator's learned values (in EST_FILE, with its arrays)"}  # fmt: skip
EST_FILE = "monitor_q_est.txt.gz"


class QERecorder(QRecorder):
    """QRecorder with the fixed-point monitor's estimator arrays recorded too: ``se`` (its Q state, integer state
    and learned values) with the state, ``ce`` (its int32 calibration and mode 06 gains) with the calibration."""

    state = ("si", "se", "li", "out")
    calib = ("ci", "ce", "obd_ci", "obd_cb")

    def arrays(self) -> dict[str, np.ndarray]:
        return {**super().arrays(), "se": self.core.se, "ce": self.core.ce}

    def _entry_names(self) -> dict[str, list[str]]:
        from idlemon.firmware.core.fixed import monitor_q as Q
        from idlemon.firmware.core.fixed import qspec as QS

        names = entry_names(self.core)
        names["se"] = golden.region_names(Q.SE, None, {"e_q": QS.QESTATE, "e_ist": QS.QEISTATE})
        names["ce"] = golden.region_names(Q.CE, None, {"e_qc": QS.QECALIB, "mon_qe": Q.MON_QE})
        return names


def generate(only: tuple[str, ...] | None = None, estimator: bool = False) -> str:
    """The fixed-point vector file's text: every scenario of the float sets (golden.scenarios()) but LEFT_OUT;
    with ``estimator``, EST_FILE's: the LEFT_OUT scenarios, the estimator's arrays recorded too."""
    r = QERecorder() if estimator else QRecorder()
    r.header()
    for sd in golden.scenarios():
        if (sd.name in LEFT_OUT) != estimator or (only and sd.name not in only):
            continue
        restored = sd.restore(np.float64) if sd.restore is not None else (None, None)
        r.scenario(sd.name, sd.doc, *restored)
        sd.drive(r)
    r.lines.append("END")
    return "\n".join(r.lines) + "\n"
