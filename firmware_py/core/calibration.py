"""The one table of calibrations of the monitor.

Every gain, threshold, frame ID, DTC code and cycle count of the monitor lives here, with its unit and whether
it is a raw (bus / integer) or scaled (engineering-unit) value. Blocks turn their section into the constant
arrays their step functions take, once, at init; nothing here changes while the monitor runs.

Sections: "frames" (bus IDs, periods, supervision), "uio", "smo", "cusum_model" (model-based detector),
"lda" (data-driven detector), "dtc" (DTC memory and life cycle), "obd" (service handler, identification),
"uds" (OBD on UDS: protocol selection, 3-byte DTCs).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Cal:
    name: str
    value: float | int | str
    unit: str
    kind: str  # "raw" (bus/integer encoding) or "scaled" (engineering units)
    doc: str


def _section(*cals: Cal) -> dict[str, Cal]:
    return {c.name: c for c in cals}


TABLE: dict[str, dict[str, Cal]] = {
    # Each section is filled by the block that owns it; see that block's module for how it is used.
    "frames": _section(
        # Owned by firmware_py/core/frames.py and the bus hosts; must match dbc/idlemon.dbc (tests check it).
        Cal("sensor_id", 0x100, "-", "raw", "EngineSensors frame ID (11-bit): MAP, speed, IAC command, E2E"),
        Cal("sensor_period_ms", 5, "ms", "scaled", "EngineSensors cycle time, one plant sample"),
        Cal("sensor_timeout_ms", 20, "ms", "scaled",
            "gap between EngineSensors frames above which the receiver counts a deadline miss (4 periods)"),
        Cal("sensor_lost_ms", 1250, "ms", "scaled",
            "EngineSensors silence (ignition on) counted as lost communication (U0100 input)"),
        Cal("status_id", 0x200, "-", "raw", "EngineStatus frame ID: ignition, operation cycle, coolant"),
        Cal("status_period_ms", 100, "ms", "scaled", "EngineStatus cycle time (GenMsgCycleTime)"),
        Cal("status_timeout_ms", 500, "ms", "scaled", "EngineStatus silence counted as lost (5 periods)"),
        Cal("harness_id", 0x6F0, "-", "raw", "HarnessCommand frame ID (test harness -> simulator, event)"),
        Cal("truth_id", 0x6F8, "-", "raw", "SimTruth frame ID (ground truth, 5 ms; not for the monitor)"),
        Cal("obd_functional_id", 0x7DF, "-", "raw", "OBD-II functional request ID (ISO 15765-4)"),
        Cal("obd_request_id", 0x7E0, "-", "raw", "OBD-II physical request ID of the monitor ECU"),
        Cal("obd_response_id", 0x7E8, "-", "raw", "OBD-II answer ID of the monitor ECU (request + 8)"),
        Cal("frame_dlc", 8, "byte", "raw", "data length of every idlemon frame"),
        Cal("e2e_crc_poly", 0x1D, "-", "raw", "CRC-8 SAE J1850 polynomial x^8+x^4+x^3+x^2+1"),
        Cal("e2e_crc_init", 0xFF, "-", "raw", "CRC-8 SAE J1850 initial value"),
        Cal("e2e_crc_xorout", 0xFF, "-", "raw", "CRC-8 SAE J1850 final XOR"),
        Cal("e2e_counter_modulo", 16, "-", "raw", "rolling counter counts 0..15 and wraps"),
        Cal("e2e_max_delta_counter", 3, "-", "raw",
            "largest counter step accepted (2..3 = frames lost, counted); larger = wrong sequence"),
    ),
    "uio": _section(
        # Owned by firmware_py/core/uio.py (and input_check.py for the in_* ranges, shared with the LDA detector).
        # The paper's linearised model in scaled deviation units: p = Pm - p0 [kPa], n = N - n0 [rpm],
        # u = theta_cmd - th0 [%]; a12 = C11*A12, b11 = C11*B11, a21 = A21/C11 (kPa instead of kg).
        Cal("a11", -5.5482, "1/s", "scaled", "manifold pole, paper A11"),
        Cal("a12", -0.133472, "kPa/(rpm*s)", "scaled", "speed -> manifold pressure rate, C11*A12"),
        Cal("b11", 33.1991, "kPa/(%*s)", "scaled", "IAC opening -> manifold pressure rate, C11*B11"),
        Cal("a21", 420.487, "rpm/(s*kPa)", "scaled", "manifold pressure -> speed rate, A21/C11"),
        Cal("a22", -0.3349, "1/s", "scaled", "speed pole, paper A22"),
        Cal("e_t", -121.0304, "rpm/(s*Nm)", "scaled", "T_fri+dist -> speed rate, paper E = -30/(J*pi)"),
        Cal("p0", 22.462, "kPa", "scaled", "nominal manifold pressure"),
        Cal("n0", 800.0, "rpm", "scaled", "nominal (set point) speed"),
        Cal("th0", 4.9345, "%", "scaled", "nominal IAC opening of the linear model's equilibrium"),
        Cal("ts", 0.005, "s", "scaled", "frame period the observers are discretised for"),
        # The manifold model the observers run (firmware_py/core/manifold.py): 1 = the filling-and-emptying equations
        # (adiabatic manifold, choked valve flow, speed-density port flow; the constants are the engine model's
        # a1..a5, P0, T0, Vm, Vd, kappa, volumetric efficiency 1.0), 0 = the paper's linearisation above.
        Cal("manifold_model", 1, "enum", "raw", "observers' manifold model: 1 nonlinear, 0 the paper's linear one"),
        Cal("c_thr", 46.870387, "kPa/s", "scaled",
            "valve flow into the manifold: kappa R T0 / Vm * mdot_thr per sqrt(th^2 + thr_b th + thr_c), in kPa/s"),
        Cal("thr_b", -3.5436773, "%", "scaled", "valve flow polynomial a2 / a1"),
        Cal("thr_c", 3.3088566, "%^2", "scaled", "valve flow polynomial a3 / a1"),
        Cal("th_min", 1.772, "%", "scaled", "valve opening below which the flow is the closed valve's leak"),
        Cal("th_max", 15.0, "%", "scaled", "valve opening of the flow model's upper limit"),
        Cal("c_port", 0.0097093549, "1/(rpm*s)", "scaled", "port flow: kappa Vd a4 / (120 Vm)"),
        Cal("p_port", 3.2167371, "kPa", "scaled", "port flow pressure offset a5 / a4"),
        Cal("k1", 20.0, "1/s", "scaled",
            "UIO output injection on the (accommodated) pressure: pole a11 - k1 = -25.5 /s"),
        Cal("tau_t", 0.1, "s", "scaled", "low-pass of the torque estimate for display (Fig. 8)"),
        Cal("in_y1_min", 10.0, "kPa", "scaled", "input check: lowest accepted MAP"),
        Cal("in_y1_max", 100.0, "kPa", "scaled", "input check: highest accepted MAP (about ambient)"),
        Cal("in_y2_min", 300.0, "rpm", "scaled", "input check: lowest accepted speed (below = stalling)"),
        Cal("in_y2_max", 2000.0, "rpm", "scaled", "input check: highest accepted speed (idle model range)"),
        Cal("in_th_min", 0.0, "%", "scaled", "input check: lowest accepted IAC command"),
        Cal("in_th_max", 15.0, "%", "scaled", "input check: highest accepted IAC command (choked-flow model)"),
    ),
    "smo": _section(
        # Owned by firmware_py/core/smo.py. Boundary-layer injection v = rho*sat(r_N/phi); rho/phi = 10 /s.
        Cal("rho", 1500.0, "rpm/s", "scaled", "switching gain (bounds the speed-channel injection)"),
        Cal("phi", 150.0, "rpm", "scaled", "boundary-layer width (linear injection inside, no chattering)"),
        Cal("rn_max", 1000.0, "rpm", "scaled",
            "saturation of the speed error r_N (n_hat = n - r_N): a held speed or command far off the model drives "
            "it to tens of thousands of rpm; the valve test's CUSUM reaches its clamp from 120 rpm"),
    ),
    "cusum_model": _section(
        # Owned by firmware_py/core/model_fdi.py and cusum.py. v_* = valve test on r_v [rpm], p_* = pressure
        # test on r_pb [kPa]: fitted normals (mu0 healthy, mu1 faulty, pooled sigma) and the threshold h.
        # Fits and thresholds: `idlemon bench fdi --method model --seed 0` (fits on validation runs 0..249,
        # thresholds by the ROC on validation runs 0..999; the test half never enters).
        Cal("jump_gate", 0.27, "kPa", "scaled",
            "one-sample pressure step the engine cannot produce (6 sigma of the innovation's noise): a sensor bias"),
        Cal("tau_base", 20.0, "s", "scaled", "time constant of the slow mean of r_N (per-engine offset)"),
        Cal("n_warm", 100, "frames", "raw", "observer warm-up after start/restart: tests held"),
        Cal("n_hold", 4, "frames", "raw", "tests held after a short gap (skipped ticks)"),
        Cal("gap_reset", 40, "ticks", "raw", "gap above which the observers restart"),
        Cal("learn_min_s", 10.0, "s", "scaled",
            "healthy adaptation of the r_N baseline before it is kept as a learned value for the next cycle"),
        Cal("keyon_gate", 0.9, "kPa", "scaled",
            "key-on check: a sensor reading this far below the restored bias means the bias went away"),
        Cal("keyon_gamma_tol", 0.025, "-", "scaled",
            "key-on: the flow factor's new estimate replaces the learned one if within this (a cold engine's "
            "volumetric efficiency is up to 2 % higher), else the learned one stays (a valve fault of the paper's "
            "size moves it by 6 %)"),
        Cal("jump_gate2", 0.2, "kPa", "scaled",
            "... and the innovation's change from the last frame above this: a step, not the manifold's ramp"),
        Cal("tau_gamma", 60.0, "s", "scaled",
            "time constant of the learned valve-flow factor of the manifold model (ambient, volumetric efficiency)"),
        Cal("bhat_max", 20.0, "kPa", "scaled",
            "saturation of the accommodated MAP sensor bias b_hat (counted), and the largest learned bias and "
            "offset restored at key-on"),
        Cal("base_max", 145.0, "rpm", "scaled", "largest learned r_N baseline restored at key-on"),
        Cal("gdev_max", 0.5, "-", "scaled",
            "saturation of the learned valve-flow factor - 1 (cold-start estimate and gradient; counted), and the "
            "largest one restored at key-on (2,500 m of altitude is about -0.26)"),
        Cal("tau_te", 0.3, "s", "scaled", "enable condition: low-pass of the torque estimate"),
        Cal("tau_ts", 3.0, "s", "scaled", "enable condition: slow mean of that torque estimate"),
        Cal("en_torque", 5.0, "Nm", "scaled",
            "valve test suspended while the torque estimate is this far off its slow mean (a load transient)"),
        Cal("en_speed", 60.0, "rpm", "scaled", "... or while the measured speed is this far from the set point"),
        Cal("en_hold_s", 1.0, "s", "scaled", "... and this long after (the transient's tail)"),
        Cal("v_frac", 0.5, "-", "scaled",
            "valve tests' alternative: this share of the fitted fault shift (detects faults of half the size)"),
        Cal("p_frac", 0.5, "-", "scaled", "pressure tests' alternative: this share of the fitted bias"),
        Cal("v_mu0", 0.54308, "rpm", "scaled", "valve residual mean, healthy (fit, validation seed 0)"),
        Cal("v_mu1", 36.1493, "rpm", "scaled", "valve residual mean, first 5 s after onset (fit, seed 0)"),
        Cal("v_sigma", 5.02462, "rpm", "scaled", "valve residual pooled standard deviation (fit, seed 0)"),
        Cal("v_h", 37.170, "-", "scaled", "valve CUSUM threshold (validation ROC, seed 0, 1000 runs)"),
        Cal("v_smax", 74.340, "-", "scaled", "valve CUSUM clamp (2 h)"),
        Cal("p_mu0", 0.0, "kPa", "scaled", "pressure residual mean, healthy (fit, seed 0: -1.7e-5)"),
        Cal("p_mu1", 1.79917, "kPa", "scaled", "pressure residual mean, first 5 s after onset (fit, seed 0)"),
        Cal("p_sigma", 0.0568082, "kPa", "scaled", "pressure residual pooled standard deviation (fit, seed 0)"),
        Cal("p_h", 753.54, "-", "scaled", "pressure CUSUM threshold (validation ROC, seed 0, 1000 runs)"),
        Cal("p_smax", 1507.1, "-", "scaled", "pressure CUSUM clamp (2 h)"),
    ),
    "estimator": _section(
        # Owned by firmware_py/core/fault_estimator.py (docs/estimator.md): the fault estimator, a third detector
        # that estimates the valve bias [%] and the MAP bias [kPa] themselves. The manifold model is the "uio"
        # section's (nonlinear equation, learned flow factor); the input check is the shared one.
        Cal("omega", 4.0, "rad/s", "scaled",
            "valve observer bandwidth: double pole of the (pressure, valve bias) loop at -omega"),
        Cal("sigma_e", 0.0335, "kPa", "scaled",
            "innovation noise of the MAP reading against the observer, healthy (validation seed 0)"),
        Cal("jump_gate", 0.27, "kPa", "scaled",
            "one-frame step of the innovation the engine cannot make (6 sigma): a MAP bias step ..."),
        Cal("jump_quiet", 0.6, "-", "scaled",
            "... with quiet frames around it: the one-frame steps before it and the two after it add up to less "
            "than this share of it (a valve fault's ramp, even with noise that makes a staircase of it, moves them)"),
        Cal("glr_pre", 20, "frames", "raw", "step GLR: frames before the hypothesised onset in its window"),
        Cal("glr_post", 20, "frames", "raw", "step GLR: frames from the hypothesised onset (the decision lag)"),
        Cal("glr_z", 6.0, "sigma", "scaled",
            "step GLR: a MAP step is taken when its estimate is this many standard deviations from zero"),
        Cal("glr_fit", 1.0, "-", "scaled",
            "step GLR: ... and only when a step explains the window: the residual variance after the step and the "
            "window's mean at most (1 + this) sigma_e^2 (a valve onset misaligned with the window leaks into the "
            "step estimate, but leaves a ramp the step does not explain)"),
        Cal("glr_dmean", 0.5, "-", "scaled",
            "step GLR: ... and when the step also moved the window's mean (post minus pre, over the template's "
            "mean) within this share of it (a valve onset late in the window leaks with the opposite sign)"),
        Cal("glr_slope", 0.5, "-", "scaled",
            "step GLR: ... and when the window after the onset is flat: its least-squares change, less the step "
            "template's own, within this share of the step (a valve onset is a ramp there)"),
        Cal("n_gcal", 20, "frames", "raw", "key-on: frames of the flow balance that set the flow factor"),
        Cal("n_gend", 5, "frames", "raw",
            "key-on flow balance: frames averaged at each of its ends for the pressure change over it"),
        Cal("n_warm", 40, "frames", "raw", "warm-up after a (re)start: tests held"),
        Cal("n_hold", 4, "frames", "raw", "tests held after a short gap (skipped ticks)"),
        Cal("gap_reset", 40, "ticks", "raw", "gap above which the observer restarts"),
        Cal("tau_g", 20.0, "s", "scaled",
            "time constant of the transfer of the valve estimate into the learned flow factor, while healthy "
            "(an engine's own slow drift: volumetric efficiency while warming up)"),
        Cal("tau_te", 0.3, "s", "scaled", "enable condition: low-pass of the torque estimate"),
        Cal("tau_ts", 3.0, "s", "scaled", "enable condition: slow mean of that torque estimate"),
        Cal("en_torque", 5.0, "Nm", "scaled",
            "valve test suspended while the torque estimate is this far off its slow mean (a load transient)"),
        Cal("en_speed", 150.0, "rpm", "scaled",
            "... or while the measured speed is this far from the set point (a 10 Nm step dips it by 140 rpm; "
            "a valve fault's own speed bump, 46 rpm at the paper's size, should not suspend its test)"),
        Cal("en_hold_s", 1.0, "s", "scaled", "... and this long after (the transient's tail)"),
        Cal("fv_max", 6.0, "%", "scaled", "valve bias estimate saturation (faults up to 5 % are modelled)"),
        Cal("fp_max", 25.0, "kPa", "scaled", "MAP bias estimate saturation (faults up to 20 kPa are modelled)"),
        Cal("keyon_cold", 0.02, "-", "scaled",
            "key-on check: how far an engine's own flow factor may lie from the one it learned, either way (its "
            "volumetric efficiency's rise when cold: 2 % for the simulated engine)"),
        Cal("keyon_rel", 0.1, "-", "scaled",
            "key-on check: the learned fault estimates' error, a share of each (the estimates 10 s after the onset: "
            "p95 of the error 10-11 % of the size for the valve, 2.3-2.8 % for the MAP bias)"),
        Cal("learn_min_s", 2.0, "s", "scaled",
            "learned values: the flow factor is worth keeping after this long tested while healthy (the "
            "observer's settling after the key-on balance, ~1.5 s)"),
        Cal("v_alt", 0.1, "%", "scaled", "valve tests: alternative |bias| of the CUSUM on the valve estimate"),
        Cal("v_sigma", 0.0083292, "%", "scaled",
            "valve tests: rms of the healthy valve estimate (fit: validation runs 0..249 of seed 0)"),
        Cal("v_h", 430.64, "-", "scaled", "valve CUSUM threshold (validation ROC, seed 0, 1000 runs)"),
        Cal("p_alt", 0.3, "kPa", "scaled", "pressure tests: alternative |bias| of the CUSUM on the MAP estimate"),
        Cal("p_sigma", 0.05, "kPa", "scaled", "pressure tests: scale of the CUSUM on the MAP estimate"),
        Cal("p_h", 394.68, "-", "scaled", "pressure CUSUM threshold (validation ROC, seed 0, 1000 runs)"),
    ),
    "lda": _section(
        # Owned by firmware_py/core/lda_detector.py (core) and lda_cal.py (file); see docs/data-driven.md.
        # idlemon train copies these into the calibration file's "detector" block; the monitor uses the file.
        # Input ranges: the shared input check (section "uio", in_*).
        Cal("file", "lda_cal.json", "-", "raw", "versioned LDA calibration shipped in firmware_py/ (lda_cal.py)"),
        Cal("format_version", 1, "-", "raw", "calibration file format version the monitor reads"),
        Cal("train_seed", 0, "-", "raw", "seed of the shipped calibration's training set"),
        Cal("train_n_per_class", 800, "runs", "raw", "runs per class of the shipped calibration's training set"),
        Cal("projection", "lda_ref", "-", "raw",
            "detector projection: lda_ref (run-referenced discriminants) or lda (the paper's LDA)"),
        Cal("load_weight", 1.0, "-", "scaled", "weight of one load change in the run-referenced within scatter"),
        Cal("hop_ms", 250, "ms", "scaled",
            "half-frame (0.5 s frames in 0.25 s increments): hop_ms / sensor_period_ms samples, the default of the "
            "integer calibration when no file's detector block gives it"),
        Cal("min_half", 45, "samples", "raw", "valid samples needed in each 0.25 s half of a 0.5 s frame"),
        Cal("alpha", 0.1, "1/frame", "scaled", "reference adaptation gain (0 = the paper's fixed healthy mean)"),
        Cal("rclip", 0.5, "z", "scaled", "largest reference innovation per frame, in discriminant units"),
        Cal("n_init", 1, "half-frames", "raw", "0.25 s half-frames averaged into a run's initial reference"),
        Cal("lclip", 1.0, "-", "scaled", "clip of the normalised per-frame log-likelihood ratio"),
        Cal("h_valve", 0.25, "-", "scaled", "stage-1 CUSUM threshold for the valve alarm (ROC-tuned per fault)"),
        Cal("h_pressure", 0.25, "-", "scaled", "stage-1 CUSUM threshold for the pressure alarm (ROC-tuned per fault)"),
        Cal("h2", 2.0, "-", "scaled", "stage-2 CUSUM threshold, valve vs pressure (chosen on validation seed 0)"),
        Cal("n_gate", 20.0, "rpm", "scaled", "frames with mean speed this far below 800 rpm are transients, skipped"),
        Cal("n_gate_hi", 60.0, "rpm", "scaled", "... or this far above (a valve fault's own bump, 30-42 rpm, passes)"),
        Cal("hold", 4, "frames", "raw", "frames also skipped after a transient (its tail)"),
        Cal("learn_min_frames", 40, "frames", "raw",
            "frames (10 s) a run's reference must have been in use to be kept as a learned value"),
        Cal("s_max", 100.0, "-", "scaled",
            "saturation of the CUSUM statistics S1, SV, SP (at least the largest threshold + lclip; 100 = 50 s of "
            "evidence: a fault held longer is not cleared faster than 50 s after it goes)"),
        Cal("z_max", 500.0, "z", "scaled",
            "largest |z| of a frame mean inside the accepted input range; the calibration file check rejects a "
            "projection that exceeds it (so the states have a declared range)"),
    ),
    "dtc": _section(
        # DTC memory (firmware_py/core/dtc.py). Codes in J2012 text form; the doc string is the description.
        Cal("code_valve", "P0507", "DTC", "raw", "Idle Control System RPM Higher Than Expected"),
        Cal("code_pressure", "P0106", "DTC", "raw", "MAP/Barometric Pressure Circuit Range/Performance"),
        Cal("code_lost_comm", "U0100", "DTC", "raw", "Lost Communication With ECM/PCM A"),
        Cal("code_valve_low", "P0506", "DTC", "raw", "Idle Control System RPM Lower Than Expected"),
        Cal("tick_ms", 1.0, "ms", "scaled", "length of one tick of the time argument of dtc.report"),
        Cal("fail_ms_valve", 0.0, "ms", "scaled", "valve alarm held this long before a qualified failure"),
        Cal("pass_ms_valve", 500.0, "ms", "scaled", "no valve alarm for this long = test completed, passed"),
        Cal("fail_ms_valve_low", 0.0, "ms", "scaled", "lower-side valve alarm held this long"
        " before a qualified failure"),
        Cal("pass_ms_valve_low", 500.0, "ms", "scaled", "no lower-side valve alarm for this long = test passed"),
        Cal("fail_ms_pressure", 20.0, "ms", "scaled",
            "pressure alarm held this long before a qualified fail (4 frames: a one-frame MAP glitch is not a bias)"),
        Cal("pass_ms_pressure", 500.0, "ms", "scaled", "no pressure alarm for this long = test passed"),
        Cal("fail_ms_lost_comm", 1000.0, "ms", "scaled",
            "frame-timeout reports held this long before U0100 (after the host's own frame timeout)"),
        Cal("pass_ms_lost_comm", 1000.0, "ms", "scaled", "frames arriving this long = test passed"),
        Cal("confirm_cycles", 2, "cycles", "raw", "consecutive failing operation cycles to confirm (MIL on)"),
        Cal("mil_off_cycles", 3, "cycles", "raw", "consecutive passing cycles to switch the MIL off"),
        Cal("erase_warmups", 40, "cycles", "raw", "warm-up cycles without failure (MIL off) to erase a DTC"),
        # Mode 06 tests: manufacturer OBDMIDs E1-E3, TIDs >= 0x80, unit/scaling IDs of J1979 Appendix E. Each is
        # the test that decides its DTC (dtc.MONITOR_TESTS), so mode 06 and the DTC status agree.
        Cal("mid_valve_cusum", 0xE1, "OBDMID", "raw", "IAC valve monitor (P0507)"),
        Cal("tid_valve_cusum", 0x80, "TID", "raw", "decision statistic / threshold, fails above 1.00"),
        Cal("uasid_valve_cusum", 0x03, "UASID", "raw", "unsigned, 0.01 per bit (0 .. 655.35)"),
        Cal("mid_valve_low_cusum", 0xE1, "OBDMID", "raw", "IAC valve monitor, less air (P0506)"),
        Cal("tid_valve_low_cusum", 0x81, "TID", "raw", "decision statistic / threshold, fails above 1.00"),
        Cal("uasid_valve_low_cusum", 0x03, "UASID", "raw", "unsigned, 0.01 per bit (0 .. 655.35)"),
        Cal("mid_pressure_cusum", 0xE2, "OBDMID", "raw", "MAP rationality monitor (P0106)"),
        Cal("tid_pressure_cusum", 0x80, "TID", "raw", "decision statistic / threshold, fails above 1.00"),
        Cal("uasid_pressure_cusum", 0x03, "UASID", "raw", "unsigned, 0.01 per bit (0 .. 655.35)"),
        Cal("mid_frames_gap", 0xE3, "OBDMID", "raw", "sensor frame supervision (U0100)"),
        Cal("tid_frames_gap", 0x80, "TID", "raw", "frame gap or silence vs the frame timeout"),
        Cal("uasid_frames_gap", 0x10, "UASID", "raw", "unsigned, 1 ms per bit (0 .. 65535 ms)"),
        # The fault estimator's magnitudes (reported while monitor.estimator_enabled = 1; "not completed" else):
        # the valve bias estimate against the P0507 side (fails above +v_alt/2) and the P0506 side (fails below
        # -v_alt/2), the MAP bias estimate against +/-p_alt/2 (P0106).
        Cal("mid_valve_est", 0xE1, "OBDMID", "raw", "IAC valve monitor: valve bias estimate (P0507 side)"),
        Cal("tid_valve_est", 0x84, "TID", "raw", "valve bias estimate, % of opening, fails above +v_alt/2"),
        Cal("uasid_valve_est", 0xAF, "UASID", "raw", "signed, 0.01 % per bit (-327.68 .. 327.67 %)"),
        Cal("mid_valve_low_est", 0xE1, "OBDMID", "raw", "IAC valve monitor: valve bias estimate (P0506 side)"),
        Cal("tid_valve_low_est", 0x85, "TID", "raw", "valve bias estimate, % of opening, fails below -v_alt/2"),
        Cal("uasid_valve_low_est", 0xAF, "UASID", "raw", "signed, 0.01 % per bit"),
        Cal("mid_pressure_est", 0xE2, "OBDMID", "raw", "MAP rationality monitor: MAP bias estimate (P0106)"),
        Cal("tid_pressure_est", 0x81, "TID", "raw", "MAP bias estimate, kPa, fails outside +/-p_alt/2"),
        Cal("uasid_pressure_est", 0xFC, "UASID", "raw", "signed, 0.01 kPa per bit (-327.68 .. 327.67 kPa)"),
    ),
    "monitor": _section(
        # The composition of the monitor core (firmware_py/core/monitor.py).
        Cal("dtc_source_valve", "model", "-", "raw",
            "detector whose decision drives P0507 / P0506: model, lda, either (OR of model and lda), both (AND), "
            "estimator (the fault estimator; needs estimator_enabled = 1)"),
        Cal("dtc_source_pressure", "model", "-", "raw",
            "detector whose decision drives P0106: model, lda, either (OR), both (AND), estimator"),
        Cal("estimator_enabled", 0, "bool", "raw",
            "1 = the fault estimator runs on every accepted sensor frame (a DTC source if named so above; its "
            "magnitudes in mode 06 E1/84, E1/85, E2/81 and in the freeze frames, DID FD05); 0 = not run (its "
            "state untouched, the step's cost as without it): the default (docs/estimator.md, \"In the monitor\")"),
        Cal("report_every_ms", 50, "ms", "scaled",
            "test results go to the DTC memory when they change and at least this often (its debouncing is in ms)"),
        Cal("warmup_rise_c", 22.0, "degC", "scaled",
            "a warm-up cycle: coolant rose at least this much in the cycle (J1979 / CARB definition) ..."),
        Cal("warmup_min_c", 71.0, "degC", "scaled", "... and reached at least this temperature"),
        Cal("keep_learned", 1, "bool", "raw",
            "1 = the model-based detector's learned values (baseline, sensor bias) carry over to the next "
            "operation cycle (kept in keep-alive memory, forgotten at a DTC clear); 0 = cold start every cycle"),
    ),
    "obd": _section(
        # OBD service handler (firmware_py/core/obd_service.py) and its ISO-TP server (firmware_py/host/obd_isotp.py).
        # CAN IDs: in the "frames" section (obd_functional_id, obd_request_id, obd_response_id).
        Cal("tx_padding", 0x55, "byte", "raw", "ISO-TP padding byte (frames padded to 8 bytes)"),
        Cal("stmin_ms", 0, "ms", "raw", "STmin this ECU asks for in its flow control frames"),
        Cal("blocksize", 0, "frames", "raw", "block size in this ECU's flow control frames (0 = no limit)"),
        Cal("n_bs_ms", 75, "ms", "raw", "N_Bs: longest wait for the tester's flow control (ISO 15765-4: 75 ms)"),
        Cal("n_cr_ms", 150, "ms", "raw", "N_Cr: longest wait for the next consecutive frame (ISO 15765-4: 150 ms)"),
        Cal("max_pids", 6, "PIDs", "raw", "most PIDs in one service 01/02 request (J1979 on CAN: 6)"),
        Cal("max_dids", 6, "DIDs", "raw",
            "most DIDs in one service 22 request, J1979 (FDxx) and OBD on UDS alike (more: 7F 22 13; J1979's 6 PIDs)"),
        Cal("obd_standard", 1, "enum", "raw", "PID 1C value (1 = OBD-II as defined by CARB)"),
        Cal("refuse_clear_running", 0, "bool", "raw", "1 = answer 7F 04 22 to a clear while the engine runs"),
        Cal("vin", "5DLMNTRS7S7000063", "ASCII", "raw", "VIN, 17 characters, ISO 3779 (InfoType 02)"),
        Cal("calid", "IDLEMON-CAL-0001", "ASCII", "raw", "calibration ID, up to 16 characters (InfoType 04)"),
        Cal("ecu_name", "ECM-IdleMonitor", "ASCII", "raw", "ECU name, up to 20 characters (InfoType 0A)"),
    ),
    "uds": _section(
        # OBD on UDS (SAE J1979-2 / ISO 14229-1), firmware_py/core/uds_service.py; same IDs, DTC memory and live values.
        Cal("protocol", "both", "-", "raw",
            "diagnostic protocols served: j1979 (services 01-0A), j1979-2 (UDS 10 14 19 22 3E), both"),
        Cal("ftb_valve", 0x00, "FTB", "raw", "failure type byte of P0507 in 3-byte DTCs (00: no sub-type)"),
        Cal("ftb_pressure", 0x00, "FTB", "raw", "failure type byte of P0106 in 3-byte DTCs"),
        Cal("ftb_lost_comm", 0x00, "FTB", "raw", "failure type byte of U0100 in 3-byte DTCs"),
        Cal("ftb_valve_low", 0x00, "FTB", "raw", "failure type byte of P0506 in 3-byte DTCs"),
        Cal("severity", 0x40, "-", "raw",
            "DTCSeverity of every DTC in 19 42 records (ISO 14229-1: 20 maintenanceOnly, 40 checkAtNextHalt, "
            "80 checkImmediately; low 5 bits = DTC class, 0 = none)"),
        Cal("p2_server_ms", 50, "ms", "raw", "P2server_max announced by 10 01 (J1979: 50 ms)"),
        Cal("p2_star_server_ms", 5000, "ms", "raw", "P2*server_max announced by 10 01 (after NRC 78), 10 ms steps"),
    ),
}


def value(section: str, name: str):
    """The value of one calibration; KeyError names what is missing."""
    return TABLE[section][name].value
