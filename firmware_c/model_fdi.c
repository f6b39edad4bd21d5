/* Model-based FDI core (see model_fdi.h; the reasoning of every step: docs/model-based.md). */
#include "model_fdi.h"

#include <stdbool.h>
#include <string.h>

#include "csem.h"
#include "cusum.h"
#include "input_check.h"
#include "manifold.h"
#include "smo.h"
#include "uio.h"

#define L_BASE 0
#define L_RPOFF 1
#define L_BHAT 2
#define L_VALID 3
#define L_GDEV 4

static int32_t alarm_bits(const idm_mfdi_state_t *st, const idm_mfdi_cal_t *cal)
{
    int32_t d = 0;
    if (idm_cusum_alarm(&st->cv, &cal->cv)) {
        d |= IDM_MFDI_D_VALVE;
    }
    if (idm_cusum_alarm(&st->cvl, &cal->cvl)) {
        d |= IDM_MFDI_D_VALVE_LOW;
    }
    if (idm_cusum_alarm(&st->cp, &cal->cp) || idm_cusum_alarm(&st->cpl, &cal->cpl)) {
        d |= IDM_MFDI_D_PRESS;
    }
    return d;
}

static void count_sat(idm_mfdi_istate_t *ist)
{
    ist->n_sat = idm_sat_add(ist->n_sat, 1);
}

/* x saturated to [-xmax, xmax], counted (float operands) */
static float sat_count_f(idm_mfdi_istate_t *ist, float x, float xmax)
{
    float r = x;
    if (x > xmax) {
        count_sat(ist);
        r = xmax;
    } else if (x < -xmax) {
        count_sat(ist);
        r = -xmax;
    } else {
        /* inside */
    }
    return r;
}

/* num / den - 1 saturated to [-gmax, gmax] (den > 0), compared before the division (once per cold start) */
static float factor_ratio(idm_mfdi_istate_t *ist, float num, float den, float gmax)
{
    float r;
    if (num >= ((1.0f + gmax) * den)) {
        count_sat(ist);
        r = (gmax + num) - num; /* the reference's gmax + num - num */
    } else if (num <= ((1.0f - gmax) * den)) {
        count_sat(ist);
        r = ((-gmax) + num) - num;
    } else {
        r = (num / den) - 1.0f;
    }
    return r;
}

static bool observers_saturated(const idm_mfdi_state_t *st, const idm_mfdi_cal_t *cal)
{
    float rmax = cal->smo.rn_max;
    float lo = cal->smo.mf.p_min;
    float hi = cal->smo.mf.p_max;
    float rn = st->smo.r_n;
    float pm = st->smo.pm;
    float pu = st->uio.z;
    return (IDM_FABSF(rn) >= rmax) || (pm >= hi) || (pm <= lo) || (pu >= hi) || (pu <= lo);
}

static bool keyon_check(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal, float dev)
{
    bool corrected = false;
    if (dev < -cal->keyon_gate) {
        st->b_hat = sat_count_f(ist, st->b_hat + dev, cal->bhat_max);
        if (ist->restored == 1) {
            st->g_dev = st->g_rest;
        }
        ist->n_accom = idm_sat_add(ist->n_accom, 1);
        ist->n_keyon = idm_sat_add(ist->n_keyon, 1);
        corrected = true;
    }
    return corrected;
}

static int32_t init_observers(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                              const idm_mfdi_cali_t *cali, float y2,
                              float p, float n)
{
    float pc = p - st->b_hat;
    float pm;
    idm_uio_init(&st->uio, &cal->uio, pc, n);
    idm_smo_init(&st->smo, &cal->smo, pc, n);
    st->uio.g = st->g_dev;
    st->smo.g = st->g_dev;
    ist->warm = cali->n_warm;
    ist->hold = 0;
    ist->susp = 0;
    st->rj_prev = 0.0f;
    st->t_e = (((-cal->uio.a21) * pc) - (cal->uio.a22 * n)) * cal->uio.inv_e;
    st->t_slow = st->t_e;
    pm = st->smo.pm;
    st->r_p = p - pm;
    st->pm_hat = pm + cal->p0;
    st->n_hat = y2;
    return alarm_bits(st, cal) | IDM_MFDI_D_HOLD;
}

static int32_t start(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                     const idm_mfdi_cali_t *cali, float y2, float th,
                     float p, float n)
{
    if (ist->started != 0) {
        ist->n_restart = idm_sat_add(ist->n_restart, 1);
    } else if (ist->restored != 2) {
        if (ist->restored == 0) {
            float g = idm_mf_flow_factor(&cal->smo.mf, p - st->b_hat, n, th - cal->th0);
            st->g_dev = sat_count_f(ist, g, cal->gdev_max);
        }
        if (cal->smo.mf.nl != 0.0f) {
            ist->gcal = cali->n_warm / 2;
            st->s_port = 0.0f;
            st->s_thr = 0.0f;
        }
    } else {
        /* only a b_hat was restored: no cold-start factor */
    }
    ist->started = 1;
    return init_observers(st, ist, cal, cali, y2, p, n);
}

void idm_mfdi_reset(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist)
{
    (void)memset(st, 0, sizeof(*st));
    (void)memset(ist, 0, sizeof(*ist));
    idm_ic_reset(&ist->ic);
    ist->first_v = -1;
    ist->first_p = -1;
    ist->first_vl = -1;
}

void idm_mfdi_learned(const idm_mfdi_state_t *st, const idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                      const idm_mfdi_cali_t *cali, float out[IDM_MFDI_NL])
{
    (void)cal; /* the float calibration: not needed here (the API takes both, as every entry) */
    if ((ist->first_v >= 0) || (ist->first_vl >= 0)) {
        out[L_BASE] = st->l_base;
        out[L_RPOFF] = st->l_rp_off;
        out[L_GDEV] = st->l_g_dev;
        out[L_VALID] = (ist->l_valid != 0) ? 1.0f : 0.0f;
    } else {
        out[L_BASE] = st->base;
        out[L_RPOFF] = st->rp_off;
        out[L_GDEV] = st->g_dev;
        out[L_VALID] = (ist->learn >= cali->n_learn) ? 1.0f : 0.0f;
    }
    out[L_BHAT] = st->b_hat;
}

/* -m <= x <= m, as |x| <= m (the same for every x and m, see IDM_FABSF; false for NaN) */
static bool within(float x, float m)
{
    return IDM_FABSF(x) <= m;
}

void idm_mfdi_reset_learned(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                            const idm_mfdi_cali_t *cali, const float vals[IDM_MFDI_NL])
{
    float base = vals[L_BASE];
    float rpoff = vals[L_RPOFF];
    float bhat = vals[L_BHAT];
    float gdev = vals[L_GDEV];
    bool valid = vals[L_VALID] > 0.5f;
    float bm = cal->bhat_max;
    float nm = cal->base_max;
    float gm = cal->gdev_max;
    idm_mfdi_reset(st, ist);
    if (within(bhat, bm)) {
        st->b_hat = bhat;
    }
    if (valid && within(base, nm) && within(rpoff, bm)) {
        st->base = base;
        st->rp_off = rpoff;
        if (within(gdev, gm)) {
            st->g_dev = gdev;
            st->g_rest = gdev;
        }
        ist->learn = cali->n_learn;
        ist->restored = 1;
    } else if (st->b_hat != 0.0f) {
        ist->restored = 2;
        st->l_rp_off = within(rpoff, bm) ? rpoff : 0.0f; /* NaN too */
        if (within(gdev, gm)) {
            st->g_dev = gdev;
        }
    } else {
        /* nothing restored */
    }
}

/* the warm-up frames (tests held): the cold-start flow factor, the baselines following r_N, the key-on check */
static int32_t warm_up(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                       const idm_mfdi_cali_t *cali, float y2, float p,
                       float n, float u, float rp, float rn, float bhat, bool transient)
{
    int32_t r = -1;
    if (transient) {
        ist->warm = cali->n_warm;
        if ((ist->restored != 2) && (ist->n_tested == 0) && (cal->smo.mf.nl != 0.0f)) {
            ist->gcal = cali->n_warm / 2;
            st->s_port = 0.0f;
            st->s_thr = 0.0f;
        }
    }
    ist->warm -= 1;
    if (ist->gcal > 0) {
        st->s_port = st->s_port + idm_mf_factor_num(&cal->smo.mf, p - bhat, n);
        st->s_thr = st->s_thr + idm_mf_factor_den(&cal->smo.mf, p - bhat, n, u);
        ist->gcal -= 1;
        if ((ist->gcal == 0) && (st->s_thr > 0.0f)) {
            float g = factor_ratio(ist, st->s_port, st->s_thr, cal->gdev_max);
            float d = g - st->g_rest;
            int32_t warm;
            float te;
            float ts;
            if ((ist->restored == 1) && ((d > cal->g_tol) || (d < -cal->g_tol))) {
                g = st->g_rest;
            }
            st->g_dev = g;
            warm = ist->warm;
            te = st->t_e;
            ts = st->t_slow;
            (void)init_observers(st, ist, cal, cali, y2, p, n);
            ist->warm = warm;
            st->t_e = te;
            st->t_slow = ts;
            r = alarm_bits(st, cal) | IDM_MFDI_D_HOLD;
        }
    }
    if (r < 0) {
        if (ist->restored != 1) {
            st->base = rn;
            st->rp_off = rp - bhat;
            if ((ist->restored == 2) && (ist->warm == 0)) {
                ist->restored = 0;
                if (keyon_check(st, ist, cal, (rp - bhat) - st->l_rp_off)) {
                    (void)init_observers(st, ist, cal, cali, y2, p, n);
                }
            }
        } else if ((ist->warm == 0) && keyon_check(st, ist, cal, (rp - bhat) - st->rp_off)) {
            (void)init_observers(st, ist, cal, cali, y2, p, n);
        } else {
            /* the restored baseline stays */
        }
        r = alarm_bits(st, cal) | IDM_MFDI_D_HOLD;
    }
    return r;
}

/* the valve tests (unless suspended), the baselines' adaptation and the pressure tests */
static int32_t tests(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                     const idm_mfdi_cali_t *cali, float rp, float rn,
                     float rv, float rj, float bhat, bool transient, int32_t tick)
{
    int32_t d = 0;
    float r;
    bool press_up;
    bool press_lo;
    if (transient) {
        ist->susp = cali->n_susp;
    }
    if (ist->susp > 0) {
        ist->susp -= 1;
        ist->n_susp = idm_sat_add(ist->n_susp, 1);
        d |= IDM_MFDI_D_SUSP | (alarm_bits(st, cal) & (IDM_MFDI_D_VALVE | IDM_MFDI_D_VALVE_LOW));
    } else {
        bool had = (ist->first_v >= 0) || (ist->first_vl >= 0);
        bool up;
        bool lo;
        ist->n_tested = idm_sat_add(ist->n_tested, 1);
        up = idm_cusum_step(&st->cv, &cal->cv, rv);
        lo = idm_cusum_step(&st->cvl, &cal->cvl, rv);
        if (up) {
            d |= IDM_MFDI_D_VALVE;
            if (ist->first_v < 0) {
                ist->first_v = tick;
            }
        }
        if (lo) {
            d |= IDM_MFDI_D_VALVE_LOW;
            if (ist->first_vl < 0) {
                ist->first_vl = tick;
            }
        }
        if ((up || lo) && (!had)) {
            st->l_base = st->base;
            st->l_rp_off = st->rp_off;
            st->l_g_dev = st->g_dev;
            ist->l_valid = 0;
            if (ist->learn >= cali->n_learn) {
                ist->l_valid = 1;
            }
        }
        if ((st->cv.s <= 0.0f) && (st->cvl.s <= 0.0f)) {
            float g;
            st->base = st->base + (cal->alpha_b * (rn - st->base));
            st->rp_off = st->rp_off + (cal->alpha_b * ((rp - bhat) - st->rp_off));
            ist->learn = idm_sat_add(ist->learn, 1);
            g = sat_count_f(ist, st->g_dev + (cal->alpha_g * (rp - bhat)), cal->gdev_max);
            st->g_dev = g;
            st->uio.g = g;
            st->smo.g = g;
        }
    }
    r = bhat + rj;
    press_up = idm_cusum_step(&st->cp, &cal->cp, r);
    press_lo = idm_cusum_step(&st->cpl, &cal->cpl, r);
    if (press_up || press_lo) {
        d |= IDM_MFDI_D_PRESS;
        if (ist->first_p < 0) {
            ist->first_p = tick;
        }
    }
    return d;
}

int32_t idm_mfdi_step(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                      const idm_mfdi_cali_t *cali, float y1, float y2,
                      float theta_cmd, int32_t tick)
{
    int32_t status;
    int32_t d;
    float p;
    float n;
    float u;
    st->in_y1 = y1;
    st->in_y2 = y2;
    st->in_th = theta_cmd;
    status = idm_ic_step(&ist->ic, &cal->ic, y1, y2, theta_cmd, tick);
    p = y1 - cal->p0;
    n = y2 - cal->n0;
    u = theta_cmd - cal->th0;
    if (status > IDM_IC_GAP) {
        d = alarm_bits(st, cal) | IDM_MFDI_D_REJECTED;
    } else if ((ist->started == 0) || (ist->ic.gap > cali->gap_reset)) {
        d = start(st, ist, cal, cali, y2, theta_cmd, p, n);
    } else if (status == IDM_IC_GAP) {
        ist->n_resync = idm_sat_add(ist->n_resync, 1);
        st->r_p = p - st->smo.pm;
        (void)idm_uio_resync(&st->uio, &cal->uio, p - st->b_hat, n, u);
        (void)idm_smo_resync(&st->smo, &cal->smo, n, u);
        ist->hold = cali->n_hold;
        d = alarm_bits(st, cal) | IDM_MFDI_D_HOLD;
    } else {
        float bhat = st->b_hat;
        float pm = st->smo.pm; /* the pressure estimate for this tick */
        float rp = p - pm;
        float rj = rp - st->r_p; /* one-frame innovation of the pressure residual */
        float dj = rj - st->rj_prev;
        float w;
        float t_raw;
        float rn;
        float rv;
        float dt;
        bool jump;
        bool transient;
        st->rj_prev = rj;
        jump = ((rj > cal->gate) && (dj > cal->gate2)) || ((rj < -cal->gate) && (dj < -cal->gate2));
        if (jump) {
            bhat = sat_count_f(ist, bhat + rj, cal->bhat_max);
            st->b_hat = bhat;
            ist->n_accom = idm_sat_add(ist->n_accom, 1);
            rj = rj - rj; /* the jump went into b_hat */
        }
        w = idm_uio_step(&st->uio, &cal->uio, p - bhat, n, u);
        t_raw = st->uio.t_raw;
        rn = idm_smo_step(&st->smo, &cal->smo, n, u, w);
        if (observers_saturated(st, cal)) {
            count_sat(ist);
        }
        rv = rn - st->base;
        st->r_p = rp;
        st->r_n = rn;
        st->r_j = rj;
        st->r_pb = bhat + rj;
        st->r_v = rv;
        st->pm_hat = pm + cal->p0;
        st->n_hat = st->smo.n_hat + cal->n0;
        st->t_hat = st->uio.t_f;
        st->t_e = st->t_e + (cal->alpha_te * (t_raw - st->t_e));
        st->t_slow = st->t_slow + (cal->alpha_ts * (st->t_e - st->t_slow));
        dt = st->t_e - st->t_slow;
        transient = (IDM_FABSF(dt) > cal->t_gate) || (IDM_FABSF(n) > cal->n_gate);
        if (ist->warm > 0) {
            d = warm_up(st, ist, cal, cali, y2, p, n, u, rp, rn, bhat, transient);
        } else if (ist->hold > 0) {
            ist->hold -= 1;
            d = alarm_bits(st, cal) | IDM_MFDI_D_HOLD;
        } else {
            d = tests(st, ist, cal, cali, rp, rn, rv, rj, bhat, transient, tick);
        }
    }
    return d;
}
