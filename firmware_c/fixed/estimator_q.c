/* Fixed-point fault estimator: the C build of firmware_py/core/fixed/estimator_q.py, function by function (integer
 * only; the formats, shifts and saturations of qspec's "fault estimator" section, as #defines in qlayout.h). */
#include "estimator_q.h"

#include "qfixed.h"

#define S(x) qs[IDQ_ES_##x]
#define SR(x) ((int64_t)qs[IDQ_ES_##x])
#define C(x) ((int64_t)qc[IDQ_EC_##x])
#define I(x) ist[IDQ_EI_##x]

/* floor(sqrt(n)) of a 32-bit n (Newton's iteration in 32-bit divisions: model_fdi_q.c's) */
static uint32_t isqrt32(uint32_t n)
{
    uint32_t x;
    uint32_t y;
    uint32_t b;
    if (n == 0u) {
        return 0u;
    }
    b = 32u - (uint32_t)__builtin_clz(n);
    x = (uint32_t)1u << ((b + 1u) >> 1u);
    y = (x + (n / x)) >> 1u;
    while (y < x) {
        x = y;
        y = (x + (n / x)) >> 1u;
    }
    return x;
}

/* floor(sqrt(q)) for 0 <= q < 2^62, bit by bit */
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

/* round(sqrt(q)) for 0 <= q < 2^62: the Python model's integer (model_fdi_q.c's isqrt_r) */
static int64_t isqrt_r(int64_t q)
{
    const uint64_t uq = (uint64_t)q;
    const uint32_t qh = (uint32_t)(uq >> 32u);
    uint64_t r;
    if (qh == 0u) {
        r = isqrt32((uint32_t)uq);
    } else if (qh < ((uint32_t)1u << 14u)) {
        const uint32_t e = ((32u - (uint32_t)__builtin_clz(qh)) + 1u) & ~1u;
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
    if ((uq - (r * r)) > r) {
        r += 1u;
    }
    return (int64_t)r;
}

static int64_t iabs64(int64_t x)
{
    return (x < 0) ? -x : x;
}

/* x saturated to [lo, hi], counted in n_sat when outside (the float has no clamp there) */
static int64_t sat_c(int32_t *ist, int64_t x, int64_t lo, int64_t hi)
{
    int64_t r = x;
    if (x > hi) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = hi;
    } else if (x < lo) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = lo;
    } else {
        /* inside */
    }
    return r;
}

static void inc(int32_t *ist, int32_t i)
{
    ist[i] = idq_sat_add(ist[i], 1);
}

void idq_est_reset(int32_t *qs, int32_t *ist)
{
    int32_t i;
    for (i = 0; i < IDQ_ES_N; i++) {
        qs[i] = 0;
    }
    for (i = 0; i < IDQ_EI_N; i++) {
        ist[i] = 0;
    }
    I(IC_LAST_TICK) = -1;
    I(IC_GAP) = 1;
    I(FIRST_V) = -1;
    I(FIRST_VL) = -1;
    I(FIRST_P) = -1;
}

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
    return idq_mulr(isqrt_r(q), C(M_CTHR), IDQ_ESH_M_CTHR);
}

/* pm_hat one frame ahead [P] (estimator_q._advance) */
static int64_t advance(const int32_t *qs, const int32_t *qc, int64_t n, int64_t u, int64_t pc)
{
    const int64_t p = SR(PM_HAT);
    const int64_t g = SR(GDEV);
    const int64_t vf = valve_flow(qc, u + SR(FV_HAT));
    const int64_t nabs = n + C(N0);
    const int64_t pp = (p + C(MF_P_OFF)) - idq_mulr(g, C(MF_P_PORT), 30);
    const int64_t port = idq_mulr(idq_mulr(nabs, pp, IDQ_NP_SHIFT), C(M_CPORT), IDQ_ESH_M_CPORT);
    int64_t d = ((vf + idq_mulr(g, vf, 30)) - port) + idq_mulr(pc - p, C(L1), IDQ_ESH_L1);
    const int64_t x = idq_mulr(nabs, C(M_CPORT_TS), IDQ_ESH_M_CPORT_TS) + C(X_L1);
    int64_t poly;
    d = idq_sat(d, -(int64_t)IDQ_R_BOUND, IDQ_R_BOUND);
    poly = IDQ_ONE_X - idq_mulr(x, IDQ_HALF_X - idq_mulr(x, IDQ_SIXTH_X, 30), 30);
    return p + idq_mulr(idq_mulr(poly, d, 30), C(M_TS), IDQ_ESH_M_TS);
}

static int64_t factor_num(const int32_t *qc, int64_t pc, int64_t n)
{
    return idq_mulr(idq_mulr(n + C(N0), (pc + C(MF_P_OFF)) + C(MF_P_PORT), IDQ_NP_SHIFT), C(B_NUM), IDQ_ESH_B_NUM);
}

static int64_t factor_den(const int32_t *qc, int64_t n, int64_t u)
{
    return idq_rshr(valve_flow(qc, u), IDQ_E_VF_SHIFT) + idq_mulr(n + C(N0), C(B_DEN), IDQ_ESH_B_DEN);
}

/* num / den - 1 in G saturated to +/-0.5 (den > 0), counted; the quotient of positive operands rounded half up */
static int64_t ratio(int32_t *ist, int64_t num, int64_t den)
{
    int64_t r;
    if ((num * IDQ_P2_30) >= ((IDQ_ONE_X + (int64_t)IDQ_E_G_LIM) * den)) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = IDQ_E_G_LIM;
    } else if ((num * IDQ_P2_30) <= ((IDQ_ONE_X - (int64_t)IDQ_E_G_LIM) * den)) {
        I(N_SAT) = idq_sat_add(I(N_SAT), 1);
        r = -(int64_t)IDQ_E_G_LIM;
    } else {
        r = (((num * IDQ_P2_31) + den) / (2 * den)) - IDQ_ONE_X;
    }
    return r;
}

static int32_t cusum(int32_t *qs, int32_t o, int64_t gain, int32_t sh, int64_t mid, int64_t h, int64_t smax, int64_t r)
{
    int64_t s = (int64_t)qs[o] + idq_mulr(r - mid, gain, sh);
    if (s < 0) {
        s = 0;
    }
    if (s > smax) {
        s = smax;
    }
    qs[o] = idq_w(s);
    return (s >= h) ? IDQ_TRUE : IDQ_FALSE;
}

static int32_t bits(const int32_t *qs, const int32_t *qc)
{
    int32_t d = 0;
    if (SR(CV) >= C(CV_H)) {
        d |= IDQ_E_D_VALVE;
    }
    if (SR(CVL) >= C(CVL_H)) {
        d |= IDQ_E_D_VALVE_LOW;
    }
    if ((SR(CP) >= C(CP_H)) || (SR(CPL) >= C(CPL_H))) {
        d |= IDQ_E_D_PRESS;
    }
    return d;
}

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

static void clear_balance(int32_t *qs)
{
    S(S_NUM) = 0;
    S(S_DEN) = 0;
    S(S_P0) = 0;
    S(S_P1) = 0;
    S(S_N) = 0;
    S(S_DENV) = 0;
}

static void buf_set(int32_t *qs, int32_t k, int64_t b)
{
    qs[IDQ_ES_BUF_0 + k] = idq_w(b);
    qs[IDQ_ES_BUF_0 + IDQ_E_N_WIN + k] = idq_w(b);
}

/* the observer's prediction moves by dlt (the balance's close starts it again on the reading): the innovations kept
 * for the jump test move with it; its one-frame steps are kept (fault_estimator.py, _rebase) */
static void rebase(int32_t *qs, int64_t dlt)
{
    int32_t j;
    for (j = 0; j < IDQ_E_N_WIN; j++) {
        buf_set(qs, j, idq_sat((int64_t)qs[IDQ_ES_BUF_0 + j] - dlt, -(int64_t)IDQ_E_E_LIM, IDQ_E_E_LIM));
    }
}

static void capture(int32_t *qs, int32_t *ist)
{
    if ((I(FIRST_V) < 0) && (I(FIRST_VL) < 0)) {
        S(LG) = S(GDEV);
        I(LGV) = I(LVALID);
    }
}

static int64_t hyp_dist(int64_t r, int64_t mv, int64_t mp, int32_t hv, int32_t hp, int64_t cold, int64_t relm)
{
    int64_t lo = 0;
    int64_t half = cold;
    int64_t d = 0;
    if (hv == 1) {
        lo = mv;
        half = half + idq_mulr(iabs64(mv), relm, IDQ_ESH_KEYON_REL);
    }
    if (hp == 0) {
        lo = lo - mp;
        half = half + idq_mulr(iabs64(mp), relm, IDQ_ESH_KEYON_REL);
    }
    if (r < (lo - half)) {
        d = (lo - half) - r;
    } else if (r > (lo + half)) {
        d = (r - lo) - half;
    } else {
        /* inside */
    }
    return d;
}

static void keyon_check(int32_t *qs, int32_t *ist, const int32_t *qc)
{
    const int64_t sden = SR(S_DEN);
    const int64_t g1den = sden + idq_mulr(SR(RG), sden, 30);
    const int64_t r = SR(S_NUM) - g1den;
    const int64_t dv = SR(S_DENV) - sden;
    const int64_t mv = dv + idq_mulr(SR(RG), dv, 30);
    const int64_t mp = idq_rshr(SR(FP_HAT) * SR(S_N), IDQ_E_RN_SHIFT);
    const int64_t cold = idq_mulr(sden, C(KEYON_COLD), IDQ_ESH_KEYON_COLD);
    const int64_t relm = C(KEYON_REL);
    const int32_t hp0 = (S(FP_HAT) == 0) ? 1 : 0;
    int64_t best = hyp_dist(r, mv, mp, 0, 1, cold, relm);
    int32_t bv = 1;
    int32_t bp = 1;
    int32_t hv;
    int32_t hp;
    for (hv = 0; hv < 2; hv++) {
        for (hp = hp0; hp < 2; hp++) {
            const int64_t d = hyp_dist(r, mv, mp, hv, hp, cold, relm);
            if (d < best) {
                best = d;
            }
        }
    }
    for (hv = 0; hv < 2; hv++) {
        for (hp = hp0; hp < 2; hp++) {
            if (hyp_dist(r, mv, mp, hv, hp, cold, relm) <= best) {
                if (hv == 0) {
                    bv = 0;
                }
                if (hp == 0) {
                    bp = 0;
                }
            }
        }
    }
    S(RFP) = S(FP_HAT);
    if (hyp_dist(r, mv, mp, bv, bp, cold, relm) > best) {
        bp = 0;
        I(RESTORED) = 3;
    } else {
        I(RESTORED) = 2;
        if (bv == 1) {
            inc(ist, IDQ_EI_N_KEYON_V);
        } else {
            S(RFV) = 0;
        }
        if (bp == 0) {
            inc(ist, IDQ_EI_N_KEYON_P);
        }
    }
    if (bp == 0) {
        S(S_NUM) = idq_w(sat_c(ist, SR(S_NUM) + mp, IDQ_E_SUM_LO, IDQ_E_SUM_HI));
        S(FP_HAT) = 0;
    }
}

static int32_t start(int32_t *qs, int32_t *ist, const int32_t *qc, int64_t p, int64_t n, int64_t u)
{
    int64_t pc;
    int64_t te;
    int32_t j;
    if (I(STARTED) != 0) {
        inc(ist, IDQ_EI_N_RESTART);
    } else {
        const int64_t den = factor_den(qc, n, u);
        S(GDEV) = idq_w((den > 0) ? ratio(ist, factor_num(qc, p, n), den) : 0);
        I(GCAL) = qc[IDQ_EC_N_GCAL];
        clear_balance(qs);
    }
    I(STARTED) = 1;
    pc = p - SR(FP_HAT);
    S(PM_HAT) = idq_w(idq_sat(pc, IDQ_E_PM_LO, IDQ_E_PM_HI));
    S(E_RAW) = idq_w(sat_c(ist, p - SR(PM_HAT), IDQ_E_ER_LO, IDQ_E_ER_HI));
    S(RJ1) = 0;
    S(RJ2) = 0;
    S(RJ3) = 0;
    S(N_PREV) = idq_w(n);
    S(PC_PREV) = idq_w(idq_sat(pc, IDQ_E_PCP_LO, IDQ_E_PCP_HI));
    te = sat_c(ist, idq_mulr(SR(PC_PREV), C(TE_P), IDQ_ESH_TE_P) + idq_mulr(n, C(TE_N), IDQ_ESH_TE_N), IDQ_E_T_LO,
               IDQ_E_T_HI);
    S(T_E) = idq_w(te);
    S(T_SLOW) = idq_w(te);
    for (j = 0; j < (2 * IDQ_E_N_WIN); j++) {
        qs[IDQ_ES_BUF_0 + j] = 0;
    }
    I(WARM) = qc[IDQ_EC_N_WARM];
    I(HOLD) = 0;
    I(SUSP) = 0;
    I(GHOLD) = IDQ_E_N_WIN;
    return bits(qs, qc) | IDQ_E_D_HOLD;
}

int32_t idq_est_step(int32_t *qs, int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th, int32_t tick)
{
    const int32_t status = input_check(ist, qc, y1, y2, th, tick);
    int64_t p;
    int64_t n;
    int64_t u;
    int64_t pm;
    int64_t er;
    int64_t rj;
    int64_t r1;
    int64_t r2;
    int64_t r3;
    int64_t a2;
    int64_t qq;
    int64_t e;
    int64_t acc = 0;
    int64_t ap;
    int64_t aap;
    int64_t pc;
    int64_t w;
    int64_t t_raw;
    int64_t dt;
    int32_t idx;
    int32_t o;
    int32_t j;
    int32_t consistent = 0;
    int32_t transient;
    int32_t d = 0;
    if (status > IDQ_ICS_GAP) {
        return bits(qs, qc) | IDQ_E_D_REJECTED;
    }
    p = ((int64_t)y1 * 65536) - C(P0);
    n = ((int64_t)y2 * 16384) - C(N0);
    u = ((int64_t)th * 65536) - C(TH0);
    if ((I(STARTED) == 0) || (I(IC_GAP) > qc[IDQ_EC_GAP_RESET])) {
        return start(qs, ist, qc, p, n, u);
    }
    if (status == IDQ_ICS_GAP) {
        S(N_PREV) = idq_w(n);
        S(PC_PREV) = idq_w(idq_sat(p - SR(FP_HAT), IDQ_E_PCP_LO, IDQ_E_PCP_HI));
        S(E_RAW) = idq_w(sat_c(ist, p - SR(PM_HAT), IDQ_E_ER_LO, IDQ_E_ER_HI));
        S(RJ1) = 0;
        S(RJ2) = 0;
        S(RJ3) = 0;
        S(PM_HAT) = idq_w(sat_c(ist, advance(qs, qc, n, u, p - SR(FP_HAT)), IDQ_E_PM_LO, IDQ_E_PM_HI));
        I(HOLD) = qc[IDQ_EC_N_HOLD];
        I(GHOLD) = IDQ_E_N_WIN;
        return bits(qs, qc) | IDQ_E_D_HOLD;
    }

    /* ---- innovation and the jump test (decided two frames after the step) ---- */
    pm = SR(PM_HAT);
    er = sat_c(ist, p - pm, IDQ_E_ER_LO, IDQ_E_ER_HI);
    rj = sat_c(ist, er - SR(E_RAW), IDQ_E_RJ_LO, IDQ_E_RJ_HI);
    S(E_RAW) = idq_w(er);
    r1 = SR(RJ1);
    r2 = SR(RJ2);
    r3 = SR(RJ3);
    S(RJ3) = idq_w(r2);
    S(RJ2) = idq_w(r1);
    S(RJ1) = idq_w(rj);
    a2 = iabs64(r2);
    qq = (iabs64(r3) + iabs64(r1)) + iabs64(rj);
    idx = I(IDX);
    if ((a2 > C(JUMP_GATE)) && (qq < idq_mulr(a2, C(JUMP_QUIET), IDQ_ESH_JUMP_QUIET))) {
        const int32_t l1 = (idx > 0) ? (idx - 1) : (IDQ_E_N_WIN - 1);
        const int32_t l2 = (l1 > 0) ? (l1 - 1) : (IDQ_E_N_WIN - 1);
        int64_t base = 0;
        int64_t e_sum;
        int64_t a;
        for (j = 0; j < IDQ_E_N_WIN; j++) {
            if ((j != l1) && (j != l2)) {
                base += qs[IDQ_ES_BUF_0 + j];
            }
        }
        e_sum = (((int64_t)qs[IDQ_ES_BUF_0 + l2] + (int64_t)qs[IDQ_ES_BUF_0 + l1]) + er) - SR(FP_HAT);
        a = idq_mulr(e_sum - idq_mulr(base, C(JUMP_MEAN3), IDQ_ESH_JUMP_MEAN3), C(INV_TP012), IDQ_ESH_INV_TP012);
        S(FP_HAT) = idq_w(idq_sat(SR(FP_HAT) + a, -C(FP_MAX), C(FP_MAX)));
        S(FV_HAT) = idq_w(sat_c(ist, SR(FV_HAT) - idq_mulr(a, C(RFV2), IDQ_ESH_RFV2), IDQ_E_FV_LO, IDQ_E_FV_HI));
        pm = sat_c(ist, pm - idq_mulr(a, C(RPM2), IDQ_ESH_RPM2), IDQ_E_PM_LO, IDQ_E_PM_HI);
        S(PM_HAT) = idq_w(pm);
        buf_set(qs, l2, idq_sat((int64_t)qs[IDQ_ES_BUF_0 + l2] - idq_mulr(a, qc[IDQ_EC_TP_0], IDQ_E_SH_TP),
                                -(int64_t)IDQ_E_E_LIM, IDQ_E_E_LIM));
        buf_set(qs, l1, idq_sat((int64_t)qs[IDQ_ES_BUF_0 + l1] - idq_mulr(a, qc[IDQ_EC_TP_0 + 1], IDQ_E_SH_TP),
                                -(int64_t)IDQ_E_E_LIM, IDQ_E_E_LIM));
        S(RJ1) = 0;
        S(RJ2) = 0;
        S(RJ3) = 0;
        inc(ist, IDQ_EI_N_JUMP);
        /* the balance had the bias in it: again; also in a key-on's warm-up, the step maybe one of its last frames */
        if ((I(GCAL) > 0) || ((I(WARM) > 0) && (I(N_RESTART) == 0))) {
            I(GCAL) = qc[IDQ_EC_N_GCAL];
            I(WARM) = qc[IDQ_EC_N_WARM];
            clear_balance(qs);
        }
    }
    e = idq_sat((p - SR(FP_HAT)) - pm, -(int64_t)IDQ_E_E_LIM, IDQ_E_E_LIM);
    S(E) = idq_w(e);

    /* ---- step GLR over the window (oldest frame at idx) ---- */
    buf_set(qs, idx, e);
    idx = ((idx + 1) < IDQ_E_N_WIN) ? (idx + 1) : 0;
    I(IDX) = idx;
    o = IDQ_ES_BUF_0 + idx;
    for (j = 0; j < IDQ_E_N_WIN; j++) {
        acc += (int64_t)qc[IDQ_EC_W_0 + j] * (int64_t)qs[o + j];
    }
    ap = sat_c(ist, idq_rshr(acc, IDQ_E_SH_W), IDQ_E_AP_LO, IDQ_E_AP_HI);
    S(A_P) = idq_w(ap);
    aap = iabs64(ap);
    if (aap > C(GLR_THR)) {
        int64_t s_pre = 0;
        int64_t s_post = 0;
        int64_t s_slope = 0;
        int64_t s_tp = 0;
        int64_t s2 = 0;
        int64_t s1;
        int64_t c;
        int64_t rss;
        int64_t apc;
        int64_t aapc;
        int64_t dm;
        int64_t tol;
        int64_t drift;
        int64_t tol_s;
        for (j = 0; j < IDQ_E_N_WIN; j++) {
            const int64_t b = idq_rshr(qs[o + j], IDQ_E_C_SHIFT);
            s2 += b * b;
            if (j < IDQ_E_N_PRE) {
                s_pre += b;
            } else {
                s_post += b;
                s_slope += (int64_t)((2 * (j - IDQ_E_N_PRE)) - (IDQ_E_N_POST - 1)) * b;
                s_tp += (int64_t)qc[IDQ_EC_TP_0 + (j - IDQ_E_N_PRE)] * b;
            }
        }
        s1 = s_pre + s_post;
        c = idq_rshr(s_tp, IDQ_E_SH_TP) - idq_mulr(s1, C(M_STP), IDQ_ESH_M_STP);
        rss = (s2 - (s1 * idq_mulr(s1, C(INV_L), IDQ_ESH_INV_L))) - (c * idq_mulr(c, C(INV_Q_TP), IDQ_ESH_INV_Q_TP));
        apc = idq_rshr(ap, IDQ_E_C_SHIFT);
        aapc = iabs64(apc);
        dm = idq_mulr(idq_mulr(s_post, C(INV_POST), IDQ_ESH_INV_POST) - idq_mulr(s_pre, C(INV_PRE), IDQ_ESH_INV_PRE),
                      C(INV_TPM), IDQ_ESH_INV_TPM) - apc;
        tol = idq_mulr(aapc, C(GLR_DMEAN), IDQ_ESH_GLR_DMEAN);
        drift = idq_mulr(s_slope, C(SLOPE_W2), IDQ_ESH_SLOPE_W2) - idq_mulr(apc, C(TPL_DROP), IDQ_ESH_TPL_DROP);
        tol_s = idq_mulr(aapc, C(GLR_SLOPE), IDQ_ESH_GLR_SLOPE);
        consistent = ((rss < C(GLR_FIT)) && (-tol < dm) && (dm < tol) && (-tol_s < drift) && (drift < tol_s)) ? 1 : 0;
    }
    if (I(GHOLD) > 0) {
        I(GHOLD) -= 1;
    } else if ((aap > C(GLR_THR)) && (consistent != 0)) {
        int32_t i;
        S(FP_HAT) = idq_w(idq_sat(SR(FP_HAT) + ap, -C(FP_MAX), C(FP_MAX)));
        S(FV_HAT) = idq_w(sat_c(ist, SR(FV_HAT) - idq_mulr(ap, C(RFVW), IDQ_ESH_RFVW), IDQ_E_FV_LO, IDQ_E_FV_HI));
        S(PM_HAT) = idq_w(sat_c(ist, SR(PM_HAT) - idq_mulr(ap, C(RPMW), IDQ_ESH_RPMW), IDQ_E_PM_LO, IDQ_E_PM_HI));
        for (i = 0; i < IDQ_E_N_POST; i++) {
            int32_t k = (idx + IDQ_E_N_PRE) + i;
            if (k >= IDQ_E_N_WIN) {
                k -= IDQ_E_N_WIN;
            }
            buf_set(qs, k, idq_sat((int64_t)qs[IDQ_ES_BUF_0 + k] - idq_mulr(ap, qc[IDQ_EC_TP_0 + i], IDQ_E_SH_TP),
                                   -(int64_t)IDQ_E_E_LIM, IDQ_E_E_LIM));
        }
        e = idq_sat((p - SR(FP_HAT)) - SR(PM_HAT), -(int64_t)IDQ_E_E_LIM, IDQ_E_E_LIM);
        S(E) = idq_w(e);
        inc(ist, IDQ_EI_N_GLR);
    }

    /* ---- the valve bias, the pressure model one frame ahead ---- */
    S(FV_HAT) = idq_w(idq_sat(SR(FV_HAT) + idq_mulr(e, C(L2TS), IDQ_ESH_L2TS), -C(FV_MAX), C(FV_MAX)));
    pc = p - SR(FP_HAT);
    S(PM_HAT) = idq_w(idq_sat(advance(qs, qc, n, u, pc), IDQ_E_PM_LO, IDQ_E_PM_HI));

    /* ---- torque estimate and the enable conditions ---- */
    w = ((n - SR(N_PREV)) - idq_mulr(SR(PC_PREV), C(TS_A21), IDQ_ESH_TS_A21)) -
        idq_mulr(SR(N_PREV), C(TS_A22), IDQ_ESH_TS_A22);
    t_raw = idq_sat(idq_mulr(w, C(INV_TS_E), IDQ_ESH_INV_TS_E), IDQ_E_T_LO, IDQ_E_T_HI);
    S(T_RAW) = idq_w(t_raw);
    S(N_PREV) = idq_w(n);
    S(PC_PREV) = idq_w(idq_sat(pc, IDQ_E_PCP_LO, IDQ_E_PCP_HI));
    S(T_E) = idq_w(sat_c(ist, SR(T_E) + idq_mulr(t_raw - SR(T_E), C(ALPHA_TE), IDQ_ESH_ALPHA_TE), IDQ_E_T_LO,
                         IDQ_E_T_HI));
    S(T_SLOW) = idq_w(sat_c(ist, SR(T_SLOW) + idq_mulr(SR(T_E) - SR(T_SLOW), C(ALPHA_TS), IDQ_ESH_ALPHA_TS),
                            IDQ_E_T_LO, IDQ_E_T_HI));
    dt = SR(T_E) - SR(T_SLOW);
    transient = ((dt > C(T_GATE)) || (dt < -C(T_GATE)) || (n > C(N_GATE)) || (n < -C(N_GATE))) ? 1 : 0;

    /* ---- warm-up: the key-on flow balance, then the observer settles ---- */
    if ((transient != 0) && (I(GCAL) == 0) && (I(N_TESTED) == 0) && (I(N_RESTART) == 0)) {
        I(GCAL) = qc[IDQ_EC_N_GCAL];
        I(WARM) = qc[IDQ_EC_N_WARM];
        clear_balance(qs);
    }
    if (I(WARM) > 0) {
        if (transient != 0) {
            I(SUSP) = qc[IDQ_EC_N_SUSP];
        }
        if (I(SUSP) > 0) {
            I(SUSP) -= 1;
            if (I(GCAL) > 0) {
                I(GCAL) = qc[IDQ_EC_N_GCAL];
                I(WARM) = qc[IDQ_EC_N_WARM];
                clear_balance(qs);
            }
        }
        I(WARM) -= 1;
        if (I(GCAL) > 0) {
            const int64_t k = C(N_GCAL) - (int64_t)I(GCAL);
            int64_t c = k + 1;
            if (C(N_GEND) < c) {
                c = C(N_GEND);
            }
            if (((int64_t)I(GCAL) - 1) < c) {
                c = (int64_t)I(GCAL) - 1;
            }
            if (k < C(N_GEND)) {
                S(S_P0) = idq_w(sat_c(ist, SR(S_P0) + idq_rshr(pc, IDQ_E_P4_SHIFT), IDQ_E_SP_LO, IDQ_E_SP_HI));
            }
            if ((int64_t)I(GCAL) <= C(N_GEND)) {
                S(S_P1) = idq_w(sat_c(ist, SR(S_P1) + idq_rshr(pc, IDQ_E_P4_SHIFT), IDQ_E_SP_LO, IDQ_E_SP_HI));
            }
            S(S_NUM) = idq_w(sat_c(ist, SR(S_NUM) + (c * factor_num(qc, pc, n)), IDQ_E_SUM_LO, IDQ_E_SUM_HI));
            S(S_DEN) = idq_w(sat_c(ist, SR(S_DEN) + (c * factor_den(qc, n, u)), IDQ_E_SUM_LO, IDQ_E_SUM_HI));
            if (I(RESTORED) != 0) {
                S(S_DENV) = idq_w(sat_c(ist, SR(S_DENV) + (c * factor_den(qc, n, u + SR(RFV))), IDQ_E_SUM_LO,
                                        IDQ_E_SUM_HI));
            }
            S(S_N) = idq_w(sat_c(ist, SR(S_N) + (c * idq_mulr(n + C(N0), C(B_SN), IDQ_ESH_B_SN)), IDQ_E_SN_LO,
                                 IDQ_E_SN_HI));
            I(GCAL) -= 1;
            if ((I(GCAL) == 0) && (S(S_DEN) > 0)) {
                S(S_NUM) = idq_w(sat_c(ist, SR(S_NUM) + idq_mulr(SR(S_P1) - SR(S_P0), C(B_RATE), IDQ_ESH_B_RATE),
                                       IDQ_E_SUM_LO, IDQ_E_SUM_HI));
                if (I(RESTORED) == 1) {
                    keyon_check(qs, ist, qc);
                }
                if ((I(RESTORED) == 2) && (S(RFV) != 0) && (S(S_DENV) > 0)) {
                    S(GDEV) = idq_w(ratio(ist, SR(S_NUM), SR(S_DENV)));
                    S(FV_HAT) = S(RFV);
                } else {
                    S(GDEV) = idq_w(ratio(ist, SR(S_NUM), SR(S_DEN)));
                    S(FV_HAT) = 0;
                }
                pc = idq_sat(p - SR(FP_HAT), IDQ_E_PM_LO, IDQ_E_PM_HI);
                rebase(qs, pc - SR(PM_HAT));
                S(PM_HAT) = idq_w(pc);
                S(E_RAW) = S(FP_HAT);
                I(GHOLD) = IDQ_E_N_WIN;
            }
        }
        return bits(qs, qc) | IDQ_E_D_HOLD;
    }
    if (I(HOLD) > 0) {
        I(HOLD) -= 1;
        return bits(qs, qc) | IDQ_E_D_HOLD;
    }
    if (I(RESTORED) == 3) {
        return IDQ_E_D_HOLD;
    }

    /* ---- decisions on the estimates ---- */
    {
        const int64_t fv = SR(FV_HAT);
        int64_t fp;
        int32_t a;
        int32_t b;
        if (transient != 0) {
            I(SUSP) = qc[IDQ_EC_N_SUSP];
        }
        if (I(SUSP) > 0) {
            I(SUSP) -= 1;
            inc(ist, IDQ_EI_N_SUSP);
            d |= IDQ_E_D_SUSP | (bits(qs, qc) & (IDQ_E_D_VALVE | IDQ_E_D_VALVE_LOW));
        } else {
            inc(ist, IDQ_EI_N_TESTED);
            if (I(N_TESTED) >= qc[IDQ_EC_N_LEARN]) {
                I(LVALID) = 1;
            }
            if (cusum(qs, IDQ_ES_CV, C(CV_GAIN), IDQ_ESH_CV_GAIN, C(CV_MID), C(CV_H), C(CV_SMAX), fv) != 0) {
                d |= IDQ_E_D_VALVE;
                if (I(FIRST_V) < 0) {
                    capture(qs, ist);
                    I(FIRST_V) = tick;
                }
            }
            if (cusum(qs, IDQ_ES_CVL, C(CVL_GAIN), IDQ_ESH_CVL_GAIN, C(CVL_MID), C(CVL_H), C(CVL_SMAX), fv) != 0) {
                d |= IDQ_E_D_VALVE_LOW;
                if (I(FIRST_VL) < 0) {
                    capture(qs, ist);
                    I(FIRST_VL) = tick;
                }
            }
            if ((S(CV) <= 0) && (S(CVL) <= 0)) {
                const int64_t dg = idq_mulr(fv, C(ALPHA_G), IDQ_ESH_ALPHA_G);
                S(FV_HAT) = idq_w(fv - dg);
                S(GDEV) = idq_w(idq_sat(SR(GDEV) + idq_mulr(dg, C(KGV), IDQ_ESH_KGV), -(int64_t)IDQ_E_G_LIM,
                                        IDQ_E_G_LIM));
            }
        }
        fp = SR(FP_HAT);
        a = cusum(qs, IDQ_ES_CP, C(CP_GAIN), IDQ_ESH_CP_GAIN, C(CP_MID), C(CP_H), C(CP_SMAX), fp);
        b = cusum(qs, IDQ_ES_CPL, C(CPL_GAIN), IDQ_ESH_CPL_GAIN, C(CPL_MID), C(CPL_H), C(CPL_SMAX), fp);
        if ((a != 0) || (b != 0)) {
            d |= IDQ_E_D_PRESS;
            if (I(FIRST_P) < 0) {
                I(FIRST_P) = tick;
            }
        }
    }
    return d;
}

void idq_est_learned(const int32_t *qs, const int32_t *ist, const int32_t *qc, int32_t *out)
{
    const int32_t va = ((ist[IDQ_EI_FIRST_V] >= 0) || (ist[IDQ_EI_FIRST_VL] >= 0)) ? 1 : 0;
    int32_t v;
    if (ist[IDQ_EI_RESTORED] == 3) {
        out[IDQ_E_L_G] = S(RG);
        out[IDQ_E_L_FV] = S(RFV);
        out[IDQ_E_L_FP] = S(RFP);
        out[IDQ_E_L_VALID] = 1;
        return;
    }
    out[IDQ_E_L_G] = (va != 0) ? S(LG) : S(GDEV);
    if (va != 0) {
        out[IDQ_E_L_FV] = idq_w(idq_sat(SR(FV_HAT) + idq_mulr(SR(GDEV) - SR(LG), C(INV_KGV), IDQ_ESH_INV_KGV),
                                        -C(FV_MAX), C(FV_MAX)));
    } else {
        out[IDQ_E_L_FV] = 0;
    }
    out[IDQ_E_L_FP] = (ist[IDQ_EI_FIRST_P] >= 0) ? S(FP_HAT) : 0;
    v = (va != 0) ? ist[IDQ_EI_LGV] : ist[IDQ_EI_LVALID];
    out[IDQ_E_L_VALID] = (v != 0) ? 1 : 0;
}

void idq_est_reset_learned(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *vals)
{
    const int64_t g = vals[IDQ_E_L_G];
    const int64_t fv = vals[IDQ_E_L_FV];
    const int64_t fp = vals[IDQ_E_L_FP];
    const int32_t ok = vals[IDQ_E_L_VALID];
    idq_est_reset(qs, ist);
    if (ok != 0) {
        S(RG) = idq_w(idq_sat(g, -(int64_t)IDQ_E_G_LIM, IDQ_E_G_LIM));
        S(RFV) = idq_w(idq_sat(fv, -C(FV_MAX), C(FV_MAX)));
        S(FP_HAT) = idq_w(idq_sat(fp, -C(FP_MAX), C(FP_MAX)));
        I(RESTORED) = 1;
        I(LVALID) = 1;
    }
}
