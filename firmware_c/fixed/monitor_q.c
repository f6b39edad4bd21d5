/* The fixed-point monitor step (see monitor_q.h): firmware_py/core/fixed/monitor_q.py function by function, which
 * is firmware_c/monitor.c with the fixed-point detectors fed the raw values and the mode 06 values as integer
 * multiply-shifts. */
#include "monitor_q.h"

#include <string.h>

#include "csem.h"
#include "lda_q.h"
#include "model_fdi_q.h"
#include "supervision.h"
#if IDQ_WITH_ESTIMATOR
#include "qfixed.h"
#endif

#define MON_COOLANT_NONE_MIN 32767
#define MON_COOLANT_NONE_MAX (-32768)

static uint32_t mon_u16(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8u);
}

static int32_t mon_s16(const uint8_t *p)
{
    uint32_t v = mon_u16(p);
    return (v >= 32768u) ? ((int32_t)v - 65536) : (int32_t)v;
}

/* E2E status of a received frame: a length other than the DLC is WRONG_DLC and no byte is read. */
static int32_t mon_e2e(const idq_mon_cal_t *cal, int32_t frame_id, uint32_t dlc, const uint8_t *data)
{
    int32_t st;
    if (dlc != (uint32_t)cal->frames->dlc) {
        st = IDM_E2E_WRONG_DLC;
    } else if (data[0] == idm_e2e_crc(cal->frames, (uint32_t)frame_id, data)) {
        st = IDM_E2E_OK;
    } else {
        st = IDM_E2E_WRONG_CRC;
    }
    return st;
}

static bool mon_combine(int32_t src, bool model_on, bool lda_on)
{
    bool r;
    if (src == IDQ_MON_SRC_MODEL) {
        r = model_on;
    } else if (src == IDQ_MON_SRC_LDA) {
        r = lda_on;
    } else if (src == IDQ_MON_SRC_EITHER) {
        r = model_on || lda_on;
    } else {
        r = model_on && lda_on;
    }
    return r;
}

static bool mon_valve_low(int32_t src_valve, bool model_on, bool lda_on)
{
    bool r = false;
    if ((src_valve == IDQ_MON_SRC_MODEL) || (src_valve == IDQ_MON_SRC_EITHER)) {
        r = model_on;
    } else if (src_valve == IDQ_MON_SRC_BOTH) {
        r = model_on && lda_on;
    } else {
        /* "lda" alone names no P0506 */
    }
    return r;
}

/* one DTC's mode 06 candidate at 2^-sh of its raw unit, over the detectors as its source says: the CUSUM S times
 * its gain, the data-driven latched alarm q_lda 2^sh or 0 (non-negative; S gm < 2^62, q_lda 2^sh < 2^63) */
static int64_t mon_num06(int32_t src, int32_t s, int32_t gm, bool lda_on, int32_t q_lda, int32_t sh)
{
    const uint64_t one_u = (uint64_t)1u << (uint32_t)sh;
    int64_t model = (int64_t)s * (int64_t)gm;
    int64_t lda = lda_on ? ((int64_t)q_lda * (int64_t)one_u) : 0;
    int64_t r;
    if (src == IDQ_MON_SRC_MODEL) {
        r = model;
    } else if (src == IDQ_MON_SRC_LDA) {
        r = lda;
    } else if (src == IDQ_MON_SRC_EITHER) {
        r = (lda > model) ? lda : model;
    } else {
        r = (lda < model) ? lda : model;
    }
    return r;
}

/* test t's raw candidate r with its verdict to the DTC memory; the clip / refusal counters */
static void mon_set06(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t t, int32_t r, bool above, bool below)
{
    const idq_mon_ical_t *mc = cal->mon;
    int32_t status = idm_dtc_set_monitor_raw(&m->dtc, cal->dtc, mc->row[t], r, above, below, mc->lim[t][0],
                                             mc->lim[t][1]);
    if ((status & IDM_MON_SATURATED) != 0) {
        m->mi.mode06_saturated = idm_sat_add(m->mi.mode06_saturated, 1);
    }
    if ((status & IDM_MON_REFUSED) != 0) {
        m->mi.mode06_refused = idm_sat_add(m->mi.mode06_refused, 1);
    }
}

/* test t's candidate num (2^-sh raw units, >= 0) rounded half up; the verdict of the unrounded value */
static void mon_set06_num(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t t, int64_t num)
{
    const idq_mon_ical_t *mc = cal->mon;
    uint32_t sh = (uint32_t)mc->sh;
    const uint64_t one_u = (uint64_t)1u << sh;
    const int64_t one = (int64_t)one_u;
    const uint64_t r_u = ((uint64_t)num + (one_u >> 1u)) >> sh; /* num >= 0: unsigned, the same bits */
    int64_t r = (int64_t)r_u;
    bool above = num > ((int64_t)mc->lim[t][1] * one);
    bool below = num < ((int64_t)mc->lim[t][0] * one);
    int32_t rr = (r > (int64_t)IDM_I32_MAX) ? IDM_I32_MAX : (int32_t)r;
    mon_set06(m, cal, t, rr, above, below);
}

#if IDQ_WITH_ESTIMATOR
/* the fault estimator runs: switched on by the calibration and attached */
static bool mon_est_on(const idq_mon_t *m, const idq_mon_cal_t *cal)
{
    return (cal->mon->estimator != 0) && (m->est != NULL);
}

/* test t's candidate num (2^-sh raw units, >= 0) rounded half up with the shift sh (mon_set06_num's) */
static void mon_set06_num_sh(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t t, int64_t num, int32_t sh)
{
    const idq_mon_ical_t *mc = cal->mon;
    const uint64_t one_u = (uint64_t)1u << (uint32_t)sh;
    const int64_t one = (int64_t)one_u;
    const uint64_t r_u = ((uint64_t)num + (one_u >> 1u)) >> (uint32_t)sh;
    int64_t r = (int64_t)r_u;
    bool above = num > ((int64_t)mc->lim[t][1] * one);
    bool below = num < ((int64_t)mc->lim[t][0] * one);
    int32_t rr = (r > (int64_t)IDM_I32_MAX) ? IDM_I32_MAX : (int32_t)r;
    mon_set06(m, cal, t, rr, above, below);
}

/* test t's signed candidate num (2^-sh raw units, |num| < 2^62, sh >= 32: |raw| < 2^30) rounded half up */
static void mon_set06_signed(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t t, int64_t num, int32_t sh)
{
    const idq_mon_ical_t *mc = cal->mon;
    const uint64_t one_u = (uint64_t)1u << (uint32_t)sh;
    const int64_t one = (int64_t)one_u;
    int64_t r = idq_rshr(num, sh);
    mon_set06(m, cal, t, (int32_t)r, num > ((int64_t)mc->lim[t][1] * one), num < ((int64_t)mc->lim[t][0] * one));
}

/* the estimator's magnitude test of entry idx (monitor_q._mode06's last part) */
static void mon_mode06_est(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t idx)
{
    const idq_mon_ecal_t *ge = cal->emon;
    const int32_t *eq = m->est->q;
    if (idx == IDM_DTC_VALVE) {
        mon_set06_signed(m, cal, IDM_N_DTC, (int64_t)eq[IDQ_ES_FV_HAT] * (int64_t)ge->q_valve, ge->shq);
    } else if (idx == IDM_DTC_VALVE_LOW) {
        mon_set06_signed(m, cal, IDM_N_DTC + 1, (int64_t)eq[IDQ_ES_FV_HAT] * (int64_t)ge->q_valve_low, ge->shq);
    } else {
        mon_set06_signed(m, cal, IDM_N_DTC + 2, (int64_t)eq[IDQ_ES_FP_HAT] * (int64_t)ge->q_pressure, ge->shq);
    }
}

/* a freeze frame's estimate field (0.01 unit per bit, -32767 .. 32767) of a Q estimate x */
static int32_t mon_ff_est(int32_t x, int32_t gf, int32_t sh)
{
    const int64_t num = (int64_t)x * (int64_t)gf;
    const int64_t lim = (int64_t)32767 * (int64_t)((uint64_t)1u << (uint32_t)sh);
    int32_t r;
    if (num >= lim) {
        r = 32767;
    } else if (num <= -lim) {
        r = -32767;
    } else {
        r = (int32_t)idq_rshr(num, sh);
    }
    return r;
}
#endif

static void mon_mode06(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t idx, uint32_t now)
{
    const idq_mon_ical_t *mc = cal->mon;
    int32_t src_v = mc->src_valve;
    bool lda_v = m->l_si[IDQ_LI_ALARM_V] >= 0;
#if IDQ_WITH_ESTIMATOR
    const bool est = (m->est != NULL);
    const idq_mon_ecal_t *ge = cal->emon;
    if (est && (idx == IDM_DTC_VALVE) && (src_v == IDQ_MON_SRC_EST)) {
        mon_set06_num_sh(m, cal, idx, (int64_t)m->est->q[IDQ_ES_CV] * (int64_t)ge->ge[0], ge->sh);
    } else if (est && (idx == IDM_DTC_PRESSURE) && (mc->src_pressure == IDQ_MON_SRC_EST)) {
        int64_t a = (int64_t)m->est->q[IDQ_ES_CP] * (int64_t)ge->ge[1];
        int64_t b = (int64_t)m->est->q[IDQ_ES_CPL] * (int64_t)ge->ge[2];
        mon_set06_num_sh(m, cal, idx, (b > a) ? b : a, ge->sh);
    } else if (est && (idx == IDM_DTC_VALVE_LOW) && (src_v == IDQ_MON_SRC_EST)) {
        mon_set06_num_sh(m, cal, idx, (int64_t)m->est->q[IDQ_ES_CVL] * (int64_t)ge->ge[3], ge->sh);
    } else
#endif
    if (idx == IDM_DTC_VALVE) {
        mon_set06_num(m, cal, idx, mon_num06(src_v, m->m_q[IDQ_MS_CV_S], mc->gm[0], lda_v, mc->q_lda_valve, mc->sh));
    } else if (idx == IDM_DTC_PRESSURE) {
        bool lda_p = m->l_si[IDQ_LI_ALARM_P] >= 0;
        int64_t a = mon_num06(mc->src_pressure, m->m_q[IDQ_MS_CP_S], mc->gm[1], lda_p, mc->q_lda_pressure, mc->sh);
        int64_t b = mon_num06(mc->src_pressure, m->m_q[IDQ_MS_CPL_S], mc->gm[2], lda_p, mc->q_lda_pressure, mc->sh);
        mon_set06_num(m, cal, idx, (b > a) ? b : a);
    } else if (idx == IDM_DTC_VALVE_LOW) {
        int32_t src = (src_v == IDQ_MON_SRC_EITHER) ? IDQ_MON_SRC_MODEL : src_v;
        int64_t num = 0;
        if (src != IDQ_MON_SRC_LDA) {
            num = mon_num06(src, m->m_q[IDQ_MS_CVL_S], mc->gm[3], lda_v, mc->q_lda_valve, mc->sh);
        }
        mon_set06_num(m, cal, idx, num);
    } else { /* the gap test counts whole ms (1 ms per bit) */
        int32_t r = (m->sup.timed_out != 0) ? idm_elapsed_ms(now, m->sup.last_rx_ms) : m->mi.gap_ms;
        mon_set06(m, cal, idx, r, r > mc->lim[idx][1], r < mc->lim[idx][0]);
    }
#if IDQ_WITH_ESTIMATOR
    if (mon_est_on(m, cal) && (idx != IDM_DTC_LOST_COMM)) {
        mon_mode06_est(m, cal, idx);
    }
#endif
}

/* a freeze frame's coolant (whole C, -40 .. 215) of a raw coolant (0.1 C): round half up, saturated */
static int32_t mon_ff_coolant(int32_t c_raw)
{
    int32_t r = -40;
    if (c_raw > -400) {
        r = ((c_raw + 405) / 10) - 40; /* a non-negative operand */
        if (r > 215) {
            r = 215;
        }
    }
    return r;
}

static uint32_t mon_report(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t idx, bool failed, uint32_t now)
{
    uint32_t gen = m->dtc.g.gen;
    idm_dtc_ff_t ff = {0, 0, 0, 0, -40, IDM_FF_NA, IDM_FF_NA};
    mon_mode06(m, cal, idx, now);
    if (failed) { /* the DTC memory reads the freeze-frame values of failing reports only */
        if (m->mi.have_sensor != 0) {
            ff.map = m->mi.map_raw;
            ff.rpm = (m->mi.rpm_raw > 0) ? m->mi.rpm_raw : 0;
            ff.iac = (m->mi.iac_raw + 5) / 10;
        }
        if (m->mi.have_status != 0) {
            ff.coolant = mon_ff_coolant(m->mi.coolant_raw);
        }
#if IDQ_WITH_ESTIMATOR
        if (mon_est_on(m, cal)) {
            ff.fv = mon_ff_est(m->est->q[IDQ_ES_FV_HAT], cal->emon->ff_valve, cal->emon->shf);
            ff.fp = mon_ff_est(m->est->q[IDQ_ES_FP_HAT], cal->emon->ff_pressure, cal->emon->shf);
        }
#endif
    }
    (void)idm_dtc_report_raw(&m->dtc, cal->dtc, idx, failed, now, &ff);
    return (m->dtc.g.gen != gen) ? IDQ_MON_EV_DTC : 0u;
}

static void mon_reset_detectors(idq_mon_t *m, const idq_mon_cal_t *cal, bool restore, const int32_t *learned,
                                const int32_t *lda_learned)
{
    idq_ic_reset(m->ic);
    if (restore && (cal->mon->keep_learned != 0)) {
        idq_mfdi_reset_learned(m->m_q, m->m_ist, cal->mqc, learned);
        idq_lda_reset_learned(m->l_q, m->l_si, cal->lqc, lda_learned);
    } else {
        idq_mfdi_reset(m->m_q, m->m_ist);
        idq_lda_init(m->l_q, m->l_si, cal->lqc);
    }
}

static void mon_resync_detectors(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    int32_t learned_now[IDQ_M_NL]; /* what the detectors learned so far (on the stack: a resync is rare) */
    int32_t lda_learned_now[IDQ_L_NL];
    idq_mfdi_learned(m->m_q, m->m_ist, cal->mqc, learned_now);
    idq_lda_learned(m->l_q, m->l_si, cal->lqc, lda_learned_now);
    mon_reset_detectors(m, cal, true, learned_now, lda_learned_now);
}

static uint32_t mon_poll(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    uint32_t ev = 0u;
    uint32_t n = m->dtc.g.clears;
    if (n != m->mi.clears_seen) {
        m->mi.clears_seen = n;
        if (cal->mon->keep_learned != 0) {
            (void)memset(m->learned, 0, sizeof(m->learned));
            (void)memset(m->lda_learned, 0, sizeof(m->lda_learned));
            m->mi.learned_gen = idm_sat_add(m->mi.learned_gen, 1);
            idq_mfdi_reset(m->m_q, m->m_ist);
#if IDQ_WITH_ESTIMATOR
            if (m->est != NULL) { /* (the estimator keeps running: a clear does not change the engine) */
                (void)memset(m->est->learned, 0, sizeof(m->est->learned));
            }
#endif
            ev = IDQ_MON_EV_LEARNED;
        }
    }
    return ev;
}

/* U0100's failing report owed by the sensor frame that ended a silence (monitor._owed_lost) */
static uint32_t mon_owed_lost(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    m->mi.lost_failing = 1;
    return mon_report(m, cal, IDM_DTC_LOST_COMM, true, m->mi.last_sensor_ms);
}

/* silence: U0100 fails, the detectors freeze (monitor._on_time, whose U0100 reports the callers make);
 * *timed: the stream is timed out at now */
static uint32_t mon_on_time(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t now, bool *timed)
{
    uint32_t ev = 0u;
    m->mi.last_now_ms = now;
    *timed = idm_sup_step_time(&m->sup, cal->sup, now) != 0;
    if (*timed && (m->mi.frozen == 0)) {
        m->mi.frozen = 1;
        ev = IDQ_MON_EV_TIMEOUT;
    }
    return ev;
}

static int32_t mon_lda_dec(const int32_t *l_si)
{
    int32_t dec = 0;
    if (l_si[IDQ_LI_ALARM_V] >= 0) {
        dec |= IDQ_MON_DEC_LDA_VALVE;
    }
    if (l_si[IDQ_LI_ALARM_P] >= 0) {
        dec |= IDQ_MON_DEC_LDA_PRESSURE;
    }
    return dec;
}

typedef struct { /* one frame's decisions for its reports */
    bool due;
    bool changed;
    bool held;
    bool suspended;
    bool valve;
    bool v_low;
    bool press;
} mon_dec_t;

/* the periodic reports queued at once every report_ms (mi.report_pending: one bit per DTC entry) */
#define MON_R_VALVE (1u << (uint32_t)IDM_DTC_VALVE)
#define MON_R_PRESSURE (1u << (uint32_t)IDM_DTC_PRESSURE)
#define MON_R_LOST (1u << (uint32_t)IDM_DTC_LOST_COMM)
#define MON_R_VALVE_LOW (1u << (uint32_t)IDM_DTC_VALVE_LOW)
#define MON_R_ALL (MON_R_VALVE | MON_R_PRESSURE | MON_R_LOST | MON_R_VALVE_LOW)
/* the last frame that wanted a report made none (a data-driven frame evaluation): the next one does */
#define MON_R_WAIT 16u

/* at most one test result of this frame to the DTC memory (monitor._reports, as firmware_c/monitor.c) */
static uint32_t mon_reports(idq_mon_t *m, const idq_mon_cal_t *cal, const mon_dec_t *d, uint32_t now)
{
    uint32_t ev = 0u;
    uint32_t pend = (uint32_t)m->mi.report_pending & MON_R_ALL; /* (MON_R_WAIT cleared: this frame runs the queue) */
    bool valve_go = (!d->held) && (!d->suspended);
    int32_t idx = -1;
    bool failed = false;
    if (d->due) {
        pend = MON_R_ALL;
        m->mi.last_report_ms = now;
        m->mi.have_report = 1;
    }
    if (d->held) {
        pend &= MON_R_LOST;
    } else if (d->suspended) {
        pend &= ~(MON_R_VALVE | MON_R_VALVE_LOW);
    } else {
        /* every pending report can be made */
    }
    if (valve_go && (((pend & MON_R_VALVE) != 0u) || (d->valve != (m->mi.last_valve != 0)))) {
        idx = IDM_DTC_VALVE;
        failed = d->valve;
        m->mi.last_valve = d->valve ? 1 : 0;
    } else if (valve_go && (((pend & MON_R_VALVE_LOW) != 0u) || (d->v_low != (m->mi.last_valve_low != 0)))) {
        idx = IDM_DTC_VALVE_LOW;
        failed = d->v_low;
        m->mi.last_valve_low = d->v_low ? 1 : 0;
    } else if ((!d->held) && (((pend & MON_R_PRESSURE) != 0u) || (d->press != (m->mi.last_press != 0)))) {
        idx = IDM_DTC_PRESSURE;
        failed = d->press;
        m->mi.last_press = d->press ? 1 : 0;
    } else if (((pend & MON_R_LOST) != 0u) || (m->mi.lost_failing != 0)) {
        idx = IDM_DTC_LOST_COMM;
        m->mi.lost_failing = 0;
    } else {
        /* nothing wanted */
    }
    if (idx >= 0) {
        pend &= ~(1u << (uint32_t)idx);
        ev = mon_report(m, cal, idx, failed, now);
    }
    m->mi.report_pending = (int32_t)pend;
    return ev;
}

#if IDQ_WITH_ESTIMATOR
/* the fault estimator's step on the accepted raw sample and each DTC from its source (monitor._decide_est) */
static void mon_decide_est(idq_mon_t *m, const idq_mon_cal_t *cal, int32_t mb, bool lda_v, bool lda_p, int32_t tk,
                           int32_t *dec, mon_dec_t *d)
{
    const idq_mon_ical_t *mc = cal->mon;
    const int32_t src_v = mc->src_valve;
    const int32_t src_p = mc->src_pressure;
    const int32_t eb = idq_est_step(m->est->q, m->est->ist, cal->eqc, m->mi.map_raw, m->mi.rpm_raw, m->mi.iac_raw,
                                    tk);
    const bool model_held = (mb & (IDQ_M_D_HOLD | IDQ_M_D_REJECTED)) != 0;
    const bool est_held = (eb & (IDQ_E_D_HOLD | IDQ_E_D_REJECTED)) != 0;
    m->out.est_bits = (uint8_t)eb;
    if ((eb & IDQ_E_D_VALVE) != 0) {
        *dec |= IDQ_MON_DEC_EST_VALVE;
    }
    if ((eb & IDQ_E_D_PRESS) != 0) {
        *dec |= IDQ_MON_DEC_EST_PRESSURE;
    }
    if ((eb & IDQ_E_D_VALVE_LOW) != 0) {
        *dec |= IDQ_MON_DEC_EST_VALVE_LOW;
    }
    if (src_v == IDQ_MON_SRC_EST) {
        d->valve = (eb & IDQ_E_D_VALVE) != 0;
        d->v_low = (eb & IDQ_E_D_VALVE_LOW) != 0;
        d->suspended = (eb & IDQ_E_D_SUSP) != 0;
    } else {
        d->valve = mon_combine(src_v, (mb & IDQ_M_D_VALVE) != 0, lda_v);
        d->v_low = mon_valve_low(src_v, (mb & IDQ_M_D_VALVE_LOW) != 0, lda_v);
        d->suspended = ((mb & IDQ_M_D_SUSP) != 0) && (src_v != IDQ_MON_SRC_LDA);
    }
    if (src_p == IDQ_MON_SRC_EST) {
        d->press = (eb & IDQ_E_D_PRESS) != 0;
    } else {
        d->press = mon_combine(src_p, (mb & IDQ_M_D_PRESS) != 0, lda_p);
    }
    d->held = (((src_v != IDQ_MON_SRC_EST) || (src_p != IDQ_MON_SRC_EST)) && model_held) ||
              (((src_v == IDQ_MON_SRC_EST) || (src_p == IDQ_MON_SRC_EST)) && est_held);
}

static void mon_reset_estimator(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    if (mon_est_on(m, cal)) {
        if (cal->mon->keep_learned != 0) {
            idq_est_reset_learned(m->est->q, m->est->ist, cal->eqc, m->est->learned);
        } else {
            idq_est_reset(m->est->q, m->est->ist);
        }
    }
}

void idq_mon_attach_estimator(idq_mon_t *m, idq_mon_est_t *est)
{
    m->est = est;
    idq_est_reset(est->q, est->ist);
    (void)memset(est->learned, 0, sizeof(est->learned));
}
#endif

static uint32_t mon_sensor(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t dlc, const uint8_t *data,
                           uint32_t now)
{
    const idq_mon_ical_t *mc = cal->mon;
    /* a frame that makes U0100's report owed by an earlier frame makes no other report (monitor._sensor) */
    bool owed = m->mi.lost_failing == 2;
    uint32_t ev = owed ? mon_owed_lost(m, cal) : 0u;
    /* the stream is timed out at this frame (it ends the silence if accepted): no report on this frame either */
    bool silent;
    int32_t e2e;
    int32_t counter = 0;
    int32_t flags = 0;
    int32_t m_raw = 0;
    int32_t s_raw = 0;
    int32_t i_raw = 0;
    bool had_prev;
    uint32_t prev_rx;
    int32_t v;
    ev |= mon_on_time(m, cal, now, &silent);
    ev |= mon_poll(m, cal);
    m->out.kind = (int8_t)IDQ_MON_K_SENSOR;
    e2e = mon_e2e(cal, mc->sensor_id, dlc, data);
    if (e2e != IDM_E2E_WRONG_DLC) {
        uint32_t b1 = data[1];
        uint32_t cnt_u = b1 & 0xFu;
        uint32_t flags_u = (b1 >> 4u) & 0x7u;
        counter = (int32_t)cnt_u;
        flags = (int32_t)flags_u;
        m_raw = (int32_t)mon_u16(&data[2]);
        s_raw = mon_s16(&data[4]);
        i_raw = (int32_t)mon_u16(&data[6]);
    }
    if (silent) { /* U0100 failing: owed by a frame the supervision may accept, else made on this frame */
        if ((e2e == IDM_E2E_OK) && (flags == 0)) {
            m->mi.lost_failing = owed ? (int32_t)3 : (int32_t)2; /* 3: a second silence, the first's report made */
        } else {
            ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now);
            m->mi.lost_failing = 1;
        }
    }
    silent = silent || owed;
    had_prev = m->sup.last_counter >= 0;
    prev_rx = m->sup.last_rx_ms;
    v = idm_sup_step_frame(&m->sup, cal->sup, now, e2e, counter, flags);
    m->out.verdict = (int8_t)v;
    if (v >= IDM_V_REJ_DLC) {
        if (m->mi.lost_failing >= 2) { /* a repeated counter: the silence goes on, the report on this frame */
            ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now);
            m->mi.lost_failing = 1;
        }
        m->out.dec_bits = (uint8_t)mon_lda_dec(m->l_si);
    } else {
        int32_t tk;
        int32_t mb;
        int32_t lb;
        int32_t dec;
        int32_t src_v = mc->src_valve;
        bool lda_v;
        bool lda_p;
        mon_dec_t d;
        m->mi.gap_ms = had_prev ? idm_elapsed_ms(now, prev_rx) : 0;
        m->mi.last_sensor_ms = now;
        m->mi.have_sensor = 1;
        if ((v == IDM_V_RESYNC) || (m->mi.frozen != 0)) {
            mon_resync_detectors(m, cal);
            m->mi.frozen = 0;
            ev |= IDQ_MON_EV_RESYNC;
        }
        tk = m->sup.tick;
        m->out.tick = tk;
        m->mi.map_raw = m_raw;
        m->mi.rpm_raw = s_raw;
        m->mi.iac_raw = i_raw;
        if (m->mi.lost_failing == 3) { /* a second silence's end, the first's report made: no detector (monitor) */
            m->mi.lost_failing = 2;
            return ev;
        }
        mb = idq_mfdi_step(m->m_q, m->m_ist, cal->mqc, m_raw, s_raw, i_raw, tk);
        lb = idq_lda_step(m->l_q, m->l_si, cal->lqc, m->ic, m_raw, s_raw, i_raw, tk);
        m->out.model_bits = (uint8_t)mb;
        m->out.lda_bits = (uint8_t)lb;
        if ((lb & (IDQ_L_ST_ALARM_V | IDQ_L_ST_ALARM_P)) != 0) {
            m->mi.alarms = idm_sat_add(m->mi.alarms, 1);
            ev |= IDQ_MON_EV_ALARM;
        }
        lda_v = m->l_si[IDQ_LI_ALARM_V] >= 0;
        lda_p = m->l_si[IDQ_LI_ALARM_P] >= 0;
        dec = mon_lda_dec(m->l_si);
        if ((mb & IDQ_M_D_VALVE) != 0) {
            dec |= IDQ_MON_DEC_MODEL_VALVE;
        }
        if ((mb & IDQ_M_D_PRESS) != 0) {
            dec |= IDQ_MON_DEC_MODEL_PRESSURE;
        }
        if ((mb & IDQ_M_D_VALVE_LOW) != 0) {
            dec |= IDQ_MON_DEC_MODEL_VALVE_LOW;
        }
#if IDQ_WITH_ESTIMATOR
        if (mon_est_on(m, cal)) {
            mon_decide_est(m, cal, mb, lda_v, lda_p, tk, &dec, &d);
        } else
#endif
        {
        d.valve = mon_combine(src_v, (mb & IDQ_M_D_VALVE) != 0, lda_v);
        d.v_low = mon_valve_low(src_v, (mb & IDQ_M_D_VALVE_LOW) != 0, lda_v);
        d.press = mon_combine(mc->src_pressure, (mb & IDQ_M_D_PRESS) != 0, lda_p);
        d.held = (mb & (IDQ_M_D_HOLD | IDQ_M_D_REJECTED)) != 0;
        d.suspended = ((mb & IDQ_M_D_SUSP) != 0) && (src_v != IDQ_MON_SRC_LDA);
        }
        m->out.dec_bits = (uint8_t)dec;
        m->out.valve = d.valve ? 1u : 0u;
        m->out.pressure = d.press ? 1u : 0u;
        m->out.valve_low = d.v_low ? 1u : 0u;
        m->out.valve_suspended = d.suspended ? 1u : 0u;
        d.due = (m->mi.have_report == 0) || (idm_elapsed_ms(now, m->mi.last_report_ms) >= mc->report_ms);
        d.changed = (d.valve != (m->mi.last_valve != 0)) || (d.press != (m->mi.last_press != 0)) ||
                    (d.v_low != (m->mi.last_valve_low != 0));
        if ((!silent) && ((ev & IDQ_MON_EV_RESYNC) == 0u) && /* none on a resynchronising frame (monitor) */
            (d.due || (m->mi.lost_failing != 0) || (m->mi.report_pending != 0) || (d.changed && !d.held))) {
            /* none on a frame on which the data-driven detector evaluated a frame: they wait one frame at most
             * (the next frame runs the queue, which clears MON_R_WAIT: monitor._sensor) */
            uint32_t pend = (uint32_t)m->mi.report_pending;
            if ((((lb & IDQ_L_ST_FRAME) != 0) || (m->l_si[IDQ_LI_N_CUR] == 0)) && ((pend & MON_R_WAIT) == 0u)) {
                pend |= MON_R_WAIT;
                m->mi.report_pending = (int32_t)pend;
            } else {
                ev |= mon_reports(m, cal, &d, now);
            }
        }
    }
    return ev;
}

static uint32_t mon_end_cycle(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    const idq_mon_ical_t *mc = cal->mon;
    uint32_t gen = m->dtc.g.gen;
    bool warm_up = ((m->mi.coolant_max_raw - m->mi.coolant_min_raw) >= mc->warmup_rise_raw) &&
                   (m->mi.coolant_max_raw >= mc->warmup_min_raw);
    uint32_t ev;
    if (m->dtc.g.in_cycle != 0) {
        uint32_t dtc_ev[IDM_N_DTC];
        idm_dtc_cycle_end(&m->dtc, cal->dtc, warm_up, dtc_ev);
    }
    m->mi.cycle_open = 0;
    ev = IDQ_MON_EV_CYCLE_END | ((m->dtc.g.gen != gen) ? IDQ_MON_EV_DTC : 0u);
    if (mc->keep_learned != 0) {
        idq_mfdi_learned(m->m_q, m->m_ist, cal->mqc, m->learned);
        idq_lda_learned(m->l_q, m->l_si, cal->lqc, m->lda_learned);
#if IDQ_WITH_ESTIMATOR
        if (mon_est_on(m, cal)) {
            idq_est_learned(m->est->q, m->est->ist, cal->eqc, m->est->learned);
        }
#endif
        m->mi.learned_gen = idm_sat_add(m->mi.learned_gen, 1);
        ev |= IDQ_MON_EV_LEARNED;
    }
    return ev;
}

static uint32_t mon_start_cycle(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t cycle_id)
{
    uint32_t gen = m->dtc.g.gen;
    uint32_t dtc_ev[IDM_N_DTC];
    idm_dtc_cycle_start(&m->dtc, cal->dtc, cycle_id, dtc_ev);
    m->mi.cycle_open = 1;
    m->mi.coolant_min_raw = MON_COOLANT_NONE_MIN;
    m->mi.coolant_max_raw = MON_COOLANT_NONE_MAX;
    mon_reset_detectors(m, cal, true, m->learned, m->lda_learned);
#if IDQ_WITH_ESTIMATOR
    mon_reset_estimator(m, cal);
#endif
    m->mi.frozen = 0;
    return IDQ_MON_EV_CYCLE_START | ((m->dtc.g.gen != gen) ? IDQ_MON_EV_DTC : 0u);
}

static uint32_t mon_status(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t dlc, const uint8_t *data,
                           uint32_t now)
{
    uint32_t ev = 0u;
    m->out.kind = (int8_t)IDQ_MON_K_STATUS;
    m->mi.n_status = idm_sat_add(m->mi.n_status, 1);
    if (mon_e2e(cal, cal->mon->status_id, dlc, data) != IDM_E2E_OK) {
        m->mi.n_status_bad = idm_sat_add(m->mi.n_status_bad, 1);
    } else {
        uint32_t flags = ((uint32_t)data[1] >> 4u) & 0xFu;
        int32_t cyc = (int32_t)mon_u16(&data[2]);
        int32_t c_raw = mon_s16(&data[4]);
        bool ignition = (flags & 1u) != 0u;
        if (m->mi.lost_failing == 2) { /* owed by the frame that ended a silence: in its cycle */
            ev = mon_owed_lost(m, cal);
        }
        ev |= mon_poll(m, cal);
        m->mi.last_now_ms = now;
        m->mi.last_status_ms = now;
        m->mi.have_status = 1;
        m->mi.coolant_raw = c_raw;
        m->mi.engine_running = 0;
        if ((flags & 2u) != 0u) {
            m->mi.engine_running = 1;
        }
        if (ignition) {
            if ((m->mi.cycle_open != 0) && (0 <= m->mi.op_cycle) && (m->mi.op_cycle != cyc)) {
                ev |= mon_end_cycle(m, cal); /* a new cycle without the ignition-off frame in between */
            }
            if (m->mi.cycle_open == 0) {
                ev |= mon_start_cycle(m, cal, (uint32_t)cyc);
            }
        } else if (m->mi.cycle_open != 0) {
            ev |= mon_end_cycle(m, cal);
        } else {
            /* ignition off outside a cycle: nothing to end */
        }
        m->mi.op_cycle = cyc;
        if (m->mi.cycle_open != 0) {
            if (c_raw < m->mi.coolant_min_raw) {
                m->mi.coolant_min_raw = c_raw;
            }
            if (c_raw > m->mi.coolant_max_raw) {
                m->mi.coolant_max_raw = c_raw;
            }
        }
        idm_sup_set_ignition(&m->sup, ignition);
    }
    return ev;
}

static int32_t mon_sat_i32(int32_t x)
{
    return (x < 0) ? 0 : x; /* the counters are saturating int32 already; negative never occurs */
}

void idq_mon_live(const idq_mon_t *m, const idq_mon_cal_t *cal, idm_live_i_t *li, bool *sensors_stale,
                  bool *status_stale)
{
    uint32_t now = m->mi.last_now_ms;
    int32_t stale = cal->mon->stale_ms;
    const idm_sup_state_t *s = &m->sup;
    *sensors_stale = (m->mi.have_sensor == 0) || (idm_elapsed_ms(now, m->mi.last_sensor_ms) > stale) ||
                     (m->mi.frozen != 0);
    *status_stale = (m->mi.have_status == 0) || (idm_elapsed_ms(now, m->mi.last_status_ms) > stale);
    li->engine_running = *status_stale ? 0 : m->mi.engine_running;
    li->have_supervision = 1;
    li->have_enable = 1;
    li->frames_rx = mon_sat_i32(s->n_rx);
    li->frames_rejected = idm_sat_add(idm_sat_add(idm_sat_add(s->n_dlc, s->n_crc), s->n_repeated), s->n_range);
    li->frame_gaps = idm_sat_add(idm_sat_add(s->n_timeouts, s->n_resync), s->n_late);
    li->alarms = m->mi.alarms;
    li->sup_rx = s->n_rx;
    li->sup_used = s->n_used;
    li->sup_wrong_dlc = s->n_dlc;
    li->sup_wrong_crc = s->n_crc;
    li->sup_repeated = s->n_repeated;
    li->sup_out_of_range = s->n_range;
    li->sup_lost_frames = s->n_lost;
    li->sup_late = s->n_late;
    li->sup_timeouts = s->n_timeouts;
    li->sup_resyncs = s->n_resync;
    li->valve_frames_tested = m->m_ist[IDQ_MI_N_TESTED];
    li->valve_frames_suspended = m->m_ist[IDQ_MI_N_SUSP];
}

static void mon_clear_out(idq_mon_out_t *o, int32_t kind)
{
    o->kind = (int8_t)kind;
    o->verdict = -1;
    o->tick = -1;
    o->model_bits = 0u;
    o->lda_bits = 0u;
    o->dec_bits = 0u;
    o->valve = 0u;
    o->pressure = 0u;
    o->valve_low = 0u;
    o->valve_suspended = 0u;
    o->events = 0u;
    o->est_bits = 0u;
    o->pad = 0u;
}

void idq_mon_init(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    (void)memset(m, 0, sizeof(*m));
    idm_dtc_init(&m->dtc);
    m->mi.clears_seen = m->dtc.g.clears;
    idm_sup_reset(&m->sup);
    m->mi.coolant_min_raw = MON_COOLANT_NONE_MIN;
    m->mi.coolant_max_raw = MON_COOLANT_NONE_MAX;
    m->mi.op_cycle = -1;
    idq_ic_reset(m->ic);
    idq_mfdi_reset(m->m_q, m->m_ist);
    idq_lda_init(m->l_q, m->l_si, cal->lqc);
    mon_clear_out(&m->out, IDQ_MON_K_NONE);
}

uint32_t idq_mon_step(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t frame_id, uint32_t dlc, const uint8_t *data,
                      uint32_t now_ms)
{
    uint32_t ev;
    mon_clear_out(&m->out, IDQ_MON_K_UNKNOWN);
    if (frame_id == (uint32_t)cal->mon->sensor_id) {
        ev = mon_sensor(m, cal, dlc, data, now_ms);
    } else if (frame_id == (uint32_t)cal->mon->status_id) {
        ev = mon_status(m, cal, dlc, data, now_ms);
    } else {
        m->mi.n_unknown = idm_sat_add(m->mi.n_unknown, 1);
        ev = 0u;
    }
    m->out.events = (uint8_t)ev;
    return ev;
}

uint32_t idq_mon_tick(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t now_ms)
{
    bool timed;
    uint32_t ev;
    mon_clear_out(&m->out, IDQ_MON_K_NONE);
    ev = (m->mi.lost_failing == 2) ? mon_owed_lost(m, cal) : 0u;
    ev |= mon_on_time(m, cal, now_ms, &timed);
    if (timed) {
        ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now_ms);
        m->mi.lost_failing = 1;
    }
    m->out.events = (uint8_t)ev;
    return ev;
}

uint32_t idq_mon_poll_clear(idq_mon_t *m, const idq_mon_cal_t *cal)
{
    return mon_poll(m, cal);
}

void idq_mon_load_cleared(idq_mon_t *m, const idq_mon_cal_t *cal, const uint8_t *img, uint32_t len)
{
    uint32_t clears = m->dtc.g.clears;
    (void)idm_dtc_from_image(&m->dtc, img, len, cal->dtc);
    m->dtc.g.clears = clears + 1u;
}
