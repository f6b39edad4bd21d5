/* Frame supervision (see supervision.h and the Python reference's comments for the reasoning). */
#include "supervision.h"

#include <string.h>

#include "csem.h"
#include "frames.h"

void idm_sup_reset(idm_sup_state_t *st)
{
    (void)memset(st, 0, sizeof(*st));
    st->last_counter = -1;
    st->ignition = 1;
}

static int32_t max_i32(int32_t a, int32_t b)
{
    return (a > b) ? a : b;
}

int32_t idm_sup_step_frame(idm_sup_state_t *st, const idm_sup_cal_t *cal, uint32_t now_ms, int32_t e2e_status,
                           int32_t counter, int32_t range_flags)
{
    int32_t verdict = IDM_V_USE;
    int32_t last = st->last_counter;
    int32_t gap_ms = 0;
    int32_t gap_pos;
    int32_t delta = 1;
    bool done = false;

    st->n_rx = idm_sat_add(st->n_rx, 1);
    if (e2e_status == IDM_E2E_WRONG_DLC) {
        st->n_dlc = idm_sat_add(st->n_dlc, 1);
        verdict = IDM_V_REJ_DLC;
        done = true;
    } else if (e2e_status != IDM_E2E_OK) {
        st->n_crc = idm_sat_add(st->n_crc, 1);
        verdict = IDM_V_REJ_CRC;
        done = true;
    } else {
        if (last >= 0) {
            gap_ms = idm_elapsed_ms(now_ms, st->last_rx_ms);
        }
    }
    gap_pos = (gap_ms > 0) ? gap_ms : 0;
    if ((!done) && (last >= 0)) {
        delta = idm_mod_nonneg(counter - last, cal->modulo);
        if (delta == 0) {
            st->n_repeated = idm_sat_add(st->n_repeated, 1);
            verdict = IDM_V_REJ_REPEATED;
            done = true;
        } else if (gap_pos > 0) {
            /* whole counter wraps inside a long gap are lost frames too (periods rounded, wraps floored);
             * unsigned: gap_pos + period / 2 may exceed INT32_MAX, the quotient does not */
            uint32_t per = (uint32_t)cal->period_ms;
            uint32_t periods_u = ((uint32_t)gap_pos + (per / 2u)) / per; /* <= gap_pos */
            int32_t periods = (int32_t)periods_u;
            if ((periods - delta) >= cal->modulo) {
                delta += ((periods - delta) / cal->modulo) * cal->modulo;
            }
        } else {
            /* a gap of zero or less: the counter step alone */
        }
    }
    if ((!done) && (range_flags != 0)) {
        st->last_counter = counter;
        st->last_rx_ms = now_ms;
        st->tick = idm_sat_add(st->tick, delta);
        if (delta > 1) {
            st->n_lost = idm_sat_add(st->n_lost, delta - 1);
        }
        st->n_range = idm_sat_add(st->n_range, 1);
        verdict = IDM_V_REJ_RANGE;
        done = true;
    }
    if (!done) {
        if (gap_ms > st->max_gap_ms) {
            st->max_gap_ms = gap_ms;
        }
        if (gap_ms > cal->late_ms) {
            st->n_late = idm_sat_add(st->n_late, 1);
        }
        if ((st->timed_out != 0) || (last < 0)) {
            verdict = IDM_V_USE;
            if (st->timed_out != 0) {
                verdict = IDM_V_RESYNC;
            }
            st->timed_out = 0;
            st->tick = idm_sat_add(st->tick, (last >= 0) ? max_i32(1, gap_pos / cal->period_ms) : 0);
        } else if (delta == 1) {
            st->tick = idm_sat_add(st->tick, 1);
        } else if (delta <= cal->max_delta) {
            st->n_lost = idm_sat_add(st->n_lost, delta - 1);
            st->tick = idm_sat_add(st->tick, delta);
            verdict = IDM_V_USE_LOST;
        } else {
            st->n_wrong_seq = idm_sat_add(st->n_wrong_seq, 1);
            st->n_lost = idm_sat_add(st->n_lost, delta - 1);
            st->tick = idm_sat_add(st->tick, max_i32(delta, gap_pos / cal->period_ms));
            verdict = IDM_V_RESYNC;
        }
        if (verdict == IDM_V_RESYNC) {
            st->n_resync = idm_sat_add(st->n_resync, 1);
        }
        st->last_counter = counter;
        st->last_rx_ms = now_ms;
        st->n_used = idm_sat_add(st->n_used, 1);
    }
    return verdict;
}

int32_t idm_sup_step_time(idm_sup_state_t *st, const idm_sup_cal_t *cal, uint32_t now_ms)
{
    int32_t r = 0;
    if ((st->ignition != 0) && (st->last_counter >= 0)) {
        if ((st->timed_out == 0) && (idm_elapsed_ms(now_ms, st->last_rx_ms) > cal->lost_ms)) {
            st->timed_out = 1;
            st->n_timeouts = idm_sat_add(st->n_timeouts, 1);
        }
        r = st->timed_out;
    }
    return r;
}

void idm_sup_set_ignition(idm_sup_state_t *st, bool on)
{
    if (on && (st->ignition == 0)) {
        st->last_counter = -1;
        st->last_rx_ms = 0u;
        st->timed_out = 0;
    }
    st->ignition = 0;
    if (on) {
        st->ignition = 1;
    }
}
