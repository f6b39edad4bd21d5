/* Fixed-point fault estimator (C build of firmware_py/core/fixed/estimator_q.py): integer only, bit for bit.
 *
 * State qs[IDQ_ES_N] (int32, qspec.QESTATE: the float estimator's state less the frame as received, each entry in
 * its Q format), integer state ist[IDQ_EI_N] (qspec.QEISTATE: fault_estimator.ISTATE, then n_sat), calibration
 * qc[IDQ_EC_N] (qspec.QECALIB, built by estimator_q.make_cal); inputs the raw CAN signals (y1 0.01 kPa, y2 0.25 rpm,
 * theta_cmd 0.001 %). The caller owns every array. */
#ifndef IDQ_ESTIMATOR_Q_H
#define IDQ_ESTIMATOR_Q_H

#include <stdint.h>

#include "qlayout.h"

void idq_est_reset(int32_t *qs, int32_t *ist);
/* one frame; returns fault_estimator's decision bits (IDQ_E_D_*) */
int32_t idq_est_step(int32_t *qs, int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th, int32_t tick);
/* out[IDQ_E_NL]: flow factor (G), valve bias (U), MAP bias (P), valid (estimator_q.learned) */
void idq_est_learned(const int32_t *qs, const int32_t *ist, const int32_t *qc, int32_t *out);
void idq_est_reset_learned(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *vals);

#endif
