/* Batch entry points: one call runs a whole recorded run through a detector (the evaluation's and the
 * benchmarks' fast path from Python; the same step functions as the per-frame path). */
#ifndef IDM_BATCH_H
#define IDM_BATCH_H

#include <stdbool.h>
#include <stdint.h>

#include "input_check.h"
#include "layouts.h"
#include "monitor.h"

void idm_mfdi_run_frames(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                         const idm_mfdi_cali_t *cali, const float *y1, const float *y2, const float *th,
                         const int32_t *ticks, int32_t *dec, uint32_t n);
void idm_lda_run_frames(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                        const idm_lda_cali_t *cali, idm_ic_state_t *ist,
                        const idm_ic_cal_t *ical, const float *y1, const float *y2, const float *th,
                        const int32_t *ticks, int32_t *status, uint32_t n);

/* The whole monitor over a recorded frame stream (ids[n], dlcs[n], data[n * 8], now_ms[n]; events[n] gets each
 * call's IDM_MON_EV_* bits): a negative id is a watchdog tick at that time (monitor.run_frames). */
void idm_mon_run_frames(idm_mon_t *m, const idm_mon_cal_t *cal, const int64_t *ids, const int64_t *dlcs,
                        const uint8_t *data, const int64_t *now_ms, uint32_t *events, uint32_t n);

/* The model-based evaluation's loop over runs r0 .. r1 - 1 of [n_runs, n_k] float32 frames (simbench/fdi_model.py
 * run_batch: the same outputs, row-major): per fault j (0 valve either side, 1 pressure) the first alarm frame
 * (-1 none), the largest statistic before the fault's onset (pre), in [onset, onset + win_k) (win), its running
 * maximum every env_step frames from the onset (env, n_env values) and before the other fault's onset (pre_oth);
 * with keep_trace the valve and pressure-fault residuals per frame (trace_rv, trace_rpb: n_runs x n_k). */
void idm_mfdi_eval_runs(const idm_mfdi_cal_t *cal, const idm_mfdi_cali_t *cali, const float *y1, const float *y2,
                        const float *th, uint32_t n_k, uint32_t r0, uint32_t r1, const int64_t *onset_k,
                        int64_t win_k, int64_t env_step, uint32_t n_env, int64_t *first, double *pre, double *win,
                        double *env, double *pre_oth, bool keep_trace, double *trace_rv, double *trace_rpb);

/* The data-driven detector's per-sample step (input check included) over runs r0 .. r1 - 1 of [n_runs, n_k]
 * float32 samples from tick0 (simbench/eval_lda.py run_batch): alarms[r * 3 + 0 / 1 / 2] = valve alarm, pressure
 * alarm, last stage-1 detection tick (-1 none). */
void idm_lda_eval_runs(const idm_lda_cal_t *cal, const idm_lda_cali_t *cali, const idm_ic_cal_t *ical,
                       const float *y1, const float *y2, const float *th, uint32_t n_k, uint32_t r0, uint32_t r1,
                       int32_t tick0, int64_t *alarms);

/* The classifier over precomputed half-frame means (threshold sweeps; lda_detector.halves_one): hp, ht, hn
 * [n_runs, n_h] the halves' centred means of y1, theta and y2 - n_set (float32), each over n_per_half samples
 * (2 .. 64); half h ends at tick tick0 + (h + 1) * half - 1. alarms as idm_lda_eval_runs. Through the public step:
 * each half's sums are set in the state and one sample at the next half's first tick closes it (see batch.c). */
void idm_lda_eval_halves(const idm_lda_cal_t *cal, const idm_lda_cali_t *cali, const float *hp, const float *ht,
                         const float *hn, uint32_t n_h, uint32_t r0, uint32_t r1, int32_t n_per_half, int32_t tick0,
                         int64_t *alarms);

#endif
