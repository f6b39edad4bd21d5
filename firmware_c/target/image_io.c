/* Target-only: the inputs of the image figure's main (image.c), in an object of their own. */
#include "monitor.h"
#include "obd_service.h"

idm_mon_cal_t image_cal;
volatile uint8_t image_in[8];
uint8_t image_req[IDM_OBD_MAX_ANSWER];
volatile uint32_t image_sink;
