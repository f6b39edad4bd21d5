/* The default calibrations of the C blocks (cal_default.c, generated from the calibration table). */
#ifndef IDM_CAL_DEFAULT_H
#define IDM_CAL_DEFAULT_H

#include <stddef.h>
#include <stdint.h>

#include "dtc.h"
#include "frames.h"
#include "layouts.h"
#include "obd_service.h"

extern const idm_frames_cal_t idm_frames_cal_default;
extern const idm_sup_cal_t idm_sup_cal_default;
extern const idm_dtc_cal_t idm_dtc_cal_default;
extern const idm_mfdi_cal_t idm_mfdi_cal_default;
/* the input check's: the model-based detector's ic member (the same entries of the table; the generator checks
 * them equal), one copy in ROM */
#define idm_ic_cal_default (idm_mfdi_cal_default.ic)
extern const idm_mfdi_cali_t idm_mfdi_cali_default;
#if IDM_WITH_ESTIMATOR /* the fault estimator's: only in a build with it (monitor.h) */
extern const idm_fe_cal_t idm_fe_cal_default;
extern const idm_fe_cali_t idm_fe_cali_default;
#define IDM_FE_CAL_DEFAULT (&idm_fe_cal_default)
#define IDM_FE_CALI_DEFAULT (&idm_fe_cali_default)
#else /* none: the monitor calibration's estimator pointers are NULL */
#define IDM_FE_CAL_DEFAULT NULL
#define IDM_FE_CALI_DEFAULT NULL
#endif
extern const idm_lda_cal_t idm_lda_cal_default;
extern const idm_lda_cali_t idm_lda_cali_default;
extern const uint32_t idm_learned_fingerprint_default;
extern const uint32_t idm_fe_fingerprint_default;
extern const idm_obd_cal_t idm_obd_cal_default;
#ifndef IDM_INTEGER_ONLY
/* the scalings of the scaled conveniences (cal_scaled.c: host code, SCALED_SRC, not the target's core) */
extern const idm_frames_scale_t idm_frames_scale_default;
extern const idm_dtc_scale_t idm_dtc_scale_default;
#endif

#endif
