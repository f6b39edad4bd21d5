/* OBD on UDS (see uds_service.h; every byte choice: docs/obd.md, "OBD on UDS"). */
#include "uds_service.h"

#define NRC_SERVICE_NOT_SUPPORTED 0x11u
#define NRC_SUBFUNCTION_NOT_SUPPORTED 0x12u
#define NRC_INCORRECT_LENGTH 0x13u
#define NRC_CONDITIONS_NOT_CORRECT 0x22u
#define NRC_REQUEST_OUT_OF_RANGE 0x31u

#define FGID_EMISSIONS 0x33u
#define GROUP_EMISSIONS 0xFFFF33u
#define GROUP_ALL 0xFFFFFFu
#define DTC_FORMAT_J2012_04 0x04u
#define STATUS_AVAILABILITY 0xFFu /* every bit of the status byte is maintained */
#define SEVERITY_AVAILABILITY 0xE0u
#define FREEZE_RECORD 0x00u
#define ALL_RECORDS 0xFFu
#define N_SNAPSHOT_DIDS 5

static uint8_t uds_byte(uint32_t v)
{
    return (uint8_t)(v & 0xFFu);
}

/* the failure-type byte of entry i (uds.ftb_valve ... in dtc.ENTRY_NAMES order) */
static uint32_t ftb(const idm_obd_cal_t *cal, int32_t i)
{
    int32_t v;
    switch (i) {
    case 0: v = cal->i.ftb_valve; break;
    case 1: v = cal->i.ftb_pressure; break;
    case 2: v = cal->i.ftb_lost_comm; break;
    default: v = cal->i.ftb_valve_low; break;
    }
    return (uint32_t)v & 0xFFu;
}

/* the 3-byte DTC of entry i: J2012 two-byte code << 8 | failure-type byte */
static uint32_t dtc3(const idm_dtc_cal_t *dcal, const idm_obd_cal_t *cal, int32_t i)
{
    return (((uint32_t)dcal->c[i].code & 0xFFFFu) << 8u) | ftb(cal, i);
}

static int32_t dtc_and_status(const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal, const idm_obd_cal_t *cal,
                              int32_t i, uint8_t *out, int32_t pos)
{
    uint32_t v = dtc3(dcal, cal, i);
    out[pos] = uds_byte(v >> 16u);
    out[pos + 1] = uds_byte(v >> 8u);
    out[pos + 2] = uds_byte(v);
    out[pos + 3] = uds_byte((uint32_t)dtc->d[i].status & STATUS_AVAILABILITY);
    return pos + 4;
}

/* entry whose 3-byte DTC is req[2..4], -1 if this memory has no such DTC */
static int32_t entry_of(const uint8_t *req, const idm_dtc_cal_t *dcal, const idm_obd_cal_t *cal)
{
    uint32_t want = ((uint32_t)req[2] << 16u) | ((uint32_t)req[3] << 8u) | (uint32_t)req[4];
    int32_t found = -1;
    int32_t i;
    for (i = 0; (i < IDM_N_DTC) && (found < 0); i++) {
        if (dtc3(dcal, cal, i) == want) {
            found = i;
        }
    }
    return found;
}

/* 19 ReadDTCInformation: the request length of each reportType (0 = not supported) */
static int32_t report_length(uint32_t rt)
{
    int32_t n = 0;
    if ((rt == 0x01u) || (rt == 0x02u) || (rt == 0x55u)) {
        n = 3;
    } else if ((rt == 0x03u) || (rt == 0x0Au)) {
        n = 2;
    } else if ((rt == 0x04u) || (rt == 0x06u)) {
        n = 6;
    } else if (rt == 0x42u) {
        n = 5;
    } else {
        /* not supported */
    }
    return n;
}

/* extended data record r (1 .. 4) of an entry: failing cycles, passing cycles, aging warm-ups, permanent flag */
static int32_t ext_record(const idm_dtc_entry_t *e, uint32_t r)
{
    int32_t v;
    switch (r) {
    case 1u: v = e->fail_cyc; break;
    case 2u: v = e->pass_cyc; break;
    case 3u: v = e->warmups; break;
    default: v = e->perm; break;
    }
    return v;
}

static int32_t report_04(const uint8_t *req, const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal,
                         const idm_obd_cal_t *cal, uint8_t *out)
{
    static const uint32_t snapshot_dids[N_SNAPSHOT_DIDS] = {0xF405u, 0xF40Bu, 0xF40Cu, 0xF40Du, 0xF44Cu};
    int32_t r = -(int32_t)NRC_REQUEST_OUT_OF_RANGE;
    int32_t i = entry_of(req, dcal, cal);
    if ((i >= 0) && ((req[5] == FREEZE_RECORD) || (req[5] == ALL_RECORDS))) {
        const idm_dtc_entry_t *e = &dtc->d[i];
        int32_t pos = dtc_and_status(dtc, dcal, cal, i, out, 2);
        if (e->ff_seq != 0u) {
            int32_t k;
            out[pos] = (uint8_t)FREEZE_RECORD;
            out[pos + 1] = (uint8_t)N_SNAPSHOT_DIDS;
            pos += 2;
            for (k = 0; k < N_SNAPSHOT_DIDS; k++) {
                int32_t w;
                pos = idm_obd_put16(out, pos, snapshot_dids[k]);
                w = idm_obd_ff_pid_put(snapshot_dids[k] & 0xFFu, e, out, pos, (int32_t)IDM_OBD_MAX_ANSWER);
                pos = (w >= 0) ? w : pos; /* the five PIDs always have a value from a stored frame */
            }
        }
        r = pos;
    }
    return r;
}

static int32_t report_06(const uint8_t *req, const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal,
                         const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r = -(int32_t)NRC_REQUEST_OUT_OF_RANGE;
    int32_t i = entry_of(req, dcal, cal);
    uint32_t rec = (uint32_t)req[5];
    if ((i >= 0) && ((rec == ALL_RECORDS) || ((rec >= 1u) && (rec <= 4u)))) {
        int32_t pos = dtc_and_status(dtc, dcal, cal, i, out, 2);
        uint32_t k;
        for (k = 1u; k <= 4u; k++) {
            if ((rec == k) || (rec == ALL_RECORDS)) {
                int32_t v = ext_record(&dtc->d[i], k);
                out[pos] = uds_byte(k);
                out[pos + 1] = uds_byte((v > 255) ? 255u : ((v < 0) ? 0u : (uint32_t)v));
                pos += 2;
            }
        }
        r = pos;
    }
    return r;
}

/* the positive answer of one 19 report (its length), or -NRC */
static int32_t report(const uint8_t *req, const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal,
                      const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    int32_t i;
    int32_t pos;
    uint32_t rt = (uint32_t)req[1] & 0x7Fu;
    out[0] = 0x59u;
    out[1] = uds_byte(rt);
    if (rt == 0x01u) {
        uint32_t k = 0u;
        for (i = 0; i < IDM_N_DTC; i++) {
            if (((uint32_t)dtc->d[i].status & (uint32_t)req[2] & STATUS_AVAILABILITY) != 0u) {
                k++;
            }
        }
        out[2] = (uint8_t)STATUS_AVAILABILITY;
        out[3] = (uint8_t)DTC_FORMAT_J2012_04;
        r = idm_obd_put16(out, 4, k);
    } else if ((rt == 0x02u) || (rt == 0x0Au)) {
        out[2] = (uint8_t)STATUS_AVAILABILITY;
        pos = 3;
        for (i = 0; i < IDM_N_DTC; i++) {
            if ((rt == 0x0Au) || (((uint32_t)dtc->d[i].status & (uint32_t)req[2]) != 0u)) {
                pos = dtc_and_status(dtc, dcal, cal, i, out, pos);
            }
        }
        r = pos;
    } else if (rt == 0x03u) {
        pos = 2;
        i = idm_obd_ff_next(dtc, 0u, -1);
        while (i >= 0) {
            pos = dtc_and_status(dtc, dcal, cal, i, out, pos);
            out[pos - 1] = (uint8_t)FREEZE_RECORD; /* the record number in place of the status byte */
            i = idm_obd_ff_next(dtc, dtc->d[i].ff_seq, i);
        }
        r = pos;
    } else if (rt == 0x04u) {
        r = report_04(req, dtc, dcal, cal, out);
    } else if (rt == 0x06u) {
        r = report_06(req, dtc, dcal, cal, out);
    } else if (rt == 0x42u) {
        r = -(int32_t)NRC_REQUEST_OUT_OF_RANGE;
        if (req[2] == FGID_EMISSIONS) {
            uint32_t sev = (uint32_t)cal->i.severity;
            out[2] = (uint8_t)FGID_EMISSIONS;
            out[3] = (uint8_t)STATUS_AVAILABILITY;
            out[4] = (uint8_t)SEVERITY_AVAILABILITY;
            out[5] = (uint8_t)DTC_FORMAT_J2012_04;
            pos = 6;
            for (i = 0; i < IDM_N_DTC; i++) {
                if ((((uint32_t)dtc->d[i].status & (uint32_t)req[3]) != 0u) && ((sev & (uint32_t)req[4]) != 0u)) {
                    out[pos] = uds_byte(sev);
                    pos = dtc_and_status(dtc, dcal, cal, i, out, pos + 1);
                }
            }
            r = pos;
        }
    } else { /* 0x55, the only other reportType report_length lets through */
        r = -(int32_t)NRC_REQUEST_OUT_OF_RANGE;
        if (req[2] == FGID_EMISSIONS) {
            out[2] = (uint8_t)FGID_EMISSIONS;
            out[3] = (uint8_t)STATUS_AVAILABILITY;
            out[4] = (uint8_t)DTC_FORMAT_J2012_04;
            pos = 5;
            for (i = 0; i < IDM_N_DTC; i++) {
                if (dtc->d[i].perm != 0) {
                    pos = dtc_and_status(dtc, dcal, cal, i, out, pos);
                }
            }
            r = pos;
        }
    }
    return r;
}

static int32_t service_19(const uint8_t *req, int32_t n, bool functional, const idm_dtc_state_t *dtc,
                          const idm_dtc_cal_t *dcal, const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    if (n < 2) {
        r = idm_obd_neg_uds(out, 0x19u, NRC_INCORRECT_LENGTH, functional);
    } else {
        int32_t want = report_length((uint32_t)req[1] & 0x7Fu);
        if (want == 0) {
            r = idm_obd_neg_uds(out, 0x19u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
        } else if (n != want) {
            r = idm_obd_neg_uds(out, 0x19u, NRC_INCORRECT_LENGTH, functional);
        } else {
            r = report(req, dtc, dcal, cal, out);
            if (r < 0) {
                r = idm_obd_neg_uds(out, 0x19u, (uint32_t)-r, functional);
            } else if (((uint32_t)req[1] & 0x80u) != 0u) {
                r = 0; /* suppressPosRspMsgIndicationBit */
            } else {
                /* the positive answer */
            }
        }
    }
    return r;
}

/* 10 DiagnosticSessionControl (default session only) and 3E TesterPresent: the same checks, in this order */
static int32_t service_10_3e(uint32_t sid, const uint8_t *req, int32_t n, bool functional,
                             const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    uint32_t sub = 0x00u; /* 3E 00 */
    if (sid == 0x10u) {
        sub = 0x01u; /* 10 01: the default session */
    }
    if (n < 2) {
        r = idm_obd_neg_uds(out, sid, NRC_INCORRECT_LENGTH, functional);
    } else if (((uint32_t)req[1] & 0x7Fu) != sub) {
        r = idm_obd_neg_uds(out, sid, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else if (n != 2) {
        r = idm_obd_neg_uds(out, sid, NRC_INCORRECT_LENGTH, functional);
    } else if (((uint32_t)req[1] & 0x80u) != 0u) {
        r = 0; /* suppressPosRspMsgIndicationBit */
    } else if (sid == 0x10u) {
        out[0] = 0x50u;
        out[1] = 0x01u;
        r = idm_obd_put16(out, 2, (uint32_t)cal->i.p2_ms);
        r = idm_obd_put16(out, r, (uint32_t)cal->i.p2_star_10ms);
    } else {
        out[0] = 0x7Eu;
        out[1] = 0x00u;
        r = 2;
    }
    return r;
}

static int32_t service_14(const uint8_t *req, int32_t n, bool functional, idm_dtc_state_t *dtc,
                          const idm_live_i_t *li, const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    if (n != 4) {
        r = idm_obd_neg_uds(out, 0x14u, NRC_INCORRECT_LENGTH, functional);
    } else {
        uint32_t group = ((uint32_t)req[1] << 16u) | ((uint32_t)req[2] << 8u) | (uint32_t)req[3];
        if ((group != GROUP_EMISSIONS) && (group != GROUP_ALL)) {
            r = idm_obd_neg_uds(out, 0x14u, NRC_REQUEST_OUT_OF_RANGE, functional);
        } else if (!idm_obd_clear(dtc, li, cal)) {
            r = idm_obd_neg_uds(out, 0x14u, NRC_CONDITIONS_NOT_CORRECT, functional);
        } else {
            out[0] = 0x54u;
            r = 1;
        }
    }
    return r;
}

static bool is_uds_service(uint32_t sid)
{
    return (sid == 0x10u) || (sid == 0x14u) || (sid == 0x19u) || (sid == 0x22u) || (sid == 0x3Eu);
}

uint32_t idm_uds_handle(const uint8_t *req, uint32_t n_req, bool functional, idm_dtc_state_t *dtc,
                        const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                        const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size)
{
    uint32_t r = 0u;
    if ((n_req > 0u) && (out_size >= IDM_OBD_MIN_ANSWER)) {
        int32_t n = (n_req > 0x7FFFFFFFu) ? (int32_t)0x7FFFFFFF : (int32_t)n_req;
        uint32_t sid = (uint32_t)req[0];
        int32_t proto = cal->i.protocol;
        int32_t k;
        if ((sid == 0x7Fu) || ((sid >= 0x40u) && (is_uds_service(sid - 0x40u) || idm_obd_is_service(sid - 0x40u)))) {
            k = 0; /* an answer (another ECU's, or our own echo) is never answered */
        } else if ((proto != IDM_PROTO_J1979) && is_uds_service(sid)) {
            if (sid == 0x19u) {
                k = service_19(req, n, functional, dtc, dcal, cal, out);
            } else if (sid == 0x22u) {
                k = idm_obd_service_22(req, n, functional, true, dtc, dcal, lf, li, cal, out, out_size);
            } else if (sid == 0x14u) {
                k = service_14(req, n, functional, dtc, li, cal, out);
            } else {
                k = service_10_3e(sid, req, n, functional, cal, out);
            }
        } else if ((proto == IDM_PROTO_J1979_2) && (sid >= 0x01u) && (sid <= 0x0Au)) {
            k = idm_obd_neg_uds(out, sid, NRC_SERVICE_NOT_SUPPORTED, functional);
        } else {
            k = (int32_t)idm_obd_j1979(req, n_req, functional, dtc, dcal, lf, li, cal, out, out_size, false);
        }
        r = (uint32_t)k;
    }
    return r;
}
