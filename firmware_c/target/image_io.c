/* Target-only: the inputs of the image figure's main (image.c), in an object of their own; the monitor's
 * calibration is the generated one (its block calibrations and its own values), as a firmware image's can be
 * (docs/porting.md, "The API"). */
#include "cal_default.h"
#include "mon_cal_default.h"
#include "monitor.h"
#include "obd_service.h"

const idm_mon_cal_t *const image_cal = &idm_mon_cal_default;
volatile uint8_t image_in[8];
uint8_t image_req[IDM_OBD_MAX_ANSWER];
volatile uint32_t image_sink;
