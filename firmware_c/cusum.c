/* CUSUM (see cusum.h). */
#include "cusum.h"

void idm_cusum_reset(idm_cusum_state_t *st, const idm_cusum_cal_t *cal)
{
    st->s = cal->h - cal->h; /* the reference's h - h: 0, or NaN for a NaN threshold */
}

bool idm_cusum_step(idm_cusum_state_t *st, const idm_cusum_cal_t *cal, float r)
{
    float s = st->s + (cal->gain * (r - cal->mid));
    if (s < 0.0f) {
        s = s - s; /* the reference's s - s: +0 (NaN for -inf) */
    }
    if (s > cal->smax) {
        s = cal->smax;
    }
    st->s = s;
    return s >= cal->h;
}

bool idm_cusum_alarm(const idm_cusum_state_t *st, const idm_cusum_cal_t *cal)
{
    return st->s >= cal->h;
}
