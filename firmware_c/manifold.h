/* Manifold-pressure model shared by the UIO and the SMO (mirror of firmware_py/core/manifold.py): the paper's
 * linearisation or the nonlinear filling-and-emptying equation, one frame ahead, saturated to the accepted MAP
 * range. Calibration layout: layouts.h (idm_manifold_cal_t).
 *
 * Arithmetic, as the float32 reference computes it: float throughout, constants included (1.0f + g,
 * 1.0f - x (0.5f - x (1.0f / 6.0f))): no double on the per-frame path, so a single-precision FPU runs it all.
 */
#ifndef IDM_MANIFOLD_H
#define IDM_MANIFOLD_H

#include "layouts.h"

float idm_mf_valve_flow(const idm_manifold_cal_t *cal, float u);
float idm_mf_rate(const idm_manifold_cal_t *cal, float p, float n, float u, float g);
float idm_mf_advance(const idm_manifold_cal_t *cal, float p, float n, float u, float g, float k, float y, float ts);
float idm_mf_clamp_f(const idm_manifold_cal_t *cal, float p);
float idm_mf_factor_num(const idm_manifold_cal_t *cal, float p, float n);
float idm_mf_factor_den(const idm_manifold_cal_t *cal, float p, float n, float u);
float idm_mf_flow_factor(const idm_manifold_cal_t *cal, float p, float n, float u);

#endif
