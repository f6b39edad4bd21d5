/* The monitor step (see monitor.h): the composition of firmware_py/core/monitor.py, function by function. */
#include "monitor.h"

#include <math.h>
#include <string.h>

#include "csem.h"
#include "input_check.h"
#include "supervision.h"

/* the quiet NaN of the reference (positive, no payload): <math.h>'s constant, not one that arithmetic makes (its
 * sign differs between targets) */
#define MON_NAN_F ((float)NAN)

/* raw units per physical unit of the decoded signals (the DBC's factors 0.01 kPa, 0.25 rpm, 0.001 %, 0.1 C): the
 * reference decodes raw * factor in double and hands the detectors that value rounded to float; raw / units in
 * float (one correctly rounded division) is the same float for every raw value of the 16-bit fields (the test
 * suite checks all of them), without a double */
#define MON_MAP_UNITS IDM_MON_MAP_UNITS
#define MON_SPEED_UNITS IDM_MON_SPEED_UNITS
#define MON_IAC_UNITS IDM_MON_IAC_UNITS
#define MON_COOLANT_UNITS 10.0f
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
static int32_t mon_e2e(const idm_mon_cal_t *cal, int32_t frame_id, uint32_t dlc, const uint8_t *data)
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
    if (src == IDM_MON_SRC_MODEL) {
        r = model_on;
    } else if (src == IDM_MON_SRC_LDA) {
        r = lda_on;
    } else if (src == IDM_MON_SRC_EITHER) {
        r = model_on || lda_on;
    } else {
        r = model_on && lda_on;
    }
    return r;
}

static bool mon_valve_low(int32_t src_valve, bool model_on, bool lda_on)
{
    bool r = false;
    if ((src_valve == IDM_MON_SRC_MODEL) || (src_valve == IDM_MON_SRC_EITHER)) {
        r = model_on;
    } else if (src_valve == IDM_MON_SRC_BOTH) {
        r = model_on && lda_on;
    } else {
        /* "lda" alone names no P0506 */
    }
    return r;
}

/* one DTC's decision statistic over its threshold in its mode 06 test's raw unit, over the detectors as its source
 * says: the CUSUM times its gain 1 / (h scale), the data-driven detector's latched alarm as q_lda or 0 */
static float mon_qratio(int32_t src, float s, float g, bool lda_on, float q_lda)
{
    float model = s * g;
    float lda = lda_on ? q_lda : 0.0f;
    float r;
    if (src == IDM_MON_SRC_MODEL) {
        r = model;
    } else if (src == IDM_MON_SRC_LDA) {
        r = lda;
    } else if (src == IDM_MON_SRC_EITHER) {
        r = (lda > model) ? lda : model;
    } else {
        r = (lda < model) ? lda : model;
    }
    return r;
}

typedef struct { /* a mode 06 candidate in raw units */
    int32_t r;   /* rounded */
    bool above;  /* the unrounded value above the upper limit */
    bool below;  /* ... below the lower one */
    bool nan;
} mon_cand_t;

/* floor(q + 0.5) saturated first (the comparisons before the conversion), the verdict against the raw limits */
static mon_cand_t mon_cand_f(float q, int32_t lo, int32_t hi)
{
    mon_cand_t c = {0, false, false, true};
    if (q == q) {
        c.nan = false;
        c.above = q > (float)hi;
        c.below = q < (float)lo;
        if (q >= 1.0e9f) {
            c.r = 1000000000;
        } else if (q <= -1.0e9f) {
            c.r = -1000000000;
        } else {
            float y = q + 0.5f;
            int32_t t = (int32_t)y; /* truncates towards zero; exact: |y| < 2**24 or y is an integer */
            if ((float)t > y) {
                t -= 1;
            }
            c.r = t;
        }
    }
    return c;
}

#if IDM_WITH_ESTIMATOR
/* the fault estimator runs: enabled by the calibration and attached */
static bool mon_est_on(const idm_mon_t *m, const idm_mon_cal_t *cal)
{
    return (cal->estimator != 0) && (m->est != NULL);
}
#endif

/* idm_mon_init's status for a calibration that wants the estimator */
#if IDM_WITH_ESTIMATOR
#define MON_INIT_EST IDM_MON_INIT_OK
#else
#define MON_INIT_EST IDM_MON_INIT_NO_ESTIMATOR
#endif

/* the mode 06 indices of the estimator's magnitude tests (dtc.MONITOR_TESTS order) */
#define MON_T_VALVE_EST 4
#define MON_T_VALVE_LOW_EST 5
#define MON_T_PRESSURE_EST 6

/* test t's (dtc.MONITOR_TESTS order) raw candidate to the DTC memory; the clip / refusal counters */
static void mon_set06(idm_mon_t *m, const idm_mon_cal_t *cal, int32_t t, mon_cand_t c)
{
    int32_t status = IDM_MON_REFUSED;
    if (!c.nan) {
        status = idm_dtc_set_monitor_raw(&m->dtc, cal->dtc, cal->row[t], c.r, c.above, c.below, cal->lim[t][0],
                                         cal->lim[t][1]);
    }
    if ((status & IDM_MON_SATURATED) != 0) {
        m->mi.mode06_saturated = idm_sat_add(m->mi.mode06_saturated, 1);
    }
    if ((status & IDM_MON_REFUSED) != 0) {
        m->mi.mode06_refused = idm_sat_add(m->mi.mode06_refused, 1);
    }
}

/* test t's float candidate q, already in its raw unit (one product in float), rounded */
static void mon_set06_f(idm_mon_t *m, const idm_mon_cal_t *cal, int32_t t, float q)
{
    mon_set06(m, cal, t, mon_cand_f(q, cal->lim[t][0], cal->lim[t][1]));
}

static void mon_mode06(idm_mon_t *m, const idm_mon_cal_t *cal, int32_t idx, uint32_t now)
{
    int32_t src_v = cal->src_valve;
    bool lda_v = m->l_si.alarm_v >= 0;
#if IDM_WITH_ESTIMATOR
    bool est = mon_est_on(m, cal);
#endif
    if (idx == IDM_DTC_VALVE) {
        float q;
#if IDM_WITH_ESTIMATOR
        if ((src_v == IDM_MON_SRC_EST) && est) {
            q = m->est->st.cv * cal->ge_valve;
        } else
#endif
        {
            q = mon_qratio(src_v, m->m_st.cv.s, cal->g_valve, lda_v, cal->q_lda_valve);
        }
        mon_set06_f(m, cal, idx, q);
    } else if (idx == IDM_DTC_PRESSURE) {
        float a;
        float b;
#if IDM_WITH_ESTIMATOR
        if ((cal->src_pressure == IDM_MON_SRC_EST) && est) {
            a = m->est->st.cp * cal->ge_pressure;
            b = m->est->st.cpl * cal->ge_pressure_low;
        } else
#endif
        {
            bool lda_p = m->l_si.alarm_p >= 0;
            a = mon_qratio(cal->src_pressure, m->m_st.cp.s, cal->g_pressure, lda_p, cal->q_lda_pressure);
            b = mon_qratio(cal->src_pressure, m->m_st.cpl.s, cal->g_pressure_low, lda_p, cal->q_lda_pressure);
        }
        mon_set06_f(m, cal, idx, (b > a) ? b : a);
    } else if (idx == IDM_DTC_VALVE_LOW) {
        int32_t src = (src_v == IDM_MON_SRC_EITHER) ? IDM_MON_SRC_MODEL : src_v;
        float q;
        if (src == IDM_MON_SRC_LDA) {
            q = 0.0f;
#if IDM_WITH_ESTIMATOR
        } else if ((src == IDM_MON_SRC_EST) && est) {
            q = m->est->st.cvl * cal->ge_valve_low;
#endif
        } else {
            q = mon_qratio(src, m->m_st.cvl.s, cal->g_valve_low, lda_v, cal->q_lda_valve);
        }
        mon_set06_f(m, cal, idx, q);
    } else { /* the gap test counts whole ms (1 ms per bit) */
        mon_cand_t c;
        c.r = (m->sup.timed_out != 0) ? idm_elapsed_ms(now, m->sup.last_rx_ms) : m->mi.gap_ms;
        c.above = c.r > cal->lim[idx][1];
        c.below = c.r < cal->lim[idx][0];
        c.nan = false;
        mon_set06(m, cal, idx, c);
    }
#if IDM_WITH_ESTIMATOR
    if (est && (idx != IDM_DTC_LOST_COMM)) { /* the estimated magnitude against the entry's side */
        if (idx == IDM_DTC_VALVE) {
            mon_set06_f(m, cal, MON_T_VALVE_EST, m->est->st.fv_hat * cal->q_valve_est);
        } else if (idx == IDM_DTC_VALVE_LOW) {
            mon_set06_f(m, cal, MON_T_VALVE_LOW_EST, m->est->st.fv_hat * cal->q_valve_low_est);
        } else {
            mon_set06_f(m, cal, MON_T_PRESSURE_EST, m->est->st.fp_hat * cal->q_pressure_est);
        }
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

#if IDM_WITH_ESTIMATOR
/* a freeze frame's estimate field (0.01 unit per bit, -32767 .. 32767) of an estimate: one product and
 * floor(. + 0.5) in float, saturated (the comparisons before the conversion); NaN: IDM_FF_NA */
static int32_t mon_ff_est(float x)
{
    int32_t r = IDM_FF_NA;
    if (x == x) {
        float q = x * 100.0f;
        if (q >= 32767.0f) {
            r = 32767;
        } else if (q <= -32767.0f) {
            r = -32767;
        } else {
            float y = q + 0.5f;
            int32_t t = (int32_t)y; /* truncates towards zero; exact: |y| < 2**24 */
            if ((float)t > y) {
                t -= 1;
            }
            r = t;
        }
    }
    return r;
}
#endif

static uint32_t mon_report(idm_mon_t *m, const idm_mon_cal_t *cal, int32_t idx, bool failed, uint32_t now)
{
    /* the freeze-frame values of a report without any received value (and of every passing report: the DTC
     * memory reads the values of failing reports only) */
    static const idm_dtc_ff_t mon_ff_none = {0, 0, 0, 0, -40, IDM_FF_NA, IDM_FF_NA};
    uint32_t gen = m->dtc.g.gen;
    idm_dtc_ff_t ff;
    const idm_dtc_ff_t *ffp = &mon_ff_none; /* a passing report: no copy of the values it does not read */
    mon_mode06(m, cal, idx, now);
    if (failed) { /* the DTC memory reads the freeze-frame values of failing reports only */
        ff = mon_ff_none;
        ffp = &ff;
        if (m->mi.have_sensor != 0u) {
            int32_t iac = (int32_t)m->mi.iac_raw;
            ff.map = (int32_t)m->mi.map_raw;
            ff.rpm = (m->mi.rpm_raw > 0) ? m->mi.rpm_raw : 0;
            ff.iac = (iac + 5) / 10;
        }
        if (m->mi.have_status != 0u) {
            ff.coolant = mon_ff_coolant(m->mi.coolant_raw);
        }
#if IDM_WITH_ESTIMATOR
        if (mon_est_on(m, cal)) { /* the estimates: not available while the estimator does not run */
            ff.fv = mon_ff_est(m->est->st.fv_hat);
            ff.fp = mon_ff_est(m->est->st.fp_hat);
        }
#endif
    }
    (void)idm_dtc_report_raw(&m->dtc, cal->dtc, idx, failed, now, ffp);
    return (m->dtc.g.gen != gen) ? IDM_MON_EV_DTC : 0u;
}

static void mon_reset_detectors(idm_mon_t *m, const idm_mon_cal_t *cal, bool restore, const float *learned,
                                const float *lda_learned)
{
    idm_ic_reset(&m->ic);
    if (restore && (cal->keep_learned != 0)) {
        idm_mfdi_reset_learned(&m->m_st, &m->m_ist, cal->mfdi, cal->mfdi_i, learned);
        idm_lda_reset_learned(&m->l_sf, &m->l_si, cal->lda, cal->lda_i, lda_learned);
    } else {
        idm_mfdi_reset(&m->m_st, &m->m_ist);
        idm_lda_init(&m->l_sf, &m->l_si, cal->lda, cal->lda_i);
    }
}

static void mon_resync_detectors(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    float learned_now[IDM_MFDI_NL]; /* what the detectors learned so far (on the stack: a resync is rare) */
    float lda_learned_now[IDM_LDA_NL];
    idm_mfdi_learned(&m->m_st, &m->m_ist, cal->mfdi, cal->mfdi_i, learned_now);
    idm_lda_learned(&m->l_sf, &m->l_si, cal->lda, cal->lda_i, lda_learned_now);
    mon_reset_detectors(m, cal, true, learned_now, lda_learned_now);
}

static uint32_t mon_poll(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    uint32_t ev = 0u;
    uint32_t n = m->dtc.g.clears;
    if (n != m->mi.clears_seen) {
        m->mi.clears_seen = n;
        if (cal->keep_learned != 0) {
            (void)memset(m->learned, 0, sizeof(m->learned));
            (void)memset(m->lda_learned, 0, sizeof(m->lda_learned));
#if IDM_WITH_ESTIMATOR
            if (m->est != NULL) { /* (the estimator keeps running: a clear does not change the engine) */
                (void)memset(m->est->learned, 0, sizeof(m->est->learned));
            }
#endif
            m->mi.learned_gen = idm_sat_add(m->mi.learned_gen, 1);
            idm_mfdi_reset(&m->m_st, &m->m_ist);
            ev = IDM_MON_EV_LEARNED;
        }
    }
    return ev;
}

/* U0100's failing report that the sensor frame ending a silence left to the next call (a tick, a sensor frame or
 * a good status frame: monitor._owed_lost), made first, at that frame's time and with the silence's length */
static uint32_t mon_owed_lost(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    m->mi.lost_failing = 1u;
    return mon_report(m, cal, IDM_DTC_LOST_COMM, true, m->mi.last_sensor_ms);
}

/* silence: U0100 fails, the detectors freeze (monitor._on_time, whose U0100 reports the callers make);
 * *timed: the stream is timed out at now */
static uint32_t mon_on_time(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t now, bool *timed)
{
    uint32_t ev = 0u;
    m->mi.last_now_ms = now;
    *timed = idm_sup_step_time(&m->sup, cal->sup, now) != 0;
    if (*timed && (m->mi.frozen == 0u)) {
        m->mi.frozen = 1u;
        ev = IDM_MON_EV_TIMEOUT;
    }
    return ev;
}

static int32_t mon_lda_dec(const idm_lda_istate_t *l_si)
{
    int32_t dec = 0;
    if (l_si->alarm_v >= 0) {
        dec |= IDM_MON_DEC_LDA_VALVE;
    }
    if (l_si->alarm_p >= 0) {
        dec |= IDM_MON_DEC_LDA_PRESSURE;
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

#if IDM_WITH_ESTIMATOR
static int32_t mon_est_dec(int32_t eb)
{
    int32_t dec = 0;
    if ((eb & IDM_FE_D_VALVE) != 0) {
        dec |= IDM_MON_DEC_EST_VALVE;
    }
    if ((eb & IDM_FE_D_PRESS) != 0) {
        dec |= IDM_MON_DEC_EST_PRESSURE;
    }
    if ((eb & IDM_FE_D_VALVE_LOW) != 0) {
        dec |= IDM_MON_DEC_EST_VALVE_LOW;
    }
    return dec;
}

/* a frame's decisions with the fault estimator enabled: each DTC from its source; held while a detector that is
 * a source holds; the valve test suspended by its source's enable conditions (monitor._decide_est) */
static void mon_decide_est(const idm_mon_cal_t *cal, int32_t mb, int32_t eb, bool lda_v, bool lda_p, mon_dec_t *d)
{
    int32_t src_v = cal->src_valve;
    int32_t src_p = cal->src_pressure;
    bool model_held = (mb & (IDM_MFDI_D_HOLD | IDM_MFDI_D_REJECTED)) != 0;
    bool est_held = (eb & (IDM_FE_D_HOLD | IDM_FE_D_REJECTED)) != 0;
    if (src_v == IDM_MON_SRC_EST) {
        d->valve = (eb & IDM_FE_D_VALVE) != 0;
        d->v_low = (eb & IDM_FE_D_VALVE_LOW) != 0;
        d->suspended = (eb & IDM_FE_D_SUSP) != 0;
    } else {
        d->valve = mon_combine(src_v, (mb & IDM_MFDI_D_VALVE) != 0, lda_v);
        d->v_low = mon_valve_low(src_v, (mb & IDM_MFDI_D_VALVE_LOW) != 0, lda_v);
        d->suspended = ((mb & IDM_MFDI_D_SUSP) != 0) && (src_v != IDM_MON_SRC_LDA);
    }
    if (src_p == IDM_MON_SRC_EST) {
        d->press = (eb & IDM_FE_D_PRESS) != 0;
    } else {
        d->press = mon_combine(src_p, (mb & IDM_MFDI_D_PRESS) != 0, lda_p);
    }
    d->held = (((src_v != IDM_MON_SRC_EST) || (src_p != IDM_MON_SRC_EST)) && model_held) ||
              (((src_v == IDM_MON_SRC_EST) || (src_p == IDM_MON_SRC_EST)) && est_held);
}
#endif

/* the periodic reports queued at once every report_ms (mi.report_pending: one bit per DTC entry) */
#define MON_R_VALVE (1u << (uint32_t)IDM_DTC_VALVE)
#define MON_R_PRESSURE (1u << (uint32_t)IDM_DTC_PRESSURE)
#define MON_R_LOST (1u << (uint32_t)IDM_DTC_LOST_COMM)
#define MON_R_VALVE_LOW (1u << (uint32_t)IDM_DTC_VALVE_LOW)
#define MON_R_ALL (MON_R_VALVE | MON_R_PRESSURE | MON_R_LOST | MON_R_VALVE_LOW)
/* the last frame that wanted a report made none (a data-driven frame evaluation): the next one does */
#define MON_R_WAIT 16u

/* at most one test result of this frame to the DTC memory (monitor._reports): the first of P0507, P0506 (unless
 * the valve test is suspended), P0106 (unless the tests are held), U0100 passing that is wanted: its decision
 * changed since its last report, its periodic report is pending, or (U0100) it failed since */
static uint32_t mon_reports(idm_mon_t *m, const idm_mon_cal_t *cal, const mon_dec_t *d, uint32_t now)
{
    uint32_t ev = 0u;
    uint32_t pend = (uint32_t)m->mi.report_pending & MON_R_ALL; /* (MON_R_WAIT cleared: this frame runs the queue) */
    bool valve_go = (!d->held) && (!d->suspended);
    int32_t idx = -1;
    bool failed = false;
    if (d->due) {
        pend = MON_R_ALL;
        m->mi.last_report_ms = now;
        m->mi.have_report = 1u;
    }
    if (d->held) {
        pend &= MON_R_LOST;
    } else if (d->suspended) {
        pend &= ~(MON_R_VALVE | MON_R_VALVE_LOW);
    } else {
        /* every pending report can be made */
    }
    if (valve_go && (((pend & MON_R_VALVE) != 0u) || (d->valve != (m->mi.last_valve != 0u)))) {
        idx = IDM_DTC_VALVE;
        failed = d->valve;
        m->mi.last_valve = d->valve ? 1u : 0u;
    } else if (valve_go && (((pend & MON_R_VALVE_LOW) != 0u) || (d->v_low != (m->mi.last_valve_low != 0u)))) {
        idx = IDM_DTC_VALVE_LOW;
        failed = d->v_low;
        m->mi.last_valve_low = d->v_low ? 1u : 0u;
    } else if ((!d->held) && (((pend & MON_R_PRESSURE) != 0u) || (d->press != (m->mi.last_press != 0u)))) {
        idx = IDM_DTC_PRESSURE;
        failed = d->press;
        m->mi.last_press = d->press ? 1u : 0u;
    } else if (((pend & MON_R_LOST) != 0u) || (m->mi.lost_failing != 0u)) {
        idx = IDM_DTC_LOST_COMM;
        m->mi.lost_failing = 0u;
    } else {
        /* nothing wanted */
    }
    if (idx >= 0) {
        pend &= ~(1u << (uint32_t)idx);
        ev = mon_report(m, cal, idx, failed, now);
    }
    m->mi.report_pending = (uint8_t)pend; /* MON_R_ALL at most */
    return ev;
}

static void mon_clear_out(idm_mon_out_t *o, int32_t kind)
{
    o->kind = (int8_t)kind;
    o->verdict = -1;
    o->model_bits = 0u;
    o->lda_bits = 0u;
    o->dec_bits = 0u;
    o->valve = 0u;
    o->pressure = 0u;
    o->valve_low = 0u;
    o->valve_suspended = 0u;
    o->events = 0u;
    o->est_bits = 0u;
}

static uint32_t mon_sensor(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t dlc, const uint8_t *data,
                           uint32_t now)
{
    /* a frame that makes U0100's report owed by an earlier frame makes no other report (monitor._sensor) */
    bool owed = m->mi.lost_failing == 2u;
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
    m->mi.last_now_ms = now; /* mon_on_time and mon_poll written out: every frame runs them */
    silent = idm_sup_step_time(&m->sup, cal->sup, now) != 0;
    if (silent && (m->mi.frozen == 0u)) {
        m->mi.frozen = 1u;
        ev |= IDM_MON_EV_TIMEOUT;
    }
    if (m->dtc.g.clears != m->mi.clears_seen) {
        ev |= mon_poll(m, cal);
    }
    m->out.kind = (int8_t)IDM_MON_K_SENSOR;
    e2e = mon_e2e(cal, cal->sensor_id, dlc, data);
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
            m->mi.lost_failing = owed ? 3u : 2u; /* 3: it would end a second silence, the first's report made */
        } else {
            ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now);
            m->mi.lost_failing = 1u;
        }
    }
    silent = silent || owed;
    had_prev = m->sup.last_counter >= 0;
    prev_rx = m->sup.last_rx_ms;
    v = idm_sup_step_frame(&m->sup, cal->sup, now, e2e, counter, flags);
    m->out.verdict = (int8_t)v;
    if (v < IDM_V_REJ_DLC) {
        m->mi.gap_ms = had_prev ? idm_elapsed_ms(now, prev_rx) : 0;
        m->mi.last_sensor_ms = now;
        m->mi.have_sensor = 1u;
        m->mi.map_raw = (uint16_t)m_raw; /* 0 .. 65535, -32768 .. 32767, 0 .. 65535: the fields' ranges */
        m->mi.rpm_raw = (int16_t)s_raw;
        m->mi.iac_raw = (uint16_t)i_raw;
        if ((v == IDM_V_RESYNC) || (m->mi.frozen != 0u)) {
            mon_resync_detectors(m, cal);
            m->mi.frozen = 0u;
            ev |= IDM_MON_EV_RESYNC;
        }
    }
    /* lost_failing 3: it ends a second silence with no call since the first ended; it made that one's owed report
     * and resynchronised the detectors, it owes its own, and its sample goes to no detector (monitor._sensor) */
    if ((v >= IDM_V_REJ_DLC) || (m->mi.lost_failing == 3u)) {
        if (m->mi.lost_failing >= 2u) {
            if (v >= IDM_V_REJ_DLC) { /* a repeated counter: the silence goes on, the report on this frame */
                ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now);
                m->mi.lost_failing = 1u;
            } else {
                m->mi.lost_failing = 2u;
            }
        }
        mon_clear_out(&m->out, IDM_MON_K_SENSOR); /* (the verdict again, and the data-driven decisions) */
        m->out.verdict = (int8_t)v;
        m->out.dec_bits = (uint8_t)mon_lda_dec(&m->l_si);
    } else {
        int32_t tk;
        float y1f;
        float y2f;
        float thf;
        int32_t mb;
        int32_t lb;
        int32_t dec;
        int32_t src_v = cal->src_valve;
        bool lda_v;
        bool lda_p;
        mon_dec_t d;
        tk = m->sup.tick;
        /* the detectors get the samples in their float type */
        y1f = (float)m_raw / MON_MAP_UNITS;
        y2f = (float)s_raw / MON_SPEED_UNITS;
        thf = (float)i_raw / MON_IAC_UNITS;
        mb = idm_mfdi_step(&m->m_st, &m->m_ist, cal->mfdi, cal->mfdi_i, y1f, y2f, thf, tk);
        lb = idm_lda_step(&m->l_sf, &m->l_si, cal->lda, cal->lda_i, &m->ic, cal->ic, y1f, y2f, thf, tk);
        m->out.model_bits = (uint8_t)mb;
        m->out.lda_bits = (uint8_t)lb;
        if ((lb & (IDM_LDA_ST_ALARM_V | IDM_LDA_ST_ALARM_P)) != 0) {
            m->mi.alarms = idm_sat_add(m->mi.alarms, 1);
            ev |= IDM_MON_EV_ALARM;
        }
        lda_v = m->l_si.alarm_v >= 0;
        lda_p = m->l_si.alarm_p >= 0;
        dec = mon_lda_dec(&m->l_si);
        if ((mb & IDM_MFDI_D_VALVE) != 0) {
            dec |= IDM_MON_DEC_MODEL_VALVE;
        }
        if ((mb & IDM_MFDI_D_PRESS) != 0) {
            dec |= IDM_MON_DEC_MODEL_PRESSURE;
        }
        if ((mb & IDM_MFDI_D_VALVE_LOW) != 0) {
            dec |= IDM_MON_DEC_MODEL_VALVE_LOW;
        }
        m->out.est_bits = 0u; /* (the accepted frame's output: every other field is written below) */
#if IDM_WITH_ESTIMATOR
        if (mon_est_on(m, cal)) { /* the fault estimator, and the decisions where it is a source */
            int32_t eb = idm_fe_step(&m->est->st, &m->est->ist, cal->fe, cal->fe_i, y1f, y2f, thf, tk);
            m->out.est_bits = (uint8_t)eb;
            dec |= mon_est_dec(eb);
            mon_decide_est(cal, mb, eb, lda_v, lda_p, &d);
        } else
#endif
        { /* the paper's two detectors only (the default) */
            d.valve = mon_combine(src_v, (mb & IDM_MFDI_D_VALVE) != 0, lda_v);
            d.v_low = mon_valve_low(src_v, (mb & IDM_MFDI_D_VALVE_LOW) != 0, lda_v);
            d.press = mon_combine(cal->src_pressure, (mb & IDM_MFDI_D_PRESS) != 0, lda_p);
            d.held = (mb & (IDM_MFDI_D_HOLD | IDM_MFDI_D_REJECTED)) != 0;
            d.suspended = ((mb & IDM_MFDI_D_SUSP) != 0) && (src_v != IDM_MON_SRC_LDA);
        }
        m->out.dec_bits = (uint8_t)dec;
        m->out.valve = d.valve ? 1u : 0u;
        m->out.pressure = d.press ? 1u : 0u;
        m->out.valve_low = d.v_low ? 1u : 0u;
        m->out.valve_suspended = d.suspended ? 1u : 0u;
        d.due = (m->mi.have_report == 0u) || (idm_elapsed_ms(now, m->mi.last_report_ms) >= cal->report_ms);
        d.changed = (d.valve != (m->mi.last_valve != 0u)) || (d.press != (m->mi.last_press != 0u)) ||
                    (d.v_low != (m->mi.last_valve_low != 0u));
        /* none on a frame that resynchronised the detectors (a counter jump; the end of a silence is silent):
         * the wanted reports wait for the next frame (monitor._sensor) */
        if ((!silent) && ((ev & IDM_MON_EV_RESYNC) == 0u) &&
            (d.due || (m->mi.lost_failing != 0u) || (m->mi.report_pending != 0u) || (d.changed && !d.held))) {
            /* none on a frame on which the data-driven detector evaluated a frame or closed a half-frame (its
             * current half empty after it): they wait one frame at most (the next frame runs the queue, which
             * clears MON_R_WAIT: monitor._sensor) */
            if ((((lb & IDM_LDA_ST_FRAME) != 0) || (m->l_si.n_cur == 0)) &&
                (((uint32_t)m->mi.report_pending & MON_R_WAIT) == 0u)) {
                m->mi.report_pending = (uint8_t)(m->mi.report_pending | MON_R_WAIT);
            } else {
                ev |= mon_reports(m, cal, &d, now);
            }
        }
    }
    return ev;
}

static uint32_t mon_end_cycle(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    uint32_t gen = m->dtc.g.gen;
    bool warm_up = ((m->mi.coolant_max_raw - m->mi.coolant_min_raw) >= cal->warmup_rise_raw) &&
                   (m->mi.coolant_max_raw >= cal->warmup_min_raw);
    uint32_t ev;
    if (m->dtc.g.in_cycle != 0) {
        uint32_t dtc_ev[IDM_N_DTC];
        idm_dtc_cycle_end(&m->dtc, cal->dtc, warm_up, dtc_ev);
    }
    m->mi.cycle_open = 0u;
    ev = IDM_MON_EV_CYCLE_END | ((m->dtc.g.gen != gen) ? IDM_MON_EV_DTC : 0u);
    if (cal->keep_learned != 0) {
        idm_mfdi_learned(&m->m_st, &m->m_ist, cal->mfdi, cal->mfdi_i, m->learned);
        idm_lda_learned(&m->l_sf, &m->l_si, cal->lda, cal->lda_i, m->lda_learned);
#if IDM_WITH_ESTIMATOR
        if (mon_est_on(m, cal)) {
            idm_fe_learned(&m->est->st, &m->est->ist, cal->fe, m->est->learned);
        }
#endif
        m->mi.learned_gen = idm_sat_add(m->mi.learned_gen, 1);
        ev |= IDM_MON_EV_LEARNED;
    }
    return ev;
}

static uint32_t mon_start_cycle(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t cycle_id)
{
    uint32_t gen = m->dtc.g.gen;
    uint32_t dtc_ev[IDM_N_DTC];
    idm_dtc_cycle_start(&m->dtc, cal->dtc, cycle_id, dtc_ev);
    m->mi.cycle_open = 1u;
    m->mi.coolant_min_raw = MON_COOLANT_NONE_MIN;
    m->mi.coolant_max_raw = MON_COOLANT_NONE_MAX;
    mon_reset_detectors(m, cal, true, m->learned, m->lda_learned);
#if IDM_WITH_ESTIMATOR
    if (mon_est_on(m, cal)) { /* the estimator from its learned values (its key-on check decides what stays) */
        if (cal->keep_learned != 0) {
            idm_fe_reset_learned(&m->est->st, &m->est->ist, cal->fe, m->est->learned);
        } else {
            idm_fe_reset(&m->est->st, &m->est->ist);
        }
    }
#endif
    m->mi.frozen = 0u;
    return IDM_MON_EV_CYCLE_START | ((m->dtc.g.gen != gen) ? IDM_MON_EV_DTC : 0u);
}

static uint32_t mon_status(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t dlc, const uint8_t *data,
                           uint32_t now)
{
    uint32_t ev = 0u;
    m->out.kind = (int8_t)IDM_MON_K_STATUS;
    m->mi.n_status = idm_sat_add(m->mi.n_status, 1);
    if (mon_e2e(cal, cal->status_id, dlc, data) != IDM_E2E_OK) {
        m->mi.n_status_bad = idm_sat_add(m->mi.n_status_bad, 1);
    } else {
        uint32_t flags = ((uint32_t)data[1] >> 4u) & 0xFu;
        int32_t cyc = (int32_t)mon_u16(&data[2]);
        int32_t c_raw = mon_s16(&data[4]);
        bool ignition = (flags & 1u) != 0u;
        if (m->mi.lost_failing == 2u) { /* owed by the frame that ended a silence: in its cycle */
            ev = mon_owed_lost(m, cal);
        }
        ev |= mon_poll(m, cal);
        m->mi.last_now_ms = now;
        m->mi.last_status_ms = now;
        m->mi.have_status = 1u;
        m->mi.coolant_raw = (int16_t)c_raw; /* a signed 16-bit field */
        m->mi.engine_running = 0u;
        if ((flags & 2u) != 0u) {
            m->mi.engine_running = 1u;
        }
        if (ignition) {
            if ((m->mi.cycle_open != 0u) && (0 <= m->mi.op_cycle) && (m->mi.op_cycle != cyc)) {
                ev |= mon_end_cycle(m, cal); /* a new cycle without the ignition-off frame in between */
            }
            if (m->mi.cycle_open == 0u) {
                ev |= mon_start_cycle(m, cal, (uint32_t)cyc);
            }
        } else if (m->mi.cycle_open != 0u) {
            ev |= mon_end_cycle(m, cal);
        } else {
            /* ignition off outside a cycle: nothing to end */
        }
        m->mi.op_cycle = cyc;
        if (m->mi.cycle_open != 0u) {
            if (c_raw < m->mi.coolant_min_raw) {
                m->mi.coolant_min_raw = (int16_t)c_raw;
            }
            if (c_raw > m->mi.coolant_max_raw) {
                m->mi.coolant_max_raw = (int16_t)c_raw;
            }
        }
        idm_sup_set_ignition(&m->sup, ignition);
    }
    return ev;
}

#if IDM_WITH_UDS /* the manufacturer DIDs' counters: service 22's (FD00, FD03, FD04), the UDS option's */
static int32_t mon_sat_i32(int32_t x)
{
    return (x < 0) ? 0 : x; /* the counters are saturating int32 already; negative never occurs */
}

static int32_t mon_sum_sat(int32_t a, int32_t b)
{
    return idm_sat_add(a, b);
}

static void mon_live_counters(const idm_mon_t *m, idm_live_i_t *li)
{
    const idm_sup_state_t *s = &m->sup;
    li->have_supervision = 1;
    li->have_enable = 1;
    li->frames_rx = mon_sat_i32(s->n_rx);
    li->frames_rejected = mon_sum_sat(mon_sum_sat(mon_sum_sat(s->n_dlc, s->n_crc), s->n_repeated), s->n_range);
    li->frame_gaps = mon_sum_sat(mon_sum_sat(s->n_timeouts, s->n_resync), s->n_late);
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
    li->valve_frames_tested = m->m_ist.n_tested;
    li->valve_frames_suspended = m->m_ist.n_susp;
}
#endif

void idm_mon_live(const idm_mon_t *m, const idm_mon_cal_t *cal, idm_live_f_t *lf, idm_live_i_t *li)
{
    uint32_t now = m->mi.last_now_ms;
    bool sensors_stale = (m->mi.have_sensor == 0u) || (idm_elapsed_ms(now, m->mi.last_sensor_ms) > cal->stale_ms) ||
                         (m->mi.frozen != 0u);
    bool status_stale = (m->mi.have_status == 0u) || (idm_elapsed_ms(now, m->mi.last_status_ms) > cal->stale_ms);
    float nan_f = MON_NAN_F;
#if IDM_WITH_UDS
    mon_live_counters(m, li);
#else /* the counters' only reader is service 22: zeros (have_supervision, have_enable 0: not available) */
    (void)memset(li, 0, sizeof(*li));
#endif
    if (sensors_stale) {
        lf->map_kpa = nan_f;
        lf->rpm = nan_f;
        lf->iac_pct = nan_f;
    } else {
        lf->map_kpa = (float)m->mi.map_raw / MON_MAP_UNITS;
        lf->rpm = (float)m->mi.rpm_raw / MON_SPEED_UNITS;
        lf->iac_pct = (float)m->mi.iac_raw / MON_IAC_UNITS;
    }
    if (status_stale) {
        lf->coolant_c = nan_f;
        lf->speed_kph = nan_f;
        li->engine_running = 0;
    } else {
        lf->coolant_c = (float)m->mi.coolant_raw / MON_COOLANT_UNITS;
        lf->speed_kph = 0.0f; /* no speed signal on this bus: the idle monitor's vehicle stands */
        li->engine_running = (int32_t)m->mi.engine_running;
    }
}


int32_t idm_mon_init(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    int32_t status = IDM_MON_INIT_OK;
    (void)memset(m, 0, sizeof(*m));
    idm_dtc_init(&m->dtc);
    m->mi.clears_seen = m->dtc.g.clears;
    idm_sup_reset(&m->sup);
    m->mi.coolant_min_raw = MON_COOLANT_NONE_MIN;
    m->mi.coolant_max_raw = MON_COOLANT_NONE_MAX;
    m->mi.op_cycle = -1;
    idm_ic_reset(&m->ic);
    idm_mfdi_reset(&m->m_st, &m->m_ist);
    idm_lda_init(&m->l_sf, &m->l_si, cal->lda, cal->lda_i);
    m->out.verdict = -1;
    if ((cal->estimator != 0) || (cal->src_valve == IDM_MON_SRC_EST) || (cal->src_pressure == IDM_MON_SRC_EST)) {
        status = MON_INIT_EST; /* a build without the estimator refuses the calibration's wish for it */
    }
    return status;
}

#if IDM_WITH_ESTIMATOR
void idm_mon_attach_estimator(idm_mon_t *m, idm_fe_t *est)
{
    m->est = est;
    if (est != NULL) { /* a fresh estimator: no state, no learned values */
        idm_fe_reset(&est->st, &est->ist);
        (void)memset(est->learned, 0, sizeof(est->learned));
    }
}
#endif

uint32_t idm_mon_step(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t frame_id, uint32_t dlc, const uint8_t *data,
                      uint32_t now_ms)
{
    uint32_t ev;
    if (frame_id == (uint32_t)cal->sensor_id) {
        ev = mon_sensor(m, cal, dlc, data, now_ms); /* it writes every field of the output itself */
    } else {
        mon_clear_out(&m->out, IDM_MON_K_UNKNOWN);
        if (frame_id == (uint32_t)cal->status_id) {
            ev = mon_status(m, cal, dlc, data, now_ms);
        } else {
            m->mi.n_unknown = idm_sat_add(m->mi.n_unknown, 1);
            ev = 0u;
        }
    }
    m->out.events = (uint8_t)ev;
    return ev;
}

uint32_t idm_mon_tick(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t now_ms)
{
    bool timed;
    uint32_t ev;
    mon_clear_out(&m->out, IDM_MON_K_NONE);
    ev = (m->mi.lost_failing == 2u) ? mon_owed_lost(m, cal) : 0u;
    ev |= mon_on_time(m, cal, now_ms, &timed);
    if (timed) {
        ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now_ms);
        m->mi.lost_failing = 1u;
    }
    m->out.events = (uint8_t)ev;
    return ev;
}

uint32_t idm_mon_poll_clear(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    return mon_poll(m, cal);
}
