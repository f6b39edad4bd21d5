/* SMO (see smo.h). */
#include "smo.h"

#include "manifold.h"

void idm_smo_init(idm_smo_state_t *st, const idm_smo_cal_t *cal, float p, float n)
{
    float pc = idm_mf_clamp_f(&cal->mf, p);
    st->pm = pc;
    st->pm_prev = pc;
    st->n_hat = n;
    st->v = pc - pc;
    st->r_n = pc - pc;
    st->g = pc - pc;
}

/* the boundary layer: x - x + 1 (as the reference writes it: NaN stays NaN) */
static float sat1(float x)
{
    float r = x;
    if (x > 1.0f) {
        r = (x - x) + 1.0f;
    } else if (x < -1.0f) {
        r = (x - x) - 1.0f;
    } else {
        /* linear inside the layer */
    }
    return r;
}

static float smo_advance(const idm_smo_state_t *st, const idm_smo_cal_t *cal, float pm, float n, float u)
{
    float p;
    if (cal->mf.nl == 0.0f) {
        float lin = ((cal->phi_p * pm) + (cal->g_n * n)) + (cal->g_u * u);
        p = idm_mf_clamp_f(&cal->mf, lin);
    } else {
        p = idm_mf_clamp_f(&cal->mf, idm_mf_advance(&cal->mf, pm, n, u, st->g, pm - pm, pm, cal->ts));
    }
    return p;
}

float idm_smo_step(idm_smo_state_t *st, const idm_smo_cal_t *cal, float n, float u, float w)
{
    float nh = (((st->n_hat + (cal->ts_a21 * st->pm_prev)) + (cal->ts_a22 * st->n_hat)) + w) + st->v;
    float rn = n - nh;
    float rmax = cal->rn_max;
    float pm = st->pm;
    if (rn > rmax) {
        rn = rmax;
        nh = n - rmax;
    } else if (rn < -rmax) {
        rn = -rmax;
        nh = n + rmax;
    } else {
        /* inside the saturation */
    }
    st->n_hat = nh;
    st->r_n = rn;
    st->v = cal->rho_ts * sat1(rn * cal->inv_phi);
    st->pm_prev = pm;
    st->pm = smo_advance(st, cal, pm, n, u);
    return rn;
}

float idm_smo_resync(idm_smo_state_t *st, const idm_smo_cal_t *cal, float n, float u)
{
    float pm = st->pm;
    st->n_hat = n - st->r_n;
    st->pm_prev = pm;
    st->pm = smo_advance(st, cal, pm, n, u);
    return st->r_n;
}
