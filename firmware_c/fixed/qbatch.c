/* Batch entry points of the fixed-point cores for the host library (evaluation, benchmarks): many runs of raw
 * samples in one call. Not part of the target's core. */
#include <stddef.h>
#include <stdint.h>

#include "lda_q.h"
#include "model_fdi_q.h"
#include "monitor_q.h"

void idq_mfdi_first_alarms(const int32_t *qc, const int32_t *y1, const int32_t *y2, const int32_t *th,
                           int32_t n_runs, int32_t n_frames, int32_t *first);
void idq_lda_alarms(const int32_t *qc, const int32_t *y1, const int32_t *y2, const int32_t *th, int32_t n_runs,
                    int32_t n_frames, int32_t tick0, int32_t *alarms);
void idq_mfdi_run_frames(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *y1, const int32_t *y2,
                         const int32_t *th, const int32_t *ticks, int32_t *dec, int32_t n);
void idq_lda_run_frames(int32_t *qf, int32_t *si, const int32_t *qc, int32_t *ist, const int32_t *y1,
                        const int32_t *y2, const int32_t *th, const int32_t *ticks, int32_t *st, int32_t n);

/* first[2 r], first[2 r + 1]: the first frame (0-based, tick = frame) of run r with a valve (either side) /
 * pressure decision, -1 none (as simbench.fdi_fixed.first_alarms_fixed) */
void idq_mfdi_first_alarms(const int32_t *qc, const int32_t *y1, const int32_t *y2, const int32_t *th,
                           int32_t n_runs, int32_t n_frames, int32_t *first)
{
    int32_t qs[IDQ_MS_N];
    int32_t ist[IDQ_MI_N];
    int32_t r;
    int32_t k;
    for (r = 0; r < n_runs; r++) {
        const int32_t o = r * n_frames;
        int32_t fv = -1;
        int32_t fp = -1;
        idq_mfdi_reset(qs, ist);
        for (k = 0; k < n_frames; k++) {
            int32_t d = idq_mfdi_step(qs, ist, qc, y1[o + k], y2[o + k], th[o + k], k);
            if ((fv < 0) && ((d & (IDQ_M_D_VALVE | IDQ_M_D_VALVE_LOW)) != 0)) {
                fv = k;
            }
            if ((fp < 0) && ((d & IDQ_M_D_PRESS) != 0)) {
                fp = k;
            }
        }
        first[2 * r] = fv;
        first[(2 * r) + 1] = fp;
    }
}

/* alarms[3 r ..]: valve, pressure, last detection ticks of run r (-1 none), samples from tick0 */
void idq_lda_alarms(const int32_t *qc, const int32_t *y1, const int32_t *y2, const int32_t *th, int32_t n_runs,
                    int32_t n_frames, int32_t tick0, int32_t *alarms)
{
    int32_t qf[IDQ_LS_N];
    int32_t si[IDQ_LI_N];
    int32_t ist[IDQ_IC_N];
    int32_t r;
    int32_t k;
    for (r = 0; r < n_runs; r++) {
        const int32_t o = r * n_frames;
        idq_lda_init(qf, si, qc);
        idq_ic_reset(ist);
        for (k = 0; k < n_frames; k++) {
            (void)idq_lda_step(qf, si, qc, ist, y1[o + k], y2[o + k], th[o + k], tick0 + k);
        }
        alarms[3 * r] = si[IDQ_LI_ALARM_V];
        alarms[(3 * r) + 1] = si[IDQ_LI_ALARM_P];
        alarms[(3 * r) + 2] = si[IDQ_LI_DETECT];
    }
}

void idq_mfdi_run_frames(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *y1, const int32_t *y2,
                         const int32_t *th, const int32_t *ticks, int32_t *dec, int32_t n)
{
    int32_t k;
    for (k = 0; k < n; k++) {
        dec[k] = idq_mfdi_step(qs, ist, qc, y1[k], y2[k], th[k], ticks[k]);
    }
}

void idq_lda_run_frames(int32_t *qf, int32_t *si, const int32_t *qc, int32_t *ist, const int32_t *y1,
                        const int32_t *y2, const int32_t *th, const int32_t *ticks, int32_t *st, int32_t n)
{
    int32_t k;
    for (k = 0; k < n; k++) {
        st[k] = idq_lda_step(qf, si, qc, ist, y1[k], y2[k], th[k], ticks[k]);
    }
}

#if IDQ_WITH_ESTIMATOR
void idq_est_first_alarms(const int32_t *qc, const int32_t *y1, const int32_t *y2, const int32_t *th,
                          int32_t r0, int32_t r1, int32_t n_frames, int32_t *first, int32_t *fv, int32_t *fp);
void idq_est_run_frames(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *y1, const int32_t *y2,
                        const int32_t *th, const int32_t *ticks, int32_t *dec, int32_t n);

/* the fault estimator on runs r0 .. r1 - 1 of y1, y2, th [n_runs, n_frames] (each from a reset, tick = frame):
 * first[2 r], first[2 r + 1] the first frame with a valve (either side) / MAP decision, -1 none (as
 * simbench.fdi_fixed.estimator_side_by_side's first_q); fv, fp [n_runs, n_frames] (both NULL: not kept) the valve
 * and MAP bias estimates (U, P) after each frame */
void idq_est_first_alarms(const int32_t *qc, const int32_t *y1, const int32_t *y2, const int32_t *th,
                          int32_t r0, int32_t r1, int32_t n_frames, int32_t *first, int32_t *fv, int32_t *fp)
{
    int32_t qs[IDQ_ES_N];
    int32_t ist[IDQ_EI_N];
    int32_t r;
    int32_t k;
    for (r = r0; r < r1; r++) {
        const int32_t o = r * n_frames;
        int32_t fvk = -1;
        int32_t fpk = -1;
        idq_est_reset(qs, ist);
        for (k = 0; k < n_frames; k++) {
            int32_t d = idq_est_step(qs, ist, qc, y1[o + k], y2[o + k], th[o + k], k);
            if ((fvk < 0) && ((d & (IDQ_E_D_VALVE | IDQ_E_D_VALVE_LOW)) != 0)) {
                fvk = k;
            }
            if ((fpk < 0) && ((d & IDQ_E_D_PRESS) != 0)) {
                fpk = k;
            }
            if ((fv != NULL) && (fp != NULL)) {
                fv[o + k] = qs[IDQ_ES_FV_HAT];
                fp[o + k] = qs[IDQ_ES_FP_HAT];
            }
        }
        first[2 * r] = fvk;
        first[(2 * r) + 1] = fpk;
    }
}

void idq_est_run_frames(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *y1, const int32_t *y2,
                        const int32_t *th, const int32_t *ticks, int32_t *dec, int32_t n)
{
    int32_t k;
    for (k = 0; k < n; k++) {
        dec[k] = idq_est_step(qs, ist, qc, y1[k], y2[k], th[k], ticks[k]);
    }
}
#endif

/* ---- the fixed-point monitor, for the host's ctypes binding (firmware_py/host/c_qmonitor.py) ---- */
void idq_mon_layout(int32_t *out);
void idq_mon_run_frames(idq_mon_t *m, const idq_mon_cal_t *cal, const int32_t *ids, const int32_t *dlcs,
                        const uint8_t *data, const uint32_t *now_ms, uint32_t *events, int32_t n);

/* out[13]: sizeof(idq_mon_t), then the offsets of mi, sup, ic, m_q, m_ist, l_q, l_si, dtc, learned, lda_learned,
 * out, and sizeof(idm_dtc_state_t) */
void idq_mon_layout(int32_t *out)
{
    out[0] = (int32_t)sizeof(idq_mon_t);
    out[1] = (int32_t)offsetof(idq_mon_t, mi);
    out[2] = (int32_t)offsetof(idq_mon_t, sup);
    out[3] = (int32_t)offsetof(idq_mon_t, ic);
    out[4] = (int32_t)offsetof(idq_mon_t, m_q);
    out[5] = (int32_t)offsetof(idq_mon_t, m_ist);
    out[6] = (int32_t)offsetof(idq_mon_t, l_q);
    out[7] = (int32_t)offsetof(idq_mon_t, l_si);
    out[8] = (int32_t)offsetof(idq_mon_t, dtc);
    out[9] = (int32_t)offsetof(idq_mon_t, learned);
    out[10] = (int32_t)offsetof(idq_mon_t, lda_learned);
    out[11] = (int32_t)offsetof(idq_mon_t, out);
    out[12] = (int32_t)sizeof(idm_dtc_state_t);
}

/* a recorded frame stream (ids[n], dlcs[n], data[8 n], now_ms[n]; a negative id is a tick at that time), the
 * events of each call into events[n] (as monitor_q.run_frames) */
void idq_mon_run_frames(idq_mon_t *m, const idq_mon_cal_t *cal, const int32_t *ids, const int32_t *dlcs,
                        const uint8_t *data, const uint32_t *now_ms, uint32_t *events, int32_t n)
{
    int32_t k;
    for (k = 0; k < n; k++) {
        if (ids[k] < 0) {
            events[k] = idq_mon_tick(m, cal, now_ms[k]);
        } else {
            events[k] = idq_mon_step(m, cal, (uint32_t)ids[k], (uint32_t)dlcs[k], &data[8 * k], now_ms[k]);
        }
    }
}

