/* Manifold model (see manifold.h). */
#include "manifold.h"

/* IEEE square root of a float (correctly rounded, as the reference's float32 math.sqrt). With GCC and
 * -fno-math-errno this is one instruction (vsqrt.f32 on the Cortex-M4F): no library call per frame. */
#if defined(__GNUC__)
#define IDM_SQRTF(x) __builtin_sqrtf(x)
#else
#include <math.h>
#define IDM_SQRTF(x) sqrtf(x)
#endif

float idm_mf_valve_flow(const idm_manifold_cal_t *cal, float u)
{
    float th = u + cal->th0;
    float q;
    if (th < cal->th_min) {
        th = cal->th_min;
    } else if (th > cal->th_max) {
        th = cal->th_max;
    } else {
        /* inside the valve's range */
    }
    q = ((th * th) + (cal->thr_b * th)) + cal->thr_c;
    if (q < 0.0f) {
        q = q - q; /* a guard for a bad calibration, as in the reference */
    }
    return cal->c_thr * IDM_SQRTF(q);
}

float idm_mf_rate(const idm_manifold_cal_t *cal, float p, float n, float u, float g)
{
    float r;
    if (cal->nl == 0.0f) {
        r = ((cal->a11 * p) + (cal->a12 * n)) + (cal->b11 * u);
    } else {
        float port = (cal->c_port * (n + cal->n0)) * ((p + cal->p_off) - (g * cal->p_port));
        r = ((1.0f + g) * idm_mf_valve_flow(cal, u)) - port;
    }
    return r;
}

float idm_mf_advance(const idm_manifold_cal_t *cal, float p, float n, float u, float g, float k, float y, float ts)
{
    float d = idm_mf_rate(cal, p, n, u, g) + (k * (y - p)); /* with the output injection */
    float x = ts * ((cal->c_port * (n + cal->n0)) + k);
    float poly = 1.0f - (x * (0.5f - (x * (1.0f / 6.0f)))); /* 1.0f / 6.0f: a constant expression */
    return p + ((ts * poly) * d);
}

float idm_mf_clamp_f(const idm_manifold_cal_t *cal, float p)
{
    float r = p;
    if (p > cal->p_max) {
        r = cal->p_max;
    } else if (p < cal->p_min) {
        r = cal->p_min;
    } else {
        /* inside the accepted MAP range */
    }
    return r;
}

float idm_mf_factor_num(const idm_manifold_cal_t *cal, float p, float n)
{
    return (cal->c_port * (n + cal->n0)) * ((p + cal->p_off) + cal->p_port);
}

float idm_mf_factor_den(const idm_manifold_cal_t *cal, float p, float n, float u)
{
    (void)p; /* the reference takes p for symmetry with the numerator */
    return idm_mf_valve_flow(cal, u) + ((cal->c_port * (n + cal->n0)) * cal->p_port);
}

/* the flow factor - 1 that makes the nonlinear model steady (one division: at a cold start, not per frame) */
float idm_mf_flow_factor(const idm_manifold_cal_t *cal, float p, float n, float u)
{
    float r = p - p;
    if (cal->nl != 0.0f) {
        float den = idm_mf_factor_den(cal, p, n, u);
        if (den <= 0.0f) {
            /* a closed valve: no factor (NaN goes on to the division, as in the reference) */
        } else {
            r = (idm_mf_factor_num(cal, p, n) / den) - 1.0f;
        }
    }
    return r;
}
