/* Fixed-point data-driven detector: the C build of firmware_py/core/fixed/lda_q.py, function by function. */
#include "lda_q.h"

#include "qfixed.h"

#define F(x) qf[IDQ_LS_##x]
#define FR(x) ((int64_t)qf[IDQ_LS_##x])
#define C(x) ((int64_t)qc[IDQ_LC_##x])
#define I(x) si[IDQ_LI_##x]

static int32_t frame(int32_t *qf, int32_t *si, const int32_t *qc, int64_t pm, int64_t tm, int64_t nm, int32_t tick);

void idq_ic_reset(int32_t *ist)
{
    int32_t i;
    for (i = 0; i < IDQ_IC_N; i++) {
        ist[i] = 0;
    }
    ist[IDQ_IC_LAST_TICK] = -1;
    ist[IDQ_IC_GAP] = 1;
}

void idq_lda_init(int32_t *qf, int32_t *si, const int32_t *qc)
{
    int32_t i;
    for (i = 0; i < IDQ_LS_N; i++) {
        qf[i] = 0;
    }
    for (i = 0; i < IDQ_LI_N; i++) {
        si[i] = 0;
    }
    I(LAST_TICK) = -1;
    I(ALARM_V) = -1;
    I(ALARM_P) = -1;
    I(DETECT) = -1;
    I(HALFN) = qc[IDQ_LC_HALF];
    if ((C(ALPHA) > 0) && (C(N_INIT) > 0)) {
        I(MODE) = IDQ_L_MODE_INIT;
    } else {
        I(MODE) = IDQ_L_MODE_HEALTHY;
        F(R1) = qc[IDQ_LC_RH1];
        F(R2) = qc[IDQ_LC_RH2];
    }
}

/* a frame mean: the sum of at most 2 HALF_MAX raw distances (within +/-2^21 each half, by the input ranges) times
 * 1 / k (inv <= 2^30): 32 x 32 -> 64 products; the mean (within the largest raw distance 2^12, plus off) is int32 */
static int64_t mean(int64_t s, int64_t inv, int64_t off)
{
    return idq_rshr((int64_t)idq_w(s) * (int64_t)idq_w(inv), IDQ_LDA_MEAN_SHIFT) + off;
}

static int64_t zproj(int64_t w1, int32_t sh1, int64_t w2, int32_t sh2, int64_t mp, int64_t mt)
{
    return idq_sat(idq_mulr32(idq_w(mp), idq_w(w1), sh1) + idq_mulr32(idq_w(mt), idq_w(w2), sh2), IDQ_LZ_LO,
                   IDQ_LZ_HI);
}

static int64_t nllr(int64_t e, int64_t apb, int64_t inv, int64_t clip)
{
    return idq_sat(idq_mulr((e + e) - apb, inv, IDQ_LSH_INV_DV1), -clip, clip);
}

static int64_t sat01(int64_t x, int64_t smax)
{
    return idq_sat(x, 0, smax);
}

static void track(int32_t *qf, const int32_t *qc, int64_t z1, int64_t z2)
{
    const int64_t a = C(ALPHA);
    if (a > 0) {
        const int64_t c = C(RCLIP);
        const int64_t d1 = idq_sat(z1 - FR(R1), -c, c);
        const int64_t d2 = idq_sat(z2 - FR(R2), -c, c);
        /* |z - r| < 2^31 by the declared ranges of z and r (+/-500 and +/-1500 z): 32 x 32 -> 64 products */
        F(R1) = idq_w(idq_sat(FR(R1) + idq_mulr32(idq_w(d1), idq_w(a), IDQ_LSH_ALPHA), IDQ_LR_LO, IDQ_LR_HI));
        F(R2) = idq_w(idq_sat(FR(R2) + idq_mulr32(idq_w(d2), idq_w(a), IDQ_LSH_ALPHA), IDQ_LR_LO, IDQ_LR_HI));
    }
}

static void init_reference(int32_t *qf, int32_t *si, const int32_t *qc, int64_t pm, int64_t tm)
{
    int32_t n = I(N_INIT) + 1;
    int64_t inv;
    int64_t z1;
    int64_t z2;
    I(N_INIT) = n;
    inv = (int64_t)qc[IDQ_LC_INV_N_0 + n];
    z1 = zproj(C(W11), IDQ_LSH_W11, C(W12), IDQ_LSH_W12, pm, tm);
    z2 = zproj(C(W21), IDQ_LSH_W21, C(W22), IDQ_LSH_W22, pm, tm);
    F(R1) = idq_w(idq_sat(FR(R1) + idq_mulr(z1 - FR(R1), inv, 30), IDQ_LR_LO, IDQ_LR_HI));
    F(R2) = idq_w(idq_sat(FR(R2) + idq_mulr(z2 - FR(R2), inv, 30), IDQ_LR_LO, IDQ_LR_HI));
    if (n >= qc[IDQ_LC_N_INIT]) {
        I(MODE) = IDQ_L_MODE_HEALTHY;
    }
}

static int32_t close_half(int32_t *qf, int32_t *si, const int32_t *qc, int32_t tick)
{
    int32_t st = 0;
    int32_t n_prev = I(N_PREV);
    int32_t n_cur = I(N_CUR);
    int32_t mh = qc[IDQ_LC_MIN_HALF];
    int64_t inv;
    if ((n_prev > 0) || (n_cur > 0)) {
        if ((n_prev >= mh) && (n_cur >= mh)) {
            int64_t pm;
            int64_t tm;
            int64_t nm;
            inv = (int64_t)qc[IDQ_LC_INV_N_0 + n_prev + n_cur];
            pm = mean(FR(SP_PREV) + FR(SP_CUR), inv, C(OFF_P));
            tm = mean(FR(ST_PREV) + FR(ST_CUR), inv, C(OFF_T));
            nm = idq_sat(mean(FR(SN_PREV) + FR(SN_CUR), inv, C(OFF_N)), IDQ_LNM_LO, IDQ_LNM_HI);
            st |= IDQ_L_ST_FRAME | frame(qf, si, qc, pm, tm, nm, tick);
        } else if (n_prev > 0) {
            I(N_SHORT) = idq_sat_add(I(N_SHORT), 1);
            st |= IDQ_L_ST_SHORT;
        } else {
            /* an empty previous half: nothing to emit */
        }
    }
    if ((I(MODE) == IDQ_L_MODE_INIT) && (n_cur >= mh)) {
        inv = (int64_t)qc[IDQ_LC_INV_N_0 + n_cur];
        init_reference(qf, si, qc, mean(FR(SP_CUR), inv, C(OFF_P)), mean(FR(ST_CUR), inv, C(OFF_T)));
    }
    F(SP_PREV) = F(SP_CUR);
    F(ST_PREV) = F(ST_CUR);
    F(SN_PREV) = F(SN_CUR);
    I(N_PREV) = n_cur;
    F(SP_CUR) = 0;
    F(ST_CUR) = 0;
    F(SN_CUR) = 0;
    I(N_CUR) = 0;
    /* half_end is declared uint32 (it can pass 2^31 - 1 by a half-frame): the sum in uint32 */
    {
        const uint32_t he = (uint32_t)I(HALF_END) + (uint32_t)I(HALFN);
        I(HALF_END) = (int32_t)he;
    }
    return st;
}

int32_t idq_lda_input_check(int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th, int32_t tick)
{
    int32_t st = IDQ_ICS_OK;
    if (!((C(Y1_MIN) <= y1) && (y1 <= C(Y1_MAX)) && (C(Y2_MIN) <= y2) && (y2 <= C(Y2_MAX)) && (C(TH_MIN) <= th) &&
          (th <= C(TH_MAX)))) {
        ist[IDQ_IC_N_RANGE] = idq_sat_add(ist[IDQ_IC_N_RANGE], 1);
        st = IDQ_ICS_REJ_RANGE;
    } else {
        const int32_t last = ist[IDQ_IC_LAST_TICK];
        if ((tick < 0) || (tick <= last)) {
            ist[IDQ_IC_N_TICK] = idq_sat_add(ist[IDQ_IC_N_TICK], 1);
            st = IDQ_ICS_REJ_TICK;
        } else {
            const int32_t gap = (last < 0) ? IDQ_TRUE : (tick - last);
            ist[IDQ_IC_LAST_TICK] = tick;
            ist[IDQ_IC_GAP] = gap;
            ist[IDQ_IC_N_OK] = idq_sat_add(ist[IDQ_IC_N_OK], 1);
            if (gap > 1) {
                ist[IDQ_IC_N_SKIPPED] = idq_sat_add(ist[IDQ_IC_N_SKIPPED], (int64_t)gap - 1);
                ist[IDQ_IC_N_GAPS] = idq_sat_add(ist[IDQ_IC_N_GAPS], 1);
                st = IDQ_ICS_GAP;
            }
        }
    }
    return st;
}

static int64_t half_end_after(int32_t tick, int32_t halfn)
{
    return (((int64_t)tick / (int64_t)halfn) + 1) * (int64_t)halfn; /* tick >= 0, halfn > 0 */
}

int32_t idq_lda_step_checked(int32_t *qf, int32_t *si, const int32_t *qc, int32_t y1, int32_t y2, int32_t th,
                             int32_t tick, int32_t status)
{
    int32_t st = 0;
    if (status > IDQ_ICS_GAP) {
        I(N_REJECT) = idq_sat_add(I(N_REJECT), 1);
        return IDQ_L_ST_REJECT;
    }
    if (I(STARTED) == 1) {
        if (((int64_t)tick - (int64_t)I(LAST_TICK)) > 1) {
            I(N_MISSED) = idq_sat_add(I(N_MISSED), ((int64_t)tick - (int64_t)I(LAST_TICK)) - 1);
            st |= IDQ_L_ST_GAP;
        }
    } else {
        I(STARTED) = 1;
        I(HALF_END) = (int32_t)(uint32_t)half_end_after(tick, I(HALFN));
    }
    I(LAST_TICK) = tick;
    while ((int64_t)tick >= (int64_t)(uint32_t)I(HALF_END)) {
        st |= close_half(qf, si, qc, tick);
        if ((int64_t)tick >= (int64_t)(uint32_t)I(HALF_END)) {
            I(N_PREV) = 0;
            I(HALF_END) = (int32_t)(uint32_t)half_end_after(tick, I(HALFN));
        }
    }
    F(SP_CUR) = idq_w(FR(SP_CUR) + ((int64_t)y1 - C(X0P_RAW)));
    F(ST_CUR) = idq_w(FR(ST_CUR) + ((int64_t)th - C(X0T_RAW)));
    F(SN_CUR) = idq_w(FR(SN_CUR) + ((int64_t)y2 - C(NSET_RAW)));
    I(N_CUR) += 1;
    if ((int64_t)tick == ((int64_t)(uint32_t)I(HALF_END) - 1)) {
        st |= close_half(qf, si, qc, tick);
    }
    return st;
}

int32_t idq_lda_step(int32_t *qf, int32_t *si, const int32_t *qc, int32_t *ist, int32_t y1, int32_t y2,
                     int32_t th, int32_t tick)
{
    return idq_lda_step_checked(qf, si, qc, y1, y2, th, tick, idq_lda_input_check(ist, qc, y1, y2, th, tick));
}

static int32_t frame(int32_t *qf, int32_t *si, const int32_t *qc, int64_t pm, int64_t tm, int64_t nm, int32_t tick)
{
    int32_t st = 0;
    int32_t mode;
    int64_t z1;
    int64_t z2;
    int64_t clip;
    int64_t smax;
    int64_t e1;
    int64_t s1;
    I(N_FRAMES) = idq_sat_add(I(N_FRAMES), 1);
    z1 = zproj(C(W11), IDQ_LSH_W11, C(W12), IDQ_LSH_W12, pm, tm);
    z2 = zproj(C(W21), IDQ_LSH_W21, C(W22), IDQ_LSH_W22, pm, tm);
    F(Z1) = idq_w(z1);
    F(Z2) = idq_w(z2);
    F(NM) = idq_w(nm);
    mode = I(MODE);
    if ((mode == IDQ_L_MODE_INIT) || (mode == IDQ_L_MODE_DONE)) {
        return st;
    }
    if (C(N_GATE) > 0) {
        if ((nm < -C(N_GATE)) || (nm > C(N_GATE_HI))) {
            I(N_GATED) = idq_sat_add(I(N_GATED), 1);
            I(HOLD) = qc[IDQ_LC_HOLD];
            return st;
        }
        if (I(HOLD) > 0) {
            I(HOLD) -= 1;
            I(N_GATED) = idq_sat_add(I(N_GATED), 1);
            return st;
        }
    }
    clip = C(LCLIP);
    smax = C(S_MAX);
    e1 = z1 - FR(R1);
    if (mode == IDQ_L_MODE_OTHER) {
        int64_t l1;
        int64_t h;
        if (I(FIRST) == IDQ_L_FAULT_VALVE) {
            l1 = nllr(e1, C(DBV), C(INV_DBV), clip);
            h = C(HP);
        } else {
            l1 = nllr(e1, C(DBP), C(INV_DBP), clip);
            h = C(HV);
        }
        s1 = sat01(FR(S1) + l1, smax);
        F(S1) = idq_w(s1);
        if (s1 >= h) {
            if (I(FIRST) == IDQ_L_FAULT_VALVE) {
                I(ALARM_P) = tick;
                st |= IDQ_L_ST_ALARM_P;
            } else {
                I(ALARM_V) = tick;
                st |= IDQ_L_ST_ALARM_V;
            }
            I(MODE) = IDQ_L_MODE_DONE;
        } else if (s1 == 0) {
            track(qf, qc, z1, z2);
        } else {
            /* evidence building */
        }
        return st;
    }
    s1 = sat01(FR(S1) + nllr(e1, C(DV1), C(INV_DV1), clip), smax);
    F(S1) = idq_w(s1);
    if (s1 > 0) {
        const int64_t l2 = nllr(e1, C(APB_VP), C(INV_VP), clip);
        F(SV) = idq_w(sat01(FR(SV) - l2, smax));
        F(SP) = idq_w(sat01(FR(SP) + l2, smax));
    } else {
        F(SV) = 0;
        F(SP) = 0;
        track(qf, qc, z1, z2);
        I(MODE) = IDQ_L_MODE_HEALTHY;
        return st;
    }
    if ((mode == IDQ_L_MODE_HEALTHY) && ((s1 >= C(HV)) || (s1 >= C(HP)))) {
        I(MODE) = IDQ_L_MODE_ISOLATE;
        I(DETECT) = tick;
    }
    if (I(MODE) == IDQ_L_MODE_ISOLATE) {
        const int64_t sv = FR(SV);
        const int64_t sp = FR(SP);
        int32_t first = 0;
        if ((s1 >= C(HV)) && (sv >= C(H2)) && (sv >= sp)) {
            first = IDQ_L_FAULT_VALVE;
            I(ALARM_V) = tick;
            st |= IDQ_L_ST_ALARM_V;
            F(R1) = idq_w(idq_sat(FR(R1) + C(DV1), IDQ_LR_LO, IDQ_LR_HI));
            F(R2) = idq_w(idq_sat(FR(R2) + C(DV2), IDQ_LR_LO, IDQ_LR_HI));
        } else if ((s1 >= C(HP)) && (sp >= C(H2)) && (sp > sv)) {
            first = IDQ_L_FAULT_PRESS;
            I(ALARM_P) = tick;
            st |= IDQ_L_ST_ALARM_P;
            F(R1) = idq_w(idq_sat(FR(R1) + C(DP1), IDQ_LR_LO, IDQ_LR_HI));
            F(R2) = idq_w(idq_sat(FR(R2) + C(DP2), IDQ_LR_LO, IDQ_LR_HI));
        } else {
            /* not yet isolated */
        }
        if (first != 0) {
            I(FIRST) = first;
            I(MODE) = IDQ_L_MODE_OTHER;
            F(S1) = 0;
            F(SV) = 0;
            F(SP) = 0;
        }
    }
    return st;
}

void idq_lda_learned(const int32_t *qf, const int32_t *si, const int32_t *qc, int32_t *out)
{
    int64_t r1 = FR(R1);
    int64_t r2 = FR(R2);
    if (I(FIRST) == IDQ_L_FAULT_VALVE) {
        r1 -= C(DV1);
        r2 -= C(DV2);
    } else if (I(FIRST) == IDQ_L_FAULT_PRESS) {
        r1 -= C(DP1);
        r2 -= C(DP2);
    } else {
        /* no fault named */
    }
    out[IDQ_L_L_R1] = idq_w(r1);
    out[IDQ_L_L_R2] = idq_w(r2);
    out[IDQ_L_L_VALID] = ((C(ALPHA) > 0) && (I(MODE) != IDQ_L_MODE_INIT) && (I(N_FRAMES) >= qc[IDQ_LC_N_LEARN])) ? IDQ_TRUE : IDQ_FALSE;
}

void idq_lda_reset_learned(int32_t *qf, int32_t *si, const int32_t *qc, const int32_t *vals)
{
    int32_t r1 = vals[IDQ_L_L_R1];
    int32_t r2 = vals[IDQ_L_L_R2];
    int32_t valid = vals[IDQ_L_L_VALID];
    idq_lda_init(qf, si, qc);
    if ((valid != 0) && (C(ALPHA) > 0) && (IDQ_LZ_LO <= r1) && (r1 <= IDQ_LZ_HI) && (IDQ_LZ_LO <= r2) &&
        (r2 <= IDQ_LZ_HI)) {
        F(R1) = r1;
        F(R2) = r2;
        I(MODE) = IDQ_L_MODE_HEALTHY;
    }
}
