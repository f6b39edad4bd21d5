/* UIO (see uio.h). */
#include "uio.h"

#include "manifold.h"

void idm_uio_init(idm_uio_state_t *st, const idm_uio_cal_t *cal, float p, float n)
{
    float pc = idm_mf_clamp_f(&cal->mf, p);
    st->z = pc;
    st->p_prev = pc;
    st->n_prev = n;
    st->t_raw = pc - pc; /* the reference's zero of the state's type */
    st->t_f = pc - pc;
    st->p_u = pc;
    st->g = pc - pc;
}

/* p_u one frame ahead, saturated (the reference's _advance; float throughout) */
static float uio_advance(const idm_uio_state_t *st, const idm_uio_cal_t *cal, float pu, float n, float u, float p)
{
    float z;
    if (cal->mf.nl == 0.0f) {
        float lin = (((cal->phi * pu) + (cal->g_n * n)) + (cal->g_u * u)) + (cal->g_y * p);
        z = idm_mf_clamp_f(&cal->mf, lin);
    } else {
        z = idm_mf_clamp_f(&cal->mf, idm_mf_advance(&cal->mf, pu, n, u, st->g, cal->k1, p, cal->ts));
    }
    return z;
}

float idm_uio_step(idm_uio_state_t *st, const idm_uio_cal_t *cal, float p, float n, float u)
{
    float w = ((n - st->n_prev) - (cal->ts_a21 * st->p_prev)) - (cal->ts_a22 * st->n_prev);
    float t_raw = w * cal->inv_ts_e;
    float pu = st->z;
    st->t_raw = t_raw;
    st->t_f = st->t_f + (cal->alpha_t * (t_raw - st->t_f));
    st->p_u = pu;
    st->p_prev = pu;
    st->n_prev = n;
    st->z = uio_advance(st, cal, pu, n, u, p);
    return w;
}

float idm_uio_resync(idm_uio_state_t *st, const idm_uio_cal_t *cal, float p, float n, float u)
{
    float pu = st->z;
    st->p_u = pu;
    st->p_prev = pu;
    st->n_prev = n;
    st->z = uio_advance(st, cal, pu, n, u, p);
    return p - p;
}
