/* Batch entry points (see batch.h). */
#include "batch.h"

#include "lda_detector.h"
#include "model_fdi.h"

/* the host library's loops inline the whole call they repeat (the blocks under it included, across files with the
 * library's link-time optimisation), as a firmware image that links the core statically can: GCC's and clang's
 * flatten attribute. Host code only (the core's files carry no attribute); the bits are the same. */
#if defined(__GNUC__)
#define IDM_FLATTEN __attribute__((flatten))
#else
#define IDM_FLATTEN
#endif

void idm_mfdi_run_frames(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                         const idm_mfdi_cali_t *cali, const float *y1, const float *y2, const float *th,
                         const int32_t *ticks, int32_t *dec, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        dec[k] = idm_mfdi_step(st, ist, cal, cali, y1[k], y2[k], th[k], ticks[k]);
    }
}

void idm_lda_run_frames(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                        const idm_lda_cali_t *cali, idm_ic_state_t *ist,
                        const idm_ic_cal_t *ical, const float *y1, const float *y2, const float *th,
                        const int32_t *ticks, int32_t *status, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        status[k] = idm_lda_step(sf, si, cal, cali, ist, ical, y1[k], y2[k], th[k], ticks[k]);
    }
}

IDM_FLATTEN void idm_mon_run_frames(idm_mon_t *m, const idm_mon_cal_t *cal, const int64_t *ids, const int64_t *dlcs,
                        const uint8_t *data, const int64_t *now_ms, uint32_t *events, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        const uint32_t now = (uint32_t)((uint64_t)now_ms[k] & 0xFFFFFFFFu);
        if (ids[k] < 0) {
            events[k] = idm_mon_tick(m, cal, now);
        } else {
            events[k] = idm_mon_step(m, cal, (uint32_t)ids[k], (uint32_t)dlcs[k], &data[k * 8u], now);
        }
    }
}

static float max_f(float a, float b)
{
    return (b > a) ? b : a;
}

void idm_mfdi_eval_runs(const idm_mfdi_cal_t *cal, const idm_mfdi_cali_t *cali, const float *y1, const float *y2,
                        const float *th, uint32_t n_k, uint32_t r0, uint32_t r1, const int64_t *onset_k,
                        int64_t win_k, int64_t env_step, uint32_t n_env, int64_t *first, double *pre, double *win,
                        double *env, double *pre_oth, bool keep_trace, double *trace_rv, double *trace_rpb)
{
    uint32_t r;
    for (r = r0; r < r1; r++) {
        idm_mfdi_state_t st;
        idm_mfdi_istate_t ist;
        double run_max[2] = {0.0, 0.0};
        uint32_t j;
        uint32_t k;
        const uint32_t base = r * n_k;
        idm_mfdi_reset(&st, &ist);
        for (j = 0u; j < 2u; j++) {
            uint32_t m;
            first[(r * 2u) + j] = -1;
            pre[(r * 2u) + j] = 0.0;
            win[(r * 2u) + j] = 0.0;
            pre_oth[(r * 2u) + j] = 0.0;
            for (m = 0u; m < n_env; m++) {
                env[(((r * 2u) + j) * n_env) + m] = 0.0;
            }
        }
        for (k = 0u; k < n_k; k++) {
            const int32_t d = idm_mfdi_step(&st, &ist, cal, cali, y1[base + k], y2[base + k], th[base + k],
                                            (int32_t)k);
            const int64_t kk = (int64_t)k;
            for (j = 0u; j < 2u; j++) {
                const uint32_t o = (r * 2u) + j;
                const float s = (j == 0u) ? max_f(st.cv.s, st.cvl.s) : max_f(st.cp.s, st.cpl.s);
                const int32_t bits = (j == 0u) ? (IDM_MFDI_D_VALVE | IDM_MFDI_D_VALVE_LOW) : IDM_MFDI_D_PRESS;
                const int64_t oo = onset_k[(r * 2u) + (1u - j)];
                const int64_t ok = onset_k[o];
                const double sd = (double)s;
                if ((first[o] < 0) && ((d & bits) != 0)) {
                    first[o] = kk;
                }
                if (((oo < 0) || (kk < oo)) && (sd > pre_oth[o])) {
                    pre_oth[o] = sd;
                }
                if ((ok < 0) || (kk < ok)) {
                    if (sd > pre[o]) {
                        pre[o] = sd;
                    }
                } else {
                    const int64_t q = kk - ok;
                    const int64_t m = q / env_step;
                    if ((kk < (ok + win_k)) && (sd > win[o])) {
                        win[o] = sd;
                    }
                    if (sd > run_max[j]) {
                        run_max[j] = sd;
                    }
                    if (((q % env_step) == 0) && (m < (int64_t)n_env)) {
                        env[(o * n_env) + (uint32_t)m] = run_max[j];
                    }
                }
            }
            if (keep_trace) {
                trace_rv[base + k] = (double)st.r_v;
                trace_rpb[base + k] = (double)st.r_pb;
            }
        }
    }
}

static void lda_alarms(const idm_lda_istate_t *si, int32_t shift, int64_t *out)
{
    out[0] = (si->alarm_v >= 0) ? ((int64_t)si->alarm_v - shift) : -1;
    out[1] = (si->alarm_p >= 0) ? ((int64_t)si->alarm_p - shift) : -1;
    out[2] = (si->detect >= 0) ? ((int64_t)si->detect - shift) : -1;
}

void idm_lda_eval_runs(const idm_lda_cal_t *cal, const idm_lda_cali_t *cali, const idm_ic_cal_t *ical,
                       const float *y1, const float *y2, const float *th, uint32_t n_k, uint32_t r0, uint32_t r1,
                       int32_t tick0, int64_t *alarms)
{
    uint32_t r;
    for (r = r0; r < r1; r++) {
        idm_lda_state_t sf;
        idm_lda_istate_t si;
        idm_ic_state_t ist;
        uint32_t k;
        const uint32_t base = r * n_k;
        idm_lda_init(&sf, &si, cal, cali);
        idm_ic_reset(&ist);
        for (k = 0u; k < n_k; k++) {
            (void)idm_lda_step(&sf, &si, cal, cali, &ist, ical, y1[base + k], y2[base + k], th[base + k],
                               tick0 + (int32_t)k);
        }
        lda_alarms(&si, 0, &alarms[r * 3u]);
    }
}

/* Each half's sums (mean x n_per_half, in float32 as halves_one computes them) go into the state as the current
 * half; a step at the next half's first tick then closes it exactly as halves_one does (the step first closes
 * the half its tick has passed, on the state as set), so every frame mean, CUSUM and decision is halves_one's.
 * That frame is recorded at the closing tick, one after halves_one's (the half's last tick): the alarm ticks
 * are shifted back by one. The sample the step adds after the close (centred values zero) is overwritten by
 * the next half's sums; the step's gap counters are not reported. */
void idm_lda_eval_halves(const idm_lda_cal_t *cal, const idm_lda_cali_t *cali, const float *hp, const float *ht,
                         const float *hn, uint32_t n_h, uint32_t r0, uint32_t r1, int32_t n_per_half, int32_t tick0,
                         int64_t *alarms)
{
    uint32_t r;
    const float cnt = (float)n_per_half;
    for (r = r0; r < r1; r++) {
        idm_lda_state_t sf;
        idm_lda_istate_t si;
        uint32_t h;
        const uint32_t base = r * n_h;
        idm_lda_init(&sf, &si, cal, cali);
        si.started = 1;
        si.half_end = (uint32_t)tick0 + (uint32_t)si.halfn;
        si.last_tick = tick0 - 1;
        for (h = 0u; h < n_h; h++) {
            const int32_t tick = (int32_t)si.half_end; /* the next half's first tick */
            sf.sp_cur = hp[base + h] * cnt;
            sf.st_cur = ht[base + h] * cnt;
            sf.sn_cur = hn[base + h] * cnt;
            si.n_cur = n_per_half;
            (void)idm_lda_step_checked(&sf, &si, cal, cali, cal->x0_p, cal->n_set, cal->x0_t, tick, IDM_IC_OK);
        }
        lda_alarms(&si, 1, &alarms[r * 3u]);
    }
}
