"""The nonlinear idle plant e1..e11, its speed controller, faults, loads and noise, as jitted kernels.

One kernel, `_advance`, simulates one run over a range of 5 ms samples and is resumable: its whole state lives
in three small arrays (continuous and controller state, the delayed-pressure history, the noise generator), so
the batch simulator, the simulator ECU (which injects faults at run time) and the accuracy reference (more RK4
sub-steps per sample) all run the same code.

Per sample k (t_k = k Ts): measure y1 = Pm + f_p + noise, y2 = N + noise; the PID computes theta_cmd from y2;
then RK4 integrates [m, Tm, N] over [t_k, t_k + Ts] with theta_cmd + f_thr and the load held (zero-order hold).
The torque uses Pm(t - tau), tau = 30/N s, interpolated linearly from the sub-step history of Pm.
Noise: splitmix64 + Box-Muller per run, seeded from the scenario row, so runs are bit-identical whatever the
number of threads or the order in which runs are computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

# --- state layout of x (float64) ---
X_M = 0  # manifold air mass, kg
X_TM = 1  # manifold temperature, K
X_N = 2  # engine speed, rpm
X_I = 3  # controller integrator, %
X_D = 4  # filtered speed derivative, rpm/s
X_Y2P = 5  # previous measured speed, rpm
X_J = 6  # sub-step counter of the history ring (time = j * h)
X_PMI = 7  # initial pressure (history before t = 0), Pa
X_STALL = 8  # time of the first stall, s (nan = none)
X_NMIN = 9  # lowest speed seen, rpm
X_K = 10  # next sample index
NX = 11
NH = 512  # history ring length (>= TAU_MAX / h + 2 for h down to 0.25 ms)

# truth channels written when requested
TR_TFD, TR_PM, TR_N, TR_TM, TR_LOAD = 0, 1, 2, 3, 4
NTRUTH = 5


@nb.njit(cache=True, inline="always", error_model="numpy")
def _t_fw(n):
    return P.F0 + P.F1 * n + P.F2 * n * n


@nb.njit(cache=True, inline="always", error_model="numpy")
def _cold(t, z):
    w = t * _INV_WARM
    if w > 1.0:
        w = 1.0
    return z * (1.0 - w)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _mdot_thr(theta_act, k_thr):
    """Choked flow through the valve at opening theta_act (%), k_thr = AMB_KTHR."""
    th = theta_act
    if th < P.TH_MIN:
        th = P.TH_MIN
    elif th > P.TH_MAX:
        th = P.TH_MAX
    return k_thr * math.sqrt(P.A1 * th * th + P.A2 * th + P.A3)


_MASK = NH - 1
_R_VM = P.R / P.VM
_PORT = P.VD / (120.0 * P.R)
_INV_WARM = 1.0 / P.WARMUP_S


@nb.njit(cache=True, inline="always", error_model="numpy")
def _pm_delayed(hist, j, inv_h, pm_init, td):
    # td is never later than the newest history entry (tau >= TAU_MIN >= h)
    if td <= 0.0:
        return pm_init
    u = td * inv_h
    i0 = int(u)
    if i0 >= j:
        return hist[j & _MASK]
    fr = u - i0
    return hist[i0 & _MASK] * (1.0 - fr) + hist[(i0 + 1) & _MASK] * fr


@nb.njit(cache=True, inline="always", error_model="numpy")
def _subsonic(pm, pa):
    """Throttle flow below choking, as a fraction of the choked flow: Psi(pm/pa) / Psi*, 0 for pm >= pa."""
    pr = pm / pa
    if pr >= 1.0:
        return 0.0
    return math.sqrt(_PSI_C * (pr ** (2.0 / P.KAPPA) - pr ** ((P.KAPPA + 1.0) / P.KAPPA)))


@nb.njit(cache=True, inline="always", error_model="numpy")
def _deriv(t, m, tm, n, mdot_thr, t_load, z, kv0, hist, j, inv_h, pm_init, amb):
    """(dm/dt, dTm/dt, dN/dt) of e2..e9 with the delayed pressure from the history; amb = _ambient(row)."""
    pm = m * tm * _R_VM
    if pm > amb[AMB_PCRIT]:  # the valve no longer chokes (never at the paper's ambient and loads)
        mdot_thr = mdot_thr * _subsonic(pm, amb[AMB_PA])
    w = t * _INV_WARM
    cold = z * (1.0 - w) if w < 1.0 else 0.0
    mdot_port = _PORT * n / tm * (P.A4 * pm - amb[AMB_A5]) * (kv0 * (1.0 + P.KV_COLD_GAIN * cold))
    if n > 30.0 / P.TAU_MAX:
        tau = 30.0 / n
        if tau < P.TAU_MIN:
            tau = P.TAU_MIN
    else:
        tau = P.TAU_MAX
    pm_d = _pm_delayed(hist, j, inv_h, pm_init, t - tau)
    t_ind = P.G * (amb[AMB_A6] * pm_d + P.A7) + amb[AMB_PUMP]
    t_fri = _t_fw(n) * (1.0 + P.COLD_GAIN * cold)
    return (
        mdot_thr - mdot_port,
        (mdot_thr * (amb[AMB_KTA] - tm) - mdot_port * (P.KAPPA - 1.0) * tm) / m,
        (t_ind - t_fri - t_load) * P.K_N,
    )


# --- ambient constants of one run (amb array, from the row's ambient pressure and temperature) ---
AMB_PA = 0  # ambient pressure, Pa
AMB_KTHR = 1  # choked-flow constant K_THR pa/P0 sqrt(T0/Ta), kg/(s m^2)
AMB_A5 = 2  # port-flow offset A5 pa/P0, Pa (residual gas at exhaust pressure ~ ambient)
AMB_A6 = 3  # torque slope A6 T0/Ta, Nm/Pa (charge density at the manifold temperature Ta)
AMB_PUMP = 4  # pumping-torque change VD/(4 pi) (P0 - pa), Nm (exhaust back pressure ~ ambient)
AMB_KTA = 5  # kappa Ta, K (enthalpy of the inflow, e5)
AMB_TA = 6  # ambient temperature, K
AMB_PCRIT = 7  # manifold pressure above which the valve stops choking, Pa
NAMB = 8
_PSI_C = 2.0 / (P.KAPPA - 1.0) / ((2.0 / (P.KAPPA + 1.0)) ** ((P.KAPPA + 1.0) / (P.KAPPA - 1.0)))
PR_CRIT = (2.0 / (P.KAPPA + 1.0)) ** (P.KAPPA / (P.KAPPA - 1.0))  # 0.528


@nb.njit(cache=True, error_model="numpy")
def ambient(p_amb_kpa, t_amb_k, amb):
    """Fill amb (NAMB) for an ambient pressure (kPa) and temperature (K). At the paper's 99.79 kPa and 298 K
    every factor is exactly 1 (and the pumping change exactly 0), so the paper's runs are bit-identical."""
    ratio = p_amb_kpa / S.P_AMB_KPA
    amb[AMB_PA] = P.P0 * ratio
    amb[AMB_KTHR] = P.K_THR * (ratio * math.sqrt(P.T0 / t_amb_k))
    amb[AMB_A5] = P.A5 * ratio
    amb[AMB_A6] = P.A6 * (P.T0 / t_amb_k)
    amb[AMB_PUMP] = P.VD / (4.0 * math.pi) * (P.P0 - amb[AMB_PA])
    amb[AMB_KTA] = P.KAPPA * t_amb_k
    amb[AMB_TA] = t_amb_k
    amb[AMB_PCRIT] = PR_CRIT * amb[AMB_PA]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _acc_level(t, on, rise, off, fall):
    lv = 1.0 if rise <= 0.0 or t >= on + rise else (t - on) / rise
    if t >= off:
        lf = 0.0 if fall <= 0.0 or t >= off + fall else 1.0 - (t - off) / fall
        if lf < lv:
            lv = lf
    return lv


@nb.njit(cache=True, inline="always", error_model="numpy")
def _accessories(row, t, t_load):
    """t_load plus the accessory slots' torque at t (slots not yet on add nothing, not even 0.0)."""
    for i in range(S.N_ACC):
        c = S.COL_ACC + S.ACC_W * i
        if t >= row[c + S.ACC_ON]:
            t_load += row[c + S.ACC_NM] * _acc_level(t, row[c + S.ACC_ON], row[c + S.ACC_RISE],
                                                     row[c + S.ACC_OFF], row[c + S.ACC_FALL])  # fmt: skip
    return t_load


@nb.njit(cache=True, inline="always", error_model="numpy")
def _splitmix(rng):
    rng[0] += np.uint64(0x9E3779B97F4A7C15)
    zz = rng[0]
    zz = (zz ^ (zz >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    zz = (zz ^ (zz >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return zz ^ (zz >> np.uint64(31))


@nb.njit(cache=True, inline="always", error_model="numpy")
def _gauss_pair(rng, out):
    u1 = ((_splitmix(rng) >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740992.0)  # (0, 1]
    u2 = (_splitmix(rng) >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    r = math.sqrt(-2.0 * math.log(u1))
    out[0] = r * math.cos(2.0 * math.pi * u2)
    out[1] = r * math.sin(2.0 * math.pi * u2)


@nb.njit(cache=True, error_model="numpy")
def equilibrium_at(t_extra, kv, f_valve, amb):
    """(Pm Pa, m kg, theta_cmd %) at 800 rpm, Tm = Ta, carrying t_extra Nm above warm friction, in the ambient
    of amb (``ambient``). theta_cmd is above TH_MAX when the valve cannot pass the air (the engine will stall)."""
    t_tot = _t_fw(P.N_SET) + t_extra
    pm = ((t_tot - amb[AMB_PUMP]) / P.G - P.A7) / amb[AMB_A6]
    ta = amb[AMB_TA]
    mdot = P.VD * P.N_SET / (120.0 * P.R * ta) * (P.A4 * pm - amb[AMB_A5]) * kv
    k_thr = amb[AMB_KTHR]
    if pm > amb[AMB_PCRIT]:
        k_thr = k_thr * max(_subsonic(pm, amb[AMB_PA]), 1e-3)
    p_area = (mdot / k_thr) ** 2
    # invert a1 th^2 + a2 th + a3 = p on the branch th >= TH_MIN
    th = (-P.A2 + math.sqrt(P.A2 * P.A2 - 4.0 * P.A1 * (P.A3 - p_area))) / (2.0 * P.A1)
    return pm, pm * P.VM / (P.R * ta), th - f_valve


@nb.njit(cache=True, error_model="numpy")
def equilibrium(t_extra, kv, f_valve):
    """(Pm Pa, m kg, theta_cmd %) at 800 rpm, Tm = T0, carrying t_extra Nm above warm friction (paper ambient)."""
    amb = np.empty(NAMB)
    ambient(S.P_AMB_KPA, P.T0, amb)
    return equilibrium_at(t_extra, kv, f_valve, amb)


@nb.njit(cache=True, error_model="numpy")
def init_state(row, x, hist, rng):
    """Start a run at t = 0 in equilibrium with its initial cold friction and the loads present at t = 0
    (accessories switched on at 0; no fault before 2 s)."""
    amb = np.empty(NAMB)
    ambient(row[S.COL_P_AMB], row[S.COL_T_AMB], amb)
    z = row[S.COL_Z]
    kv = row[S.COL_KV0] * (1.0 + P.KV_COLD_GAIN * z)
    t_extra = _accessories(row, 0.0, _t_fw(P.N_SET) * P.COLD_GAIN * z + row[S.COL_EXTRA_LOAD])
    f_v = row[S.COL_F_VALVE] if row[S.COL_T_VALVE] <= 0.0 else 0.0
    pm, m, th = equilibrium_at(t_extra, kv, f_v, amb)
    x[X_M] = m
    x[X_TM] = amb[AMB_TA]
    x[X_N] = P.N_SET
    x[X_I] = th - P.THETA0  # integrator preset: the controller starts at its equilibrium
    x[X_D] = 0.0
    x[X_Y2P] = P.N_SET
    x[X_J] = 0.0
    x[X_PMI] = pm
    x[X_STALL] = np.nan
    x[X_NMIN] = P.N_SET
    x[X_K] = 0.0
    for i in range(NH):
        hist[i] = pm
    rng[0] = np.uint64(int(row[S.COL_SEED])) * np.uint64(0x2545F4914F6CDD1D) + np.uint64(0x1D1E)


@nb.njit(cache=True, error_model="numpy")
def _advance(row, x, hist, rng, n_samples, nsub, y1, y2, th_out, truth, want_truth, o0):
    """Simulate n_samples samples from x[X_K]; write them to outputs at o0.. (o0 < 0: skip until >= 0)."""
    h = P.TS / nsub
    z = row[S.COL_Z]
    kv0 = row[S.COL_KV0]
    noise = row[S.COL_NOISE]
    inv_h = 1.0 / h
    hh = 0.5 * h
    h6 = h / 6.0
    a_d = P.TF_D / (P.TF_D + P.TS)
    g = np.empty(2)
    amb_a = np.empty(NAMB)
    ambient(row[S.COL_P_AMB], row[S.COL_T_AMB], amb_a)
    # a tuple of scalars: kept in registers (array loads could not be hoisted past the history stores)
    amb = (amb_a[0], amb_a[1], amb_a[2], amb_a[3], amb_a[4], amb_a[5], amb_a[6], amb_a[7])
    k_thr = amb[AMB_KTHR]
    m = x[X_M]
    tm = x[X_TM]
    n = x[X_N]
    integ = x[X_I]
    dfilt = x[X_D]
    y2p = x[X_Y2P]
    j = int(x[X_J])
    pm_init = x[X_PMI]
    k = int(x[X_K])
    for s in range(n_samples):
        t = k * P.TS
        # measurement
        pm = m * tm * _R_VM
        _gauss_pair(rng, g)
        y1_k = pm * 1e-3 + noise * P.SIGMA_P * 1e-3 * g[0]
        if t >= row[S.COL_T_PRESS]:
            y1_k += row[S.COL_F_PRESS]
        y2_k = n + noise * P.SIGMA_N * g[1]
        # PID, derivative on the measurement, conditional-integration anti-windup
        e = P.N_SET - y2_k
        dfilt = a_d * dfilt + (1.0 - a_d) * (y2_k - y2p) / P.TS
        y2p = y2_k
        u = P.THETA0 + P.KP * e + integ - P.KD * dfilt
        if u > P.U_MAX:
            u = P.U_MAX
            if e < 0.0:
                integ += P.KI * e * P.TS
        elif u < P.U_MIN:
            u = P.U_MIN
            if e > 0.0:
                integ += P.KI * e * P.TS
        else:
            integ += P.KI * e * P.TS
        # inputs held over the sample
        theta_act = u + (row[S.COL_F_VALVE] if t >= row[S.COL_T_VALVE] else 0.0)
        mdot_thr = _mdot_thr(theta_act, k_thr)
        t_load = row[S.COL_EXTRA_LOAD]
        if row[S.COL_ON1] <= t < row[S.COL_OFF1] or row[S.COL_ON2] <= t < row[S.COL_OFF2]:
            t_load += row[S.COL_LOAD]
        t_load = _accessories(row, t, t_load)
        o = o0 + s
        if o >= 0:
            y1[o] = y1_k
            y2[o] = y2_k
            th_out[o] = u
            if want_truth:
                truth[TR_TFD, o] = t_load + _t_fw(n) * P.COLD_GAIN * _cold(t, z)
                truth[TR_PM, o] = pm * 1e-3
                truth[TR_N, o] = n
                truth[TR_TM, o] = tm
                truth[TR_LOAD, o] = t_load
        # RK4 over nsub sub-steps
        for _ in range(nsub):
            ts = j * h
            a0, a1, a2 = _deriv(ts, m, tm, n, mdot_thr, t_load, z, kv0, hist, j, inv_h, pm_init, amb)
            b0, b1, b2 = _deriv(ts + hh, m + hh * a0, tm + hh * a1, n + hh * a2,
                                mdot_thr, t_load, z, kv0, hist, j, inv_h, pm_init, amb)  # fmt: skip
            c0, c1, c2 = _deriv(ts + hh, m + hh * b0, tm + hh * b1, n + hh * b2,
                                mdot_thr, t_load, z, kv0, hist, j, inv_h, pm_init, amb)  # fmt: skip
            d0, d1, d2 = _deriv(ts + h, m + h * c0, tm + h * c1, n + h * c2,
                                mdot_thr, t_load, z, kv0, hist, j, inv_h, pm_init, amb)  # fmt: skip
            m += h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            tm += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            n += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            if m < 1e-6:  # keep the state physical if the engine dies
                m = 1e-6
            if n < 0.0:
                n = 0.0
            j += 1
            hist[j & _MASK] = m * tm * _R_VM
        k += 1
        if n < x[X_NMIN]:
            x[X_NMIN] = n
        if n < P.STALL_RPM and math.isnan(x[X_STALL]):
            x[X_STALL] = k * P.TS
    x[X_M] = m
    x[X_TM] = tm
    x[X_N] = n
    x[X_I] = integ
    x[X_D] = dfilt
    x[X_Y2P] = y2p
    x[X_J] = j
    x[X_K] = k


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _batch(table, k_keep, n_keep, nsub, y1, y2, th, truth, want_truth, stall_t, n_min):
    n_runs = table.shape[0]
    for r in nb.prange(n_runs):
        x = np.empty(NX)
        hist = np.empty(NH)
        rng = np.zeros(1, dtype=np.uint64)
        init_state(table[r], x, hist, rng)
        _advance(table[r], x, hist, rng, k_keep + n_keep, nsub, y1[r], y2[r], th[r], truth[r], want_truth, -k_keep)
        stall_t[r] = x[X_STALL]
        n_min[r] = x[X_NMIN]


@dataclass
class Batch:
    """Simulated runs: samples from t_keep (2 s) on, one row per run."""

    t: np.ndarray
    y1: np.ndarray  # kPa, measured manifold pressure
    y2: np.ndarray  # rpm, measured speed
    theta: np.ndarray  # %, commanded IAC opening
    stall_t: np.ndarray  # s, first time below 300 rpm (nan = none)
    n_min: np.ndarray  # rpm, lowest true speed
    onset_valve: np.ndarray  # s (nan = none)
    onset_press: np.ndarray
    table: np.ndarray
    tfd: np.ndarray | None = None  # Nm, true T_fri+dist
    pm: np.ndarray | None = None  # kPa, true manifold pressure
    n: np.ndarray | None = None  # rpm, true speed
    tm: np.ndarray | None = None  # K, manifold temperature
    load: np.ndarray | None = None  # Nm, load torque

    @property
    def stalled(self) -> np.ndarray:
        return ~np.isnan(self.stall_t)

    def run(self, i: int) -> Batch:
        sl = slice(i, i + 1)
        pick = lambda a: None if a is None else a[sl]  # noqa: E731
        return Batch(self.t, self.y1[sl], self.y2[sl], self.theta[sl], self.stall_t[sl], self.n_min[sl],
                     self.onset_valve[sl], self.onset_press[sl], self.table[sl], pick(self.tfd), pick(self.pm),
                     pick(self.n), pick(self.tm), pick(self.load))  # fmt: skip


def simulate_batch(table: np.ndarray, keep_truth: bool = False, nsub: int = 1, t_keep: float = P.T_KEEP_S) -> Batch:
    """Simulate every row of a scenario table (all rows must share one duration)."""
    table = np.ascontiguousarray(np.atleast_2d(table), dtype=np.float64)
    for row in table:
        S.validate_row(row)
    durations = np.unique(table[:, S.COL_DURATION])
    if durations.size != 1:
        from idlemon.errors import ConfigError

        raise ConfigError("duration", "all runs of a batch must have the same duration")
    k_total = int(round(durations[0] / P.TS))
    k_keep = int(round(t_keep / P.TS))
    n_keep = k_total - k_keep
    n_runs = table.shape[0]
    y1 = np.empty((n_runs, n_keep))
    y2 = np.empty((n_runs, n_keep))
    th = np.empty((n_runs, n_keep))
    truth = np.empty((n_runs, NTRUTH, n_keep)) if keep_truth else np.empty((n_runs, NTRUTH, 0))
    stall_t = np.empty(n_runs)
    n_min = np.empty(n_runs)
    _batch(table, k_keep, n_keep, nsub, y1, y2, th, truth, keep_truth, stall_t, n_min)
    sc = S.Scenarios(table)
    b = Batch(t=(k_keep + np.arange(n_keep)) * P.TS, y1=y1, y2=y2, theta=th, stall_t=stall_t, n_min=n_min,
              onset_valve=sc.onset_valve, onset_press=sc.onset_press, table=table)  # fmt: skip
    if keep_truth:
        b.tfd, b.pm, b.n, b.tm, b.load = (truth[:, i, :] for i in range(NTRUTH))
    return b


class Simulator:
    """One run, advanced a block of samples at a time, with faults and load switchable at run time."""

    def __init__(self, row: np.ndarray):
        self.row = np.array(row, dtype=np.float64).reshape(S.NCOL).copy()
        S.validate_row(self.row)
        self.x = np.empty(NX)
        self.hist = np.empty(NH)
        self.rng = np.zeros(1, dtype=np.uint64)
        init_state(self.row, self.x, self.hist, self.rng)

    @property
    def k(self) -> int:
        return int(self.x[X_K])

    @property
    def t(self) -> float:
        return self.k * P.TS

    @property
    def stalled(self) -> bool:
        return not math.isnan(self.x[X_STALL])

    @property
    def stall_t(self) -> float:
        return float(self.x[X_STALL])

    def advance(self, n: int) -> dict[str, np.ndarray]:
        """The next n samples: t, y1 (kPa), y2 (rpm), theta (%), tfd (Nm), pm (kPa), n (rpm), tm (K), load (Nm)."""
        y1, y2, th = np.empty(n), np.empty(n), np.empty(n)
        truth = np.empty((NTRUTH, n))
        t = (self.k + np.arange(n)) * P.TS
        _advance(self.row, self.x, self.hist, self.rng, n, 1, y1, y2, th, truth, True, 0)
        return {"t": t, "y1": y1, "y2": y2, "theta": th, "tfd": truth[TR_TFD], "pm": truth[TR_PM],
                "n": truth[TR_N], "tm": truth[TR_TM], "load": truth[TR_LOAD]}  # fmt: skip

    def set_valve_fault(self, on: bool) -> None:
        self.row[S.COL_T_VALVE] = self.t if on else math.inf

    def set_pressure_fault(self, on: bool) -> None:
        self.row[S.COL_T_PRESS] = self.t if on else math.inf

    def set_load(self, nm: float) -> None:
        """A constant extra load torque from the next sample on (0 removes it)."""
        self.row[S.COL_EXTRA_LOAD] = float(nm)


# --- linearisation (paper section 3.1) ---


def _f_lin(x: np.ndarray, theta: float, t_fd: float) -> np.ndarray:
    """The two-state model the paper linearises: Tm = T0, no combustion delay, warm friction."""
    m, n = x
    pm = m * P.R * P.T0 / P.VM
    mdot_thr = P.K_THR * math.sqrt(P.A1 * theta**2 + P.A2 * theta + P.A3)
    mdot_port = P.VD * n / (120.0 * P.R * P.T0) * (P.A4 * pm - P.A5)
    t_ind = P.G * (P.A6 * pm + P.A7)
    return np.array([mdot_thr - mdot_port, (t_ind - _t_fw(n) - t_fd) * P.K_N])


def linearize() -> dict:
    """Central finite differences at the nominal point; A, B, E, C in the paper's units and state order."""
    pm0, m0, th0 = equilibrium(0.0, 1.0, 0.0)
    x0 = np.array([m0, P.N0])
    f0 = _f_lin(x0, th0, 0.0)
    steps = np.array([m0 * 1e-6, P.N0 * 1e-6])
    a = np.empty((2, 2))
    for i in range(2):
        dx = np.zeros(2)
        dx[i] = steps[i]
        a[:, i] = (_f_lin(x0 + dx, th0, 0.0) - _f_lin(x0 - dx, th0, 0.0)) / (2 * steps[i])
    dth = 1e-6 * th0
    b1 = (_f_lin(x0, th0 + dth, 0.0) - _f_lin(x0, th0 - dth, 0.0)) / (2 * dth)
    b2 = f0 - a @ x0 - b1 * th0  # the constant column: x' = A x + B [theta, 1] + E T_fd exactly at x0
    e = (_f_lin(x0, th0, 1e-3) - _f_lin(x0, th0, -1e-3)) / 2e-3
    c = np.array([[P.R * P.T0 / P.VM, 0.0], [0.0, 1.0]])
    return {
        "A": a, "B": np.column_stack([b1, b2]), "E": e.reshape(2, 1), "C": c,
        "nominal": {"m": m0, "N": P.N0, "Pm": pm0, "Tm": P.T0, "theta": th0},
    }  # fmt: skip


PAPER_LINEAR = {
    "A": np.array([[-5.5482, -4.5257e-6], [1.2401e7, -0.3349]]),
    "B": np.array([[1.1257e-3, 2.29154e-3], [0.0, -9.1775e3]]),
    "E": np.array([[0.0], [-121.0304]]),
    "C": np.array([[2.9492e7, 0.0], [0.0, 1.0]]),
}
