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
static uint32_t dtc3(idm_obd_req_t *q, int32_t i)
{
    return (((uint32_t)q->dcal->c[i].code & 0xFFFFu) << 8u) | ftb(q->cal, i);
}

/* the 3-byte DTC of entry i and its status byte (or, rec, the freeze record's number 00 in its place) */
static void dtc_and_status(idm_obd_req_t *q, int32_t i, bool rec)
{
    uint32_t st = rec ? FREEZE_RECORD : ((uint32_t)q->dtc->d[i].status & STATUS_AVAILABILITY);
    idm_obd_put(q, (dtc3(q, i) << 8u) | st, 4);
}

/* entry whose 3-byte DTC is req[2..4], -1 if this memory has no such DTC */
static int32_t entry_of(idm_obd_req_t *q)
{
    const uint8_t *req = q->req;
    uint32_t want = ((uint32_t)req[2] << 16u) | ((uint32_t)req[3] << 8u) | (uint32_t)req[4];
    int32_t found = -1;
    int32_t i;
    for (i = 0; (i < IDM_N_DTC) && (found < 0); i++) {
        if (dtc3(q, i) == want) {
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

/* 19 04 (snapshot, record 00 or FF) and 19 06 (extended data, record 1 .. 4 or FF) of the DTC req[2..4] */
static int32_t report_04_06(idm_obd_req_t *q, uint32_t rt)
{
    static const uint8_t snapshot_pids[N_SNAPSHOT_DIDS] = {0x05u, 0x0Bu, 0x0Cu, 0x0Du, 0x4Cu}; /* DIDs F4xx */
    int32_t r = -(int32_t)NRC_REQUEST_OUT_OF_RANGE;
    int32_t i = entry_of(q);
    uint32_t rec = q->req[5];
    bool ok = (rt == 0x04u) ? ((rec == FREEZE_RECORD) || (rec == ALL_RECORDS))
                            : ((rec == ALL_RECORDS) || ((rec >= 1u) && (rec <= 4u)));
    if ((i >= 0) && ok) {
        const idm_dtc_entry_t *e = &q->dtc->d[i];
        uint32_t k;
        q->pos = 2;
        dtc_and_status(q, i, false);
        if (rt == 0x06u) {
            for (k = 1u; k <= 4u; k++) {
                if ((rec == k) || (rec == ALL_RECORDS)) {
                    int32_t v = ext_record(e, k);
                    idm_obd_put(q, (k << 8u) | ((v > 255) ? 255u : ((v < 0) ? 0u : (uint32_t)v)), 2);
                }
            }
        } else if (e->ff_seq != 0u) {
            idm_obd_put(q, (uint32_t)N_SNAPSHOT_DIDS, 2); /* record 00, then the DIDs' count */
            for (k = 0u; k < (uint32_t)N_SNAPSHOT_DIDS; k++) {
                int32_t w;
                idm_obd_put(q, 0xF400u | snapshot_pids[k], 2);
                w = idm_obd_ff_pid_put(snapshot_pids[k], e, q->out, q->pos, q->cap);
                if (w >= 0) { /* the five PIDs always have a value from a stored frame */
                    q->pos = w;
                }
            }
        } else {
            /* no freeze frame stored: the DTC and its status only */
        }
        r = q->pos;
    }
    return r;
}

/* the positive answer of one 19 report (its length), or -NRC */
static int32_t report(idm_obd_req_t *q)
{
    const idm_dtc_state_t *dtc = q->dtc;
    const uint8_t *req = q->req;
    int32_t r = -(int32_t)NRC_REQUEST_OUT_OF_RANGE;
    int32_t i;
    uint32_t rt = (uint32_t)req[1] & 0x7Fu;
    uint32_t sev = (uint32_t)q->cal->i.severity;
    q->out[0] = 0x59u;
    q->out[1] = (uint8_t)rt;
    q->pos = 2;
    if (rt == 0x01u) {
        uint32_t k = 0u;
        for (i = 0; i < IDM_N_DTC; i++) {
            if (((uint32_t)dtc->d[i].status & (uint32_t)req[2] & STATUS_AVAILABILITY) != 0u) {
                k++;
            }
        }
        idm_obd_put(q, ((uint32_t)STATUS_AVAILABILITY << 24u) | ((uint32_t)DTC_FORMAT_J2012_04 << 16u) | k, 4);
        r = q->pos;
    } else if (rt == 0x03u) {
        i = idm_obd_ff_next(dtc, 0u, -1);
        while (i >= 0) {
            dtc_and_status(q, i, true);
            i = idm_obd_ff_next(dtc, dtc->d[i].ff_seq, i);
        }
        r = q->pos;
    } else if ((rt == 0x04u) || (rt == 0x06u)) {
        r = report_04_06(q, rt);
    } else if ((rt >= 0x42u) && (req[2] != FGID_EMISSIONS)) {
        /* 42 and 55 (the only reportTypes above 0A that report_length lets through): another functional group */
    } else { /* 02, 0A, 42, 55: a header, then each DTC the report selects (42: each after its severity byte) */
        uint32_t head = STATUS_AVAILABILITY;
        int32_t nh = 1;
        if (rt == 0x42u) {
            head = ((uint32_t)FGID_EMISSIONS << 24u) | ((uint32_t)STATUS_AVAILABILITY << 16u) |
                   ((uint32_t)SEVERITY_AVAILABILITY << 8u) | DTC_FORMAT_J2012_04;
            nh = 4;
        } else if (rt == 0x55u) {
            head = ((uint32_t)FGID_EMISSIONS << 16u) | ((uint32_t)STATUS_AVAILABILITY << 8u) | DTC_FORMAT_J2012_04;
            nh = 3;
        } else {
            /* 02, 0A: the status availability mask */
        }
        idm_obd_put(q, head, nh);
        for (i = 0; i < IDM_N_DTC; i++) {
            uint32_t s = (uint32_t)dtc->d[i].status;
            bool sel;
            if (rt == 0x02u) {
                sel = (s & (uint32_t)req[2]) != 0u;
            } else if (rt == 0x0Au) {
                sel = true;
            } else if (rt == 0x42u) {
                sel = ((s & (uint32_t)req[3]) != 0u) && ((sev & (uint32_t)req[4]) != 0u);
            } else { /* 55 */
                sel = dtc->d[i].perm != 0;
            }
            if (sel) {
                if (rt == 0x42u) {
                    idm_obd_put(q, sev, 1);
                }
                dtc_and_status(q, i, false);
            }
        }
        r = q->pos;
    }
    return r;
}

static int32_t service_19(idm_obd_req_t *q)
{
    int32_t r;
    int32_t want = (q->n < 2) ? -1 : report_length((uint32_t)q->req[1] & 0x7Fu);
    if (want == 0) {
        r = idm_obd_neg(q, 0x19u, NRC_SUBFUNCTION_NOT_SUPPORTED, true);
    } else if (q->n != want) {
        r = idm_obd_neg(q, 0x19u, NRC_INCORRECT_LENGTH, true);
    } else {
        r = report(q);
        if (r < 0) {
            r = idm_obd_neg(q, 0x19u, (uint32_t)-r, true);
        } else if (((uint32_t)q->req[1] & 0x80u) != 0u) {
            r = 0; /* suppressPosRspMsgIndicationBit */
        } else {
            /* the positive answer */
        }
    }
    return r;
}

/* 10 DiagnosticSessionControl (default session only) and 3E TesterPresent: the same checks, in this order */
static int32_t service_10_3e(idm_obd_req_t *q, uint32_t sid)
{
    int32_t r;
    uint32_t sub = 0x00u; /* 3E 00 */
    if (sid == 0x10u) {
        sub = 0x01u; /* 10 01: the default session */
    }
    if (q->n < 2) {
        r = idm_obd_neg(q, sid, NRC_INCORRECT_LENGTH, true);
    } else if (((uint32_t)q->req[1] & 0x7Fu) != sub) {
        r = idm_obd_neg(q, sid, NRC_SUBFUNCTION_NOT_SUPPORTED, true);
    } else if (q->n != 2) {
        r = idm_obd_neg(q, sid, NRC_INCORRECT_LENGTH, true);
    } else if (((uint32_t)q->req[1] & 0x80u) != 0u) {
        r = 0; /* suppressPosRspMsgIndicationBit */
    } else if (sid == 0x10u) {
        q->out[0] = 0x50u;
        q->out[1] = 0x01u;
        q->pos = 2;
        idm_obd_put(q, ((uint32_t)q->cal->i.p2_ms << 16u) | ((uint32_t)q->cal->i.p2_star_10ms & 0xFFFFu), 4);
        r = q->pos;
    } else {
        q->out[0] = 0x7Eu;
        q->out[1] = 0x00u;
        r = 2;
    }
    return r;
}

static int32_t service_14(idm_obd_req_t *q)
{
    int32_t r;
    const uint8_t *req = q->req;
    if (q->n != 4) {
        r = idm_obd_neg(q, 0x14u, NRC_INCORRECT_LENGTH, true);
    } else {
        uint32_t group = ((uint32_t)req[1] << 16u) | ((uint32_t)req[2] << 8u) | (uint32_t)req[3];
        if ((group != GROUP_EMISSIONS) && (group != GROUP_ALL)) {
            r = idm_obd_neg(q, 0x14u, NRC_REQUEST_OUT_OF_RANGE, true);
        } else if (!idm_obd_clear(q)) {
            r = idm_obd_neg(q, 0x14u, NRC_CONDITIONS_NOT_CORRECT, true);
        } else {
            q->out[0] = 0x54u;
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
    idm_obd_req_t q;
    int32_t k = 0;
    if (idm_obd_req_init(&q, req, n_req, functional, dtc, dcal, lf, li, cal, out, out_size)) {
        uint32_t sid = (uint32_t)req[0];
        int32_t proto = cal->i.protocol;
        if ((sid == 0x7Fu) || ((sid >= 0x40u) && (is_uds_service(sid - 0x40u) || idm_obd_is_service(sid - 0x40u)))) {
            k = 0; /* an answer (another ECU's, or our own echo) is never answered */
        } else if ((proto != IDM_PROTO_J1979) && is_uds_service(sid)) {
            if (sid == 0x19u) {
                k = service_19(&q);
            } else if (sid == 0x22u) {
                q.uds_dids = true;
                k = idm_obd_service_22(&q);
            } else if (sid == 0x14u) {
                k = service_14(&q);
            } else {
                k = service_10_3e(&q, sid);
            }
        } else if ((proto == IDM_PROTO_J1979_2) && (sid >= 0x01u) && (sid <= 0x0Au)) {
            k = idm_obd_neg(&q, sid, NRC_SERVICE_NOT_SUPPORTED, true);
        } else {
            k = idm_obd_dispatch(&q);
        }
    }
    return (uint32_t)k;
}
