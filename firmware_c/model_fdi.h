/* Model-based FDI core (mirror of firmware_py/core/model_fdi.py): input check -> UIO -> SMO -> residuals ->
 * the valve and pressure CUSUM tests, with the jump accommodation, the enable conditions, the warm-up, the
 * cold-start flow factor, the learned values and the key-on check. float32 throughout, in the reference's
 * operation order (no double: constants are float, integer calibrations compare as integers); state, integer state
 * and calibration layouts: layouts.h. Never fails:
 * a rejected frame is a decision bit.
 */
#ifndef IDM_MODEL_FDI_H
#define IDM_MODEL_FDI_H

#include <stdint.h>

#include "layouts.h"

#define IDM_MFDI_D_VALVE ((int32_t)1)
#define IDM_MFDI_D_PRESS ((int32_t)2)
#define IDM_MFDI_D_REJECTED ((int32_t)4)
#define IDM_MFDI_D_HOLD ((int32_t)8)
#define IDM_MFDI_D_VALVE_LOW ((int32_t)16)
#define IDM_MFDI_D_SUSP ((int32_t)32)

#define IDM_MFDI_NL 5 /* learned values: base, rp_off, b_hat, valid, g_dev */

void idm_mfdi_reset(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist);
int32_t idm_mfdi_step(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                      const idm_mfdi_cali_t *cali, float y1, float y2,
                      float theta_cmd, int32_t tick);
void idm_mfdi_learned(const idm_mfdi_state_t *st, const idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                      const idm_mfdi_cali_t *cali, float out[IDM_MFDI_NL]);
void idm_mfdi_reset_learned(idm_mfdi_state_t *st, idm_mfdi_istate_t *ist, const idm_mfdi_cal_t *cal,
                            const idm_mfdi_cali_t *cali, const float vals[IDM_MFDI_NL]);

#endif
