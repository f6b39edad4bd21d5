/* Batch entry points: one call runs a whole recorded run through a detector (the evaluation's and the
 * benchmarks' fast path from Python; the same step functions as the per-frame path). */
#ifndef IDM_BATCH_H
#define IDM_BATCH_H

#include <stdint.h>

#include "layouts.h"
#include "monitor.h"

void idm_mfdi_run_frames(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal, const float *y1,
                         const float *y2, const float *th, const int32_t *ticks, int32_t *dec, uint32_t n);
void idm_lda_run_frames(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, idm_ic_state_t *ist,
                        const idm_ic_cal_t *ical, const float *y1, const float *y2, const float *th,
                        const int32_t *ticks, int32_t *status, uint32_t n);

/* The whole monitor over a recorded frame stream (ids[n], dlcs[n], data[n * 8], now_ms[n]; events[n] gets each
 * call's IDM_MON_EV_* bits): a negative id is a watchdog tick at that time (monitor.run_frames). */
void idm_mon_run_frames(idm_mon_t *m, const idm_mon_cal_t *cal, const int64_t *ids, const int64_t *dlcs,
                        const uint8_t *data, const int64_t *now_ms, uint32_t *events, uint32_t n);

#endif
