/* Sliding-mode observer of Pm and N (mirror of firmware_py/core/smo.py): the manifold model driven by the command
 * and the measured speed, the speed channel driven by the UIO's unexplained speed change w and a boundary-layer
 * injection; r_N saturated at +/-rn_max. float32; layouts: layouts.h. Never fails.
 */
#ifndef IDM_SMO_H
#define IDM_SMO_H

#include "layouts.h"

void idm_smo_init(idm_smo_state_t *st, const idm_smo_cal_t *cal, float p, float n);
float idm_smo_step(idm_smo_state_t *st, const idm_smo_cal_t *cal, float n, float u, float w);
float idm_smo_resync(idm_smo_state_t *st, const idm_smo_cal_t *cal, float n, float u);

#endif
