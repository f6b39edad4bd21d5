/* Input check (see input_check.h). */
#include "input_check.h"

#include "csem.h"

void idm_ic_reset(idm_ic_state_t *ist)
{
    /* every entry stored (input_check.STATE's eight) rather than memset and two stores: a resync runs this twice
     * on one frame, and memset's set-up alone costs some 30 instructions a call on the target */
    ist->last_tick = -1;
    ist->n_ok = 0;
    ist->n_nonfinite = 0;
    ist->n_range = 0;
    ist->n_tick = 0;
    ist->n_skipped = 0;
    ist->n_gaps = 0;
    ist->gap = 1;
}

int32_t idm_ic_step(idm_ic_state_t *ist, const idm_ic_cal_t *cal, float y1, float y2, float th, int32_t tick)
{
    int32_t status;
    /* a sample inside the (finite) limits is finite: the reason of a rejection is looked for only on the way out */
    bool inside = (cal->y1_min <= y1) && (y1 <= cal->y1_max) && (cal->y2_min <= y2) && (y2 <= cal->y2_max) &&
                  (cal->th_min <= th) && (th <= cal->th_max);
    if ((!inside) && !(idm_isfinite_f(y1) && idm_isfinite_f(y2) && idm_isfinite_f(th))) {
        ist->n_nonfinite = idm_sat_add(ist->n_nonfinite, 1);
        status = IDM_IC_REJ_NONFINITE;
    } else if (!inside) {
        ist->n_range = idm_sat_add(ist->n_range, 1);
        status = IDM_IC_REJ_RANGE;
    } else if (tick <= ist->last_tick) {
        /* not advancing, or negative: last_tick is -1 (none yet) or an accepted tick >= 0 */
        ist->n_tick = idm_sat_add(ist->n_tick, 1);
        status = IDM_IC_REJ_TICK;
    } else {
        /* tick > last_tick >= -1 or last_tick < 0: the difference fits int32 for ticks in [0, INT32_MAX] */
        int32_t gap = (ist->last_tick < 0) ? 1 : (tick - ist->last_tick);
        ist->last_tick = tick;
        ist->gap = gap;
        ist->n_ok = idm_sat_add(ist->n_ok, 1);
        if (gap > 1) {
            ist->n_skipped = idm_sat_add(ist->n_skipped, gap - 1);
            ist->n_gaps = idm_sat_add(ist->n_gaps, 1);
            status = IDM_IC_GAP;
        } else {
            status = IDM_IC_OK;
        }
    }
    return status;
}
