"""Plant constants: the paper's Table 1 and a parameterisation of a1..a14 consistent with its linearisation.

docs/plant.md ("How the parameters were derived") shows how each figure follows from the paper's matrices.
SI units inside the plant (Pa, kg, K, rpm for speed, % for the valve opening); the outputs are scaled to kPa.
Numba freezes these module globals into the compiled kernels.
"""

import math

# Paper, Table 1
P0 = 99_790.0  # ambient pressure, Pa
T0 = 298.0  # ambient temperature, K
R = 287.0  # gas constant of air, J/(kg K)
KAPPA = 1.4  # specific heat ratio
VD = 0.00379  # displacement, m^3
VM = 0.0029  # intake manifold volume, m^3
J = 0.0789  # rotational inertia, kg m^2 (the paper's unit is a typo)
AF = 14.6  # air-fuel ratio
SPARK = 10.0  # spark advance, deg BTDC

K_N = 30.0 / (J * math.pi)  # rpm/s per Nm = 121.03

# e3: choked throttle flow, mdot = K_THR * sqrt(a1 th^2 + a2 th + a3) with th clamped to [TH_MIN, TH_MAX] %
K_THR = P0 * math.sqrt(KAPPA / (R * T0)) * math.sqrt((2.0 / (KAPPA + 1.0)) ** ((KAPPA + 1.0) / (KAPPA - 1.0)))
A1 = 2.36061e-11
A2 = -8.36524e-11
A3 = 7.81092e-11
TH_MIN = 1.772  # % (closed valve: the 2 mm^2 leak area remains)
TH_MAX = 15.0  # % (model validity limit, also the controller's saturation)

# e4: speed-density port flow, mdot = VD N / (120 R Tm) (A4 Pm - A5) * kv
A4 = 0.636799
A5 = 2048.415  # Pa

# e7, e8: indicated torque, T_ind = G (A6 Pm(t - tau) + A7), tau = 30 / N s (180 deg crank)
A6 = 3.93594e-3  # Nm/Pa
A7 = -49.891  # Nm
A9, A10, A11 = -0.015306, 0.404078, -1.666917
A12, A13, A14 = -4e-4, 0.02, 0.75
G = (A9 * AF**2 + A10 * AF + A11) * (A12 * SPARK**2 + A13 * SPARK + A14)
TAU_MIN = 0.005  # s, delay clamp (N > 6000 rpm)
TAU_MAX = 0.1  # s, delay clamp (N < 300 rpm: the engine has stalled)

# e9: warm friction T_fw(N) = F0 + F1 N + F2 N^2; cold start multiplies it by 1 + COLD_GAIN z (1 - t/60)
F0, F1, F2 = 32.7463, 3.67074e-4, 1.5e-6
COLD_GAIN = 0.30
WARMUP_S = 60.0
KV_COLD_GAIN = 0.02  # volumetric efficiency rises by up to 2 % while cold

# Nominal operating point (paper section 3.1)
N0 = 800.0
THETA0 = 4.935  # %, equilibrium opening of this parameterisation (docs/plant.md: why not the paper's 4.38 %)
PM0 = 22_462.0  # Pa

# Idle speed controller: PID on e = N_SET - y2, derivative on the measurement with a first-order filter
N_SET = 800.0
KP = 2.5e-4  # %/rpm
KI = 5e-3  # %/(rpm s)
KD = 4e-4  # % s/rpm
TF_D = 0.030  # s
U_MIN, U_MAX = 0.0, 15.0  # %

# Sensor noise from the paper's SNRs, 10 log10(nominal^2 / sigma^2)
SNR_P_DB = 57.0
SNR_N_DB = 46.0
SIGMA_P = PM0 / 10 ** (SNR_P_DB / 20)  # 31.7 Pa
SIGMA_N = N0 / 10 ** (SNR_N_DB / 20)  # 4.01 rpm

# Faults and disturbance as the paper defines them
F_VALVE = 0.219  # % opening (absolute)
F_PRESS = 1.797  # kPa
LOAD_NM = 10.0

# Sampling and runs
TS = 0.005  # s
DURATION_S = 120.0
T_KEEP_S = 2.0  # data kept from here
STALL_RPM = 300.0
