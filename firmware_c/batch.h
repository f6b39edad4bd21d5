/* Batch entry points: one call runs a whole recorded run through a detector (the evaluation's and the
 * benchmarks' fast path from Python; the same step functions as the per-frame path). */
#ifndef IDM_BATCH_H
#define IDM_BATCH_H

#include <stdint.h>

#include "layouts.h"

void idm_mfdi_run_frames(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal, const float *y1,
                         const float *y2, const float *th, const int32_t *ticks, int32_t *dec, uint32_t n);
void idm_lda_run_frames(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, idm_ic_state_t *ist,
                        const idm_ic_cal_t *ical, const float *y1, const float *y2, const float *th,
                        const int32_t *ticks, int32_t *status, uint32_t n);

#endif
