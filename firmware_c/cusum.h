/* One-sided CUSUM (Page) test on the log-likelihood ratio of two fitted normals (mirror of
 * firmware_py/core/cusum.py): s = min(s_max, max(0, s + gain * (r - mid))), alarm while s >= h.
 * float32 in the Python float32 core's operation order; a NaN residual makes the statistic NaN (no alarm), as
 * in the reference. Scaling and overflow behaviour: s stays in [0, s_max] for finite residuals.
 */
#ifndef IDM_CUSUM_H
#define IDM_CUSUM_H

#include <stdbool.h>

#include "layouts.h"

/* layouts (generated from the declaration): idm_cusum_cal_t {gain, mid, h, smax}, idm_cusum_state_t {s} */

void idm_cusum_reset(idm_cusum_state_t *st, const idm_cusum_cal_t *cal);
bool idm_cusum_step(idm_cusum_state_t *st, const idm_cusum_cal_t *cal, float r);
bool idm_cusum_alarm(const idm_cusum_state_t *st, const idm_cusum_cal_t *cal);

#endif
