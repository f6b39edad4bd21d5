/* Fault estimator (see fault_estimator.h; the reasoning of every step: docs/estimator.md). */
#include "fault_estimator.h"

#include <stdbool.h>
#include <string.h>

#include "cusum.h"
#include "input_check.h"
#include "manifold.h"

#define FE_BUF2 (2 * IDM_FE_N_WIN)

/* x limited to [-lim, lim] */
static float fe_clamp(float x, float lim)
{
    float r = x;
    if (x > lim) {
        r = lim;
    } else if (x < -lim) {
        r = -lim;
    } else {
        /* inside */
    }
    return r;
}

/* x limited to [lo, hi] */
static float fe_clamp2(float x, float lo, float hi)
{
    float r = x;
    if (x > hi) {
        r = hi;
    } else if (x < lo) {
        r = lo;
    } else {
        /* inside */
    }
    return r;
}

static float fe_abs(float x)
{
    return (x > 0.0f) ? x : -x;
}

static void fe_sat_inc(int32_t *x)
{
    if (*x < 2147483647) {
        *x += 1;
    }
}

/* one CUSUM statistic held as a float of the state (cusum.step_at) */
static bool fe_cusum(float *s, const idm_cusum_cal_t *c, float r)
{
    float v = *s + (c->gain * (r - c->mid));
    if (v < 0.0f) {
        v = v - v;
    }
    if (v > c->smax) {
        v = c->smax;
    }
    *s = v;
    return v >= c->h;
}

static int32_t fe_bits(const idm_fe_state_t *st, const idm_fe_cal_t *cal)
{
    int32_t d = 0;
    if (st->cv >= cal->cv.h) {
        d |= IDM_FE_D_VALVE;
    }
    if (st->cvl >= cal->cvl.h) {
        d |= IDM_FE_D_VALVE_LOW;
    }
    if ((st->cp >= cal->cp.h) || (st->cpl >= cal->cpl.h)) {
        d |= IDM_FE_D_PRESS;
    }
    return d;
}

/* pm_hat one frame ahead: the manifold equation at the opening theta_cmd + fv_hat, injection l1 on pc */
static float fe_advance(const idm_fe_state_t *st, const idm_fe_cal_t *cal, float n, float u, float pc)
{
    return idm_mf_advance(&cal->mf, st->pm_hat, n, u + st->fv_hat, st->gdev, cal->l1, pc, cal->ts);
}

static void fe_zero_steps(idm_fe_state_t *st, float p)
{
    st->rj1 = p - p;
    st->rj2 = p - p;
    st->rj3 = p - p;
}

/* the key-on flow balance again (it had a transient or a MAP step in it) */
/* the observer's prediction moves by dlt (the balance's close starts it again on the reading): the innovations kept
 * for the jump test move with it, so that the next frames' compare with them; its one-frame steps are kept (a step
 * in the balance's last two frames is decided after the close, and restarts the balance) */
static void fe_rebase(idm_fe_state_t *st, float dlt)
{
    int32_t j;
    for (j = 0; j < IDM_FE_N_WIN; j++) {
        float b = fe_clamp(st->buf[j] - dlt, 50.0f);
        st->buf[j] = b;
        st->buf[IDM_FE_N_WIN + j] = b;
    }
}

static void fe_rebalance(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cali_t *cali, float p)
{
    ist->gcal = cali->n_gcal;
    ist->warm = cali->n_warm;
    st->s_num = p - p;
    st->s_den = p - p;
    st->s_p0 = p - p;
    st->s_p1 = p - p;
    st->s_n = p - p;
    st->s_denv = p - p;
}

/* one frame of the key-on flow balance: the manifold equation's terms with the weights w_k that make their sum of
 * rates the change of the mean pressure from the balance's first n_gend frames to its last n_gend frames */
static void fe_balance_frame(idm_fe_state_t *st, const idm_fe_istate_t *ist, const idm_fe_cal_t *cal,
                             const idm_fe_cali_t *cali, float pc, float n, float u)
{
    int32_t k = cali->n_gcal - ist->gcal;
    int32_t c = k + 1;
    float w;
    if (cali->n_gend < c) {
        c = cali->n_gend;
    }
    if ((ist->gcal - 1) < c) {
        c = ist->gcal - 1;
    }
    w = (float)c * cal->inv_gend;
    if (k < cali->n_gend) {
        st->s_p0 += pc;
    }
    if (ist->gcal <= cali->n_gend) {
        st->s_p1 += pc;
    }
    st->s_num += w * idm_mf_factor_num(&cal->mf, pc, n);
    st->s_den += w * idm_mf_factor_den(&cal->mf, pc, n, u);
    if (ist->restored != 0) { /* learned values: the valve flow also at the restored opening */
        st->s_denv += w * idm_mf_factor_den(&cal->mf, pc, n, u + st->rfv);
    }
    st->s_n += w * (cal->mf.c_port * (n + cal->mf.n0));
}

/* the first valve alarm of the cycle: the flow factor as learned so far */
static void fe_capture(idm_fe_state_t *st, idm_fe_istate_t *ist)
{
    if ((ist->first_v < 0) && (ist->first_vl < 0)) {
        st->lg = st->gdev;
        ist->lgv = ist->lvalid;
    }
}

/* the distance of r to the range of the key-on hypothesis (hv valve bias kept, hp MAP bias kept): its prediction
 * (mv if the valve bias is kept, - mp if the MAP bias went away) +/- the engine's own change (cold) and the error
 * of the learned estimates it uses (rel x each); 0 inside it */
static float fe_hyp_dist(float r, float mv, float mp, int32_t hv, int32_t hp, float cold, float rel)
{
    float z = r - r;
    float lo = z;
    float half = cold;
    float d = z;
    if (hv == 1) {
        lo = mv;
        half = half + (rel * fe_abs(mv));
    }
    if (hp == 0) {
        lo = lo - mp;
        half = half + (rel * fe_abs(mp));
    }
    if (r < (lo - half)) {
        d = (lo - half) - r;
    } else if (r > (lo + half)) {
        d = (r - lo) - half;
    } else {
        /* inside the hypothesis' range: d = 0 */
    }
    return d;
}

/* the key-on check of restored learned values (fault_estimator._keyon_check): the nearest hypotheses of (valve
 * bias kept, MAP bias kept) to the balance's flow against the learned factor; of the nearest, only what all keep
 * is kept when that is one of them, else the check is undecided (nothing restored, tests held for the cycle) */
static void fe_keyon_check(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal)
{
    float z = st->s_den - st->s_den;
    float g1 = 1.0f + st->rg;
    float r = st->s_num - (g1 * st->s_den);
    float mv = g1 * (st->s_denv - st->s_den);
    float mp = st->fp_hat * st->s_n;
    float cold = cal->keyon_cold * st->s_den;
    float rel = cal->keyon_rel;
    int32_t hp0 = 0;                                      /* hp 1: the MAP bias kept (only a nonzero one can go) */
    float best = fe_hyp_dist(r, mv, mp, 0, 1, cold, rel); /* (valve gone, MAP kept): in every check */
    int32_t bv = 1;
    int32_t bp = 1;
    int32_t hv;
    int32_t hp;
    if (st->fp_hat == z) {
        hp0 = 1;
    }
    for (hv = 0; hv < 2; hv++) {
        for (hp = hp0; hp < 2; hp++) {
            float d = fe_hyp_dist(r, mv, mp, hv, hp, cold, rel);
            if (d < best) {
                best = d;
            }
        }
    }
    for (hv = 0; hv < 2; hv++) {
        for (hp = hp0; hp < 2; hp++) {
            float d = fe_hyp_dist(r, mv, mp, hv, hp, cold, rel);
            if (d <= best) { /* one of the nearest: keep only what it keeps too */
                if (hv == 0) {
                    bv = 0;
                }
                if (hp == 0) {
                    bp = 0;
                }
            }
        }
    }
    st->rfp = st->fp_hat;
    if (fe_hyp_dist(r, mv, mp, bv, bp, cold, rel) > best) {
        bp = 0; /* undecided: the observer starts as without learned values (rfv, rfp keep them) */
        ist->restored = 3;
    } else {
        ist->restored = 2;
        if (bv == 1) {
            fe_sat_inc(&ist->n_keyon_v);
        } else {
            st->rfv = z;
        }
        if (bp == 0) {
            fe_sat_inc(&ist->n_keyon_p);
        }
    }
    if (bp == 0) { /* the sensor taken as reading true: the balance without the bias it took off */
        st->s_num += mp;
        st->fp_hat = z;
    }
}

void idm_fe_learned(const idm_fe_state_t *st, const idm_fe_istate_t *ist, const idm_fe_cal_t *cal, float *out)
{
    bool va = (ist->first_v >= 0) || (ist->first_vl >= 0);
    float z = st->gdev - st->gdev;
    int32_t v = va ? ist->lgv : ist->lvalid;
    if (ist->restored == 3) { /* an undecided key-on check: the values it had, for the next key-on */
        out[IDM_FE_L_G] = st->rg;
        out[IDM_FE_L_FV] = st->rfv;
        out[IDM_FE_L_FP] = st->rfp;
        out[IDM_FE_L_VALID] = 1.0f;
    } else {
        out[IDM_FE_L_G] = va ? st->lg : st->gdev;
        /* the valve bias: its estimate and what the transfer moved into the factor since the alarm */
        out[IDM_FE_L_FV] = va ? fe_clamp(st->fv_hat + ((st->gdev - st->lg) / cal->kgv), cal->fv_max) : z;
        out[IDM_FE_L_FP] = (ist->first_p >= 0) ? st->fp_hat : z;
        out[IDM_FE_L_VALID] = (v != 0) ? 1.0f : z;
    }
}

void idm_fe_reset_learned(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal, const float *vals)
{
    float g = vals[IDM_FE_L_G];
    float fv = vals[IDM_FE_L_FV];
    float fp = vals[IDM_FE_L_FP];
    bool ok = vals[IDM_FE_L_VALID] > 0.5f;
    idm_fe_reset(st, ist);
    if (ok) {
        st->rg = fe_clamp(g, 0.5f);
        st->rfv = fe_clamp(fv, cal->fv_max);
        st->fp_hat = fe_clamp(fp, cal->fp_max);
        ist->restored = 1;
        ist->lvalid = 1;
    }
}

void idm_fe_reset(idm_fe_state_t *st, idm_fe_istate_t *ist)
{
    (void)memset(st, 0, sizeof(*st));
    (void)memset(ist, 0, sizeof(*ist));
    idm_ic_reset(&ist->ic);
    ist->first_v = -1;
    ist->first_vl = -1;
    ist->first_p = -1;
}

/* the first accepted frame (a key-on), or the first after a long gap (a restart: estimates and factor kept) */
static int32_t fe_start(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal,
                        const idm_fe_cali_t *cali, float p, float n, float u)
{
    float pc;
    float cu;
    int32_t j;
    if (ist->started != 0) {
        fe_sat_inc(&ist->n_restart);
    } else {
        st->gdev = fe_clamp(idm_mf_flow_factor(&cal->mf, p, n, u), 0.5f);
        ist->gcal = cali->n_gcal;
        st->s_num = p - p;
        st->s_den = p - p;
        st->s_p0 = p - p;
        st->s_p1 = p - p;
        st->s_n = p - p;
        st->s_denv = p - p;
    }
    ist->started = 1;
    pc = p - st->fp_hat;
    st->pm_hat = fe_clamp2(pc, -40.0f, 105.0f);
    st->e_raw = p - st->pm_hat;
    fe_zero_steps(st, p);
    st->n_prev = n;
    st->pc_prev = pc;
    cu = (cal->a21 * pc) + (cal->a22 * n); /* the torque of a steady frame here */
    st->t_e = (-cu) * cal->inv_e;
    st->t_slow = st->t_e;
    for (j = 0; j < FE_BUF2; j++) {
        st->buf[j] = p - p;
    }
    ist->warm = cali->n_warm;
    ist->hold = 0;
    ist->susp = 0;
    ist->ghold = IDM_FE_N_WIN;
    return fe_bits(st, cal) | IDM_FE_D_HOLD;
}

/* the jump test's MAP step (decided two frames after it): its size, the observer and the window corrected */
static void fe_take_jump(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal,
                         const idm_fe_cali_t *cali, float p, float er, float *pm)
{
    int32_t l1 = ist->idx - 1; /* the last frame */
    int32_t l2;               /* the step's frame */
    float base = er - er;
    float e_sum;
    float a;
    float b;
    int32_t j;
    if (l1 < 0) {
        l1 = IDM_FE_N_WIN - 1;
    }
    l2 = l1 - 1;
    if (l2 < 0) {
        l2 = IDM_FE_N_WIN - 1;
    }
    for (j = 0; j < IDM_FE_N_WIN; j++) {
        if ((j != l1) && (j != l2)) {
            base += st->buf[j];
        }
    }
    e_sum = ((st->buf[l2] + st->buf[l1]) + er) - st->fp_hat;
    a = (e_sum - ((3.0f * base) * cal->inv_l2)) * cal->inv_tp012;
    st->fp_hat = fe_clamp(st->fp_hat + a, cal->fp_max);
    st->fv_hat -= a * cal->rfv2;
    *pm = *pm - (a * cal->rpm2);
    st->pm_hat = *pm;
    b = fe_clamp(st->buf[l2] - (a * cal->tp[0]), 50.0f);
    st->buf[l2] = b;
    st->buf[IDM_FE_N_WIN + l2] = b;
    b = fe_clamp(st->buf[l1] - (a * cal->tp[1]), 50.0f);
    st->buf[l1] = b;
    st->buf[IDM_FE_N_WIN + l1] = b;
    fe_zero_steps(st, p);
    fe_sat_inc(&ist->n_jump);
    /* the flow balance so far had the bias in it: start it again; also in a key-on's warm-up after the balance,
     * where the step can be one of its last two frames (decided two frames late, after its close) */
    if ((ist->gcal > 0) || ((ist->warm > 0) && (ist->n_restart == 0))) {
        fe_rebalance(st, ist, cali, p);
    }
}

/* does a MAP step at the window's onset explain the window (three checks, computed for a candidate only)? */
static bool fe_consistent(const float *w, const idm_fe_cal_t *cal, float ap, float e)
{
    float z = 0.0f;
    float zero = e - e;
    float s_pre = zero;
    float s_post = zero;
    float s_slope = zero;
    float s_tp = zero;
    float s2 = zero;
    float s1;
    float c;
    float rss;
    float dmean;
    float tol;
    float drift;
    float tol_s;
    int32_t j;
    for (j = 0; j < IDM_FE_N_WIN; j++) {
        float b = w[j];
        s2 += b * b;
        if (j < IDM_FE_N_PRE) {
            s_pre += b;
        } else {
            s_post += b;
            int32_t i = j - IDM_FE_N_PRE;
            s_slope += ((float)i - cal->c_post) * b;
            s_tp += cal->tp[i] * b;
        }
    }
    s1 = s_pre + s_post;
    c = s_tp - (s1 * cal->m_stp);
    rss = (s2 - ((s1 * s1) * cal->inv_l)) - ((c * c) * cal->inv_q_tp);
    dmean = (((s_post * cal->inv_post) - (s_pre * cal->inv_pre)) * cal->inv_tpm) - ap;
    tol = (ap > z) ? (cal->glr_dmean * ap) : ((-cal->glr_dmean) * ap);
    drift = (s_slope * cal->slope_w) - (ap * cal->tpl_drop);
    tol_s = (ap > z) ? (cal->glr_slope * ap) : ((-cal->glr_slope) * ap);
    return (rss < cal->glr_fit) && ((-tol) < dmean) && (dmean < tol) && ((-tol_s) < drift) && (drift < tol_s);
}

int32_t idm_fe_step(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal, const idm_fe_cali_t *cali,
                    float y1, float y2, float theta_cmd, int32_t tick)
{
    int32_t status;
    int32_t r = 0;
    bool done = false;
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
        r = fe_bits(st, cal) | IDM_FE_D_REJECTED;
        done = true;
    } else if ((ist->started == 0) || (ist->ic.gap > cali->gap_reset)) {
        r = fe_start(st, ist, cal, cali, p, n, u);
        done = true;
    } else if (status == IDM_IC_GAP) { /* re-anchor: no difference across the gap; the GLR window refills */
        st->n_prev = n;
        st->pc_prev = p - st->fp_hat;
        st->e_raw = p - st->pm_hat;
        fe_zero_steps(st, p);
        st->pm_hat = fe_advance(st, cal, n, u, p - st->fp_hat);
        ist->hold = cali->n_hold;
        ist->ghold = IDM_FE_N_WIN;
        r = fe_bits(st, cal) | IDM_FE_D_HOLD;
        done = true;
    } else {
        /* a frame in sequence: below */
    }
    if (!done) {
        float z = 0.0f;
        float pm = st->pm_hat;
        float er = p - pm;
        float rj = er - st->e_raw;
        float r1 = st->rj1;
        float r2 = st->rj2;
        float r3 = st->rj3;
        float a2;
        float q;
        float e;
        float a0;
        float a1;
        float a2s;
        float a3;
        float ap;
        float pc;
        float dn;
        float t_raw;
        float dt;
        const float *w;
        bool consistent = false;
        bool transient;
        int32_t idx;
        int32_t j;
        /* ---- innovation and the jump test (decided two frames after the step: it must stand alone) ---- */
        st->e_raw = er;
        st->rj3 = r2;
        st->rj2 = r1;
        st->rj1 = rj;
        a2 = fe_abs(r2);
        q = (fe_abs(r3) + fe_abs(r1)) + fe_abs(rj);
        if ((a2 > cal->jump_gate) && (q < (cal->jump_quiet * a2))) {
            fe_take_jump(st, ist, cal, cali, p, er, &pm);
        }
        e = fe_clamp((p - st->fp_hat) - pm, 50.0f);
        st->e = e;
        /* ---- step GLR over the window (oldest frame at idx) ---- */
        idx = ist->idx;
        st->buf[idx] = e;
        st->buf[IDM_FE_N_WIN + idx] = e;
        idx += 1;
        if (idx >= IDM_FE_N_WIN) {
            idx = 0;
        }
        ist->idx = idx;
        w = &st->buf[idx]; /* the window, oldest frame first */
        a0 = e - e;
        a1 = a0;
        a2s = a0;
        a3 = a0;
        for (j = 0; j < IDM_FE_N_WIN; j += 4) {
            a0 += cal->w[j] * w[j];
            a1 += cal->w[j + 1] * w[j + 1];
            a2s += cal->w[j + 2] * w[j + 2];
            a3 += cal->w[j + 3] * w[j + 3];
        }
        ap = (a0 + a1) + (a2s + a3);
        st->a_p = ap;
        if ((ap * ap) > cal->glr_thr2) {
            consistent = fe_consistent(w, cal, ap, e);
        }
        if (ist->ghold > 0) {
            ist->ghold -= 1;
        } else if (((ap * ap) > cal->glr_thr2) && consistent) {
            st->fp_hat = fe_clamp(st->fp_hat + ap, cal->fp_max);
            st->fv_hat -= ap * cal->rfvw;
            st->pm_hat -= ap * cal->rpmw;
            for (j = 0; j < IDM_FE_N_POST; j++) { /* the window as if the step had been taken at its onset */
                int32_t k = idx + IDM_FE_N_PRE + j;
                float b;
                if (k >= IDM_FE_N_WIN) {
                    k -= IDM_FE_N_WIN;
                }
                b = fe_clamp(st->buf[k] - (ap * cal->tp[j]), 50.0f);
                st->buf[k] = b;
                st->buf[IDM_FE_N_WIN + k] = b;
            }
            e = fe_clamp((p - st->fp_hat) - st->pm_hat, 50.0f);
            st->e = e;
            fe_sat_inc(&ist->n_glr);
        } else {
            /* no step taken */
        }
        /* ---- the valve bias, the pressure model one frame ahead ---- */
        st->fv_hat = fe_clamp(st->fv_hat + (cal->l2ts * e), cal->fv_max);
        pc = p - st->fp_hat;
        st->pm_hat = fe_clamp2(fe_advance(st, cal, n, u, pc), -40.0f, 105.0f);
        /* ---- torque estimate (crankshaft equation on the corrected pressure) and the enable conditions ---- */
        dn = (n - st->n_prev) * cal->inv_ts;
        t_raw = fe_clamp(((dn - (cal->a21 * st->pc_prev)) - (cal->a22 * st->n_prev)) * cal->inv_e, 300.0f);
        st->t_raw = t_raw;
        st->n_prev = n;
        st->pc_prev = fe_clamp(pc, 150.0f);
        st->t_e += cal->alpha_te * (t_raw - st->t_e);
        st->t_slow += cal->alpha_ts * (st->t_e - st->t_slow);
        dt = st->t_e - st->t_slow;
        transient = (dt > cal->en_torque) || (dt < -cal->en_torque) || (n > cal->en_speed) || (n < -cal->en_speed);
        /* ---- warm-up: the key-on flow balance, then the observer settles ---- */
        if (transient && (ist->gcal == 0) && (ist->n_tested == 0) && (ist->n_restart == 0)) {
            fe_rebalance(st, ist, cali, p); /* a transient that began inside the balance and showed after it */
        }
        if (ist->warm > 0) {
            if (transient) {
                ist->susp = cali->n_susp;
            }
            if (ist->susp > 0) {
                ist->susp -= 1;
                if (ist->gcal > 0) { /* the flow balance needs a quiet engine: again */
                    fe_rebalance(st, ist, cali, p);
                }
            }
            ist->warm -= 1;
            if (ist->gcal > 0) {
                fe_balance_frame(st, ist, cal, cali, pc, n, u);
                ist->gcal -= 1;
                if ((ist->gcal == 0) && (st->s_den > z)) {
                    float pm_new;
                    st->s_num += (st->s_p1 - st->s_p0) * cal->bal_rate;
                    if (ist->restored == 1) {
                        fe_keyon_check(st, ist, cal);
                    }
                    /* one division per key-on; a valve bias kept from the last cycle is the restored estimate's,
                     * the factor the balance at the opening it adds */
                    if ((ist->restored == 2) && (st->rfv != z)) {
                        st->gdev = fe_clamp((st->s_num / st->s_denv) - 1.0f, 0.5f);
                        st->fv_hat = st->rfv;
                    } else {
                        st->gdev = fe_clamp((st->s_num / st->s_den) - 1.0f, 0.5f);
                        st->fv_hat = z;
                    }
                    pm_new = fe_clamp2(p - st->fp_hat, -40.0f, 105.0f); /* the observer again, new factor */
                    fe_rebase(st, pm_new - st->pm_hat);
                    st->pm_hat = pm_new;
                    st->e_raw = st->fp_hat;
                    ist->ghold = IDM_FE_N_WIN;
                }
            }
            r = fe_bits(st, cal) | IDM_FE_D_HOLD;
        } else if (ist->hold > 0) {
            ist->hold -= 1;
            r = fe_bits(st, cal) | IDM_FE_D_HOLD;
        } else if (ist->restored == 3) { /* the key-on check could not tell which fault is still there */
            r = IDM_FE_D_HOLD;
        } else {
            /* ---- decisions on the estimates ---- */
            float fv = st->fv_hat;
            bool up;
            bool lo;
            if (transient) {
                ist->susp = cali->n_susp;
            }
            if (ist->susp > 0) {
                ist->susp -= 1;
                fe_sat_inc(&ist->n_susp);
                r = IDM_FE_D_SUSP | (fe_bits(st, cal) & (IDM_FE_D_VALVE | IDM_FE_D_VALVE_LOW));
            } else {
                fe_sat_inc(&ist->n_tested);
                if (ist->n_tested >= cali->n_learn) {
                    ist->lvalid = 1;
                }
                if (fe_cusum(&st->cv, &cal->cv, fv)) {
                    r |= IDM_FE_D_VALVE;
                    if (ist->first_v < 0) {
                        fe_capture(st, ist);
                        ist->first_v = tick;
                    }
                }
                if (fe_cusum(&st->cvl, &cal->cvl, fv)) {
                    r |= IDM_FE_D_VALVE_LOW;
                    if (ist->first_vl < 0) {
                        fe_capture(st, ist);
                        ist->first_vl = tick;
                    }
                }
                if ((st->cv <= z) && (st->cvl <= z)) {
                    float dg = cal->alpha_g * fv; /* healthy: the engine's own slow drift into the flow factor */
                    st->fv_hat = fv - dg;
                    st->gdev = fe_clamp(st->gdev + (cal->kgv * dg), 0.5f);
                }
            }
            up = fe_cusum(&st->cp, &cal->cp, st->fp_hat);
            lo = fe_cusum(&st->cpl, &cal->cpl, st->fp_hat);
            if (up || lo) {
                r |= IDM_FE_D_PRESS;
                if (ist->first_p < 0) {
                    ist->first_p = tick;
                }
            }
        }
    }
    return r;
}
