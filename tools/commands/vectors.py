"""`idlemon vectors --out DIR`: golden test vectors for an ECU port: the whole monitor step (tools/golden.py:
scenarios call by call, float64 and float32, every state word) and the model-based core per block.

From one fixed scenario (seed 7, cold start z = 0.5, kv0 = 0.99, a 10 Nm load 4.0-6.5 s, valve fault at 3.2 s,
pressure fault at 5.5 s, 2-8 s kept = 1200 frames) this writes, per block, a CSV of every frame's inputs and
the expected outputs and state after the frame, and a CSV of the block's constant array. The composition file
(model_fdi.csv) has bad frames injected (NaN, inf, out of range, skipped and repeated ticks, a long gap). Beside
them: the data-driven detector alone on the same run with missing ticks (lda.csv), the J1979 handler alone under a
low-MID mode 06 table (obd_j1979.csv), the fixed-point builds. The layout is described in README.md, written next
to the files. Floats are written with 17 significant digits (exact float64).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from idlemon.errors import ConfigError

N_FRAMES = 1200


def _scenario_row() -> np.ndarray:
    from idlemon.simbench import scenarios as S

    row = S.blank_row(seed=7)
    row[S.COL_Z] = 0.5
    row[S.COL_KV0] = 0.99
    row[S.COL_T_VALVE] = 3.2
    row[S.COL_T_PRESS] = 5.5
    row[S.COL_ON1], row[S.COL_OFF1] = 4.0, 6.5
    row[S.COL_DURATION] = 8.0
    return row


def _bad_frames(y1, y2, th, ticks):
    """Inject the bad input the core must reject or re-anchor on (in place); returns a list of (frame, what)."""
    y1[150] = math.nan
    y2[151] = math.inf
    th[300] = 16.0  # above the 15 % range
    y1[301] = 5.0  # below the 10 kPa range
    ticks[450:] += 2  # two ticks skipped before frame 450
    ticks[600] = ticks[599]  # a repeated tick
    ticks[900:] += 60  # a long gap (61 ticks, above gap_reset): the composition restarts its observers
    return [(150, "y1 NaN"), (151, "y2 inf"), (300, "theta out of range"), (301, "y1 out of range"),
            (450, "2 ticks skipped"), (600, "repeated tick"), (900, "60 ticks skipped")]  # fmt: skip


def _g(x) -> str:
    if isinstance(x, str):
        return x
    return repr(float(x)) if isinstance(x, (float, np.floating)) else str(int(x))


def _write(path: Path, header: list[str], rows) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            w.writerow([_g(x) for x in r])


def _write_cal(path: Path, cal: np.ndarray, names: list[str]) -> None:
    _write(path, ["index", "name", "value"], ([i, names[i], cal[i]] for i in range(cal.size)))
    # csv writer quoted nothing: names are identifiers


def _layout_names(mod, prefix: str, n: int) -> list[str]:
    names = [f"{prefix}{i}" for i in range(n)]
    for k, v in vars(mod).items():
        if k.startswith(prefix) and isinstance(v, int) and 0 <= v < n and not k.startswith(prefix + "_"):
            names[v] = k
    return names


def _composed_names(model_fdi, IC, uio, smo, cusum) -> tuple[list[str], list[str], list[str]]:
    """Names of the composition's float state, int state and cal entries, blocks' entries prefixed."""
    f = _layout_names(model_fdi, "F_", model_fdi.NF)
    blocks = ((uio, model_fdi.F_UIO, "UIO_"), (smo, model_fdi.F_SMO, "SMO_"), (cusum, model_fdi.F_CV, "CV_"),
              (cusum, model_fdi.F_CP, "CP_"), (cusum, model_fdi.F_CVL, "CVL_"),
              (cusum, model_fdi.F_CPL, "CPL_"))  # fmt: skip
    for mod, off, pre in blocks:
        for i, nm in enumerate(_layout_names(mod, "S_", mod.NS)):
            f[off + i] = pre + nm
    ii = _layout_names(model_fdi, "I_", model_fdi.NI)
    for i, nm in enumerate(_layout_names(IC, "I_", IC.NI)):
        ii[model_fdi.I_IC + i] = "IC_" + nm
    k = _layout_names(model_fdi, "K_", model_fdi.NC)
    blocks = ((IC, model_fdi.K_IC, "IC_", IC.NC), (uio, model_fdi.K_UIO, "UIO_", uio.NC),
              (smo, model_fdi.K_SMO, "SMO_", smo.NC), (cusum, model_fdi.K_CV, "CV_", cusum.NC),
              (cusum, model_fdi.K_CP, "CP_", cusum.NC), (cusum, model_fdi.K_CVL, "CVL_", cusum.NC),
              (cusum, model_fdi.K_CPL, "CPL_", cusum.NC))  # fmt: skip
    for mod, off, pre, n in blocks:
        for i, nm in enumerate(_layout_names(mod, "C_", n)):
            k[off + i] = pre + nm
    return f, ii, k


def generate(out: Path, monitor: bool = True) -> list[Path]:
    """Write every vector file into out (monitor=False: the per-block files only); returns their paths."""
    from idlemon.firmware.core import cusum, model_fdi, smo, uio
    from idlemon.firmware.core import input_check as IC
    from idlemon.simbench import plant

    out.mkdir(parents=True, exist_ok=True)
    b = plant.simulate_batch(_scenario_row()[None, :])
    y1, y2, th = (np.array(a[0, :N_FRAMES]) for a in (b.y1, b.y2, b.theta))
    ticks = np.arange(N_FRAMES, dtype=np.int64)
    written = []

    # ---- clean composition run: gives every block its inputs
    cal = model_fdi.make_cal()
    cal_i = model_fdi.make_cal_i()
    st, ist = model_fdi.make_state()
    trace = np.empty((N_FRAMES, model_fdi.NF))
    for k in range(N_FRAMES):
        model_fdi.step(st, ist, cal, cal_i, y1[k], y2[k], th[k], int(ticks[k]))
        trace[k] = st
    p0, n0, th0 = cal[model_fdi.K_P0], cal[model_fdi.K_N0], cal[model_fdi.K_TH0]

    # ---- UIO and SMO, driven directly (frame 0 initialises, like the composition)
    cu, cs = cal[model_fdi.K_UIO:model_fdi.K_SMO].copy(), cal[model_fdi.K_SMO:model_fdi.K_CV].copy()
    su, ss = np.zeros(uio.NS), np.zeros(smo.NS)
    urows, srows = [], []
    for k in range(N_FRAMES):
        pc = y1[k] - p0 - trace[k, model_fdi.F_BHAT]
        n, u = y2[k] - n0, th[k] - th0
        if k == 0:
            uio.init(su, cu, pc, n)
            smo.init(ss, cs, pc, n)
            w = 0.0
            urows.append([k, "init", pc, n, u, w, *su])
            srows.append([k, "init", n, u, w, 0.0, *ss])
            continue
        w = uio.step(su, cu, pc, n, u)
        urows.append([k, "step", pc, n, u, w, *su])
        rn = smo.step(ss, cs, n, u, w)
        srows.append([k, "step", n, u, w, rn, *ss])
    un = _layout_names(uio, "S_", uio.NS)
    sn = _layout_names(smo, "S_", smo.NS)
    _write(out / "uio.csv", ["frame", "op", "p", "n", "u", "out_w", *("st_" + x for x in un)], urows)
    _write(out / "smo.csv", ["frame", "op", "n", "u", "w", "out_r_n", *("st_" + x for x in sn)], srows)
    _write_cal(out / "uio_cal.csv", cu, _layout_names(uio, "C_", uio.NC))
    _write_cal(out / "smo_cal.csv", cs, _layout_names(smo, "C_", smo.NC))
    written += [out / x for x in ("uio.csv", "smo.csv", "uio_cal.csv", "smo_cal.csv")]

    # ---- the two CUSUMs on the composition's residuals (from the end of the warm-up)
    k0 = int(cal_i[model_fdi.KI_N_WARM]) + 1
    for name, kc, col in (("valve", model_fdi.K_CV, model_fdi.F_RV), ("pressure", model_fdi.K_CP, model_fdi.F_RPB)):
        cc = cal[kc:kc + cusum.NC].copy()
        sc = np.zeros(cusum.NS)
        cusum.init(sc, cc)
        rows = []
        for k in range(k0, N_FRAMES):
            a = cusum.step(sc, cc, trace[k, col])
            rows.append([k, trace[k, col], int(a), sc[0]])
        _write(out / f"cusum_{name}.csv", ["frame", "r", "out_alarm", "st_S_S"], rows)
        _write_cal(out / f"cusum_{name}_cal.csv", cc, _layout_names(cusum, "C_", cusum.NC))
        written += [out / f"cusum_{name}.csv", out / f"cusum_{name}_cal.csv"]

    # ---- input check and composition with bad frames
    y1b, y2b, thb, tb = y1.copy(), y2.copy(), th.copy(), ticks.copy()
    bad = _bad_frames(y1b, y2b, thb, tb)
    ci = cal[model_fdi.K_IC:model_fdi.K_UIO].copy()
    iist = IC.make_state()
    irows = []
    for k in range(N_FRAMES):
        s = IC.step(iist, ci, y1b[k], y2b[k], thb[k], int(tb[k]))
        irows.append([k, int(tb[k]), y1b[k], y2b[k], thb[k], s, *iist])
    inames = _layout_names(IC, "I_", IC.NI)
    _write(out / "input_check.csv", ["frame", "tick", "y1", "y2", "theta", "out_status", *("ist_" + x for x in inames)],
           irows)  # fmt: skip
    _write_cal(out / "input_check_cal.csv", ci, _layout_names(IC, "C_", IC.NC))
    st, ist = model_fdi.make_state()
    mrows = []
    for k in range(N_FRAMES):
        d = model_fdi.step(st, ist, cal, cal_i, y1b[k], y2b[k], thb[k], int(tb[k]))
        mrows.append([k, int(tb[k]), y1b[k], y2b[k], thb[k], d, *st, *ist])
    fn, inn, kn = _composed_names(model_fdi, IC, uio, smo, cusum)
    _write(out / "model_fdi.csv", ["frame", "tick", "y1", "y2", "theta", "out_decision", *("st_" + x for x in fn),
                                   *("ist_" + x for x in inn)], mrows)  # fmt: skip
    _write_cal(out / "model_fdi_cal.csv", cal, kn)
    with open(out / "bad_frames.csv", "w") as f:
        f.write("frame,what\n" + "".join(f"{k},{w}\n" for k, w in bad))
    written += [out / x for x in ("input_check.csv", "input_check_cal.csv", "model_fdi.csv", "model_fdi_cal.csv",
                                  "bad_frames.csv")]  # fmt: skip
    written += _fixed_vectors(out, y1, y2, th, inn)
    written += _lda_vectors(out, y1, y2, th, ci)
    written += _obd_vectors(out)
    written += _csem_vectors(out)
    written += _dtc_vectors(out)
    if monitor:
        written += monitor_vectors(out)
    (out / "README.md").write_text(README)
    written.append(out / "README.md")
    return written


MONITOR_FILES = {"monitor_f64.txt.gz": np.float64, "monitor_f32.txt.gz": np.float32}


def monitor_vectors(out: Path) -> list[Path]:
    """The whole monitor step's golden vectors (tools/golden.py), one file per float type, and the fixed-point
    monitor's (tools/golden_fixed.py, the same scenarios)."""
    from idlemon.tools import golden, golden_fixed

    written = []
    for name, dtype in MONITOR_FILES.items():
        golden.write(out / name, golden.generate(dtype))
        written.append(out / name)
    golden.write(out / golden_fixed.FILE, golden_fixed.generate())
    golden.write(out / golden_fixed.EST_FILE, golden_fixed.generate(estimator=True))
    written += [out / golden_fixed.FILE, out / golden_fixed.EST_FILE]
    return written


def _fixed_vectors(out: Path, y1, y2, th, inn: list[str]) -> list[Path]:
    """The fixed-point core (firmware_py/core/fixed) on the same run's raw integers, with raw bad frames."""
    from idlemon.firmware.core.fixed import model_fdi_q as MQ
    from idlemon.firmware.core.fixed import qspec as QS

    r1, r2, r3 = MQ.raw_inputs(y1, y2, th)
    ticks = np.arange(N_FRAMES, dtype=np.int64)
    r1[300] = 500  # 5 kPa: below the accepted range
    r3[301] = 16000  # 16 %: above it
    r2[302] = 1000  # 250 rpm: below it
    ticks[450:] += 2  # two ticks skipped before frame 450
    ticks[600] = ticks[599]  # a repeated tick
    qc = MQ.make_cal()
    qs, ist = MQ.make_state()
    rows = []
    for k in range(N_FRAMES):
        d = MQ.step(qs, ist, qc, int(r1[k]), int(r2[k]), int(r3[k]), int(ticks[k]))
        rows.append([k, int(ticks[k]), int(r1[k]), int(r2[k]), int(r3[k]), d, *(int(x) for x in qs),
                     *(int(x) for x in ist)])  # fmt: skip
    _write(out / "model_fdi_fixed.csv", ["frame", "tick", "y1_raw", "y2_raw", "theta_raw", "out_decision",
                                         *("qs_" + x for x in QS.QSTATE.names()), *("ist_" + x for x in inn)],
           rows)  # fmt: skip
    _write(out / "model_fdi_fixed_cal.csv", ["index", "name", "value"],
           ([i, n, int(qc[i])] for i, n in enumerate(QS.QCALIB.names())))  # fmt: skip
    return [out / "model_fdi_fixed.csv", out / "model_fdi_fixed_cal.csv", *_lda_fixed_vectors(out, r1, r2, r3, ticks),
            *_estimator_fixed_vectors(out, r1, r2, r3, ticks)]


def estimator_fixed_segments(r1, r2, r3, ticks):
    """The fixed-point fault estimator's two segments: (cycle, y1_raw, y2_raw, theta_raw, ticks) arrays; cycle 1 the
    raw frames of model_fdi_fixed.csv (bad frames included), cycle 2 the clean frames again from the learned values
    of cycle 1, marked valid (its key-on check) with a 0.2 kPa MAP step from frame 900 (below the jump gate: the
    step GLR's)."""
    c2 = r1.copy()
    for k in (300,):
        c2[k] = c2[k - 1]
    r3c, r2c = r3.copy(), r2.copy()
    r3c[301], r2c[302] = r3c[300], r2c[301]
    c2[900:] += 20
    return [(1, r1, r2, r3, ticks), (2, c2, r2c, r3c, np.arange(N_FRAMES, dtype=np.int64))]


def _estimator_fixed_vectors(out: Path, r1, r2, r3, ticks) -> list[Path]:
    """The fixed-point fault estimator (estimator_q, its raw input check included): two cycles, the second from the
    first's learned values (estimator_fixed_segments)."""
    from idlemon.firmware.core.fixed import estimator_q as EQ
    from idlemon.firmware.core.fixed import qspec as QS

    qc = EQ.make_cal()
    qs, ist = EQ.make_state()
    rows = []
    lv = np.zeros(4, np.int64)
    for cycle, a, b, c, t in estimator_fixed_segments(r1, r2, r3, ticks):
        if cycle > 1:
            EQ.learned(qs, ist, qc, lv)
            lv[3] = 1  # L_VALID: taken as valid (cycle 1's valve alarm came before its 2 s of healthy testing)
            EQ.reset_learned(qs, ist, qc, lv)
        for k in range(N_FRAMES):
            d = EQ.step(qs, ist, qc, int(a[k]), int(b[k]), int(c[k]), int(t[k]))
            rows.append([cycle, k, int(t[k]), int(a[k]), int(b[k]), int(c[k]), d, *(int(x) for x in qs),
                         *(int(x) for x in ist)])  # fmt: skip
    _write(out / "estimator_fixed.csv", ["cycle", "frame", "tick", "y1_raw", "y2_raw", "theta_raw", "out_decision",
                                         *("qs_" + x for x in QS.QESTATE.names()),
                                         *("ist_" + x for x in QS.QEISTATE.names())], rows)  # fmt: skip
    _write(out / "estimator_fixed_cal.csv", ["index", "name", "value"],
           ([i, n, int(qc[i])] for i, n in enumerate(QS.QECALIB.names())))  # fmt: skip
    return [out / "estimator_fixed.csv", out / "estimator_fixed_cal.csv"]


def _lda_fixed_vectors(out: Path, r1, r2, r3, ticks) -> list[Path]:
    """The fixed-point data-driven detector (lda_q, its raw input check included) on the same raw frames."""
    from idlemon.firmware.core import input_check as IC
    from idlemon.firmware.core import lda_detector as L
    from idlemon.firmware.core.fixed import lda_q as LQ
    from idlemon.firmware.core.fixed import qspec as QS

    qc = LQ.make_cal()
    qf, si, ist = LQ.new_state()
    LQ.init(qf, si, qc)
    IC.reset(ist)
    rows = []
    for k in range(N_FRAMES):
        st = LQ.step(qf, si, qc, ist, int(r1[k]), int(r2[k]), int(r3[k]), int(ticks[k]))
        rows.append([k, int(ticks[k]), int(r1[k]), int(r2[k]), int(r3[k]), st, *(int(x) for x in qf),
                     *(int(x) for x in si), *(int(x) for x in ist)])  # fmt: skip
    _write(out / "lda_fixed.csv", ["frame", "tick", "y1_raw", "y2_raw", "theta_raw", "out_status",
                                   *("qf_" + x for x in QS.QLSTATE.names()), *("si_" + x for x in L.ISTATE.names()),
                                   *("ic_" + x for x in IC.STATE.names())], rows)  # fmt: skip
    _write(out / "lda_fixed_cal.csv", ["index", "name", "value"],
           ([i, n, int(qc[i])] for i, n in enumerate(QS.QLCALIB.names())))  # fmt: skip
    return [out / "lda_fixed.csv", out / "lda_fixed_cal.csv"]


def lda_run(y1, y2, th, ticks, ical):
    """The data-driven detector alone (lda_detector.step: its input check then step_checked, as a host running this
    detector alone calls it) from init, on the shipped LDA calibration; rows of inputs, status, states."""
    from idlemon.firmware.core import input_check as IC
    from idlemon.firmware.core import lda_detector as L
    from idlemon.firmware.host import lda_cal

    cal = lda_cal.load_array(dtype=np.float64)
    cali = lda_cal.cal_int(lda_cal.load())
    sf = np.zeros(L.STATE.size)
    si = np.zeros(L.ISTATE.size, dtype=np.int64)
    L.init(sf, si, cal, cali)
    ist = IC.make_state()
    rows = []
    for k in range(len(ticks)):
        st = L.step(sf, si, cal, cali, ist, ical, y1[k], y2[k], th[k], int(ticks[k]))
        rows.append([k, int(ticks[k]), y1[k], y2[k], th[k], int(st), *sf, *(int(x) for x in si),
                     *(int(x) for x in ist)])  # fmt: skip
    return rows


def lda_ticks(n: int) -> np.ndarray:
    """The LDA file's ticks: 3 skipped before frame 400 (inside a half-frame), 120 before frame 800 (more than a
    whole half-frame of 50: the frame restarts)."""
    t = np.arange(n, dtype=np.int64)
    t[400:] += 3
    t[800:] += 120
    return t


def _lda_vectors(out: Path, y1, y2, th, ical) -> list[Path]:
    from idlemon.firmware.core import input_check as IC
    from idlemon.firmware.core import lda_detector as L

    rows = lda_run(y1, y2, th, lda_ticks(N_FRAMES), ical)
    _write(out / "lda.csv", ["frame", "tick", "y1", "y2", "theta", "out_status", *("sf_" + x for x in L.STATE.names()),
                             *("si_" + x for x in L.ISTATE.names()), *("ic_" + x for x in IC.STATE.names())],
           rows)  # fmt: skip
    return [out / "lda.csv"]


def csem_cases() -> list[tuple]:
    """The C-semantics helpers (firmware_py/core/csem.py) at their edges: (function, arguments...). A port's own
    helpers (rounding, the 32-bit clock, the modulo of a counter difference, saturation) must give the same."""
    from idlemon.firmware.core import csem

    mx, mn = csem.I32_MAX, csem.I32_MIN
    return [("round_half_up", 3200.5), ("round_half_up", 3199.5), ("round_half_up", -0.5), ("round_half_up", -1.5),
            ("round_half_up", -2.5000000000000004), ("round_half_up", 0.49999999999999994),
            ("round_half_up", 2.4999999999999996), ("round_half_up", 1e9 + 0.5),
            ("u32", -1), ("u32", (1 << 32) + 5), ("u32", 123),
            ("elapsed_ms", 5, (1 << 32) - 5), ("elapsed_ms", 0, 1), ("elapsed_ms", mx, 0), ("elapsed_ms", 1 << 31, 0),
            ("elapsed_ms", 1000, 1000),
            ("mod_nonneg", -3, 10), ("mod_nonneg", 13, 10), ("mod_nonneg", 0, 10), ("mod_nonneg", -9, 10),
            ("sat_add", 5, 3), ("sat_add", mx - 10, 5), ("sat_add", mx - 10, 10), ("sat_add", mx - 1, 2),
            ("sat_add", mx, 0), ("sat_add", mx, 7),
            ("sat_i32", 5), ("sat_i32", -5), ("sat_i32", mx), ("sat_i32", mx + 1), ("sat_i32", mn),
            ("sat_i32", mn - 1)]  # fmt: skip


def csem_run(cases) -> list[list]:
    from idlemon.firmware.core import csem

    return [[k, fn, *(list(args) + [""])[:2], getattr(csem, fn)(*args)] for k, (fn, *args) in enumerate(cases)]


def _csem_vectors(out: Path) -> list[Path]:
    _write(out / "csem.csv", ["case", "function", "a", "b", "result"], csem_run(csem_cases()))
    return [out / "csem.csv"]


# The J1979 handler alone (obd_service.j1979_k, the entry of a host that serves J1979 only): its own checks that the
# dispatcher (uds_service.handle_k) makes first, mode 06 under a test table whose MIDs sit low in the MID range
# (31 .. 33: the bitmap MIDs 40 .. E0 chain to nothing, a table an integrator may ship), and service 22 in a buffer
# of the least size (MIN_ANSWER): two FD01 records fill 63 of its 64 bytes, so that the record of each kind of DID
# after them does not fit (NRC 14), with the live values of OBD_LIVE available. Each request: (request bytes,
# n_req, functional, buffer length, uds_dids, live: 0 none available, 1 OBD_LIVE).
OBD_MIDS = {0xE1: 0x31, 0xE2: 0x32, 0xE3: 0x33}
OBD_LIVE_NAMES = ("map_kpa", "rpm", "speed_kph", "coolant_c", "iac_pct", "engine_running", "frames_rx",
                  "frames_rejected", "frame_gaps", "alarms", "supervision", "enable")  # fmt: skip
OBD_LIVE = (35.5, 800.25, 12.0, 85.0, 4.9, True, 1000, 7, 3, 2, tuple(range(101, 111)), (900, 25))
OBD_FILL_DIDS = (0xF40C, 0xF40B, 0xF400, 0xF41C, 0xF800, 0xF802, 0xF600, 0xF631, 0xFD00, 0xFD01, 0xFD02, 0xFD03,
                 0xFD04, 0xFD05)  # fmt: skip


def obd_requests(max_answer: int | None = None, min_answer: int | None = None) -> list[tuple]:
    from idlemon.firmware.core import obd_service

    full = max_answer or obd_service.MAX_ANSWER
    least = min_answer or obd_service.MIN_ANSWER
    reqs = [(b"\x01\x00", 0, 0, full, 0, 0), (b"\x01\x00", 2, 0, least - 1, 0, 0),  # empty request, short buffer
            (b"\x41\x00", 2, 0, full, 0, 0), (b"\x7f\x01\x11", 3, 0, full, 0, 0), (b"\x46\x00", 2, 1, full, 0, 0),
            (b"\x01\x00", 2, 0, full, 0, 0), (b"\x01\x00", 2, 0, least, 0, 0)]  # echoes silent; plain requests
    for mids in ((0x00,), (0x20,), (0x40,), (0xE0,), (0x00, 0x20, 0x40, 0xE0), (0x40, 0x60)):
        reqs.append((bytes([0x06, *mids]), 1 + len(mids), 0, full, 0, 0))
    for mid in (0x31, 0x32, 0x33, 0xE1):
        reqs.append((bytes([0x06, mid]), 2, 0, full, 0, 0))
    for did in (0xF600, 0xF620, 0xF640, 0xF631, 0xF6E1):
        for fn in (0, 1):
            reqs.append((bytes([0x22, did >> 8, did & 0xFF]), 3, fn, full, 1, 0))
    reqs.append((b"\x22\xf6\x00\xf6\x20\xf6\x40\xf6\x31", 9, 0, full, 1, 0))
    fill = b"\x22\xfd\x01\xfd\x01"
    reqs.append((fill, 5, 0, least, 1, 1))  # 63 bytes: fits
    for did in OBD_FILL_DIDS:
        req = fill + did.to_bytes(2, "big")
        reqs.append((req, 7, 0, least, 1, 1))  # 14
        reqs.append((req, 7, 0, full, 1, 1))  # the whole answer
    reqs.append((fill + b"\xfd\x00", 7, 1, least, 1, 1))  # 14 to a functional request too
    return reqs


def obd_low_mid_table():
    """The shipped calibration table with the mode 06 tests' MIDs moved to OBD_MIDS."""
    import dataclasses

    from idlemon.firmware.core.calibration import TABLE

    sec = dict(TABLE["dtc"])
    for k, c in sec.items():
        if k.startswith("mid_"):
            sec[k] = dataclasses.replace(c, value=OBD_MIDS[int(c.value)])
    return {**TABLE, "dtc": sec}


def obd_j1979_run(requests=None) -> tuple[list[list], object]:
    """Each request through j1979_k on a fresh DTC memory of the low-MID table and fresh live arrays: rows of the
    request and its answer ("-" = silent); and the DTC calibration used."""
    from idlemon.firmware.core import dtc, live, obd_service, uds_service

    cal = dtc.make_cal(obd_low_mid_table())
    st = dtc.init(cal)
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(), uds_service.make_cal())
    rows = []
    for k, (req, n_req, fn, buf, uds, lv) in enumerate(requests or obd_requests()):
        lf, li = live.make(np.float64)
        if lv:
            obd_service.fill_live(obd_service.Live(*OBD_LIVE), lf, li)
        r = obd_service.request_array(req)
        out = np.zeros(buf, dtype=np.uint8)
        n = obd_service.j1979_k(r, n_req, bool(fn), st.d, st.g, st.m, cal.c, cal.mon, lf, li, ci, cb, out, uds)
        rows.append([k, uds, fn, n_req, buf, lv, req.hex(), bytes(out[:n]).hex() if n else "-"])
    return rows, cal


def _obd_vectors(out: Path) -> list[Path]:
    from idlemon.firmware.core import dtc

    rows, cal = obd_j1979_run()
    _write(out / "obd_j1979.csv", ["case", "uds_dids", "functional", "n_req", "buffer", "live", "request", "answer"],
           rows)  # fmt: skip
    _write(out / "obd_j1979_live.csv", ["name", "value"],
           ([n, ";".join(map(str, v)) if isinstance(v, tuple) else int(v) if isinstance(v, bool) else v]
            for n, v in zip(OBD_LIVE_NAMES, OBD_LIVE, strict=True)))  # fmt: skip
    _write(out / "obd_j1979_mon.csv", ["test", "mid", "tid", "uasid"],
           ([j, f"{int(m[dtc.MC_MID]):02x}", f"{int(m[dtc.MC_TID]):02x}", f"{int(m[dtc.MC_UASID]):02x}"]
            for j, m in enumerate(cal.mon)))  # fmt: skip
    return [out / "obd_j1979.csv", out / "obd_j1979_mon.csv", out / "obd_j1979_live.csv"]


# The DTC memory alone through its raw API (dtc.report_raw / set_monitor_raw, cycle start and end, clear: the C
# API's idm_dtc_report_raw, idm_dtc_set_monitor_raw ...), as a host that runs the memory on its own calls it: entry
# indexes outside the table (the monitor passes its own constants), mode 06 raw values outside a test's 16-bit
# range (clipped, or refused where clipping would change the verdict), beside a life cycle to the MIL.
# Each operation: (op, args); the freeze-frame values of DTC_FF.
DTC_FF = (2246, 3201, 0, 490, 60, -32768, -32768)  # FF_NA: the estimates not available


def dtc_ops() -> list[tuple]:
    from idlemon.firmware.core import dtc

    sg = next(j for j in range(dtc.N_MON) if dtc.make_cal().mon[j, dtc.MC_SIGNED])  # a signed test
    return [("report_raw", -1, 1, 0), ("report_raw", dtc.N_DTC, 1, 0), ("cycle_start", 1),
            ("report_raw", dtc.VALVE, 1, 100), ("report_raw", dtc.VALVE, 1, 200),
            ("set_monitor_raw", 0, 150, 1, 0, 0, 100), ("set_monitor_raw", 0, -5, 0, 1, 0, 100),
            ("set_monitor_raw", 0, 70000, 1, 0, 0, 65535), ("set_monitor_raw", 0, 70000, 1, 0, 0, 100),
            ("set_monitor_raw", sg, -40000, 0, 1, -100, 100), ("set_monitor_raw", sg, -40000, 0, 1, -32768, 100),
            ("set_monitor_raw", sg, -40000, 0, 0, -100, 100),
            ("set_monitor_raw", sg, 40000, 1, 0, -100, 100), ("set_monitor_raw", sg, -150, 0, 1, -100, 100),
            ("set_monitor_raw", sg, 50, 0, 0, -100, 100), ("set_monitor_raw", 0, 10, 0, 1, 10, 100),
            ("cycle_end", 1), ("cycle_start", 2),
            ("report_raw", dtc.VALVE, 1, 1100), ("report_raw", -7, 0, 1200), ("report_raw", dtc.VALVE, 0, 1300),
            ("report_raw", dtc.VALVE, 0, 1900), ("cycle_end", 0), ("clear",), ("report_raw", dtc.N_DTC + 3, 1, 2000)]


def dtc_run(ops=None) -> tuple[list[list], list[str]]:
    """Each operation on one memory from ``dtc.init``: rows of the operation, its result and every word of the
    memory (d, g, m) after it; and those words' names."""
    from idlemon.firmware.core import dtc

    st = dtc.init(dtc.make_cal())
    names = ([f"d{i}_{n}" for i in range(dtc.N_DTC) for n in _layout_names(dtc, "D_", dtc.D_N)]
             + _layout_names(dtc, "G_", dtc.G_N)
             + [f"m{j}_{n}" for j in range(dtc.N_MON) for n in _layout_names(dtc, "M_", dtc.M_N)])  # fmt: skip
    rows = []
    for k, (op, *a) in enumerate(ops or dtc_ops()):
        if op == "report_raw":
            res = str(dtc.report_raw(st, a[0], bool(a[1]), a[2], DTC_FF))
        elif op == "set_monitor_raw":
            res = str(dtc.set_monitor_raw(st, a[0], a[1], bool(a[2]), bool(a[3]), a[4], a[5]))
        elif op == "cycle_start":
            res = ";".join(str(int(x)) for x in dtc.operation_cycle_start(st, a[0]))
        elif op == "cycle_end":
            res = ";".join(str(int(x)) for x in dtc.operation_cycle_end(st, bool(a[0])))
        else:
            dtc.clear(st)
            res = ""
        rows.append([k, op, ";".join(map(str, a)), res, *st.d.ravel(), *st.g, *st.m.ravel()])
    return rows, names


def _dtc_vectors(out: Path) -> list[Path]:
    rows, names = dtc_run()
    _write(out / "dtc_raw.csv", ["step", "op", "args", "result", *names], rows)
    return [out / "dtc_raw.csv"]


README = """# Golden test vectors of the monitor core

## The whole monitor step: `monitor_f64.txt.gz`, `monitor_f32.txt.gz`, `monitor_q.txt.gz`

Scenarios through the monitor step (`monitor.step` / `tick`, the OBD dispatcher and `poll_clear`), call by call:
the raw inputs, the event bits, the OBD answers, every state, output and live-value word after each call (changed
words; the first dump of a scenario is complete) and the DTC memory's NVM image when it changes; floats as IEEE
bit patterns in hex, so a port compares bit for bit. One file per float type of the detectors (float64, float32).
gzip-compressed text (`gunzip -k` gives the plain file); the record format and how to replay it:
docs/porting.md, "Golden vectors of the monitor step". tests/core/test_monitor_vectors.py regenerates both and
compares them byte for byte; tests/cport/test_c_monitor_vectors.py replays the float32 set through the C monitor.
`monitor_q.txt.gz` is the fixed-point monitor's (firmware_py/core/fixed/monitor_q.py, tools/golden_fixed.py): the
same scenarios, integer words only (`FLOAT q`); tests/core/test_monitor_q_vectors.py regenerates it,
tests/cport/test_c_monitor_q_vectors.py replays it through the C fixed-point monitor. `monitor_q_est.txt.gz`: the
two scenarios that switch the fault estimator on, through the fixed-point monitor with its estimator, its arrays
`se` / `ce` recorded too (tests/core/test_monitor_q_est_vectors.py).

23 scenarios (tools/golden.py `scenarios()`; the list with what each drives: docs/porting.md), 29,865 calls per
float file (monitor_q.txt.gz: 21 of them, 24,289 calls): the faulty two-cycle drive, gaps and resyncs, the 32-bit
clock, bad frames, out-of-range values, the observers' saturations, MAP jumps, learned values at key-on, the DTC
life cycle, U0100, every OBD service, the DTC sources, calibration variants, restarts from an NVM image, the fault
estimator switched on and its learned values through its key-on check, corner paths, a valve decision that changes
while its test is suspended. monitor_f64.txt.gz 9.2 MB (30 MB of text), monitor_f32.txt.gz 6.6 MB (23 MB).
`idlemon vectors --coverage` measures the core's branch coverage under every file of this folder, these scenarios
and the per-block replays below (98.3 %: 981 of 998 branches; docs/porting.md lists every branch not taken and why
no input reaches it).

## Per block: the model-based core

Written by `idlemon vectors --out DIR` (tools/commands/vectors.py) from one fixed plant run: seed 7, cold start
z = 0.5, kv0 = 0.99, a 10 Nm load from 4.0 to 6.5 s, valve actuator fault (+0.219 %) from 3.2 s, pressure
sensor fault (+1.797 kPa) from 5.5 s; samples 2.000 .. 7.995 s, 1200 frames of 5 ms. A C port replays each
block file from the block's init and compares every frame. tests/core/test_vectors.py replays them against the
Python core.

Format: plain CSV, one header line, comma separated, `\\n` line ends. Floats are float64 written with 17
significant digits (`repr`), so they parse back bit-exactly; integers are decimal. Compare floats with a
relative tolerance of 1e-9 (a port in float32 should use about 1e-4 relative on states and the same decisions
except within one frame of a threshold crossing). Columns named `out_*` are the step's return value, `st_*` /
`ist_*` the float / int64 state array entries after the frame, in layout order (names = the module's index
constants).

Files (block -> columns per frame):
- `input_check.csv`: firmware_py/core/input_check.py `step(ist, cal, y1, y2, theta, tick)`;
  frame, tick, y1 kPa, y2 rpm, theta %, out_status (0 OK, 1 GAP, 2 NaN/inf, 3 range, 4 tick), ist_*.
- `uio.csv`: firmware_py/core/uio.py `step(st, cal, p, n, u)`; frame, op (`init` = `init(st, cal, p, n)`, or
  `step`), p kPa, n rpm, u % (deviations from p0 / n0 / th0), out_w rpm (the speed change over the frame the model
  does not explain, e Ts T_raw; T_raw itself is st_S_TRAW), st_*.
- `smo.csv`: firmware_py/core/smo.py `step(st, cal, n, u, w)`; frame, op, n, u, w (uio.csv's output), out_r_n rpm,
  st_*. Its `init(st, cal, p, n)` takes uio.csv's p and n of frame 0.
- `cusum_valve.csv`, `cusum_pressure.csv`: firmware_py/core/cusum.py `step(st, cal, r)` from `init`;
  frame, r (rpm / kPa), out_alarm (0/1), st_S_S.
- `model_fdi.csv`: firmware_py/core/model_fdi.py `step(st, ist, cal, y1, y2, theta, tick)` from `reset`;
  frame, tick, y1, y2, theta, out_decision (bits 1 valve more air, 2 pressure, 4 rejected, 8 held, 16 valve
  less air, 32 valve test suspended), st_*, ist_*.
- `model_fdi_fixed.csv`: firmware_py/core/fixed/model_fdi_q.py `step(qs, ist, qc, y1_raw, y2_raw, theta_raw,
  tick)` from `reset`, integers only (compare exactly): the same run's signals as the bus's raw integers (0.01 kPa,
  0.25 rpm, 0.001 %), frames 300 / 301 / 302 out of range (MAP 5 kPa, IAC 16 %, speed 250 rpm), two ticks skipped
  before frame 450 and a repeated tick at 600; out_decision, qs_* (the int32 state in the formats of
  docs/porting.md, "Fixed point"), ist_*. `model_fdi_fixed_cal.csv`: its int32 calibration (index, name, value).
- `lda_fixed.csv`: firmware_py/core/fixed/lda_q.py `step(qf, si, qc, ist, y1_raw, y2_raw, theta_raw, tick)` from
  `init` (the data-driven detector, with its raw input check), integers only, on the same raw frames as
  model_fdi_fixed.csv; out_status (bits 1 frame mean, 2 rejected, 4 ticks missing, 8 valve alarm, 16 pressure
  alarm, 32 frame dropped), qf_* (its int32 state), si_* (its integer state), ic_* (the input check's).
  `lda_fixed_cal.csv`: its int32 calibration.
- `estimator_fixed.csv`: firmware_py/core/fixed/estimator_q.py `step(qs, ist, qc, y1_raw, y2_raw, theta_raw, tick)`
  (the fault estimator in fixed point, its raw input check included), integers only, in two cycles: cycle 1 from
  `reset` on the raw frames of model_fdi_fixed.csv; cycle 2 from `reset_learned(qs, ist, qc, learned(cycle 1))` (its
  key-on check; L_VALID set to 1: cycle 1's valve alarm came before the flow factor's 2 s of healthy testing) on the
  same run's clean frames with the MAP reading 0.2 kPa higher from frame 900 (a step below the
  jump gate: the step GLR takes it); cycle, frame, tick, the raw inputs, out_decision (fault_estimator's bits: 1
  valve more air, 2 MAP, 4 rejected, 8 held, 16 valve less air, 32 valve test suspended), qs_* (its int32 state in
  the formats of docs/estimator.md, "Fixed point"), ist_* (its integer state). `estimator_fixed_cal.csv`: its int32
  calibration.
- `lda.csv`: firmware_py/core/lda_detector.py `step(sf, si, cal, cali, ist, ical, y1, y2, theta, tick)` from
  `init` (the data-driven detector as a host running it alone calls it: its input check on input_check_cal.csv's
  constants, then `step_checked`), float64, on the shipped LDA calibration (firmware_py/host's `lda_cal`: the
  trained file), the clean signals with 3 ticks skipped before frame 400 and 120 (more than a half-frame) before
  frame 800; out_status (the ST_* bits), sf_* / si_* (its float / integer state), ic_* (the input check's).
- `obd_j1979.csv`: firmware_py/core/obd_service.py `j1979_k(req, n_req, functional, d, g, m, c, mon, lf, li, ci, cb,
  out, uds_dids)`, the J1979 handler as a J1979-only host calls it (the dispatcher makes its first checks itself),
  each request on a fresh DTC memory (`dtc.init`) and fresh live arrays (`live.make`: nothing available, or those of
  `obd_j1979_live.csv`), the shipped calibration except the mode 06 tests' MIDs, which `obd_j1979_mon.csv` gives (31
  .. 33 instead of E1 .. E3: the bitmap MIDs 40 .. E0 then chain to nothing); case, uds_dids, functional, n_req (0:
  an empty request), buffer (the size of `out`; one below MIN_ANSWER = 64 is refused; service 22 answers 14 when its
  answer is longer), live (0: nothing available, 1: the values of `obd_j1979_live.csv`: name, value, the supervision
  and enable counters `;`-separated in obd_service.SUPERVISION_FIELDS / ENABLE_FIELDS order), request hex, answer
  hex (`-`: silent). `obd_j1979_mon.csv`: that table (test, mid, tid, uasid, hex).
- `csem.csv`: the C-semantics helpers of firmware_py/core/csem.py at their edges (docs/porting.md, "Semantics rules"):
  case, function (`round_half_up(a)` = floor(a + 0.5), `u32(a)`, `elapsed_ms(a, b)` on the 32-bit clock,
  `mod_nonneg(a, b)`, `sat_add(a, b)` saturating at 2^31 - 1, `sat_i32(a)`), a, b (empty for one argument; a
  float for round_half_up, else integers), result (an integer).
- `dtc_raw.csv`: the DTC memory alone through its raw API, as a host that runs it on its own calls it (firmware_py/
  core/dtc.py `report_raw`, `set_monitor_raw`, `operation_cycle_start` / `_end`, `clear`; the C API's
  `idm_dtc_report_raw`, `idm_dtc_set_monitor_raw`, `idm_dtc_cycle_start` / `_end`, `idm_dtc_clear` on the default
  calibration), from `init`: entry indexes outside the table (EV_BAD_INDEX), mode 06 raw values beyond a test's
  16-bit range (clipped: MON_SATURATED; refused where clipping would change the verdict), a value under its lower
  limit whose rounding reached it (kept one under, failing), a life cycle to the MIL
  and a clear; step, op, args (`;`-separated: report_raw idx, failed, tick with the freeze-frame values
  2246, 3201, 0, 490, 60, -32768, -32768; set_monitor_raw j, r, above, below, lo, hi; cycle_start id; cycle_end
  warm-up), result (the EV_* / MON_* bits; per entry, `;`-separated, for the cycle calls), then every word of the
  memory after the call (d{entry}_D_*, G_*, m{test}_M_*). tests/cport/test_c_dtc_vectors.py replays it through the
  C memory.
- `bad_frames.csv`: the bad input injected into input_check.csv and model_fdi.csv (frame, what).
- `*_cal.csv`: the block's constant array (index, name, value).

The block files use the clean signals (no bad frames); the UIO's pressure input is the composition's
accommodated pressure y1 - p0 - b_hat, so it carries the sensor bias only until the jump test takes it.
"""


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("vectors", help="write golden test vectors of the monitor step and of the blocks")
    p.add_argument("--out", metavar="DIR", help="output folder (created)")
    p.add_argument("--set", choices=("all", "monitor", "blocks"), default="all",
                   help="which vectors: the monitor step's and the blocks' (all, default), or one of them")
    p.add_argument("--coverage", action="store_true",
                   help="print the branch coverage of the core's jitted functions that a port runs, under every "
                        "shipped vector: the monitor step's scenarios and the per-block files (NUMBA_DISABLE_JIT=1 "
                        "under coverage.py; about half a minute)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.coverage:
        from idlemon.tools import golden

        golden.coverage_report()
        if args.out is None:
            return 0
    if args.out is None:
        raise ConfigError("out", "give --out DIR (or --coverage)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError("out", f"{out} exists and is not a folder")
    if args.set == "monitor":
        out.mkdir(parents=True, exist_ok=True)
        files = monitor_vectors(out)
    else:
        files = generate(out, monitor=args.set == "all")
    print(f"wrote {len(files)} files to {out}")
    return 0
