/* OBD on UDS, SAE J1979-2 over ISO 14229-1 (mirror of firmware_py/core/uds_service.py, handle_k): the monitor's
 * diagnostic dispatcher. The calibration's protocol (idm_obd_cal_i_t.protocol) selects what it serves: J1979's
 * services 01-0A (obd_service.h), the UDS services 10 14 19 22 3E, or both (the default). Answers byte by byte:
 * docs/obd.md ("OBD on UDS"). */
#ifndef IDM_UDS_SERVICE_H
#define IDM_UDS_SERVICE_H

#include <stdbool.h>
#include <stdint.h>

#include "obd_service.h"

#if !IDM_WITH_UDS
#error "uds_service.h: the UDS services are a build option (IDM_WITH_UDS 1, obd_service.h)"
#endif

/* The answer to one diagnostic request (service ID first, n_req bytes; functional: it came on 0x7DF) written into
 * out (out_size >= IDM_OBD_MIN_ANSWER bytes, else no answer; a service 22 answer longer than out_size is NRC
 * 0x14); returns its length, 0 = no answer. Services 04 and 14 clear the DTC memory. */
uint32_t idm_uds_handle(const uint8_t *req, uint32_t n_req, bool functional, idm_dtc_state_t *dtc,
                        const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                        const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size);

#endif
