/* Batch entry points (see batch.h). */
#include "batch.h"

#include "lda_detector.h"
#include "model_fdi.h"

void idm_mfdi_run_frames(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal, const float *y1,
                         const float *y2, const float *th, const int32_t *ticks, int32_t *dec, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        dec[k] = idm_mfdi_step(st, ist, cal, y1[k], y2[k], th[k], ticks[k]);
    }
}

void idm_lda_run_frames(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, idm_ic_state_t *ist,
                        const idm_ic_cal_t *ical, const float *y1, const float *y2, const float *th,
                        const int32_t *ticks, int32_t *status, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        status[k] = idm_lda_step(sf, si, cal, ist, ical, y1[k], y2[k], th[k], ticks[k]);
    }
}

void idm_mon_run_frames(idm_mon_t *m, const idm_mon_cal_t *cal, const int64_t *ids, const int64_t *dlcs,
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
