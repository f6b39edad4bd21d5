/* Fixed-point data-driven (LDA) detector (C build of firmware_py/core/fixed/lda_q.py): integer only, bit for bit.
 *
 * State qf[IDQ_LS_N] (int32, qspec.QLSTATE), integer state si[IDQ_LI_N] (lda_detector.ISTATE), input-check state
 * ist[IDQ_IC_N], calibration qc[IDQ_LC_N] (qspec.QLCALIB, built by lda_q.make_cal); raw CAN inputs. */
#ifndef IDQ_LDA_Q_H
#define IDQ_LDA_Q_H

#include <stdint.h>

#include "qlayout.h"

void idq_lda_init(int32_t *qf, int32_t *si, const int32_t *qc);
void idq_ic_reset(int32_t *ist);
/* the raw input check, then the detector; returns lda_detector's ST_* bits */
int32_t idq_lda_step(int32_t *qf, int32_t *si, const int32_t *qc, int32_t *ist, int32_t y1, int32_t y2,
                     int32_t th, int32_t tick);
/* the detector on a sample already checked (status: its input-check status) */
int32_t idq_lda_step_checked(int32_t *qf, int32_t *si, const int32_t *qc, int32_t y1, int32_t y2, int32_t th,
                             int32_t tick, int32_t status);
int32_t idq_lda_input_check(int32_t *ist, const int32_t *qc, int32_t y1, int32_t y2, int32_t th, int32_t tick);
void idq_lda_learned(const int32_t *qf, const int32_t *si, const int32_t *qc, int32_t *out);
void idq_lda_reset_learned(int32_t *qf, int32_t *si, const int32_t *qc, const int32_t *vals);

#endif
