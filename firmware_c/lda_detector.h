/* Data-driven FDI core (mirror of firmware_py/core/lda_detector.py): half-frame sums, frame means, the LDA
 * projection, the two-stage CUSUM classifier with the run's reference, the speed gate, learned values.
 * float32 with float inputs (as the reference's batch driver passes them); layouts: layouts.h. Never fails.
 */
#ifndef IDM_LDA_DETECTOR_H
#define IDM_LDA_DETECTOR_H

#include <stdint.h>

#include "layouts.h"

#define IDM_LDA_ST_FRAME ((int32_t)1)
#define IDM_LDA_ST_REJECT ((int32_t)2)
#define IDM_LDA_ST_GAP ((int32_t)4)
#define IDM_LDA_ST_ALARM_V ((int32_t)8)
#define IDM_LDA_ST_ALARM_P ((int32_t)16)
#define IDM_LDA_ST_SHORT ((int32_t)32)

#define IDM_LDA_NL 3 /* learned values: r1, r2, valid */

void idm_lda_init(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, const idm_lda_cali_t *cali);
int32_t idm_lda_step_checked(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                             const idm_lda_cali_t *cali, float y1,
                             float y2, float theta, int32_t tick, int32_t in_status);
int32_t idm_lda_step(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal, const idm_lda_cali_t *cali,
                     idm_ic_state_t *ist,
                     const idm_ic_cal_t *ical, float y1, float y2, float theta, int32_t tick);
void idm_lda_learned(const idm_lda_state_t *sf, const idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                     const idm_lda_cali_t *cali, float out[IDM_LDA_NL]);
void idm_lda_reset_learned(idm_lda_state_t *sf, idm_lda_istate_t *si, const idm_lda_cal_t *cal,
                           const idm_lda_cali_t *cali, const float vals[IDM_LDA_NL]);

#endif
