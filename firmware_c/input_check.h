/* Input check shared by both detectors (mirror of firmware_py/core/input_check.py): rejects NaN / inf, values
 * outside the calibrated ranges and ticks that do not advance or are negative; flags accepted frames after skipped ticks.
 * Layouts: layouts.h. Arithmetic: the detectors' float32; counters saturate at INT32_MAX. Never fails.
 */
#ifndef IDM_INPUT_CHECK_H
#define IDM_INPUT_CHECK_H

#include <stdbool.h>
#include <stdint.h>

#include "layouts.h"

#define IDM_IC_OK ((int32_t)0)
#define IDM_IC_GAP ((int32_t)1)
#define IDM_IC_REJ_NONFINITE ((int32_t)2)
#define IDM_IC_REJ_RANGE ((int32_t)3)
#define IDM_IC_REJ_TICK ((int32_t)4)

void idm_ic_reset(idm_ic_state_t *ist);
int32_t idm_ic_step(idm_ic_state_t *ist, const idm_ic_cal_t *cal, float y1, float y2, float th, int32_t tick);

static inline bool idm_ic_accepted(int32_t status)
{
    return status <= IDM_IC_GAP;
}

#endif
