"""The LDA calibration file: format, checksum, loading and validation, and the detector's constant array.

Host side of the data-driven detector (file I/O lives here, never in lda_detector). The file is JSON
(format ``idlemon-lda-calibration``, version ``FORMAT_VERSION``) written by ``idlemon train``; see
docs/data-driven.md for every field. Its ``checksum`` is ``sha256:`` + the SHA-256 of the canonical JSON of every
other field (``json.dumps(sort_keys=True, separators=(",", ":"))``, floats as Python's shortest round-trip repr),
so a hand edit or a damaged file is caught at load.

``load()`` returns the validated calibration dict, ``cal_array(cal, dtype)`` the constant array that
``lda_detector.step`` takes. Every problem raises ``ConfigError("lda_cal", ...)`` naming what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
from idlemon.firmware.core import calibration as CAL
from idlemon.firmware.core import csem, lda_detector

from idlemon.errors import ConfigError

FORMAT = "idlemon-lda-calibration"
FORMAT_VERSION = 1
DEFAULT_NAME = "lda_cal.json"
SAMPLE_S = 0.005  # the monitor's sensor frame period; a calibration for another period is refused

CLASS_NAMES = ("healthy", "valve", "pressure", "both")
PROJECTIONS = ("lda_ref", "lda")  # the run-referenced discriminants (default), the paper's LDA
DETECTOR_KEYS = ("projection", "half", "min_half", "alpha", "rclip", "n_init", "lclip", "h_valve", "h2",
                 "h_pressure", "n_set", "n_gate", "n_gate_hi", "hold")  # fmt: skip


def default_path() -> Path:
    """The calibration file shipped with the package (firmware_py/host/lda_cal.json)."""
    return Path(str(resources.files("idlemon.firmware.host").joinpath(DEFAULT_NAME)))


def canonical(payload: dict) -> str:
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)


def checksum(payload: dict) -> str:
    body = {k: v for k, v in payload.items() if k != "checksum"}
    return "sha256:" + hashlib.sha256(canonical(body).encode()).hexdigest()


def dumps(cal: dict) -> str:
    """The file text: the calibration with its checksum, indented for people (the checksum ignores layout)."""
    body = {k: v for k, v in cal.items() if k != "checksum"}
    body["checksum"] = checksum(body)
    return json.dumps(body, sort_keys=True, indent=1, allow_nan=False) + "\n"


def save(cal: dict, path: str | Path) -> Path:
    """Write atomically (temp file + rename) and return the path."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(dumps(cal))
        tmp.replace(path)
    except OSError as exc:
        raise ConfigError("out", f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def load(path: str | Path | None = None) -> dict:
    """Read, check and return a calibration (the packaged default when path is None)."""
    path = default_path() if path is None else Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError("lda_cal", f"calibration file {path} not found "
                                     "(make one with `idlemon train --out FILE`)") from None  # fmt: skip
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("lda_cal", f"cannot read {path}: {exc}") from None
    try:
        cal = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError("lda_cal", f"{path} is not valid JSON (corrupt?): {exc}") from None
    validate(cal, str(path))
    return cal


def validate(cal: dict, where: str = "calibration") -> None:
    """Raise ConfigError for a calibration of the wrong format, version or content, or a bad checksum."""
    if not isinstance(cal, dict):
        raise ConfigError("lda_cal", f"{where}: not a JSON object")
    if cal.get("format") != FORMAT:
        raise ConfigError("lda_cal", f"{where}: format is {cal.get('format')!r}, expected {FORMAT!r}")
    if cal.get("version") != FORMAT_VERSION:
        raise ConfigError("lda_cal", f"{where}: version {cal.get('version')!r} is not supported (this monitor "
                                     f"reads version {FORMAT_VERSION}); retrain with `idlemon train`")  # fmt: skip
    want = checksum(cal)
    if cal.get("checksum") != want:
        raise ConfigError("lda_cal", f"{where}: checksum mismatch (file edited or damaged): "
                                     f"recorded {cal.get('checksum')!r}, content gives {want!r}")  # fmt: skip
    try:
        tr, lda, cls, det = cal["training"], cal["lda"], cal["classes"], cal["detector"]
        for key in ("seed", "n_per_class", "sample_s", "frame_s", "hop_s", "features"):
            tr[key]
        center = _arr(lda["center"], (2,), "lda.center")
        if tuple(cls["names"]) != CLASS_NAMES:
            raise ConfigError("lda_cal", f"{where}: classes.names must be {list(CLASS_NAMES)}")
        for proj in PROJECTIONS:
            _arr(cal[proj]["scalings"], (2, 2), f"{proj}.scalings")
            _arr(cls[proj]["mean_z"], (4, 2), f"classes.{proj}.mean_z")
        for key in DETECTOR_KEYS:
            det[key]
    except KeyError as exc:
        raise ConfigError("lda_cal", f"{where}: missing field {exc.args[0]!r}") from None
    if not math.isclose(tr["sample_s"], SAMPLE_S, rel_tol=1e-9):
        raise ConfigError("lda_cal", f"{where}: trained for {tr['sample_s']} s samples, "
                                     f"the monitor runs at {SAMPLE_S} s")  # fmt: skip
    half = csem.round_half_up(tr["hop_s"] / tr["sample_s"])
    if det["half"] != half or not math.isclose(tr["frame_s"], 2 * tr["hop_s"], rel_tol=1e-9):
        raise ConfigError("lda_cal", f"{where}: frames of {tr['frame_s']} s every {tr['hop_s']} s do not match "
                                     f"detector.half = {det['half']} samples")  # fmt: skip
    if list(tr["features"]) != ["y1_kPa", "theta_cmd_pct"]:
        raise ConfigError("lda_cal", f"{where}: features {tr['features']} are not the detector's "
                                     "[y1_kPa, theta_cmd_pct]")  # fmt: skip
    if det["projection"] not in PROJECTIONS:
        raise ConfigError("lda_cal", f"{where}: detector.projection must be one of {list(PROJECTIONS)}")
    if not (lda_detector.MIN_HALF_LOW <= det["min_half"] <= det["half"]):
        low = lda_detector.MIN_HALF_LOW
        raise ConfigError("lda_cal", f"{where}: detector.min_half must be in {low}..{det['half']}")
    if not (0.0 <= det["alpha"] < 1.0):
        raise ConfigError("lda_cal", f"{where}: detector.alpha must be in [0, 1)")
    for key in ("h_valve", "h_pressure", "h2", "lclip"):
        if not det[key] > 0:
            raise ConfigError("lda_cal", f"{where}: detector.{key} must be > 0")
    if not np.all(np.abs(center) < 1e3):
        raise ConfigError("lda_cal", f"{where}: lda.center out of range")


def _arr(v, shape, name) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("lda_cal", f"{name} is not numeric") from None
    if a.shape != shape:
        raise ConfigError("lda_cal", f"{name} has shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError("lda_cal", f"{name} has non-finite values")
    return a


def _detector(cal: dict, overrides: dict) -> dict:
    det = dict(cal["detector"])
    for k, v in overrides.items():
        if k not in det:
            raise ConfigError(k, f"not a detector parameter (known: {', '.join(DETECTOR_KEYS)})")
        det[k] = v
    return det


def cal_int(cal: dict, **overrides) -> np.ndarray:
    """The detector's integer constant array (lda_detector.KI_* layout, int64) from the file's detector block
    (half, min_half, n_init, hold) and the calibration table (n_learn); overrides as in cal_array."""
    det = _detector(cal, overrides)
    return lda_detector.make_cal_i(int(det["half"]), int(det["min_half"]), int(det["n_init"]), int(det["hold"]))


def cal_array(cal: dict, dtype=np.float64, **overrides) -> np.ndarray:
    """The detector's float constant array (lda_detector.K_* layout) in dtype; overrides replace detector fields.
    The integer constants are cal_int's."""
    det = _detector(cal, overrides)
    if det["projection"] not in PROJECTIONS:
        raise ConfigError("projection", f"must be one of {list(PROJECTIONS)}, got {det['projection']!r}")
    c = np.zeros(lda_detector.NCAL, dtype=np.float64)
    w = np.asarray(cal[det["projection"]]["scalings"], dtype=np.float64)
    x0 = np.asarray(cal["lda"]["center"], dtype=np.float64)
    mz = np.asarray(cal["classes"][det["projection"]]["mean_z"], dtype=np.float64)
    c[lda_detector.K_X0_P], c[lda_detector.K_X0_T] = x0
    c[lda_detector.K_W11], c[lda_detector.K_W12] = w[0]
    c[lda_detector.K_W21], c[lda_detector.K_W22] = w[1]
    c[lda_detector.K_ALPHA] = det["alpha"]
    c[lda_detector.K_RCLIP] = det["rclip"]
    c[lda_detector.K_RH1], c[lda_detector.K_RH2] = mz[0]
    c[lda_detector.K_DV1], c[lda_detector.K_DV2] = mz[1] - mz[0]
    c[lda_detector.K_DP1], c[lda_detector.K_DP2] = mz[2] - mz[0]
    c[lda_detector.K_DB1], c[lda_detector.K_DB2] = mz[3] - mz[0]
    c[lda_detector.K_HV] = det["h_valve"]
    c[lda_detector.K_H2] = det["h2"]
    c[lda_detector.K_HP] = det["h_pressure"]
    c[lda_detector.K_LCLIP] = det["lclip"]
    c[lda_detector.K_N_SET] = det["n_set"]
    c[lda_detector.K_N_GATE] = det["n_gate"]
    c[lda_detector.K_N_GATE_HI] = det["n_gate_hi"]
    # constants of the calibration table and derived ones (computed once here, never per frame)
    c[lda_detector.K_SMAX] = max(float(CAL.value("lda", "s_max")), max(det["h_valve"], det["h_pressure"], det["h2"])
                                 + det["lclip"])  # fmt: skip
    dv, dp, db = c[lda_detector.K_DV1], c[lda_detector.K_DP1], c[lda_detector.K_DB1]
    for name, a, b in (("valve", 0.0, dv), ("valve/pressure", dv, dp), ("both-valve", 0.0, db - dv),
                       ("both-pressure", 0.0, db - dp)):  # fmt: skip
        if not abs(b - a) >= lda_detector.DB_MIN:
            raise ConfigError("lda_cal", f"class levels {name} are {abs(b - a):.3g} apart on z1 (at least "
                                         f"{lda_detector.DB_MIN}: the LLR divides by their difference)")  # fmt: skip
    c[lda_detector.K_INV_DV1] = 1.0 / dv
    c[lda_detector.K_APB_VP] = dv + dp
    c[lda_detector.K_INV_VP] = 1.0 / (dp - dv)
    c[lda_detector.K_DBV] = db - dv
    c[lda_detector.K_INV_DBV] = 1.0 / (db - dv)
    c[lda_detector.K_DBP] = db - dp
    c[lda_detector.K_INV_DBP] = 1.0 / (db - dp)
    c[lda_detector.K_INV_N] = 0.0
    for k in range(1, 2 * lda_detector.HALF_MAX + 1):
        c[lda_detector.K_INV_N + k] = 1.0 / k
    zb = z_bound(w, x0)
    if not zb <= lda_detector.Z_MAX:
        raise ConfigError("lda_cal", f"the projection reaches |z| = {zb:.4g} inside the accepted input range "
                                     f"(at most lda.z_max = {lda_detector.Z_MAX:g})")  # fmt: skip
    bad = lda_detector.CALIB.out_of_range(c)
    if bad:
        raise ConfigError("lda_cal", "detector constants out of range: " + ", ".join(bad))
    return c.astype(dtype)


def z_bound(w: np.ndarray, x0: np.ndarray) -> float:
    """Largest |z| = |W (x - x0)| over the input check's accepted (y1, theta_cmd) box (at a corner: z is affine)."""
    u = CAL.TABLE["uio"]
    ys = (float(u["in_y1_min"].value), float(u["in_y1_max"].value))
    ts = (float(u["in_th_min"].value), float(u["in_th_max"].value))
    return max(float(np.abs(w @ (np.array([y, t]) - x0)).max()) for y in ys for t in ts)


def load_array(path: str | Path | None = None, dtype=np.float64) -> np.ndarray:
    """The core's constant array (what MonitorCore and lda_detector.step take) from a calibration file, by
    default the shipped one: ``cal_array(load(path), dtype)``."""
    return cal_array(load(path), dtype)


def load_arrays(path: str | Path | None = None, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Both constant arrays (float in dtype, integer int64) from a calibration file, by default the shipped one."""
    cal = load(path)
    return cal_array(cal, dtype), cal_int(cal)
