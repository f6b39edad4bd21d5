/* OBD-II service handler (see obd_service.h; every answer byte by byte: docs/obd.md, "Services").
 *
 * Table-driven: the PIDs, InfoTypes and snapshot DIDs served are constant id lists (the bitmap PIDs' bits come
 * from them), and every answer goes through one writer, idm_obd_put, which writes the n low bytes of a value
 * big-endian at the request's cursor when they fit below its cap (min(out_size, IDM_OBD_MAX_ANSWER)), else
 * nothing, and moves the cursor on. The record writers write at the cursor or answer false (not supported: nothing
 * written, as the reference's NOT_SUPPORTED); a record whose end passes cap is the reference's NO_ROOM (it does
 * not fit): service 22 then answers NRC 0x14, and no answer of another service is longer than IDM_OBD_MIN_ANSWER,
 * the least buffer (6 PIDs, one InfoType, one MID's tests), so their fixed header bytes are stored directly. */
#include "obd_service.h"

#include "csem.h"

#define NOT_SUPPORTED ((int32_t)-1)
#define NO_ROOM ((int32_t)-2)

#define NRC_SERVICE_NOT_SUPPORTED 0x11u
#define NRC_SUBFUNCTION_NOT_SUPPORTED 0x12u
#define NRC_INCORRECT_LENGTH 0x13u
#define NRC_RESPONSE_TOO_LONG 0x14u
#define NRC_REQUEST_OUT_OF_RANGE 0x31u

#define DID_COUNTERS 0xFD00u
#define DID_DTC_RECORDS 0xFD01u
#define DID_FREEZE_FRAMES 0xFD02u
#define DID_SUPERVISION 0xFD03u
#define DID_ENABLE 0xFD04u
#define DID_FF_ESTIMATES 0xFD05u

#define N_PIDS_01 12
#define N_PIDS_02 9
#define N_INFOTYPES_09 5

/* the n (1 .. 4) low bytes of v big-endian at the cursor when they fit below cap (else none); the cursor moves on
 * by n either way */
void idm_obd_put(idm_obd_req_t *q, uint32_t v, int32_t n)
{
    int32_t end = q->pos + n;
    if ((end <= q->cap) && (n > 0)) { /* 1 <= n <= 4, the last byte first */
        uint8_t *out = q->out;
        out[end - 1] = (uint8_t)(v & 0xFFu);
        if (n > 1) {
            out[end - 2] = (uint8_t)((v >> 8u) & 0xFFu);
            if (n > 2) {
                out[end - 3] = (uint8_t)((v >> 16u) & 0xFFu);
                if (n > 3) {
                    out[end - 4] = (uint8_t)(v >> 24u);
                }
            }
        }
    }
    q->pos = end;
}

/* negative answer 7F sid nrc: none to a functional request for services 01-0A (ISO 15031-5), and for UDS (uds)
 * none to a functional request whose NRC is 11, 12, 31, 7E or 7F (ISO 14229-1) */
int32_t idm_obd_neg(idm_obd_req_t *q, uint32_t sid, uint32_t nrc, bool uds)
{
    bool silent = (!uds) || (nrc == 0x11u) || (nrc == 0x12u) || (nrc == 0x31u) || (nrc == 0x7Eu) || (nrc == 0x7Fu);
    int32_t r = 0;
    if (!(q->functional && silent)) { /* out[0 .. 2]: below cap, which is at least IDM_OBD_MIN_ANSWER */
        q->out[0] = 0x7Fu;
        q->out[1] = (uint8_t)(sid & 0xFFu);
        q->out[2] = (uint8_t)(nrc & 0xFFu);
        r = 3;
    }
    return r;
}

static int32_t neg_12(idm_obd_req_t *q, uint32_t sid)
{
    return idm_obd_neg(q, sid, NRC_SUBFUNCTION_NOT_SUPPORTED, false);
}

/* floor(x + 0.5) of a float 0 < x < 2**24, exactly: x - trunc(x) is exact (Sterbenz) */
static uint32_t round_pos_f(float x)
{
    uint32_t t = (uint32_t)x; /* truncation: floor for x > 0 */
    float fr = x - (float)t;
    return t + ((fr >= 0.5f) ? 1u : 0u);
}

/* the value of a value PID from its float y (not NaN): floor(y + c + 0.5) saturated to [0, hi], the comparisons
 * first, for c = 0 or 40 (coolant): what the reference's double sum y + c gives, since that sum is exact wherever
 * the rounding can turn (and for |y| < 2**-24, where it is not, both give c); PID 0C passes y = 4 f (exact in
 * float, or inf where the double is beyond 65535 too) with hi = 65535 */
static uint32_t byte_sat_f(float y, int32_t c, float hi)
{
    float lo = -(float)c;
    uint32_t r;
    if (y >= (hi + lo)) {
        r = (uint32_t)hi;
    } else if (y <= lo) {
        r = 0u;
    } else if (y > 0.0f) {
        r = round_pos_f(y) + (uint32_t)c;
    } else { /* -c < y <= 0: floor(y + 0.5) = -ceil(-y - 0.5) = -(trunc(-y) + (frac(-y) > 0.5)) */
        float a = -y;
        uint32_t t = (uint32_t)a;
        float fr = a - (float)t;
        uint32_t down = t + ((fr > 0.5f) ? 1u : 0u);
        r = (uint32_t)c - down; /* down <= c: y > -c */
    }
    return r;
}

/* PID 4C from the live IAC command f (not NaN): the reference's floor((f 255) / 100 + 0.5) in double, saturated
 * to [0, 255], in integers. f 255 is exact in double and its quotient by 100 is either a half-integer exactly or
 * at least 2**-26 / 100 from one (f is a multiple of 2**-26 where the result can exceed 0), far beyond the double
 * rounding errors (below 1e-13): so the byte is floor((255 f + 50) / 100), computed from f's integer part t and
 * its fraction in 2**-26 units F as (255 t + 50 + floor(255 F / 2**26)) / 100 */
static uint32_t iac_byte_f(float f)
{
    uint32_t r = 0u;
    if (f >= 100.0f) {
        r = 255u;
    } else if (f > 0.0f) {
        uint32_t t = (uint32_t)f;
        float fr = f - (float)t;                   /* exact; a multiple of 2**-26 once f >= 0.125 */
        uint32_t fu = (uint32_t)(fr * 67108864.0f); /* fr 2**26 (truncated below 0.125, where the byte is 0) */
        uint32_t g = (uint32_t)(((uint64_t)fu * 255u) >> 26u);
        r = ((255u * t) + 50u + g) / 100u;
    } else {
        /* f <= 0 (-0 too): 0 */
    }
    return r;
}

/* the 32-bit bitmap of base+1 .. base+0x20 of a constant id list (bit 31 = base+1) */
static uint32_t bitmap_of(const uint8_t *ids, int32_t n_ids, uint32_t base)
{
    uint32_t v = 0u;
    int32_t k;
    for (k = 0; k < n_ids; k++) {
        uint32_t p = ids[k];
        if ((base < p) && (p <= (base + 0x20u))) {
            v |= 1u << (base + 0x20u - p);
        }
    }
    return v;
}

static bool is_bitmap_pid(uint32_t pid)
{
    return ((pid & 0x1Fu) == 0u) && (pid <= 0x40u); /* 00, 20, 40 */
}

/* entry of the next stored freeze frame after (prev_seq, prev_i) in (sequence, entry) order (storage order,
 * oldest first), -1 when none; start with prev_i = -1 (any prev_seq) */
int32_t idm_obd_ff_next(const idm_dtc_state_t *dtc, uint32_t prev_seq, int32_t prev_i)
{
    int32_t best = -1;
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        uint32_t s = dtc->d[i].ff_seq;
        bool skip = s == 0u;
        if ((prev_i >= 0) && ((s < prev_seq) || ((s == prev_seq) && (i <= prev_i)))) {
            skip = true;
        }
        if ((!skip) && ((best < 0) || (s < dtc->d[best].ff_seq))) {
            best = i;
        }
    }
    return best;
}

/* x clipped to [0, hi] */
static uint32_t clip_u(int32_t x, int32_t hi)
{
    int32_t r = x;
    if (x < 0) {
        r = 0;
    } else if (x > hi) {
        r = hi;
    } else {
        /* inside */
    }
    return (uint32_t)r;
}

/* the J1979 encodings of the value PIDs from a stored freeze frame, in integers: the bytes of the reference's
 * double encodings of the scaled values (MAP / 100, rpm / 4, IAC / 100), for every value of the fields: the exact
 * quotients are at least 1/2000 from a rounding boundary unless they are on it, and the doubles are exact there */
int32_t idm_obd_ff_pid_put(uint32_t pid, const idm_dtc_entry_t *e, uint8_t *out, int32_t pos, int32_t cap)
{
    int32_t r = NOT_SUPPORTED;
    int32_t n = 1;
    uint32_t v = 0u;
    switch (pid) {
    case 0x05u:
        v = clip_u(e->ff_coolant + 40, 255);
        break;
    case 0x0Bu: /* floor(MAP / 100 + 0.5) */
        v = (e->ff_map <= 0) ? 0u : ((e->ff_map >= 25500) ? 255u : ((uint32_t)e->ff_map + 50u) / 100u);
        break;
    case 0x0Du:
        v = clip_u(e->ff_speed, 255);
        break;
    case 0x4Cu: /* floor(IAC 255 / 10000 + 0.5) */
        v = (e->ff_iac <= 0) ? 0u : ((e->ff_iac >= 10000) ? 255u : (((uint32_t)e->ff_iac * 51u) + 1000u) / 2000u);
        break;
    case 0x0Cu:
        n = 2;
        v = clip_u(e->ff_rpm, 65535);
        break;
    default:
        n = 0;
        break;
    }
    if (n > 0) {
        r = NO_ROOM;
        if ((pos + n) <= cap) {
            int32_t p = pos;
            if (n == 2) {
                out[p] = (uint8_t)(v >> 8u);
                p++;
            }
            out[p] = (uint8_t)(v & 0xFFu);
            r = p + 1;
        }
    }
    return r;
}

static bool any_status(const idm_dtc_state_t *dtc, int32_t bit)
{
    bool yes = false;
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        if ((dtc->d[i].status & bit) != 0) {
            yes = true;
        }
    }
    return yes;
}

/* 0x40 when a DTC's status has bit, else 0 */
static uint32_t bit40(const idm_dtc_state_t *dtc, int32_t bit)
{
    return any_status(dtc, bit) ? 0x40u : 0u;
}

/* data bytes of one service 01 PID (also DID F4xx) at the cursor; false: not supported (nothing written) */
static bool pid_01_put(idm_obd_req_t *q, uint32_t pid)
{
    static const uint8_t pids_01[N_PIDS_01] = {0x00u, 0x01u, 0x05u, 0x0Bu, 0x0Cu, 0x0Du, 0x1Cu, 0x20u, 0x30u,
                                               0x40u, 0x41u, 0x4Cu}; /* the PIDs served: its bitmaps' bits */
    const idm_dtc_state_t *dtc = q->dtc;
    const idm_live_f_t *lf = q->lf;
    uint32_t v = 0u;
    int32_t n = 1;
    float x = lf->map_kpa;
    int32_t c = 0;
    float hi = 255.0f;
    bool live = true;
    switch (pid) {
    case 0x01u: {
        uint32_t k = 0u;
        int32_t i;
        for (i = 0; i < IDM_N_DTC; i++) {
            if ((dtc->d[i].status & IDM_CONFIRMED) != 0) {
                k++;
            }
        }
        v = (((any_status(dtc, IDM_WIR) ? 0x80u : 0u) | ((k < 127u) ? k : 127u)) << 24u) |
            ((0x04u | bit40(dtc, IDM_TNCSLC)) << 16u);
        n = 4;
        live = false;
        break;
    }
    case 0x41u:
        v = (0x04u | bit40(dtc, IDM_TNCTOC)) << 16u;
        n = 4;
        live = false;
        break;
    case 0x1Cu:
        v = (uint32_t)q->cal->i.obd_standard;
        live = false;
        break;
    case 0x30u:
        v = (uint32_t)dtc->g.warmups_clr;
        live = false;
        break;
    case 0x05u:
        x = lf->coolant_c;
        c = 40;
        break;
    case 0x0Bu:
        break;
    case 0x0Du:
        x = lf->speed_kph;
        break;
    case 0x4Cu:
        x = lf->iac_pct;
        break;
    case 0x0Cu:
        x = lf->rpm * 4.0f;
        hi = 65535.0f;
        n = 2;
        break;
    default:
        n = is_bitmap_pid(pid) ? 4 : 0;
        v = bitmap_of(pids_01, N_PIDS_01, pid);
        live = false;
        break;
    }
    if (live) { /* the value PIDs: NaN = not available */
        if (x != x) {
            n = 0;
        } else {
            v = (pid == 0x4Cu) ? iac_byte_f(x) : byte_sat_f(x, c, hi);
        }
    }
    if (n > 0) {
        idm_obd_put(q, v, n);
    }
    return n > 0;
}

/* InfoType data (VIN, CALID, CVN, ECU name) without J1979's item-count byte at the cursor; 00 = the InfoType
 * bitmap; false: not supported (nothing written) */
static bool ident_put(idm_obd_req_t *q, uint32_t it)
{
    static const uint8_t infotypes_09[N_INFOTYPES_09] = {0x00u, 0x02u, 0x04u, 0x06u, 0x0Au};
    const idm_obd_ident_t *b = &q->cal->b;
    const uint8_t *src = b->vin;
    int32_t n = 0;
    bool ok = true;
    if (it == 0x00u) {
        idm_obd_put(q, bitmap_of(infotypes_09, N_INFOTYPES_09, 0u), 4);
    } else if (it == 0x02u) {
        n = (int32_t)sizeof(b->vin);
    } else if (it == 0x04u) {
        src = b->calid;
        n = (int32_t)sizeof(b->calid);
    } else if (it == 0x06u) {
        src = b->cvn;
        n = (int32_t)sizeof(b->cvn);
    } else if (it == 0x0Au) {
        src = b->ecu_name;
        n = (int32_t)sizeof(b->ecu_name);
    } else {
        ok = false;
    }
    if (n > 0) {
        int32_t k;
        for (k = 0; k < n; k++) {
            idm_obd_put(q, src[k], 1);
        }
    }
    return ok;
}

/* the low byte of a field */
static uint32_t lo8(int32_t v)
{
    return (uint32_t)v & 0xFFu;
}

/* the mode 06 data of MID mid at the cursor (with_mid: the MID byte before each 32-bit bitmap or test): a bitmap
 * MID's bitmap (00, 20 ...: when supported) or each of its tests' TID, UASID, value, min, max as a scan tool reads
 * them (dtc.shown_result_k): zeros while the test has not completed since a clear, or while its published result
 * does not agree with its entry's testFailed bit. Nothing for an MID not answered. */
static void mid_put(idm_obd_req_t *q, uint32_t mid, bool with_mid)
{
    const idm_dtc_cal_t *dcal = q->dcal;
    int32_t lead = 0;
    if (with_mid) {
        lead = 1;
    }
    if ((mid % 0x20u) == 0u) {
        /* a bitmap MID (mid <= 0xE0: a request byte) is answered when it is 00, a test's MID, or a test's MID is
         * above it (the reference's mid_supported): exactly when it is 00 or a test's, or its bitmap has a bit, since
         * a test's MID above it (<= 0xFF) is either in base+1 .. base+0x20 or above base+0x20 < 0x100. The bitmap:
         * each test's MID in the range, and base+0x20 (the only multiple of 0x20 there) when a test's MID is above */
        int32_t top = (int32_t)mid + 0x20;
        uint32_t v = 0u;
        bool yes = mid == 0u;
        int32_t j;
        for (j = 0; j < IDM_N_MON; j++) {
            int32_t m = dcal->mon[j].mid;
            if ((uint32_t)m == mid) {
                yes = true;
            } else if ((m > (int32_t)mid) && (m <= top)) {
                v |= 1u << ((uint32_t)top - (uint32_t)m);
            } else if ((m > top) && (top < 0x100)) {
                v |= 1u;
            } else {
                /* outside the bitmap */
            }
        }
        if (yes || (v != 0u)) {
            idm_obd_put(q, mid, lead);
            idm_obd_put(q, v, 4);
        }
    } else {
        int32_t j;
        for (j = 0; j < IDM_N_MON; j++) {
            const idm_dtc_mon_cal_t *mc = &dcal->mon[j];
            if ((uint32_t)mc->mid == mid) {
                const idm_dtc_mon_t *m = &q->dtc->m[j];
                bool tf = (q->dtc->d[mc->entry].status & IDM_TF) != 0;
                uint32_t head = (lo8(mc->tid) << 24u) | (lo8(mc->uasid) << 16u);
                /* the raw fields in the order of their values: a signed ID's two's complement with its sign bit
                 * flipped compares as the values do */
                uint32_t flip = 0u;
                uint32_t v;
                bool failed;
                bool shown;
                if (mc->is_signed != 0) {
                    flip = 0x8000u;
                }
                v = (uint32_t)m->value ^ flip;
                failed = (v < ((uint32_t)m->min ^ flip)) || (v > ((uint32_t)m->max ^ flip));
                shown = (m->valid != 0u) && (failed == tf);
                idm_obd_put(q, mid, lead);
                idm_obd_put(q, head | (shown ? (uint32_t)m->value : 0u), 4);
                idm_obd_put(q, shown ? (((uint32_t)m->min << 16u) | m->max) : 0u, 4);
            }
        }
    }
}

static uint32_t code_of(idm_obd_req_t *q, int32_t i)
{
    return (uint32_t)q->dcal->c[i].code;
}

/* --- services --------------------------------------------------------------------------------------------- */

/* the answer of services 01, 02, 06 and 09 whose items all turned out unsupported: none */
static int32_t answer_or_none(int32_t pos)
{
    return (pos > 1) ? pos : 0;
}

static int32_t service_01(idm_obd_req_t *q)
{
    int32_t r;
    if ((q->n == 1) || ((q->n - 1) > q->cal->i.max_pids)) {
        r = neg_12(q, 0x01u);
    } else {
        int32_t k;
        q->out[0] = 0x41u;
        q->pos = 1;
        for (k = 1; k < q->n; k++) {
            int32_t at = q->pos;
            q->pos = at + 1;
            if (pid_01_put(q, q->req[k])) {
                q->out[at] = q->req[k]; /* below cap: no 01 answer is longer than IDM_OBD_MIN_ANSWER */
            } else {
                q->pos = at;
            }
        }
        r = answer_or_none(q->pos);
    }
    return r;
}

/* entry of freeze frame number k (0 = the oldest), -1 when there are not that many */
static int32_t ff_nth(const idm_dtc_state_t *dtc, uint32_t k)
{
    int32_t i = -1;
    uint32_t seq = 0u;
    uint32_t t;
    bool more = true;
    for (t = 0u; (t <= k) && more; t++) {
        i = idm_obd_ff_next(dtc, seq, i);
        if (i >= 0) {
            seq = dtc->d[i].ff_seq;
        } else {
            more = false;
        }
    }
    return i;
}

static int32_t service_02(idm_obd_req_t *q)
{
    static const uint8_t pids_02[N_PIDS_02] = {0x00u, 0x02u, 0x05u, 0x0Bu, 0x0Cu, 0x0Du, 0x20u, 0x40u, 0x4Cu};
    int32_t r;
    int32_t nb = q->n - 1;
    int32_t pairs = 0;
    int32_t step = 2;
    if (nb == 1) {
        pairs = 1;
        step = 1;
    } else if ((nb > 0) && ((nb % 2) == 0) && ((nb / 2) <= q->cal->i.max_pids)) {
        pairs = nb / 2;
    } else {
        /* malformed */
    }
    if (pairs == 0) {
        r = neg_12(q, 0x02u);
    } else {
        int32_t k;
        q->out[0] = 0x42u;
        q->pos = 1;
        for (k = 0; k < pairs; k++) {
            uint32_t pid = q->req[1 + (2 * k)];
            uint32_t frame = (step == 2) ? (uint32_t)q->req[2 + (2 * k)] : 0u;
            int32_t row = ff_nth(q->dtc, frame);
            int32_t at = q->pos;
            bool ok = false;
            q->pos = at + step;
            if (is_bitmap_pid(pid) || (pid == 0x02u)) {
                if ((row >= 0) || (frame == 0u)) {
                    if (pid != 0x02u) {
                        idm_obd_put(q, bitmap_of(pids_02, N_PIDS_02, pid), 4);
                    } else {
                        idm_obd_put(q, (row >= 0) ? code_of(q, row) : 0u, 2);
                    }
                    ok = true;
                }
            } else if (row >= 0) {
                int32_t w = idm_obd_ff_pid_put(pid, &q->dtc->d[row], q->out, q->pos, q->cap);
                if (w >= 0) {
                    q->pos = w;
                    ok = true;
                }
            } else {
                /* no such frame */
            }
            if (ok) { /* below cap: no 02 answer is longer than IDM_OBD_MIN_ANSWER */
                q->out[at] = (uint8_t)pid;
                if (step == 2) {
                    q->out[at + 1] = (uint8_t)frame;
                }
            } else {
                q->pos = at;
            }
        }
        r = answer_or_none(q->pos);
    }
    return r;
}

/* 03 confirmed, 07 pending, 0A permanent: count byte, then two bytes per DTC */
static int32_t service_dtcs(idm_obd_req_t *q, uint32_t sid)
{
    int32_t r;
    if (q->n != 1) {
        r = neg_12(q, sid);
    } else {
        int32_t i;
        int32_t bit = (sid == 0x03u) ? IDM_CONFIRMED : IDM_PENDING;
        q->pos = 2;
        for (i = 0; i < IDM_N_DTC; i++) {
            const idm_dtc_entry_t *e = &q->dtc->d[i];
            if ((sid == 0x0Au) ? (e->perm != 0) : ((e->status & bit) != 0)) {
                idm_obd_put(q, code_of(q, i), 2);
            }
        }
        q->out[0] = (uint8_t)(sid + 0x40u);
        q->out[1] = (uint8_t)(((uint32_t)q->pos - 2u) / 2u);
        r = q->pos;
    }
    return r;
}

/* the clear of services 04 and 14; false (nothing changed) when refused while the engine runs */
bool idm_obd_clear(idm_obd_req_t *q)
{
    bool done = false;
    if (!((q->cal->i.refuse_clear_running != 0) && (q->li->engine_running != 0))) {
        idm_dtc_clear(q->dtc);
        done = true;
    }
    return done;
}

static int32_t service_04(idm_obd_req_t *q)
{
    int32_t r;
    if (q->n != 1) {
        r = neg_12(q, 0x04u);
    } else if (!idm_obd_clear(q)) { /* conditions not correct, to a functional request too */
        q->out[0] = 0x7Fu;
        q->out[1] = 0x04u;
        q->out[2] = 0x22u;
        r = 3;
    } else {
        q->out[0] = 0x44u;
        r = 1;
    }
    return r;
}

static int32_t service_06(idm_obd_req_t *q)
{
    int32_t r;
    int32_t nm = q->n - 1;
    bool bitmaps = true;
    int32_t k;
    for (k = 1; (k < q->n) && (k <= 6); k++) {
        if ((q->req[k] % 0x20u) != 0u) {
            bitmaps = false;
        }
    }
    if ((nm == 0) || (nm > 6) || ((!bitmaps) && (nm != 1))) {
        r = neg_12(q, 0x06u);
    } else {
        q->out[0] = 0x46u;
        q->pos = 1;
        for (k = 1; k < q->n; k++) {
            mid_put(q, q->req[k], true);
        }
        r = answer_or_none(q->pos); /* nothing supported: no answer */
    }
    return r;
}

static int32_t service_09(idm_obd_req_t *q)
{
    int32_t r;
    if (q->n != 2) {
        r = neg_12(q, 0x09u);
    } else {
        uint32_t it = q->req[1];
        q->out[0] = 0x49u;
        q->out[1] = (uint8_t)it;
        q->pos = 2;
        if (it != 0x00u) {
            q->out[2] = 0x01u; /* an item: its count */
            q->pos = 3;
        }
        r = ident_put(q, it) ? q->pos : 0; /* not a supported InfoType: no answer */
    }
    return r;
}

#if IDM_WITH_UDS
/* --- service 22, ReadDataByIdentifier (ISO 14229-1): a UDS service, the build option's (obd_service.h) ------- */

/* n counters as u32 each (negative: 0) */
static void counters_put(idm_obd_req_t *q, const int32_t *v, int32_t n)
{
    int32_t k;
    for (k = 0; k < n; k++) {
        idm_obd_put(q, (v[k] > 0) ? (uint32_t)v[k] : 0u, 4);
    }
}

/* DID FD01: a count byte, then per entry u16 DTC, status, failing and passing cycles, warm-ups, permanent flag */
static void dtc_records_put(idm_obd_req_t *q)
{
    int32_t i;
    idm_obd_put(q, (uint32_t)IDM_N_DTC, 1);
    for (i = 0; i < IDM_N_DTC; i++) {
        const idm_dtc_entry_t *e = &q->dtc->d[i];
        idm_obd_put(q, (code_of(q, i) << 8u) | lo8(e->status), 3);
        idm_obd_put(q, (lo8(e->fail_cyc) << 24u) | (lo8(e->pass_cyc) << 16u) | (lo8(e->warmups) << 8u) | lo8(e->perm),
                    4);
    }
}

/* DID FD02 (est false): each stored freeze frame, oldest first: u16 DTC, u16 MAP, u16 rpm, u8 speed, u8 coolant
 * + 40, u16 IAC, u32 tick; DID FD05 (est true): the fault estimator's estimates of the same frames: u16 DTC, s16
 * valve bias 0.01 %, s16 MAP bias 0.01 kPa (0x8000: not available). A count byte first. */
static void ff_rows_put(idm_obd_req_t *q, bool est)
{
    const idm_dtc_state_t *dtc = q->dtc;
    uint32_t rows = 0u;
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        if (dtc->d[i].ff_seq != 0u) {
            rows++;
        }
    }
    idm_obd_put(q, rows, 1);
    i = idm_obd_ff_next(dtc, 0u, -1);
    while (i >= 0) {
        const idm_dtc_entry_t *e = &dtc->d[i];
        idm_obd_put(q, code_of(q, i), 2);
        if (est) {
            idm_obd_put(q, ((uint32_t)e->ff_fv << 16u) | ((uint32_t)e->ff_fp & 0xFFFFu), 4);
        } else {
            idm_obd_put(q, ((uint32_t)e->ff_map << 16u) | ((uint32_t)e->ff_rpm & 0xFFFFu), 4);
            idm_obd_put(q, (lo8(e->ff_speed) << 24u) | ((((uint32_t)e->ff_coolant + 40u) & 0xFFu) << 16u) |
                               ((uint32_t)e->ff_iac & 0xFFFFu), 4);
            idm_obd_put(q, e->ff_tick, 4);
        }
        i = idm_obd_ff_next(dtc, e->ff_seq, i);
    }
}

/* the data record of one DID (without the DID) at the cursor: FD00-FD05, and with uds_dids F4xx / F6xx / F8xx;
 * false: not supported (nothing written) */
static bool did_record_put(idm_obd_req_t *q, uint32_t did)
{
    const idm_live_i_t *li = q->li;
    bool ok = true;
    uint32_t hi = did >> 8u; /* OBD on UDS: the J1979 data under J1979-2's DIDs */
    uint32_t lo = did & 0xFFu;
    if (q->uds_dids && (hi == 0xF4u)) {
        ok = pid_01_put(q, lo);
    } else if (q->uds_dids && (hi == 0xF6u)) {
        int32_t at = q->pos;
        mid_put(q, lo, false);
        ok = q->pos > at;
    } else if (q->uds_dids && (hi == 0xF8u)) {
        ok = ident_put(q, lo);
    } else if (did == DID_COUNTERS) {
        const int32_t v[4] = {li->frames_rx, li->frames_rejected, li->frame_gaps, li->alarms};
        counters_put(q, v, 4);
    } else if ((did == DID_SUPERVISION) && (li->have_supervision != 0)) {
        /* the ten counters in obd_service.SUPERVISION_FIELDS order */
        const int32_t v[10] = {li->sup_rx, li->sup_used, li->sup_wrong_dlc, li->sup_wrong_crc, li->sup_repeated,
                               li->sup_out_of_range, li->sup_lost_frames, li->sup_late, li->sup_timeouts,
                               li->sup_resyncs};
        counters_put(q, v, 10);
    } else if ((did == DID_ENABLE) && (li->have_enable != 0)) {
        const int32_t v[2] = {li->valve_frames_tested, li->valve_frames_suspended};
        counters_put(q, v, 2);
    } else if (did == DID_DTC_RECORDS) {
        dtc_records_put(q);
    } else if ((did == DID_FREEZE_FRAMES) || (did == DID_FF_ESTIMATES)) {
        ff_rows_put(q, did == DID_FF_ESTIMATES);
    } else {
        ok = false;
    }
    return ok;
}

/* ISO 14229-1 service 22 on a list of DIDs, answered in request order, unsupported DIDs left out; 13 for a bad
 * length or more than max_dids, 31 when none is supported, 14 when the answer does not fit out (cap bytes) */
int32_t idm_obd_service_22(idm_obd_req_t *q)
{
    int32_t r;
    int32_t nb = q->n - 1;
    if ((nb == 0) || ((nb % 2) != 0) || ((nb / 2) > q->cal->i.max_dids)) {
        r = idm_obd_neg(q, 0x22u, NRC_INCORRECT_LENGTH, true);
    } else {
        int32_t k;
        bool too_long = false;
        q->out[0] = 0x62u;
        q->pos = 1;
        for (k = 1; (k < q->n) && (!too_long); k += 2) {
            uint32_t did = ((uint32_t)q->req[k] << 8u) | (uint32_t)q->req[k + 1];
            int32_t at = q->pos;
            q->pos = at + 2;
            if (!did_record_put(q, did)) {
                q->pos = at; /* not supported: left out */
            } else if (q->pos > q->cap) {
                too_long = true;
            } else {
                q->out[at] = q->req[k]; /* below cap: the record after them fits */
                q->out[at + 1] = q->req[k + 1];
            }
        }
        if (too_long) {
            r = idm_obd_neg(q, 0x22u, NRC_RESPONSE_TOO_LONG, true);
        } else if (q->pos == 1) {
            r = idm_obd_neg(q, 0x22u, NRC_REQUEST_OUT_OF_RANGE, true);
        } else {
            r = q->pos;
        }
    }
    return r;
}

#endif /* IDM_WITH_UDS */

bool idm_obd_is_service(uint32_t sid)
{
    /* 01 02 03 04 06 07 09 0A: the bits of 0x6DE */
    return ((sid <= 0x0Au) && (((0x6DEu >> sid) & 1u) != 0u)) || (sid == 0x22u);
}

int32_t idm_obd_dispatch(idm_obd_req_t *q)
{
    int32_t r;
    uint32_t sid = q->req[0];
    switch (sid) {
    case 0x01u:
        r = service_01(q);
        break;
    case 0x02u:
        r = service_02(q);
        break;
    case 0x03u:
    case 0x07u:
    case 0x0Au:
        r = service_dtcs(q, sid);
        break;
    case 0x04u:
        r = service_04(q);
        break;
    case 0x06u:
        r = service_06(q);
        break;
    case 0x09u:
        r = service_09(q);
        break;
#if IDM_WITH_UDS
    case 0x22u:
        r = idm_obd_service_22(q);
        break;
#endif
    default:
        if ((sid == 0x7Fu) || ((sid >= 0x40u) && idm_obd_is_service(sid - 0x40u))) {
            r = 0; /* an answer (another ECU's, or our own echo) is never answered */
        } else {
            r = idm_obd_neg(q, sid, NRC_SERVICE_NOT_SUPPORTED, false);
        }
        break;
    }
    return r;
}

uint32_t idm_obd_j1979(const uint8_t *req, uint32_t n_req, bool functional, idm_dtc_state_t *dtc,
                       const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                       const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size, bool uds_dids)
{
    idm_obd_req_t q;
    int32_t r = 0;
    if (idm_obd_req_init(&q, req, n_req, functional, dtc, dcal, lf, li, cal, out, out_size)) {
        q.uds_dids = uds_dids;
        r = idm_obd_dispatch(&q);
    }
    return (uint32_t)r;
}
