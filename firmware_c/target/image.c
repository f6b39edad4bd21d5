/* Target-only: a firmware image's use of the core through its documented API (init, step, tick, the live values,
 * the diagnostic handler: the dispatcher with the UDS services, build/m4u/, the J1979 handler without, build/m4/;
 * the clear poll, both NVM images), for the ROM figure of a linked image (`make target`: linked with --gc-sections,
 * so the image holds what the API reaches, with the C library's and the compiler's routines it calls). The inputs
 * come from an object of their own (image_io.c), so nothing is constant-folded away. */
#include "cal_default.h"
#include "learned_image.h"
#include "monitor.h"
#include "obd_service.h"
#if IDM_WITH_UDS
#include "uds_service.h"
#endif

extern const idm_mon_cal_t *const image_cal;
extern volatile uint8_t image_in[8];
extern uint8_t image_req[IDM_OBD_MAX_ANSWER];
extern volatile uint32_t image_sink;

static idm_mon_t mon;
static idm_live_f_t lf;
static idm_live_i_t li;
static uint8_t answer[IDM_OBD_MAX_ANSWER];
static uint8_t dtc_img[IDM_DTC_IMAGE_SIZE];
static uint8_t lrn_img[IDM_LEARNED_IMAGE_SIZE];
static float lrn[IDM_LEARNED_NV]; /* the image's values: the model-based detector's, then the estimator's (zeros) */

int main(void);
int main(void)
{
    uint8_t d[8];
    uint32_t k;
    for (k = 0u; k < 8u; k++) {
        d[k] = image_in[k];
    }
    image_sink = (uint32_t)idm_mon_init(&mon, image_cal);
    image_sink = idm_mon_step(&mon, image_cal, image_sink, 8u, d, image_sink);
    image_sink = idm_mon_tick(&mon, image_cal, image_sink);
    idm_mon_live(&mon, image_cal, &lf, &li);
#if IDM_WITH_UDS /* the dispatcher (J1979 and OBD on UDS) */
    image_sink = idm_uds_handle(image_req, image_sink, image_sink != 0u, &mon.dtc, &idm_dtc_cal_default, &lf, &li,
                                &idm_obd_cal_default, answer, sizeof(answer));
#else /* the J1979 handler alone */
    image_sink = idm_obd_j1979(image_req, image_sink, image_sink != 0u, &mon.dtc, &idm_dtc_cal_default, &lf, &li,
                               &idm_obd_cal_default, answer, sizeof(answer), false);
#endif
    image_sink = idm_mon_poll_clear(&mon, image_cal);
    idm_dtc_to_image(&mon.dtc, &idm_dtc_cal_default, dtc_img);
    image_sink = (uint32_t)idm_dtc_from_image(&mon.dtc, dtc_img, image_sink, &idm_dtc_cal_default);
    for (k = 0u; k < (uint32_t)IDM_MFDI_NL; k++) {
        lrn[k] = mon.learned[k];
    }
    idm_learned_to_image(lrn, image_sink, idm_learned_fingerprint_default, idm_fe_fingerprint_default, lrn_img);
    image_sink = (uint32_t)idm_learned_from_image(lrn_img, image_sink, idm_learned_fingerprint_default,
                                                  idm_fe_fingerprint_default, lrn);
    for (k = 0u; k < (uint32_t)IDM_MFDI_NL; k++) {
        mon.learned[k] = lrn[k];
    }
    return 0;
}
