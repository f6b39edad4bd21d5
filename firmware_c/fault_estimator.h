/* Fault estimator (mirror of firmware_py/core/fault_estimator.py; the design: docs/estimator.md): the IAC valve
 * bias [% opening] and the MAP sensor bias [kPa] estimated frame by frame by an observer on the nonlinear
 * manifold equation with the valve bias as a slow state, a one-frame jump test and a step GLR for MAP steps, and
 * CUSUM decisions on the estimates. float32 throughout, in the reference's operation order (constants are float,
 * integer calibrations compare as integers); one square root (the valve flow) per frame, no division but one per
 * key-on. State, integer state and calibration: layouts.h (idm_fe_state_t, idm_fe_istate_t, idm_fe_cal_t), owned
 * by the caller (the monitor keeps them apart from its own struct: idm_mon_t.est). Never fails: a rejected frame
 * is a decision bit.
 */
#ifndef IDM_FAULT_ESTIMATOR_H
#define IDM_FAULT_ESTIMATOR_H

#include <stdint.h>

#include "layouts.h"

/* decision bits (the model-based detector's values) */
#define IDM_FE_D_VALVE ((int32_t)1)
#define IDM_FE_D_PRESS ((int32_t)2)
#define IDM_FE_D_REJECTED ((int32_t)4)
#define IDM_FE_D_HOLD ((int32_t)8)
#define IDM_FE_D_VALVE_LOW ((int32_t)16)
#define IDM_FE_D_SUSP ((int32_t)32)

/* learned values (fault_estimator.L_*), kept across operation cycles */
#define IDM_FE_L_G 0
#define IDM_FE_L_FV 1
#define IDM_FE_L_FP 2
#define IDM_FE_L_VALID 3
#define IDM_FE_NL 4

typedef struct { /* the estimator's whole state: the caller's, one per monitor (apart from idm_mon_t) */
    idm_fe_state_t st;
    idm_fe_istate_t ist;
    float learned[IDM_FE_NL]; /* the learned values kept across operation cycles (IDM_FE_L_*) */
} idm_fe_t;

/* Power-on: no estimate, counters cleared; the observer starts on the next accepted frame. */
void idm_fe_reset(idm_fe_state_t *st, idm_fe_istate_t *ist);
/* One frame: y1 MAP [kPa], y2 speed [rpm], theta_cmd [%], tick (5 ms frames); returns the IDM_FE_D_* bits. */
/* The values worth keeping for the next operation cycle into out[IDM_FE_NL] (fault_estimator.learned). */
void idm_fe_learned(const idm_fe_state_t *st, const idm_fe_istate_t *ist, const idm_fe_cal_t *cal, float *out);
/* idm_fe_reset, then the learned values vals[IDM_FE_NL] restored when valid (fault_estimator.reset_learned); vals
 * may be this state's own idm_fe_learned copy. */
void idm_fe_reset_learned(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal, const float *vals);
int32_t idm_fe_step(idm_fe_state_t *st, idm_fe_istate_t *ist, const idm_fe_cal_t *cal, const idm_fe_cali_t *cali,
                    float y1, float y2, float theta_cmd, int32_t tick);

#endif
