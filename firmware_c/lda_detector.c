/* Data-driven FDI core (see lda_detector.h; the method: docs/data-driven.md). */
#include "lda_detector.h"

#include <stdbool.h>
#include <string.h>

#include "csem.h"
#include "input_check.h"

#define MODE_INIT 0
#define MODE_HEALTHY 1
#define MODE_ISOLATE 2
#define MODE_OTHER 3
#define MODE_DONE 4
#define FAULT_VALVE 1
#define FAULT_PRESS 2
#define L_R1 0
#define L_R2 1
#define L_VALID 2

void idm_lda_init(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, const idm_lda_cali_t *cali)
{
    (void)memset(sf, 0, sizeof(*sf));
    (void)memset(si, 0, sizeof(*si));
    si->last_tick = -1;
    si->alarm_v = -1;
    si->alarm_p = -1;
    si->detect = -1;
    /* 0: a half outside 1 .. HALF_MAX, an unusable calibration: every sample rejected (counted) */
    si->halfn = ((cali->half >= 1) && (cali->half <= IDM_LDA_HALF_MAX)) ? cali->half : 0;
    if ((cal->alpha > 0.0f) && (cali->n_init > 0)) {
        si->mode = MODE_INIT;
    } else {
        si->mode = MODE_HEALTHY;
        sf->r1 = cal->rh1;
        sf->r2 = cal->rh2;
    }
}

/* normalised LLR ((e + e) - (a + b)) / (b - a) from a + b and 1 / (b - a), clipped to [-clip, clip] */
static float nllr(float e, float apb, float inv, float clip)
{
    float v = ((e + e) - apb) * inv;
    if (v > clip) {
        v = clip;
    } else if (v < -clip) {
        v = -clip;
    } else {
        /* inside */
    }
    return v;
}

static float sat01(float x, float smax)
{
    float r = x;
    if (x < (smax - smax)) {
        r = smax - smax;
    } else if (x > smax) {
        r = smax;
    } else {
        /* inside */
    }
    return r;
}

static float clip_c(float d, float c)
{
    float r = d;
    if (d > c) {
        r = c;
    } else if (d < -c) {
        r = -c;
    } else {
        /* inside */
    }
    return r;
}

static void track(idm_lda_state_t *sf, const idm_lda_cal_t *cal, float z1, float z2)
{
    float a = cal->alpha;
    if (a > 0.0f) {
        float c = cal->rclip;
        float d1 = clip_c(z1 - sf->r1, c);
        float d2 = clip_c(z2 - sf->r2, c);
        sf->r1 = sf->r1 + (a * d1);
        sf->r2 = sf->r2 + (a * d2);
    }
}

/* 1 / n in float32 (n >= 1): the reference's table entry inv_n_n, float32(1 / n), is that correctly rounded
 * quotient for every n of the table (the C calibration leaves the table out: 516 bytes of ROM) */
static float inv_of(int32_t n)
{
    return 1.0f / (float)n;
}

static void init_reference(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                           const idm_lda_cali_t *cali, float pm, float tm)
{
    int32_t n = si->n_init + 1;
    float inv = inv_of(n); /* 1 <= n <= n_init <= 2 HALF_MAX */
    si->n_init = n;
    sf->r1 = sf->r1 + ((((cal->w11 * pm) + (cal->w12 * tm)) - sf->r1) * inv);
    sf->r2 = sf->r2 + ((((cal->w21 * pm) + (cal->w22 * tm)) - sf->r2) * inv);
    if (n >= cali->n_init) {
        si->mode = MODE_HEALTHY;
    }
}

/* the classifier after a first fault: is the other one there too? */
static int32_t frame_other(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, float e1, float z1,
                           float z2, int32_t tick)
{
    int32_t st = 0;
    float apb = cal->dbp; /* after a pressure fault: the valve's evidence */
    float inv = cal->inv_dbp;
    float h = cal->hv;
    float s1;
    if (si->first == FAULT_VALVE) {
        apb = cal->dbv;
        inv = cal->inv_dbv;
        h = cal->hp;
    }
    s1 = sat01(sf->s1 + nllr(e1, apb, inv, cal->lclip), cal->s_max);
    sf->s1 = s1;
    if (s1 >= h) {
        if (si->first == FAULT_VALVE) {
            si->alarm_p = tick;
            st |= IDM_LDA_ST_ALARM_P;
        } else {
            si->alarm_v = tick;
            st |= IDM_LDA_ST_ALARM_V;
        }
        si->mode = MODE_DONE;
    } else if (s1 == 0.0f) {
        track(sf, cal, z1, z2);
    } else {
        /* evidence building */
    }
    return st;
}

static int32_t frame_first(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, float e1, float z1,
                           float z2, int32_t mode, int32_t tick)
{
    int32_t st = 0;
    float s1 = sat01(sf->s1 + nllr(e1, cal->dv1, cal->inv_dv1, cal->lclip), cal->s_max);
    sf->s1 = s1;
    if (s1 > 0.0f) {
        float l2 = nllr(e1, cal->apb_vp, cal->inv_vp, cal->lclip);
        sf->sv = sat01(sf->sv - l2, cal->s_max);
        sf->sp = sat01(sf->sp + l2, cal->s_max);
        if ((mode == MODE_HEALTHY) && ((s1 >= cal->hv) || (s1 >= cal->hp))) {
            si->mode = MODE_ISOLATE;
            si->detect = tick;
        }
        if (si->mode == MODE_ISOLATE) {
            float sv = sf->sv;
            float sp = sf->sp;
            int32_t first = 0;
            if ((s1 >= cal->hv) && (sv >= cal->h2) && (sv >= sp)) {
                first = FAULT_VALVE;
                si->alarm_v = tick;
                st |= IDM_LDA_ST_ALARM_V;
                sf->r1 = sf->r1 + cal->dv1;
                sf->r2 = sf->r2 + cal->dv2;
            } else if ((s1 >= cal->hp) && (sp >= cal->h2) && (sp > sv)) {
                first = FAULT_PRESS;
                si->alarm_p = tick;
                st |= IDM_LDA_ST_ALARM_P;
                sf->r1 = sf->r1 + cal->dp1;
                sf->r2 = sf->r2 + cal->dp2;
            } else {
                /* not isolated yet */
            }
            if (first != 0) {
                si->first = first;
                si->mode = MODE_OTHER;
                sf->s1 = 0.0f;
                sf->sv = 0.0f;
                sf->sp = 0.0f;
            }
        }
    } else {
        sf->sv = 0.0f;
        sf->sp = 0.0f;
        track(sf, cal, z1, z2);
        si->mode = MODE_HEALTHY; /* a detection not yet isolated is retracted */
    }
    return st;
}

static int32_t frame(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, const idm_lda_cali_t *cali,
                     float pm, float tm,
                     float nm, int32_t tick)
{
    int32_t st = 0;
    float z1 = (cal->w11 * pm) + (cal->w12 * tm);
    float z2 = (cal->w21 * pm) + (cal->w22 * tm);
    int32_t mode = si->mode;
    bool skip = false;
    si->n_frames = idm_sat_add(si->n_frames, 1);
    sf->z1 = z1;
    sf->z2 = z2;
    sf->nm = nm;
    if ((mode == MODE_INIT) || (mode == MODE_DONE)) {
        skip = true;
    } else if (cal->n_gate > 0.0f) {
        if ((nm < -cal->n_gate) || (nm > cal->n_gate_hi)) {
            si->n_gated = idm_sat_add(si->n_gated, 1);
            si->hold = cali->hold;
            skip = true;
        } else if (si->hold > 0) {
            si->hold -= 1;
            si->n_gated = idm_sat_add(si->n_gated, 1);
            skip = true;
        } else {
            /* a quiet frame */
        }
    } else {
        /* no speed gate */
    }
    if (!skip) {
        float e1 = z1 - sf->r1;
        if (mode == MODE_OTHER) {
            st = frame_other(sf, si, cal, e1, z1, z2, tick);
        } else {
            st = frame_first(sf, si, cal, e1, z1, z2, mode, tick);
        }
    }
    return st;
}

static int32_t close_half(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                          const idm_lda_cali_t *cali, int32_t tick)
{
    int32_t st = 0;
    int32_t n_prev = si->n_prev;
    int32_t n_cur = si->n_cur;
    if ((n_prev > 0) || (n_cur > 0)) {
        int32_t mh = cali->min_half;
        if ((n_prev >= mh) && (n_cur >= mh)) {
            float inv = inv_of(n_prev + n_cur);
            float pm = (sf->sp_prev + sf->sp_cur) * inv;
            float tm = (sf->st_prev + sf->st_cur) * inv;
            float nm = (sf->sn_prev + sf->sn_cur) * inv;
            st |= IDM_LDA_ST_FRAME | frame(sf, si, cal, cali, pm, tm, nm, tick);
        } else if (n_prev > 0) {
            si->n_short = idm_sat_add(si->n_short, 1);
            st |= IDM_LDA_ST_SHORT;
        } else {
            /* the first half of a frame */
        }
    }
    if ((si->mode == MODE_INIT) && (n_cur >= cali->min_half)) {
        float inv = inv_of(n_cur);
        init_reference(sf, si, cal, cali, sf->sp_cur * inv, sf->st_cur * inv);
    }
    sf->sp_prev = sf->sp_cur;
    sf->st_prev = sf->st_cur;
    sf->sn_prev = sf->sn_cur;
    si->n_prev = n_cur;
    sf->sp_cur = 0.0f;
    sf->st_cur = 0.0f;
    sf->sn_cur = 0.0f;
    si->n_cur = 0;
    si->half_end += (uint32_t)si->halfn;
    return st;
}

/* the first tick of the half-frame after the one holding tick (tick >= 0) */
static uint32_t next_half_end(const idm_lda_istate_t *si, int32_t tick)
{
    uint32_t h = (uint32_t)si->halfn;
    return (((uint32_t)tick / h) + 1u) * h;
}

int32_t idm_lda_step_checked(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                             const idm_lda_cali_t *cali, float y1,
                             float y2, float theta, int32_t tick, int32_t in_status)
{
    int32_t st = 0;
    if ((!idm_ic_accepted(in_status)) || (si->halfn == 0)) { /* halfn 0: see idm_lda_init */
        si->n_reject = idm_sat_add(si->n_reject, 1);
        st = IDM_LDA_ST_REJECT;
    } else {
        if (si->started == 1) {
            if ((tick - si->last_tick) > 1) { /* tick > last (input check): in [1, 2**31 - 1] */
                si->n_missed = idm_sat_add(si->n_missed, (tick - si->last_tick) - 1);
                st |= IDM_LDA_ST_GAP;
            }
        } else {
            si->started = 1;
            si->half_end = next_half_end(si, tick);
        }
        si->last_tick = tick;
        while ((uint32_t)tick >= si->half_end) { /* half-frames that ended without their last tick */
            st |= close_half(sf, si, cal, cali, tick);
            if ((uint32_t)tick >= si->half_end) { /* a whole half-frame (or more) is missing */
                si->n_prev = 0;
                si->half_end = next_half_end(si, tick);
            }
        }
        sf->sp_cur = sf->sp_cur + (y1 - cal->x0_p);
        sf->st_cur = sf->st_cur + (theta - cal->x0_t);
        sf->sn_cur = sf->sn_cur + (y2 - cal->n_set);
        si->n_cur += 1;
        if ((uint32_t)tick == (si->half_end - 1u)) {
            st |= close_half(sf, si, cal, cali, tick);
        }
    }
    return st;
}

int32_t idm_lda_step(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, const idm_lda_cali_t *cali,
                     idm_ic_state_t *ist,
                     const idm_ic_cal_t *ical, float y1, float y2, float theta, int32_t tick)
{
    int32_t status = idm_ic_step(ist, ical, y1, y2, theta, tick);
    return idm_lda_step_checked(sf, si, cal, cali, y1, y2, theta, tick, status);
}

void idm_lda_learned(const idm_lda_state_t *sf, const idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                     const idm_lda_cali_t *cali, float out[IDM_LDA_NL])
{
    float r1 = sf->r1;
    float r2 = sf->r2;
    bool ok;
    if (si->first == FAULT_VALVE) {
        r1 = r1 - cal->dv1;
        r2 = r2 - cal->dv2;
    } else if (si->first == FAULT_PRESS) {
        r1 = r1 - cal->dp1;
        r2 = r2 - cal->dp2;
    } else {
        /* no fault named */
    }
    out[L_R1] = r1;
    out[L_R2] = r2;
    ok = (cal->alpha > 0.0f) && (si->mode != MODE_INIT) && (si->n_frames >= cali->n_learn);
    out[L_VALID] = ok ? 1.0f : 0.0f;
}

void idm_lda_reset_learned(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                           const idm_lda_cali_t *cali, const float vals[IDM_LDA_NL])
{
    float r1 = vals[L_R1];
    float r2 = vals[L_R2];
    float valid = vals[L_VALID];
    float zm = IDM_LDA_Z_MAX;
    idm_lda_init(sf, si, cal, cali);
    if ((valid > 0.5f) && (cal->alpha > 0.0f) && (IDM_FABSF(r1) <= zm) && (IDM_FABSF(r2) <= zm)) {
        sf->r1 = r1;
        sf->r2 = r2;
        si->mode = MODE_HEALTHY;
    }
}
