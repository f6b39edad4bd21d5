/* Batch entry points of the fixed-point cores for the host library (evaluation, benchmarks): many runs of raw
 * samples in one call. Not part of the target's core. */
#include <stdint.h>

#include "lda_q.h"
#include "model_fdi_q.h"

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
