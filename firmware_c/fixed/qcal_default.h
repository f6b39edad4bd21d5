/* The fixed-point monitor's constant calibration (generated into qcal_default.c by firmware_c/gen/gen_qcal.py from
 * the calibration table and the shipped LDA calibration file): integers only. */
#ifndef IDQ_QCAL_DEFAULT_H
#define IDQ_QCAL_DEFAULT_H

#include "monitor_q.h"

extern const idm_frames_cal_t idq_frames_cal_default;
extern const idm_sup_cal_t idq_sup_cal_default;
extern const idm_dtc_cal_t idq_dtc_cal_default;
extern const int32_t idq_mqc_default[IDQ_MC_N];
extern const int32_t idq_lqc_default[IDQ_LC_N];
extern const idq_mon_ical_t idq_mon_ical_default;
extern const idq_mon_cal_t idq_mon_cal_default;
#if IDQ_WITH_ESTIMATOR
extern const int32_t idq_eqc_default[IDQ_EC_N];
extern const idq_mon_ecal_t idq_mon_ecal_default;
#endif

#endif
