/* Unknown-input observer of the idle model (mirror of firmware_py/core/uio.py): the pressure channel (manifold
 * model with output injection on the accommodated pressure) and the speed change over one frame that the model
 * does not explain (w, the torque estimate's share), without a rate intermediate. float32; layouts: layouts.h.
 * p, n, u: pressure, speed and command deviations. Never fails.
 */
#ifndef IDM_UIO_H
#define IDM_UIO_H

#include "layouts.h"

void idm_uio_init(idm_uio_state_t *st, const idm_uio_cal_t *cal, float p, float n);
float idm_uio_step(idm_uio_state_t *st, const idm_uio_cal_t *cal, float p, float n, float u);
float idm_uio_resync(idm_uio_state_t *st, const idm_uio_cal_t *cal, float p, float n, float u);

#endif
