/* Fixed-point model-based detector (C build of firmware_py/core/fixed/model_fdi_q.py): integer only, bit for bit.
 *
 * State qs[IDQ_MS_N] (int32, qspec.QSTATE: the float state's names and offsets, each in its Q format), integer
 * state ist[IDQ_MI_N] (model_fdi.ISTATE), calibration qc[IDQ_MC_N] (qspec.QCALIB, built by model_fdi_q.make_cal);
 * inputs the raw CAN signals (y1 0.01 kPa, y2 0.25 rpm, theta_cmd 0.001 %). The caller owns every array. */
#ifndef IDQ_MODEL_FDI_Q_H
#define IDQ_MODEL_FDI_Q_H

#include <stdint.h>

#include "qlayout.h"

void idq_mfdi_reset(int32_t *qs, int32_t *ist);
/* one frame; returns model_fdi's decision bits (IDQ_M_D_*) */
int32_t idq_mfdi_step(int32_t *qs, int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th,
                      int32_t tick);
/* out[IDQ_M_NL]: base, rp_off, b_hat, valid, g_dev (model_fdi_q.learned) */
void idq_mfdi_learned(const int32_t *qs, const int32_t *ist, const int32_t *qc, int32_t *out);
void idq_mfdi_reset_learned(int32_t *qs, int32_t *ist, const int32_t *qc, const int32_t *vals);

#endif
