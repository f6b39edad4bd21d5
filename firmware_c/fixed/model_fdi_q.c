/* Fixed-point model-based detector: the C build of firmware_py/core/fixed/model_fdi_q.py, function by function
 * (integer only; the formats, shifts and saturations of qspec, as #defines in qlayout.h). */
#include "model_fdi_q.h"

#include "qfixed.h"

#define S(x) qs[IDQ_MS_##x]
#define SR(x) ((int64_t)qs[IDQ_MS_##x])
#define C(x) ((int64_t)qc[IDQ_MC_##x])
#define CW(x) qc[IDQ_MC_##x] /* the int32 word, for idq_mulr32 */
#define I(x) ist[IDQ_MI_##x]

/* floor(sqrt(n)) of a 32-bit n: Newton's iteration from a power of two at or above the root, in 32-bit
 * divisions (the sequence falls to the floor of the root and stops) */
static uint32_t isqrt32(uint32_t n)
{
    uint32_t x;
    uint32_t y;
    uint32_t b;
    if (n == 0u) {
        return 0u;
    }
    b = 32u - (uint32_t)__builtin_clz(n);   /* n < 2^b */
    x = (uint32_t)1u << ((b + 1u) >> 1u);  /* >= sqrt(n), at most 2^16 */
    y = (x + (n / x)) >> 1u;
    while (y < x) {
        x = y;
        y = (x + (n / x)) >> 1u;
    }
    return x;
}

/* floor(sqrt(q)) for 0 <= q < 2^62, bit by bit on 64-bit values (beyond what the fast path covers) */
static uint64_t isqrt_bits(uint64_t uq)
{
    uint64_t r = 0u;
    uint64_t bit = (uint64_t)1u << 60u;
    uint64_t x = uq;
    while (bit > uq) {
        bit >>= 2u;
    }
    while (bit != 0u) {
        if (x >= (r + bit)) {
            x -= r + bit;
            r = (r >> 1u) + bit;
        } else {
            r >>= 1u;
        }
        bit >>= 2u;
    }
    return r;
}

/* round(sqrt(q)) for 0 <= q < 2^62: the same integer as the Python model's bit-by-bit loop (the nearest integer
 * to the root is unique), found with 32-bit arithmetic for the valve flow's q < 2^46 (the declared input ranges):
 * the root of q's top 32 bits (an even shift e <= 14) scaled back is r0 <= sqrt(q) < r0 + 2^(e/2); one Newton step
 * r0 + (q - r0^2) / (2 r0) (q - r0^2 < 2^32, 2 r0 < 2^24: a 32-bit division) lands on the floor of the root or
 * one above it (its error is below (2^(e/2))^2 / (2 r0) <= 1/4 with r0 >= 2^(15 + e/2)). */
static int64_t isqrt_r(int64_t q)
{
    const uint64_t uq = (uint64_t)q;
    const uint32_t qh = (uint32_t)(uq >> 32u);
    uint64_t r;
    if (qh == 0u) {
        r = isqrt32((uint32_t)uq);
    } else if (qh < ((uint32_t)1u << 14u)) {
        const uint32_t e = ((32u - (uint32_t)__builtin_clz(qh)) + 1u) & ~1u; /* q >> e < 2^32, e even, <= 14 */
        const uint32_t r0 = isqrt32((uint32_t)(uq >> e)) << (e >> 1u);
        const uint32_t d = (uint32_t)(uq - ((uint64_t)r0 * r0));
        uint32_t r1 = r0 + (d / (r0 << 1u));
        if (((uint64_t)r1 * r1) > uq) {
            r1 -= 1u;
        }
        r = r1;
    } else {
        r = isqrt_bits(uq);
    }
    if ((uq - (r * r)) > r) { /* q - r^2 > r  <=>  q > (r + 1/2)^2 - 1/4 */
        r += 1u;
    }
    return (int64_t)r;
}

void idq_mfdi_reset(int32_t *qs, int32_t *ist)
{
    int32_t i;
    for (i = 0; i < IDQ_MS_N; i++) {
        qs[i] = 0;
    }
    for (i = 0; i < IDQ_MI_N; i++) {
        ist[i] = 0;
    }
    I(IC_LAST_TICK) = -1;
    I(IC_GAP) = 1;
    I(FIRST_V) = -1;
    I(FIRST_P) = -1;
    I(FIRST_VL) = -1;
}

/* ---------------------------------------------------------------- manifold model */
static int64_t valve_flow(const int32_t *qc, int64_t u)
{
    int64_t th = u + C(TH0);
    int64_t t8;
    int64_t q;
    if (th < C(MF_TH_MIN)) {
        th = C(MF_TH_MIN);
    } else if (th > C(MF_TH_MAX)) {
        th = C(MF_TH_MAX);
    } else {
        /* inside */
    }
    t8 = idq_rshr(th, 8);
    q = (t8 * t8) + (C(MF_THR_B) * t8) + (C(MF_THR_C) * (int64_t)IDQ_THR_C_SCALE);
    if (q < 0) {
        q = 0;
    }
    return idq_mulr32(idq_w(isqrt_r(q)), CW(M_CTHR), IDQ_SH_M_CTHR);
}

static int64_t advance_nl(const int32_t *qc, int64_t p, int64_t n, int64_t vf, int64_t g, int32_t ink, int64_t y)
{
    int64_t nabs = n + C(N0);
    int64_t pp = (p + C(MF_P_OFF)) - idq_mulr(g, C(MF_P_PORT), 30);
    int64_t port = idq_mulr(idq_mulr(nabs, pp, IDQ_NP_SHIFT), C(M_CPORT), IDQ_SH_M_CPORT);
    int64_t d = (vf + idq_mulr(g, vf, 30)) - port;
    int64_t x = idq_mulr32(idq_w(nabs), CW(M_CPORT_TS), IDQ_SH_M_CPORT_TS);
    int64_t poly;
    if (ink != 0) {
        d += idq_mulr(y - p, C(U_K1), IDQ_SH_U_K1);
        x += C(MF_X_K1);
    }
    d = idq_sat(d, -(int64_t)IDQ_R_BOUND, IDQ_R_BOUND);
    poly = IDQ_ONE_X - idq_mulr(x, IDQ_HALF_X - idq_mulr(x, IDQ_SIXTH_X, 30), 30);
    return p + idq_mulr(idq_mulr(poly, d, 30), C(M_TS), IDQ_SH_M_TS);
}

static int64_t clamp_p(const int32_t *qc, int64_t p)
{
    return idq_sat(p, C(MF_P_MIN), C(MF_P_MAX));
}

static int64_t uio_advance(const int32_t *qs, const int32_t *qc, int64_t pu, int64_t n, int64_t u, int64_t p,
                           int64_t vf)
{
    int64_t z;
    if (C(MF_NL) == 0) {
        z = idq_mulr(pu, C(U_PHI), IDQ_SH_U_PHI) + idq_mulr(n, C(U_GN), IDQ_SH_U_GN) +
            idq_mulr(u, C(U_GU), IDQ_SH_U_GU) + idq_mulr(p, C(U_GY), IDQ_SH_U_GY);
    } else {
        z = advance_nl(qc, pu, n, vf, SR(G_DEV), 1, p);
    }
    return clamp_p(qc, z);
}

static int64_t smo_advance(const int32_t *qs, const int32_t *qc, int64_t pm, int64_t n, int64_t u, int64_t vf)
{
    int64_t z;
    if (C(MF_NL) == 0) {
        z = idq_mulr(pm, C(S_PHI), IDQ_SH_S_PHI) + idq_mulr(n, C(S_GN), IDQ_SH_S_GN) +
            idq_mulr(u, C(S_GU), IDQ_SH_S_GU);
    } else {
        z = advance_nl(qc, pm, n, vf, SR(G_DEV), 0, pm);
    }
    return clamp_p(qc, z);
}

/* ---------------------------------------------------------------- UIO and SMO */
static void uio_init(int32_t *qs, const int32_t *qc, int64_t p0, int64_t n)
{
    int64_t p = clamp_p(qc, p0);
    S(UIO_Z) = idq_w(p);
    S(UIO_P_PREV) = idq_w(p);
    S(UIO_N_PREV) = idq_w(n);
    S(UIO_T_RAW) = 0;
    S(UIO_T_F) = 0;
}

static int64_t uio_step(int32_t *qs, const int32_t *qc, int64_t p, int64_t n, int64_t u, int64_t vf)
{
    int64_t w = ((n - SR(UIO_N_PREV)) - idq_mulr(SR(UIO_P_PREV), C(U_TS_A21), IDQ_SH_U_TS_A21)) -
                idq_mulr(SR(UIO_N_PREV), C(U_TS_A22), IDQ_SH_U_TS_A22);
    int64_t t_raw = idq_sat(idq_mulr32(idq_w(w), CW(U_INV_TS_E), IDQ_SH_U_INV_TS_E), IDQ_T_LO, IDQ_T_HI);
    int64_t pu;
    S(UIO_T_RAW) = idq_w(t_raw);
    S(UIO_T_F) = idq_w(idq_sat(SR(UIO_T_F) + idq_mulr32(idq_w(t_raw - SR(UIO_T_F)), CW(U_ALPHA_T), IDQ_SH_U_ALPHA_T),
                               IDQ_T_LO, IDQ_T_HI));
    pu = SR(UIO_Z);
    S(UIO_P_PREV) = idq_w(pu);
    S(UIO_N_PREV) = idq_w(n);
    S(UIO_Z) = idq_w(uio_advance(qs, qc, pu, n, u, p, vf));
    return w;
}

static void uio_resync(int32_t *qs, const int32_t *qc, int64_t p, int64_t n, int64_t u, int64_t vf)
{
    int64_t pu = SR(UIO_Z);
    S(UIO_P_PREV) = idq_w(pu);
    S(UIO_N_PREV) = idq_w(n);
    S(UIO_Z) = idq_w(uio_advance(qs, qc, pu, n, u, p, vf));
}

static void smo_init(int32_t *qs, const int32_t *qc, int64_t p0, int64_t n)
{
    int64_t p = clamp_p(qc, p0);
    S(SMO_PM) = idq_w(p);
    S(SMO_PM_PREV) = idq_w(p);
    S(SMO_N_HAT) = idq_w(n);
    S(SMO_V) = 0;
    S(SMO_R_N) = 0;
}

static int64_t smo_step(int32_t *qs, const int32_t *qc, int64_t n, int64_t u, int64_t w, int64_t vf)
{
    int64_t nh = SR(SMO_N_HAT) + idq_mulr(SR(SMO_PM_PREV), C(S_TS_A21), IDQ_SH_S_TS_A21) +
                 idq_mulr(SR(SMO_N_HAT), C(S_TS_A22), IDQ_SH_S_TS_A22) + w + SR(SMO_V);
    int64_t rn = n - nh;
    int64_t rmax = C(RN_MAX);
    int64_t pm;
    if (rn > rmax) {
        rn = rmax;
        nh = n - rmax;
    } else if (rn < -rmax) {
        rn = -rmax;
        nh = n + rmax;
    } else {
        /* inside */
    }
    S(SMO_N_HAT) = idq_w(nh);
    S(SMO_R_N) = idq_w(rn);
    S(SMO_V) = idq_w(idq_sat(idq_mulr32(idq_w(rn), CW(S_VGAIN), IDQ_SH_S_VGAIN), -C(RHO_TS), C(RHO_TS)));
    pm = SR(SMO_PM);
    S(SMO_PM_PREV) = idq_w(pm);
    S(SMO_PM) = idq_w(smo_advance(qs, qc, pm, n, u, vf));
    return rn;
}

static void smo_resync(int32_t *qs, const int32_t *qc, int64_t n, int64_t u, int64_t vf)
{
    int64_t pm;
    S(SMO_N_HAT) = idq_w(n - SR(SMO_R_N));
    pm = SR(SMO_PM);
    S(SMO_PM_PREV) = idq_w(pm);
    S(SMO_PM) = idq_w(smo_advance(qs, qc, pm, n, u, vf));
}

/* ---------------------------------------------------------------- CUSUM */
static int32_t cusum(int32_t *s_io, int64_t gain, int32_t sh, int64_t mid, int64_t h, int64_t smax, int64_t r)
{
    int64_t s = (int64_t)*s_io + idq_mulr(r - mid, gain, sh);
    if (s < 0) {
        s = 0;
    }
    if (s > smax) {
        s = smax;
    }
    *s_io = idq_w(s);
    return (s >= h) ? IDQ_TRUE : IDQ_FALSE;
}

static int32_t alarm_bits(const int32_t *qs, const int32_t *qc)
{
    int32_t d = 0;
    if (SR(CV_S) >= C(CV_H)) {
        d |= IDQ_M_D_VALVE;
    }
    if (SR(CVL_S) >= C(CVL_H)) {
        d |= IDQ_M_D_VALVE_LOW;
    }
    if ((SR(CP_S) >= C(CP_H)) || (SR(CPL_S) >= C(CPL_H))) {
        d |= IDQ_M_D_PRESS;
    }
    return d;
}

static int64_t sat_count(int32_t *ist, int64_t x, int64_t xmax)
{
    int64_t r = x;
    if (x > xmax) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = xmax;
    } else if (x < -xmax) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = -xmax;
    } else {
        /* inside */
    }
    return r;
}

/* ---------------------------------------------------------------- cold start: the flow factor */
static int64_t factor_num(const int32_t *qc, int64_t p, int64_t n)
{
    int64_t nabs = n + C(N0);
    return idq_mulr(idq_mulr(nabs, (p + C(MF_P_OFF)) + C(MF_P_PORT), IDQ_NP_SHIFT), C(M_FNUM), IDQ_SH_M_FNUM);
}

static int64_t factor_den(const int32_t *qc, int64_t n, int64_t vf)
{
    return idq_rshr(vf, IDQ_SUM_SHIFT) + idq_mulr(n + C(N0), C(M_FDEN), IDQ_SH_M_FDEN);
}

static int64_t factor_ratio(int32_t *ist, int64_t num, int64_t den, int64_t gmax)
{
    int64_t r;
    if ((num * IDQ_P2_30) >= ((IDQ_ONE_X + gmax) * den)) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = gmax;
    } else if ((num * IDQ_P2_30) <= ((IDQ_ONE_X - gmax) * den)) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = -gmax;
    } else {
        r = (((num * IDQ_P2_31) + den) / (2 * den)) - IDQ_ONE_X; /* both operands positive */
    }
    return r;
}

/* ---------------------------------------------------------------- input check, starts */
static int32_t input_check(int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th, int32_t tick)
{
    int32_t st = IDQ_ICS_OK;
    if (!((C(Y1_MIN) <= y1) && (y1 <= C(Y1_MAX)) && (C(Y2_MIN) <= y2) && (y2 <= C(Y2_MAX)) && (C(TH_MIN) <= th) &&
          (th <= C(TH_MAX)))) {
        I(IC_N_RANGE) = idq_sat_add(I(IC_N_RANGE), 1);
        st = IDQ_ICS_REJ_RANGE;
    } else {
        const int32_t last = I(IC_LAST_TICK);
        if (tick <= last) {
            I(IC_N_TICK) = idq_sat_add(I(IC_N_TICK), 1);
            st = IDQ_ICS_REJ_TICK;
        } else {
            const int32_t gap = (last < 0) ? IDQ_TRUE : (tick - last);
            I(IC_LAST_TICK) = tick;
            I(IC_GAP) = gap;
            I(IC_N_OK) = idq_sat_add(I(IC_N_OK), 1);
            if (gap > 1) {
                I(IC_N_SKIPPED) = idq_sat_add(I(IC_N_SKIPPED), (int64_t)gap - 1);
                I(IC_N_GAPS) = idq_sat_add(I(IC_N_GAPS), 1);
                st = IDQ_ICS_GAP;
            }
        }
    }
    return st;
}

static int32_t keyon_check(int32_t *qs, int32_t *ist, const int32_t *qc, int64_t dev)
{
    int32_t r = 0;
    if (dev < -C(KEYON_GATE)) {
        S(B_HAT) = idq_w(sat_count(ist, SR(B_HAT) + dev, C(BHAT_MAX)));
        if (I(RESTORED) == 1) {
            S(G_DEV) = S(G_REST);
        }
        I(N_ACCOM) = idq_sat_add(I(N_ACCOM), 1);
        I(N_KEYON) = idq_sat_add(I(N_KEYON), 1);
        r = 1;
    }
    return r;
}

static int32_t init_observers(int32_t *qs, int32_t *ist, const int32_t *qc, int64_t p, int64_t n)
{
    int64_t pc = p - SR(B_HAT);
    int64_t te;
    int64_t pm;
    uio_init(qs, qc, pc, n);
    smo_init(qs, qc, pc, n);
    I(WARM) = qc[IDQ_MC_N_WARM];
    I(HOLD) = 0;
    I(SUSP) = 0;
    S(RJ_PREV) = 0;
    te = idq_sat(idq_mulr(pc, C(TE_P), IDQ_SH_TE_P) + idq_mulr(n, C(TE_N), IDQ_SH_TE_N), IDQ_T_LO, IDQ_T_HI);
    S(T_E) = idq_w(te);
    S(T_SLOW) = idq_w(te);
    pm = SR(SMO_PM);
    S(R_P) = idq_w(idq_sat(p - pm, IDQ_RP_LO, IDQ_RP_HI));
    return alarm_bits(qs, qc) | IDQ_M_D_HOLD;
}

static int32_t start(int32_t *qs, int32_t *ist, const int32_t *qc, int64_t p, int64_t n, int64_t u)
{
    int64_t g;
    int64_t den;
    if (I(STARTED) != 0) {
        I(N_RESTART) = idq_sat_add(I(N_RESTART), 1);
    } else if (I(RESTORED) != 2) {
        if (I(RESTORED) == 0) {
            g = 0;
            if (C(MF_NL) != 0) {
                den = factor_den(qc, n, valve_flow(qc, u));
                if (den > 0) {
                    g = factor_ratio(ist, factor_num(qc, p - SR(B_HAT), n), den, C(GDEV_MAX));
                }
            }
            S(G_DEV) = idq_w(g);
        }
        if (C(MF_NL) != 0) {
            I(GCAL) = qc[IDQ_MC_N_WARM] / 2; /* non-negative */
            S(S_PORT) = 0;
            S(S_THR) = 0;
        }
    } else {
        /* restored = 2: the flow factor as restored */
    }
    I(STARTED) = 1;
    return init_observers(qs, ist, qc, p, n);
}

/* ---------------------------------------------------------------- the step */
static int32_t warmup(int32_t *qs, int32_t *ist, const int32_t *qc, int64_t p, int64_t n, int64_t rn,
                      int64_t rp, int64_t bhat, int64_t vf, int32_t transient)
{
    if (transient != 0) {
        I(WARM) = qc[IDQ_MC_N_WARM];
        if ((I(RESTORED) != 2) && (I(N_TESTED) == 0) && (C(MF_NL) != 0)) {
            I(GCAL) = qc[IDQ_MC_N_WARM] / 2;
            S(S_PORT) = 0;
            S(S_THR) = 0;
        }
    }
    I(WARM) -= 1;
    if (I(GCAL) > 0) {
        S(S_PORT) = idq_w(idq_sat(SR(S_PORT) + factor_num(qc, p - bhat, n), IDQ_SP_LO, IDQ_SP_HI));
        S(S_THR) = idq_w(idq_sat(SR(S_THR) + factor_den(qc, n, vf), IDQ_ST_LO, IDQ_ST_HI));
        I(GCAL) -= 1;
        if ((I(GCAL) == 0) && (S(S_THR) > 0)) {
            int64_t g = factor_ratio(ist, SR(S_PORT), SR(S_THR), C(GDEV_MAX));
            const int64_t d = g - SR(G_REST);
            int32_t warm;
            int32_t te;
            int32_t ts;
            if ((I(RESTORED) == 1) && ((d > C(G_TOL)) || (d < -C(G_TOL)))) {
                g = SR(G_REST);
            }
            S(G_DEV) = idq_w(g);
            warm = I(WARM);
            te = S(T_E);
            ts = S(T_SLOW);
            (void)init_observers(qs, ist, qc, p, n);
            I(WARM) = warm;
            S(T_E) = te;
            S(T_SLOW) = ts;
            return alarm_bits(qs, qc) | IDQ_M_D_HOLD;
        }
    }
    if (I(RESTORED) != 1) {
        S(BASE) = idq_w(idq_sat(rn, IDQ_BASE_LO, IDQ_BASE_HI));
        S(RP_OFF) = idq_w(idq_sat(rp - bhat, IDQ_RPOFF_LO, IDQ_RPOFF_HI));
        if ((I(RESTORED) == 2) && (I(WARM) == 0)) {
            I(RESTORED) = 0;
            if (keyon_check(qs, ist, qc, (rp - bhat) - SR(L_RP_OFF)) != 0) {
                (void)init_observers(qs, ist, qc, p, n);
            }
        }
    } else if ((I(WARM) == 0) && (keyon_check(qs, ist, qc, (rp - bhat) - SR(RP_OFF)) != 0)) {
        (void)init_observers(qs, ist, qc, p, n);
    } else {
        /* restored baseline kept */
    }
    return alarm_bits(qs, qc) | IDQ_M_D_HOLD;
}

static int32_t tests(int32_t *qs, int32_t *ist, const int32_t *qc, int64_t rn, int64_t rp, int64_t bhat,
                     int64_t rv, int64_t rj, int32_t tick, int32_t transient)
{
    int32_t d = 0;
    int32_t a;
    int32_t b;
    int64_t r;
    if (transient != 0) {
        I(SUSP) = qc[IDQ_MC_N_SUSP];
    }
    if (I(SUSP) > 0) {
        I(SUSP) -= 1;
        I(N_SUSP) = idq_sat_add(I(N_SUSP), 1);
        d |= IDQ_M_D_SUSP | (alarm_bits(qs, qc) & (IDQ_M_D_VALVE | IDQ_M_D_VALVE_LOW));
    } else {
        int32_t up;
        int32_t lo;
        int32_t had;
        I(N_TESTED) = idq_sat_add(I(N_TESTED), 1);
        had = ((I(FIRST_V) >= 0) || (I(FIRST_VL) >= 0)) ? IDQ_TRUE : IDQ_FALSE;
        up = cusum(&S(CV_S), C(CV_GAIN), IDQ_SH_CV_GAIN, C(CV_MID), C(CV_H), C(CV_SMAX), rv);
        lo = cusum(&S(CVL_S), C(CVL_GAIN), IDQ_SH_CVL_GAIN, C(CVL_MID), C(CVL_H), C(CVL_SMAX), rv);
        if (up != 0) {
            d |= IDQ_M_D_VALVE;
            if (I(FIRST_V) < 0) {
                I(FIRST_V) = tick;
            }
        }
        if (lo != 0) {
            d |= IDQ_M_D_VALVE_LOW;
            if (I(FIRST_VL) < 0) {
                I(FIRST_VL) = tick;
            }
        }
        if (((up != 0) || (lo != 0)) && (had == 0)) {
            S(L_BASE) = S(BASE);
            S(L_RP_OFF) = S(RP_OFF);
            S(L_G_DEV) = S(G_DEV);
            I(L_VALID) = (I(LEARN) >= qc[IDQ_MC_N_LEARN]) ? IDQ_TRUE : IDQ_FALSE;
        }
        if ((S(CV_S) <= 0) && (S(CVL_S) <= 0)) {
            S(BASE) = idq_w(idq_sat(SR(BASE) + idq_mulr32(idq_w(rn - SR(BASE)), CW(ALPHA_B), IDQ_SH_ALPHA_B),
                                    IDQ_BASE_LO, IDQ_BASE_HI));
            S(RP_OFF) = idq_w(idq_sat(SR(RP_OFF) + idq_mulr32(idq_w((rp - bhat) - SR(RP_OFF)), CW(ALPHA_B),
                                                              IDQ_SH_ALPHA_B),
                                      IDQ_RPOFF_LO, IDQ_RPOFF_HI));
            I(LEARN) = idq_sat_add(I(LEARN), 1);
            const int64_t g = sat_count(ist, SR(G_DEV) + idq_mulr32(idq_w(rp - bhat), CW(ALPHA_G), IDQ_SH_ALPHA_G),
                                        C(GDEV_MAX));
            S(G_DEV) = idq_w(g);
        }
    }
    r = idq_sat(bhat + rj, IDQ_RPB_LO, IDQ_RPB_HI);
    a = cusum(&S(CP_S), C(CP_GAIN), IDQ_SH_CP_GAIN, C(CP_MID), C(CP_H), C(CP_SMAX), r);
    b = cusum(&S(CPL_S), C(CPL_GAIN), IDQ_SH_CPL_GAIN, C(CPL_MID), C(CPL_H), C(CPL_SMAX), r);
    if ((a != 0) || (b != 0)) {
        d |= IDQ_M_D_PRESS;
        if (I(FIRST_P) < 0) {
            I(FIRST_P) = tick;
        }
    }
    return d;
}

int32_t idq_mfdi_step(int32_t *qs, int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th,
                      int32_t tick)
{
    int32_t status;
    int64_t p;
    int64_t n;
    int64_t u;
    int64_t vf;
    int64_t bhat;
    int64_t pm;
    int64_t rp;
    int64_t rj;
    int64_t dj;
    int64_t w;
    int64_t t_raw;
    int64_t rn;
    int64_t rv;
    int64_t dt;
    int32_t transient;
    status = input_check(ist, qc, y1, y2, th, tick);
    if (status > IDQ_ICS_GAP) {
        return alarm_bits(qs, qc) | IDQ_M_D_REJECTED;
    }
    p = ((int64_t)y1 * 65536) - C(P0);
    n = ((int64_t)y2 * 16384) - C(N0);
    u = ((int64_t)th * 65536) - C(TH0);
    if ((I(STARTED) == 0) || (I(IC_GAP) > qc[IDQ_MC_GAP_RESET])) {
        return start(qs, ist, qc, p, n, u);
    }
    if (status == IDQ_ICS_GAP) {
        I(N_RESYNC) = idq_sat_add(I(N_RESYNC), 1);
        S(R_P) = idq_w(idq_sat(p - SR(SMO_PM), IDQ_RP_LO, IDQ_RP_HI));
        vf = (C(MF_NL) != 0) ? valve_flow(qc, u) : 0;
        uio_resync(qs, qc, p - SR(B_HAT), n, u, vf);
        smo_resync(qs, qc, n, u, vf);
        I(HOLD) = qc[IDQ_MC_N_HOLD];
        return alarm_bits(qs, qc) | IDQ_M_D_HOLD;
    }
    bhat = SR(B_HAT);
    pm = SR(SMO_PM);
    rp = idq_sat(p - pm, IDQ_RP_LO, IDQ_RP_HI);
    rj = idq_sat(rp - SR(R_P), IDQ_RJ_LO, IDQ_RJ_HI);
    dj = rj - SR(RJ_PREV);
    S(RJ_PREV) = idq_w(rj);
    if (((rj > C(GATE)) && (dj > C(GATE2))) || ((rj < -C(GATE)) && (dj < -C(GATE2)))) {
        bhat = sat_count(ist, bhat + rj, C(BHAT_MAX));
        S(B_HAT) = idq_w(bhat);
        I(N_ACCOM) = idq_sat_add(I(N_ACCOM), 1);
        rj = 0;
    }
    vf = (C(MF_NL) != 0) ? valve_flow(qc, u) : 0;
    w = uio_step(qs, qc, p - bhat, n, u, vf);
    t_raw = SR(UIO_T_RAW);
    rn = smo_step(qs, qc, n, u, w, vf);
    if ((rn >= C(RN_MAX)) || (rn <= -C(RN_MAX)) || (SR(SMO_PM) >= C(MF_P_MAX)) || (SR(SMO_PM) <= C(MF_P_MIN)) ||
        (SR(UIO_Z) >= C(MF_P_MAX)) || (SR(UIO_Z) <= C(MF_P_MIN))) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
    }
    rv = idq_sat(rn - SR(BASE), IDQ_RV_LO, IDQ_RV_HI);
    S(R_P) = idq_w(rp);
    S(R_J) = idq_w(rj);
    S(R_PB) = idq_w(idq_sat(bhat + rj, IDQ_RPB_LO, IDQ_RPB_HI));
    S(R_V) = idq_w(rv);
    S(T_E) = idq_w(idq_sat(SR(T_E) + idq_mulr32(idq_w(t_raw - SR(T_E)), CW(ALPHA_TE), IDQ_SH_ALPHA_TE), IDQ_T_LO,
                           IDQ_T_HI));
    S(T_SLOW) = idq_w(idq_sat(SR(T_SLOW) + idq_mulr32(idq_w(SR(T_E) - SR(T_SLOW)), CW(ALPHA_TS), IDQ_SH_ALPHA_TS),
                              IDQ_T_LO, IDQ_T_HI));
    dt = SR(T_E) - SR(T_SLOW);
    transient = ((dt > C(T_GATE)) || (dt < -C(T_GATE)) || (n > C(N_GATE)) || (n < -C(N_GATE))) ? IDQ_TRUE : IDQ_FALSE;
    if (I(WARM) > 0) {
        return warmup(qs, ist, qc, p, n, rn, rp, bhat, vf, transient);
    }
    if (I(HOLD) > 0) {
        I(HOLD) -= 1;
        return alarm_bits(qs, qc) | IDQ_M_D_HOLD;
    }
    return tests(qs, ist, qc, rn, rp, bhat, rv, rj, tick, transient);
}

void idq_mfdi_learned(const int32_t *qs, const int32_t *ist, const int32_t *qc, int32_t *out)
{
    if ((ist[IDQ_MI_FIRST_V] >= 0) || (ist[IDQ_MI_FIRST_VL] >= 0)) {
        out[IDQ_M_L_BASE] = S(L_BASE);
        out[IDQ_M_L_RPOFF] = S(L_RP_OFF);
        out[IDQ_M_L_GDEV] = S(L_G_DEV);
        out[IDQ_M_L_VALID] = (ist[IDQ_MI_L_VALID] != 0) ? IDQ_TRUE : IDQ_FALSE;
    } else {
        out[IDQ_M_L_BASE] = S(BASE);
        out[IDQ_M_L_RPOFF] = S(RP_OFF);
        out[IDQ_M_L_GDEV] = S(G_DEV);
        out[IDQ_M_L_VALID] = (ist[IDQ_MI_LEARN] >= qc[IDQ_MC_N_LEARN]) ? IDQ_TRUE : IDQ_FALSE;
    }
    out[IDQ_M_L_BHAT] = S(B_HAT);
}

void idq_mfdi_reset_learned(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *vals)
{
    int32_t base = vals[IDQ_M_L_BASE];
    int32_t rpoff = vals[IDQ_M_L_RPOFF];
    int32_t bhat = vals[IDQ_M_L_BHAT];
    int32_t gdev = vals[IDQ_M_L_GDEV];
    int32_t valid = vals[IDQ_M_L_VALID];
    int32_t bm = qc[IDQ_MC_BHAT_MAX];
    int32_t nm = qc[IDQ_MC_BASE_MAX];
    int32_t gm = qc[IDQ_MC_GDEV_MAX];
    idq_mfdi_reset(qs, ist);
    if ((-bm <= bhat) && (bhat <= bm)) {
        S(B_HAT) = bhat;
    }
    if ((valid != 0) && (-nm <= base) && (base <= nm) && (-bm <= rpoff) && (rpoff <= bm)) {
        S(BASE) = base;
        S(RP_OFF) = rpoff;
        if ((-gm <= gdev) && (gdev <= gm)) {
            S(G_DEV) = gdev;
            S(G_REST) = gdev;
        }
        I(LEARN) = qc[IDQ_MC_N_LEARN];
        I(RESTORED) = 1;
    } else if (S(B_HAT) != 0) {
        I(RESTORED) = 2;
        S(L_RP_OFF) = ((-bm <= rpoff) && (rpoff <= bm)) ? rpoff : 0;
        if ((-gm <= gdev) && (gdev <= gm)) {
            S(G_DEV) = gdev;
        }
    } else {
        /* nothing restored */
    }
}
