/* Frame supervision of the sensor stream (mirror of firmware_py/core/supervision.py): length, checksum,
 * counter, range and timing verdicts, silence detection. State and calibration layouts: layouts.h (generated
 * from the Python declarations). The clock is a wrapping 32-bit ms counter compared wrap-safe; the counters and
 * the tick saturate at INT32_MAX. Never fails.
 */
#ifndef IDM_SUPERVISION_H
#define IDM_SUPERVISION_H

#include <stdbool.h>
#include <stdint.h>

#include "layouts.h"

#define IDM_V_USE ((int32_t)0)
#define IDM_V_USE_LOST ((int32_t)1)
#define IDM_V_RESYNC ((int32_t)2)
#define IDM_V_REJ_DLC ((int32_t)3)
#define IDM_V_REJ_CRC ((int32_t)4)
#define IDM_V_REJ_REPEATED ((int32_t)5)
#define IDM_V_REJ_RANGE ((int32_t)6)

#define IDM_SUP_N_TELEMETRY 7

void idm_sup_reset(idm_sup_state_t *st);
int32_t idm_sup_step_frame(idm_sup_state_t *st, const idm_sup_cal_t *cal, uint32_t now_ms, int32_t e2e_status,
                           int32_t counter, int32_t range_flags);
int32_t idm_sup_step_time(idm_sup_state_t *st, const idm_sup_cal_t *cal, uint32_t now_ms);
void idm_sup_set_ignition(idm_sup_state_t *st, bool on);
/* the seven counters of supervision.telemetry; host code (host_entries.c) */
void idm_sup_telemetry(const idm_sup_state_t *st, int32_t out[IDM_SUP_N_TELEMETRY]);

#endif
