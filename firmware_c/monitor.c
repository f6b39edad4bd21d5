/* The monitor step (see monitor.h): the composition of firmware_py/core/monitor.py, function by function. */
#include "monitor.h"

#include <math.h>
#include <string.h>

#include "csem.h"
#include "input_check.h"
#include "supervision.h"

#define MON_INF (1.0e308 * 10.0)

/* the quiet NaN of the reference (positive, no payload): <math.h>'s constant, not one that arithmetic makes (its
 * sign differs between targets) */
#define MON_NAN_F ((float)NAN)
#define MON_NAN_D ((double)NAN)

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

/* decision statistic / threshold of one DTC (double), over the detectors as its source says */
static double mon_ratio(int32_t src, const idm_cusum_state_t *cs, const idm_cusum_cal_t *cc, int32_t lda_alarm)
{
    double model = (double)cs->s / (double)cc->h;
    double lda = (lda_alarm >= 0) ? 2.0 : 0.0;
    double r;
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

static void mon_mode06(idm_mon_t *m, const idm_mon_cal_t *cal, int32_t idx, uint32_t now)
{
    const idm_mfdi_cal_t *mc = cal->mfdi;
    int32_t src_v = cal->src_valve;
    int32_t status;
    double value;
    if (idx == IDM_DTC_VALVE) {
        value = mon_ratio(src_v, &m->m_st.cv, &mc->cv, m->l_si.alarm_v);
    } else if (idx == IDM_DTC_PRESSURE) {
        double a = mon_ratio(cal->src_pressure, &m->m_st.cp, &mc->cp, m->l_si.alarm_p);
        double b = mon_ratio(cal->src_pressure, &m->m_st.cpl, &mc->cpl, m->l_si.alarm_p);
        value = (b > a) ? b : a;
    } else if (idx == IDM_DTC_VALVE_LOW) {
        int32_t src = (src_v == IDM_MON_SRC_EITHER) ? IDM_MON_SRC_MODEL : src_v;
        value = (src == IDM_MON_SRC_LDA) ? 0.0 : mon_ratio(src, &m->m_st.cvl, &mc->cvl, m->l_si.alarm_v);
    } else if (m->sup.timed_out != 0) {
        value = (double)idm_elapsed_ms(now, m->sup.last_rx_ms);
    } else {
        value = (double)m->mi.gap_ms;
    }
    status = idm_dtc_set_monitor_result(&m->dtc, cal->dtc, cal->mid_tid[idx][0], cal->mid_tid[idx][1], value,
                                        cal->lim[idx][0], cal->lim[idx][1]);
    if ((status & IDM_MON_SATURATED) != 0) {
        m->mi.mode06_saturated = idm_sat_add(m->mi.mode06_saturated, 1);
    }
    if ((status & IDM_MON_REFUSED) != 0) {
        m->mi.mode06_refused = idm_sat_add(m->mi.mode06_refused, 1);
    }
}

static uint32_t mon_report(idm_mon_t *m, const idm_mon_cal_t *cal, int32_t idx, bool failed, uint32_t now)
{
    uint32_t gen = m->dtc.g.gen;
    mon_mode06(m, cal, idx, now);
    (void)idm_dtc_report(&m->dtc, cal->dtc, idx, failed, now, m->mf.map_kpa, m->mf.rpm, m->mf.speed_kph,
                         m->mf.iac_pct, m->mf.coolant_c);
    return (m->dtc.g.gen != gen) ? IDM_MON_EV_DTC : 0u;
}

static void mon_reset_detectors(idm_mon_t *m, const idm_mon_cal_t *cal, bool restore, const float *learned,
                                const float *lda_learned)
{
    idm_ic_reset(&m->ic);
    if (restore && (cal->keep_learned != 0)) {
        idm_mfdi_reset_learned(&m->m_st, &m->m_ist, cal->mfdi, learned);
        idm_lda_reset_learned(&m->l_sf, &m->l_si, cal->lda, lda_learned);
    } else {
        idm_mfdi_reset(&m->m_st, &m->m_ist);
        idm_lda_init(&m->l_sf, &m->l_si, cal->lda);
    }
}

static void mon_resync_detectors(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    idm_mfdi_learned(&m->m_st, &m->m_ist, cal->mfdi, m->learned_now);
    idm_lda_learned(&m->l_sf, &m->l_si, cal->lda, m->lda_learned_now);
    mon_reset_detectors(m, cal, true, m->learned_now, m->lda_learned_now);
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
            m->mi.learned_gen = idm_sat_add(m->mi.learned_gen, 1);
            idm_mfdi_reset(&m->m_st, &m->m_ist);
            ev = IDM_MON_EV_LEARNED;
        }
    }
    return ev;
}

static uint32_t mon_on_time(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t now)
{
    uint32_t ev = 0u;
    m->mi.last_now_ms = now;
    if (idm_sup_step_time(&m->sup, cal->sup, now) != 0) {
        if (m->mi.frozen == 0) {
            m->mi.frozen = 1;
            ev |= IDM_MON_EV_TIMEOUT;
        }
        ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, true, now);
        m->mi.lost_failing = 1;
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

static uint32_t mon_reports(idm_mon_t *m, const idm_mon_cal_t *cal, const mon_dec_t *d, uint32_t now)
{
    uint32_t ev = 0u;
    bool tests = (!d->held) && (d->due || d->changed);
    bool lost = d->due || (m->mi.lost_failing != 0);
    if (tests && !d->suspended) {
        ev |= mon_report(m, cal, IDM_DTC_VALVE, d->valve, now);
        ev |= mon_report(m, cal, IDM_DTC_VALVE_LOW, d->v_low, now);
    }
    if (tests) {
        ev |= mon_report(m, cal, IDM_DTC_PRESSURE, d->press, now);
    }
    if (lost) {
        ev |= mon_report(m, cal, IDM_DTC_LOST_COMM, false, now);
    }
    if (tests) {
        if (!d->suspended) {
            m->mi.last_valve = d->valve ? 1 : 0;
            m->mi.last_valve_low = d->v_low ? 1 : 0;
        }
        m->mi.last_press = d->press ? 1 : 0;
    }
    if (lost) {
        m->mi.lost_failing = 0;
    }
    if (d->due) {
        m->mi.last_report_ms = now;
        m->mi.have_report = 1;
    }
    return ev;
}

static uint32_t mon_sensor(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t dlc, const uint8_t *data,
                           uint32_t now)
{
    uint32_t ev = mon_on_time(m, cal, now);
    int32_t e2e;
    int32_t counter = 0;
    int32_t flags = 0;
    int32_t m_raw = 0;
    int32_t s_raw = 0;
    int32_t i_raw = 0;
    bool had_prev;
    uint32_t prev_rx;
    int32_t v;
    ev |= mon_poll(m, cal);
    m->out.kind = IDM_MON_K_SENSOR;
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
    had_prev = m->sup.last_counter >= 0;
    prev_rx = m->sup.last_rx_ms;
    v = idm_sup_step_frame(&m->sup, cal->sup, now, e2e, counter, flags);
    m->out.verdict = v;
    if (v >= IDM_V_REJ_DLC) {
        m->out.dec_bits = mon_lda_dec(&m->l_si);
    } else {
        int32_t tk;
        double y1;
        double y2;
        double th;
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
        m->mi.gap_ms = had_prev ? idm_elapsed_ms(now, prev_rx) : 0;
        m->mi.last_sensor_ms = now;
        m->mi.have_sensor = 1;
        if ((v == IDM_V_RESYNC) || (m->mi.frozen != 0)) {
            mon_resync_detectors(m, cal);
            m->mi.frozen = 0;
            ev |= IDM_MON_EV_RESYNC;
        }
        tk = m->sup.tick;
        y1 = (double)m_raw * cal->frames->map.factor;
        y2 = (double)s_raw * cal->frames->speed.factor;
        th = (double)i_raw * cal->frames->iac.factor;
        m->out.tick = tk;
        m->out.y1 = y1;
        m->out.y2 = y2;
        m->out.theta = th;
        m->mf.map_kpa = y1;
        m->mf.rpm = y2;
        m->mf.iac_pct = th;
        /* the detectors get the samples in their float type */
        y1f = (float)y1;
        y2f = (float)y2;
        thf = (float)th;
        mb = idm_mfdi_step(&m->m_st, &m->m_ist, cal->mfdi, y1f, y2f, thf, tk);
        lb = idm_lda_step(&m->l_sf, &m->l_si, cal->lda, &m->ic, cal->ic, y1f, y2f, thf, tk);
        m->out.model_bits = mb;
        m->out.lda_bits = lb;
        if ((lb & (IDM_LDA_ST_ALARM_V | IDM_LDA_ST_ALARM_P)) != 0) {
            m->mi.alarms = idm_sat_add(m->mi.alarms, 1);
            ev |= IDM_MON_EV_ALARM;
        }
        lda_v = m->l_si.alarm_v >= 0;
        lda_p = m->l_si.alarm_p >= 0;
        d.valve = mon_combine(src_v, (mb & IDM_MFDI_D_VALVE) != 0, lda_v);
        d.v_low = mon_valve_low(src_v, (mb & IDM_MFDI_D_VALVE_LOW) != 0, lda_v);
        d.press = mon_combine(cal->src_pressure, (mb & IDM_MFDI_D_PRESS) != 0, lda_p);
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
        m->out.dec_bits = dec;
        m->out.valve = d.valve ? 1 : 0;
        m->out.pressure = d.press ? 1 : 0;
        m->out.valve_low = d.v_low ? 1 : 0;
        d.held = (mb & (IDM_MFDI_D_HOLD | IDM_MFDI_D_REJECTED)) != 0;
        d.suspended = ((mb & IDM_MFDI_D_SUSP) != 0) && (src_v != IDM_MON_SRC_LDA);
        m->out.valve_suspended = d.suspended ? 1 : 0;
        d.due = (m->mi.have_report == 0) || (idm_elapsed_ms(now, m->mi.last_report_ms) >= cal->report_ms);
        d.changed = (d.valve != (m->mi.last_valve != 0)) || (d.press != (m->mi.last_press != 0)) ||
                    (d.v_low != (m->mi.last_valve_low != 0));
        if (d.due || (m->mi.lost_failing != 0) || (d.changed && !d.held)) {
            ev |= mon_reports(m, cal, &d, now);
        }
    }
    return ev;
}

static uint32_t mon_end_cycle(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    uint32_t gen = m->dtc.g.gen;
    bool warm_up = ((m->mf.coolant_max - m->mf.coolant_min) >= cal->warmup_rise_c) &&
                   (m->mf.coolant_max >= cal->warmup_min_c);
    uint32_t ev;
    if (m->dtc.g.in_cycle != 0) {
        idm_dtc_cycle_end(&m->dtc, cal->dtc, warm_up, m->dtc_ev);
    }
    m->mi.cycle_open = 0;
    ev = IDM_MON_EV_CYCLE_END | ((m->dtc.g.gen != gen) ? IDM_MON_EV_DTC : 0u);
    if (cal->keep_learned != 0) {
        idm_mfdi_learned(&m->m_st, &m->m_ist, cal->mfdi, m->learned);
        idm_lda_learned(&m->l_sf, &m->l_si, cal->lda, m->lda_learned);
        m->mi.learned_gen = idm_sat_add(m->mi.learned_gen, 1);
        ev |= IDM_MON_EV_LEARNED;
    }
    return ev;
}

static uint32_t mon_start_cycle(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t cycle_id)
{
    uint32_t gen = m->dtc.g.gen;
    idm_dtc_cycle_start(&m->dtc, cal->dtc, cycle_id, m->dtc_ev);
    m->mi.cycle_open = 1;
    m->mf.coolant_min = MON_INF;
    m->mf.coolant_max = -MON_INF;
    mon_reset_detectors(m, cal, true, m->learned, m->lda_learned);
    m->mi.frozen = 0;
    return IDM_MON_EV_CYCLE_START | ((m->dtc.g.gen != gen) ? IDM_MON_EV_DTC : 0u);
}

static uint32_t mon_status(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t dlc, const uint8_t *data,
                           uint32_t now)
{
    uint32_t ev = 0u;
    m->out.kind = IDM_MON_K_STATUS;
    m->mi.n_status = idm_sat_add(m->mi.n_status, 1);
    if (mon_e2e(cal, cal->status_id, dlc, data) != IDM_E2E_OK) {
        m->mi.n_status_bad = idm_sat_add(m->mi.n_status_bad, 1);
    } else {
        uint32_t flags = ((uint32_t)data[1] >> 4u) & 0xFu;
        int32_t cyc = (int32_t)mon_u16(&data[2]);
        double coolant = (double)mon_s16(&data[4]) * cal->frames->coolant.factor;
        bool ignition = (flags & 1u) != 0u;
        ev = mon_poll(m, cal);
        m->mi.last_now_ms = now;
        m->mi.last_status_ms = now;
        m->mi.have_status = 1;
        m->mf.coolant_c = coolant;
        m->mf.speed_kph = 0.0; /* no speed signal on this bus: the idle monitor's vehicle stands */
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
            if (coolant < m->mf.coolant_min) {
                m->mf.coolant_min = coolant;
            }
            if (coolant > m->mf.coolant_max) {
                m->mf.coolant_max = coolant;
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

static int32_t mon_sum_sat(int32_t a, int32_t b)
{
    return idm_sat_add(a, b);
}

static void mon_write_live(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    uint32_t now = m->mi.last_now_ms;
    bool sensors_stale = (m->mi.have_sensor == 0) || (idm_elapsed_ms(now, m->mi.last_sensor_ms) > cal->stale_ms) ||
                         (m->mi.frozen != 0);
    bool status_stale = (m->mi.have_status == 0) || (idm_elapsed_ms(now, m->mi.last_status_ms) > cal->stale_ms);
    const idm_sup_state_t *s = &m->sup;
    float nan_f = MON_NAN_F;
    if (sensors_stale) {
        m->lf.map_kpa = nan_f;
        m->lf.rpm = nan_f;
        m->lf.iac_pct = nan_f;
    } else {
        m->lf.map_kpa = (float)m->mf.map_kpa;
        m->lf.rpm = (float)m->mf.rpm;
        m->lf.iac_pct = (float)m->mf.iac_pct;
    }
    if (status_stale) {
        m->lf.coolant_c = nan_f;
        m->lf.speed_kph = nan_f;
        m->li.engine_running = 0;
    } else {
        m->lf.coolant_c = (float)m->mf.coolant_c;
        m->lf.speed_kph = (float)m->mf.speed_kph;
        m->li.engine_running = m->mi.engine_running;
    }
    m->li.have_supervision = 1;
    m->li.have_enable = 1;
    m->li.frames_rx = mon_sat_i32(s->n_rx);
    m->li.frames_rejected = mon_sum_sat(mon_sum_sat(mon_sum_sat(s->n_dlc, s->n_crc), s->n_repeated), s->n_range);
    m->li.frame_gaps = mon_sum_sat(mon_sum_sat(s->n_timeouts, s->n_resync), s->n_late);
    m->li.alarms = m->mi.alarms;
    m->li.sup_rx = s->n_rx;
    m->li.sup_used = s->n_used;
    m->li.sup_wrong_dlc = s->n_dlc;
    m->li.sup_wrong_crc = s->n_crc;
    m->li.sup_repeated = s->n_repeated;
    m->li.sup_out_of_range = s->n_range;
    m->li.sup_lost_frames = s->n_lost;
    m->li.sup_late = s->n_late;
    m->li.sup_timeouts = s->n_timeouts;
    m->li.sup_resyncs = s->n_resync;
    m->li.valve_frames_tested = m->m_ist.n_tested;
    m->li.valve_frames_suspended = m->m_ist.n_susp;
}

static void mon_clear_out(idm_mon_out_t *o, int32_t kind)
{
    double nan_d = MON_NAN_D;
    o->kind = kind;
    o->verdict = -1;
    o->tick = -1;
    o->y1 = nan_d;
    o->y2 = nan_d;
    o->theta = nan_d;
    o->model_bits = 0;
    o->lda_bits = 0;
    o->dec_bits = 0;
    o->valve = 0;
    o->pressure = 0;
    o->valve_low = 0;
    o->valve_suspended = 0;
    o->events = 0;
}

void idm_mon_init(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    double nan_d = MON_NAN_D;
    (void)memset(m, 0, sizeof(*m));
    idm_dtc_init(&m->dtc);
    m->mi.clears_seen = m->dtc.g.clears;
    idm_sup_reset(&m->sup);
    m->mf.coolant_min = MON_INF;
    m->mf.coolant_max = -MON_INF;
    m->mf.map_kpa = nan_d;
    m->mf.rpm = nan_d;
    m->mf.iac_pct = nan_d;
    m->mf.coolant_c = nan_d;
    m->mf.speed_kph = 0.0;
    m->mi.op_cycle = -1;
    idm_ic_reset(&m->ic);
    idm_mfdi_reset(&m->m_st, &m->m_ist);
    idm_lda_init(&m->l_sf, &m->l_si, cal->lda);
    m->out.verdict = -1;
    mon_write_live(m, cal);
}

uint32_t idm_mon_step(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t frame_id, uint32_t dlc, const uint8_t *data,
                      uint32_t now_ms)
{
    uint32_t ev;
    mon_clear_out(&m->out, IDM_MON_K_UNKNOWN);
    if (frame_id == (uint32_t)cal->sensor_id) {
        ev = mon_sensor(m, cal, dlc, data, now_ms);
    } else if (frame_id == (uint32_t)cal->status_id) {
        ev = mon_status(m, cal, dlc, data, now_ms);
    } else {
        m->mi.n_unknown = idm_sat_add(m->mi.n_unknown, 1);
        ev = 0u;
    }
    m->out.events = (int32_t)ev;
    mon_write_live(m, cal);
    return ev;
}

uint32_t idm_mon_tick(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t now_ms)
{
    uint32_t ev;
    mon_clear_out(&m->out, IDM_MON_K_NONE);
    ev = mon_on_time(m, cal, now_ms);
    m->out.events = (int32_t)ev;
    mon_write_live(m, cal);
    return ev;
}

uint32_t idm_mon_poll_clear(idm_mon_t *m, const idm_mon_cal_t *cal)
{
    uint32_t ev = mon_poll(m, cal);
    mon_write_live(m, cal);
    return ev;
}
