/* Manifold-pressure model shared by the UIO and the SMO (mirror of firmware_py/core/manifold.py): the paper's
 * linearisation or the nonlinear filling-and-emptying equation, one frame ahead, saturated to the accepted MAP
 * range. Calibration layout: layouts.h (idm_manifold_cal_t).
 *
 * Arithmetic, as the float32 reference computes it: the linear model in float; the nonlinear model's rate and
 * one-frame advance in double where the reference's float64 literals (1.0 + g, 1.0 - x (0.5 - x / 6)) promote
 * them, in float elsewhere; the result is a double the caller rounds into its float state.
 */
#ifndef IDM_MANIFOLD_H
#define IDM_MANIFOLD_H

#include "layouts.h"

float idm_mf_valve_flow(const idm_manifold_cal_t *cal, float u);
double idm_mf_rate(const idm_manifold_cal_t *cal, float p, float n, float u, float g);
double idm_mf_advance(const idm_manifold_cal_t *cal, float p, float n, float u, float g, float k, float y, float ts);
double idm_mf_clamp_d(const idm_manifold_cal_t *cal, double p);
float idm_mf_clamp_f(const idm_manifold_cal_t *cal, float p);
float idm_mf_factor_num(const idm_manifold_cal_t *cal, float p, float n);
float idm_mf_factor_den(const idm_manifold_cal_t *cal, float p, float n, float u);
double idm_mf_flow_factor(const idm_manifold_cal_t *cal, float p, float n, float u);

#endif
