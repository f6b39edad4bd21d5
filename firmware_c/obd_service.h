/* OBD-II service handler, SAE J1979 on CAN (mirror of firmware_py/core/obd_service.py, j1979_k): one request
 * in, the answer written into the caller's buffer, its length returned (0 = stay silent).
 *
 * Services 01, 02, 03, 04, 06, 07, 09, 0A and (with IDM_WITH_UDS, below) 22 (FD00-FD05; with uds_dids also F4xx /
 * F6xx / F8xx), answers and
 * negative responses byte for byte as docs/obd.md lists them. Reads the DTC memory (service 04 clears it), the
 * live values (the monitor's writes) and the handler's calibration; no allocation, no static data, never fails.
 * The dispatcher of OBD on UDS (services 10 14 19 22 3E, protocol selection) is uds_service.h.
 *
 * IDM_WITH_UDS 1: the ISO 14229-1 (UDS) services are part of the build: the dispatcher of uds_service.c (10 14 19 3E,
 * protocol selection) and service 22 ReadDataByIdentifier here, with its DIDs (the manufacturer's FD00-FD05 and
 * the J1979-2 DIDs F4xx / F6xx / F8xx): the host library and the vector runners. 0 (the default, the core's target
 * objects): none of them is compiled; idm_obd_j1979 is the J1979 handler a J1979 ECU calls, services 01-0A with
 * the answers of the build with the option, and service 22 is a service it does not support (7F 22 11, silence to
 * a functional request; uds_dids then changes nothing).
 */
#ifndef IDM_OBD_SERVICE_H
#define IDM_OBD_SERVICE_H

#include <stdbool.h>
#include <stdint.h>

#include "csem.h"
#include "dtc.h"
#include "layouts.h" /* IDM_WITH_UDS's default, 0 */

/* the largest ISO-TP message on classic CAN: no answer is longer */
#define IDM_OBD_MAX_ANSWER 4095u

/* The least answer buffer (a shorter one: no answer; obd_service.MIN_ANSWER): the longest answer of any request
 * but service 22, whose answer is NRC 0x14 when it does not fit the buffer. The longest: service 02 with 6 PID /
 * frame pairs of 4-byte bitmaps (1 + 6 * 6), service 06 on one MID holding every mode 06 test (1 + 9 N_MON), 19 42
 * with every DTC (6 + 5 N_DTC). 64 bytes with 7 tests and 4 DTCs. */
#define IDM_OBD_ANSWER_06 (1u + (9u * (uint32_t)IDM_N_MON))
#define IDM_OBD_ANSWER_19 (6u + (5u * (uint32_t)IDM_N_DTC))
#define IDM_OBD_ANSWER_0619 ((IDM_OBD_ANSWER_06 > IDM_OBD_ANSWER_19) ? IDM_OBD_ANSWER_06 : IDM_OBD_ANSWER_19)
#define IDM_OBD_MIN_ANSWER ((IDM_OBD_ANSWER_0619 > 37u) ? IDM_OBD_ANSWER_0619 : 37u)

/* protocols served (idm_obd_cal_i_t.protocol) */
#define IDM_PROTO_J1979 ((int32_t)0)
#define IDM_PROTO_J1979_2 ((int32_t)1)
#define IDM_PROTO_BOTH ((int32_t)2)

typedef struct {
    idm_obd_cal_i_t i;   /* integer limits and flags (obd_service.CAL_I) */
    idm_obd_ident_t b;   /* identification bytes (obd_service.CAL_B) */
} idm_obd_cal_t;

/* The answer to one J1979 request (service ID first, n_req bytes; functional: it came on 0x7DF) written into out
 * (out_size >= IDM_OBD_MIN_ANSWER bytes, else no answer; a service 22 answer longer than out_size or
 * IDM_OBD_MAX_ANSWER is NRC 0x14); returns its length, 0 = no answer. uds_dids: service 22 also serves the J1979
 * data under F4xx / F6xx / F8xx (OBD on UDS). */
uint32_t idm_obd_j1979(const uint8_t *req, uint32_t n_req, bool functional, idm_dtc_state_t *dtc,
                       const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                       const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size, bool uds_dids);

/* One request as the two dispatchers pass it between their services (obd_service.c, uds_service.c): the
 * request, the memory, the live values, the calibrations and the answer buffer, whose first cap bytes the
 * writers fill (cap = min(out_size, IDM_OBD_MAX_ANSWER); nothing is written at or past cap: a service 22
 * answer whose end passes cap is NRC 0x14, and no other answer is longer than IDM_OBD_MIN_ANSWER). */
typedef struct {
    const uint8_t *req;
    int32_t n;          /* request length, at most INT32_MAX */
    bool functional;    /* it came on 0x7DF */
    bool uds_dids;      /* service 22 also serves F4xx / F6xx / F8xx */
    idm_dtc_state_t *dtc;
    const idm_dtc_cal_t *dcal;
    const idm_live_f_t *lf;
    const idm_live_i_t *li;
    const idm_obd_cal_t *cal;
    uint8_t *out;
    int32_t cap;
    int32_t pos;        /* the writers' cursor: where the next byte goes */
} idm_obd_req_t;

/* a freeze frame's value PID (05 0B 0C 0D 4C) from its stored integer fields at out[pos]: the new end, -1 for
 * another PID, -2 when it does not fit below cap (nothing written) */
int32_t idm_obd_ff_pid_put(uint32_t pid, const idm_dtc_entry_t *e, uint8_t *out, int32_t pos, int32_t cap);

/* shared with uds_service.c (the same writers the Python dispatcher imports from obd_service) */
/* fills q for one request; false: no answer (an empty request or a buffer below IDM_OBD_MIN_ANSWER) */
static inline bool idm_obd_req_init(idm_obd_req_t *q, const uint8_t *req, uint32_t n_req, bool functional, idm_dtc_state_t *dtc,
                      const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                      const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size)
{
    /* a length beyond INT32_MAX reads as INT32_MAX: every service answers both with the same length NRC */
    q->req = req;
    q->n = (n_req > 0x7FFFFFFFu) ? IDM_I32_MAX : (int32_t)n_req;
    q->functional = functional;
    q->uds_dids = false;
    q->dtc = dtc;
    q->dcal = dcal;
    q->lf = lf;
    q->li = li;
    q->cal = cal;
    q->out = out;
    q->cap = (out_size < IDM_OBD_MAX_ANSWER) ? (int32_t)out_size : (int32_t)IDM_OBD_MAX_ANSWER;
    q->pos = 0;
    return (n_req > 0u) && (out_size >= IDM_OBD_MIN_ANSWER);
}
void idm_obd_put(idm_obd_req_t *q, uint32_t v, int32_t n);
int32_t idm_obd_neg(idm_obd_req_t *q, uint32_t sid, uint32_t nrc, bool uds);
int32_t idm_obd_ff_next(const idm_dtc_state_t *dtc, uint32_t prev_seq, int32_t prev_i);
bool idm_obd_clear(idm_obd_req_t *q);
bool idm_obd_is_service(uint32_t sid);
#if IDM_WITH_UDS
int32_t idm_obd_service_22(idm_obd_req_t *q);
#endif
int32_t idm_obd_dispatch(idm_obd_req_t *q);

#endif
