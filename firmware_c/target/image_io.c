/* Target-only: the inputs of the image figure's main (image.c), in an object of their own; the monitor's
 * calibration points at the generated block calibrations, as a firmware image's does (docs/porting.md, "The
 * API"); its own values play no part in the figure. */
#include "cal_default.h"
#include "monitor.h"
#include "obd_service.h"

idm_mon_cal_t image_cal = {.frames = &idm_frames_cal_default, .sup = &idm_sup_cal_default, .ic = &idm_ic_cal_default,
                           .mfdi = &idm_mfdi_cal_default, .lda = &idm_lda_cal_default, .dtc = &idm_dtc_cal_default,
                           .fe = IDM_FE_CAL_DEFAULT, .mfdi_i = &idm_mfdi_cali_default,
                           .lda_i = &idm_lda_cali_default, .fe_i = IDM_FE_CALI_DEFAULT};
volatile uint8_t image_in[8];
uint8_t image_req[IDM_OBD_MAX_ANSWER];
volatile uint32_t image_sink;
