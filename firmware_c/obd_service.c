/* OBD-II service handler (see obd_service.h; every answer byte by byte: docs/obd.md, "Services").
 *
 * The writers put their bytes at out[pos] and return the new end, or NOT_SUPPORTED (nothing written) or NO_ROOM
 * (it does not fit below cap: nothing written), as the reference's do. Service 22's cap is the caller's buffer
 * (out_size, at most IDM_OBD_MAX_ANSWER); services 01, 02, 09 and 19 04 are bounded by CAP: the reference bounds
 * them by its buffer's size instead, which is at least IDM_OBD_MIN_ANSWER, and those answers are never longer
 * than that whatever the request (6 PIDs, one InfoType, five snapshot DIDs), so the two bounds give the same
 * answers. */
#include "obd_service.h"

#include "csem.h"

#define NOT_SUPPORTED ((int32_t)-1)
#define NO_ROOM ((int32_t)-2)
#define CAP ((int32_t)IDM_OBD_MAX_ANSWER)

#define NRC_SERVICE_NOT_SUPPORTED 0x11u
#define NRC_SUBFUNCTION_NOT_SUPPORTED 0x12u
#define NRC_INCORRECT_LENGTH 0x13u
#define NRC_RESPONSE_TOO_LONG 0x14u
#define NRC_CONDITIONS_NOT_CORRECT 0x22u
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


static uint8_t obd_byte(uint32_t v)
{
    return (uint8_t)(v & 0xFFu);
}

/* the low bits of a signed 32-bit value as the reference's `v & mask` gives them (two's complement) */
static uint32_t bits(int32_t v)
{
    return (uint32_t)v;
}

int32_t idm_obd_put16(uint8_t *out, int32_t pos, uint32_t v)
{
    out[pos] = obd_byte(v >> 8u);
    out[pos + 1] = obd_byte(v);
    return pos + 2;
}

static int32_t put_u32(uint8_t *out, int32_t pos, uint32_t v)
{
    out[pos] = obd_byte(v >> 24u);
    out[pos + 1] = obd_byte(v >> 16u);
    out[pos + 2] = obd_byte(v >> 8u);
    out[pos + 3] = obd_byte(v);
    return pos + 4;
}

/* ISO 15031-5 negative answer of services 01-0A: none to a functional request */
static int32_t neg_15031(uint8_t *out, uint32_t sid, uint32_t nrc, bool functional)
{
    int32_t n = 0;
    if (!functional) {
        out[0] = 0x7Fu;
        out[1] = obd_byte(sid);
        out[2] = obd_byte(nrc);
        n = 3;
    }
    return n;
}

int32_t idm_obd_neg_uds(uint8_t *out, uint32_t sid, uint32_t nrc, bool functional)
{
    int32_t n = 0;
    bool silent = (nrc == 0x11u) || (nrc == 0x12u) || (nrc == 0x31u) || (nrc == 0x7Eu) || (nrc == 0x7Fu);
    if (!(functional && silent)) {
        out[0] = 0x7Fu;
        out[1] = obd_byte(sid);
        out[2] = obd_byte(nrc);
        n = 3;
    }
    return n;
}

/* floor(x + 0.5) of a float 0 < x < 2**24, exactly: x - trunc(x) is exact (Sterbenz) */
static uint32_t round_pos_f(float x)
{
    uint32_t t = (uint32_t)x; /* truncation: floor for x > 0 */
    float fr = x - (float)t;
    return t + ((fr >= 0.5f) ? 1u : 0u);
}

/* the byte of a one-byte value PID from its float live value f (not NaN): floor(f + c + 0.5) saturated to
 * [0, 255], the comparisons first, for c = 0 or 40 (coolant): what the reference's double sum f + c gives, since
 * that sum is exact wherever the rounding can turn (and for |f| < 2**-24, where it is not, both give c) */
static uint32_t byte_sat_f(float f, int32_t c)
{
    float lo = -(float)c;
    uint32_t r;
    if (f >= (255.0f + lo)) {
        r = 255u;
    } else if (f <= lo) {
        r = 0u;
    } else if (f > 0.0f) {
        r = round_pos_f(f) + (uint32_t)c;
    } else { /* -c < f <= 0: floor(f + 0.5) = -ceil(-f - 0.5) = -(trunc(-f) + (frac(-f) > 0.5)) */
        float a = -f;
        uint32_t t = (uint32_t)a;
        float fr = a - (float)t;
        uint32_t down = t + ((fr > 0.5f) ? 1u : 0u);
        r = (uint32_t)c - down; /* down <= c: f > -c */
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

/* PID 0C from the live speed f (not NaN): floor(4 f + 0.5) saturated to [0, 65535]; 4 f is exact in float (or
 * inf where the double is beyond 65535 too) */
static uint32_t rpm_word_f(float f)
{
    float y = f * 4.0f;
    uint32_t r = 0u;
    if (y >= 65535.0f) {
        r = 65535u;
    } else if (y > 0.0f) {
        r = round_pos_f(y);
    } else {
        /* 0 */
    }
    return r;
}

/* 4-byte bitmap of base+1 .. base+0x20 of a constant id list (bit 31 = base+1) */
static int32_t bitmap_put(uint8_t *out, int32_t pos, const uint32_t *ids, int32_t n_ids, uint32_t base)
{
    uint32_t v = 0u;
    int32_t k;
    for (k = 0; k < n_ids; k++) {
        uint32_t p = ids[k];
        if ((base < p) && (p <= (base + 0x20u))) {
            v |= 1u << (base + 0x20u - p);
        }
    }
    return put_u32(out, pos, v);
}

/* mode 06 MIDs answered: 00, every test's MID, and the bitmap MIDs 20, 40 ... that chain to a higher one */
static bool mid_supported(const idm_dtc_cal_t *dcal, uint32_t mid)
{
    bool yes = mid == 0u;
    int32_t j;
    for (j = 0; j < IDM_N_MON; j++) {
        if (bits(dcal->mon[j].mid) == mid) {
            yes = true;
        }
    }
    if ((!yes) && ((mid % 0x20u) == 0u) && (mid < 0x100u)) {
        for (j = 0; j < IDM_N_MON; j++) {
            if (dcal->mon[j].mid > (int32_t)mid) {
                yes = true;
            }
        }
    }
    return yes;
}

static int32_t mid_bitmap_put(uint8_t *out, int32_t pos, const idm_dtc_cal_t *dcal, uint32_t base)
{
    uint32_t v = 0u;
    uint32_t p;
    for (p = base + 1u; p < (base + 0x21u); p++) {
        if (mid_supported(dcal, p)) {
            v |= 1u << (base + 0x20u - p);
        }
    }
    return put_u32(out, pos, v);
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

/* J1979 encodings of the value PIDs of service 01 from the live values (NaN = not available), in float and
 * integer arithmetic: the bytes of the reference's double encodings for every float value (service 02 and the
 * UDS snapshots: idm_obd_ff_pid_put) */
static int32_t pid_value_put(uint32_t pid, const idm_live_f_t *lf, uint8_t *out, int32_t pos, int32_t cap)
{
    int32_t r = NOT_SUPPORTED;
    float x = 0.0f;
    int32_t n = 1;
    if (pid == 0x05u) {
        x = lf->coolant_c;
    } else if (pid == 0x0Bu) {
        x = lf->map_kpa;
    } else if (pid == 0x0Du) {
        x = lf->speed_kph;
    } else if (pid == 0x4Cu) {
        x = lf->iac_pct;
    } else if (pid == 0x0Cu) {
        x = lf->rpm;
        n = 2;
    } else {
        n = 0;
    }
    if ((n > 0) && (x == x)) {
        r = NO_ROOM;
        if ((pos + n) <= cap) {
            if (n == 2) {
                r = idm_obd_put16(out, pos, rpm_word_f(x));
            } else {
                out[pos] = obd_byte((pid == 0x4Cu) ? iac_byte_f(x) : byte_sat_f(x, (pid == 0x05u) ? 40 : 0));
                r = pos + 1;
            }
        }
    }
    return r;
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

/* the J1979 encodings of the value PIDs from a stored freeze frame, in integers: the bytes pid_value_put gives
 * for the scaled values (MAP / 100, rpm / 4, IAC / 100 as doubles), for every value of the fields: the exact
 * quotients are at least 1/2000 from a rounding boundary unless they are on it, and the doubles are exact there */
int32_t idm_obd_ff_pid_put(uint32_t pid, const idm_dtc_entry_t *e, uint8_t *out, int32_t pos, int32_t cap)
{
    int32_t r = NOT_SUPPORTED;
    int32_t n = 1;
    uint32_t v = 0u;
    if (pid == 0x05u) {
        v = clip_u(e->ff_coolant + 40, 255);
    } else if (pid == 0x0Bu) { /* floor(MAP / 100 + 0.5) */
        v = (e->ff_map <= 0) ? 0u : ((e->ff_map >= 25500) ? 255u : ((uint32_t)e->ff_map + 50u) / 100u);
    } else if (pid == 0x0Du) {
        v = clip_u(e->ff_speed, 255);
    } else if (pid == 0x4Cu) { /* floor(IAC 255 / 10000 + 0.5) */
        v = (e->ff_iac <= 0) ? 0u : ((e->ff_iac >= 10000) ? 255u : (((uint32_t)e->ff_iac * 51u) + 1000u) / 2000u);
    } else if (pid == 0x0Cu) {
        n = 2;
        v = clip_u(e->ff_rpm, 65535);
    } else {
        n = 0;
    }
    if (n > 0) {
        r = NO_ROOM;
        if ((pos + n) <= cap) {
            if (n == 1) {
                out[pos] = obd_byte(v);
                r = pos + 1;
            } else {
                r = idm_obd_put16(out, pos, v);
            }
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

/* data bytes of one service 01 PID (also DID F4xx) */
static int32_t pid_01_put(uint32_t pid, const idm_dtc_state_t *dtc, const idm_live_f_t *lf,
                          const idm_obd_cal_t *cal, uint8_t *out, int32_t pos, int32_t cap)
{
    static const uint32_t pids_01[N_PIDS_01] = {0x00u, 0x01u, 0x05u, 0x0Bu, 0x0Cu, 0x0Du, 0x1Cu, 0x20u, 0x30u,
                                                0x40u, 0x41u, 0x4Cu};
    int32_t r;
    if ((pid == 0x00u) || (pid == 0x20u) || (pid == 0x40u) || (pid == 0x01u) || (pid == 0x41u)) {
        r = NO_ROOM;
        if ((pos + 4) <= cap) {
            if (pid == 0x01u) {
                uint32_t n = 0u;
                int32_t i;
                for (i = 0; i < IDM_N_DTC; i++) {
                    if ((dtc->d[i].status & IDM_CONFIRMED) != 0) {
                        n++;
                    }
                }
                out[pos] = obd_byte((any_status(dtc, IDM_WIR) ? 0x80u : 0u) | ((n < 127u) ? n : 127u));
                out[pos + 1] = obd_byte(0x04u | (any_status(dtc, IDM_TNCSLC) ? 0x40u : 0u));
                out[pos + 2] = 0u;
                out[pos + 3] = 0u;
                r = pos + 4;
            } else if (pid == 0x41u) {
                out[pos] = 0u;
                out[pos + 1] = obd_byte(0x04u | (any_status(dtc, IDM_TNCTOC) ? 0x40u : 0u));
                out[pos + 2] = 0u;
                out[pos + 3] = 0u;
                r = pos + 4;
            } else {
                r = bitmap_put(out, pos, pids_01, N_PIDS_01, pid);
            }
        }
    } else if ((pid == 0x1Cu) || (pid == 0x30u)) {
        r = NO_ROOM;
        if ((pos + 1) <= cap) {
            out[pos] = obd_byte((pid == 0x1Cu) ? bits(cal->i.obd_standard) : bits(dtc->g.warmups_clr));
            r = pos + 1;
        }
    } else {
        r = pid_value_put(pid, lf, out, pos, cap);
    }
    return r;
}

/* InfoType data (VIN, CALID, CVN, ECU name) without J1979's item-count byte; 00 = the InfoType bitmap */
static int32_t ident_put(uint32_t it, const idm_obd_cal_t *cal, uint8_t *out, int32_t pos, int32_t cap)
{
    static const uint32_t infotypes_09[N_INFOTYPES_09] = {0x00u, 0x02u, 0x04u, 0x06u, 0x0Au};
    int32_t r = NOT_SUPPORTED;
    const uint8_t *src = cal->b.vin;
    int32_t n = 0; /* 0: not an identification InfoType */
    if (it == 0x00u) {
        r = NO_ROOM;
        if ((pos + 4) <= cap) {
            r = bitmap_put(out, pos, infotypes_09, N_INFOTYPES_09, 0u);
        }
    } else if (it == 0x02u) {
        src = cal->b.vin;
        n = (int32_t)sizeof(cal->b.vin);
    } else if (it == 0x04u) {
        src = cal->b.calid;
        n = (int32_t)sizeof(cal->b.calid);
    } else if (it == 0x06u) {
        src = cal->b.cvn;
        n = (int32_t)sizeof(cal->b.cvn);
    } else if (it == 0x0Au) {
        src = cal->b.ecu_name;
        n = (int32_t)sizeof(cal->b.ecu_name);
    } else {
        /* not supported */
    }
    if (n > 0) {
        r = NO_ROOM;
        if ((pos + n) <= cap) {
            int32_t k;
            for (k = 0; k < n; k++) {
                out[pos + k] = src[k];
            }
            r = pos + n;
        }
    }
    return r;
}

/* 16-bit raw of a mode 06 field as its UASID reads it (two's complement for signed IDs) */
static int32_t raw16_value(int32_t r, bool sg)
{
    int32_t v = r;
    if (sg && (r >= 32768)) {
        v = r - 65536;
    }
    return v;
}

/* test j's 8 bytes of a mode 06 answer (and of DID F6xx): TID, UASID, then value, min, max as a scan tool reads
 * them (dtc.shown_result_k): zeros while the test has not completed since a clear, or while its published result
 * does not agree with its entry's testFailed bit */
static int32_t test_put(const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal, int32_t j, uint8_t *out, int32_t pos)
{
    const idm_dtc_mon_t *m = &dtc->m[j];
    bool sg = dcal->mon[j].is_signed != 0;
    int32_t v = raw16_value(m->value, sg);
    int32_t lo = raw16_value(m->min, sg);
    int32_t hi = raw16_value(m->max, sg);
    bool failed = (v < lo) || (v > hi);
    bool tf = (dtc->d[dcal->mon[j].entry].status & IDM_TF) != 0;
    bool shown = (m->valid != 0u) && (failed == tf);
    int32_t p;
    out[pos] = obd_byte(bits(dcal->mon[j].tid));
    out[pos + 1] = obd_byte(bits(dcal->mon[j].uasid));
    p = idm_obd_put16(out, pos + 2, shown ? (uint32_t)m->value : 0u);
    p = idm_obd_put16(out, p, shown ? (uint32_t)m->min : 0u);
    return idm_obd_put16(out, p, shown ? (uint32_t)m->max : 0u);
}

/* monitor data of one MID as DID F6xx carries it: the bitmap (MIDs 00, 20 ...) or per test 8 bytes TID UASID
 * value min max */
static int32_t mode06_put(uint32_t mid, const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal, uint8_t *out,
                          int32_t pos, int32_t cap)
{
    int32_t r = NOT_SUPPORTED;
    if ((mid % 0x20u) == 0u) {
        if (mid_supported(dcal, mid)) {
            r = NO_ROOM;
            if ((pos + 4) <= cap) {
                r = mid_bitmap_put(out, pos, dcal, mid);
            }
        }
    } else {
        int32_t k = 0;
        int32_t j;
        for (j = 0; j < IDM_N_MON; j++) {
            if (bits(dcal->mon[j].mid) == mid) {
                k++;
            }
        }
        if (k > 0) {
            r = NO_ROOM;
            if ((pos + (8 * k)) <= cap) {
                int32_t p = pos;
                for (j = 0; j < IDM_N_MON; j++) {
                    if (bits(dcal->mon[j].mid) == mid) {
                        p = test_put(dtc, dcal, j, out, p);
                    }
                }
                r = p;
            }
        }
    }
    return r;
}

static uint32_t u32_nonneg(int32_t v)
{
    return (v > 0) ? (uint32_t)v : 0u;
}

/* n counters as u32 each (negative: 0), if they fit below cap */
static int32_t counters_put(const int32_t *v, int32_t n, uint8_t *out, int32_t pos, int32_t cap)
{
    int32_t r = NO_ROOM;
    if ((pos + (4 * n)) <= cap) {
        int32_t k;
        r = pos;
        for (k = 0; k < n; k++) {
            r = put_u32(out, r, u32_nonneg(v[k]));
        }
    }
    return r;
}

static int32_t dtc_records_put(const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal, uint8_t *out, int32_t pos,
                               int32_t cap)
{
    int32_t r = NO_ROOM;
    if ((pos + 1 + (7 * IDM_N_DTC)) <= cap) {
        int32_t p = pos + 1;
        int32_t i;
        out[pos] = (uint8_t)IDM_N_DTC;
        for (i = 0; i < IDM_N_DTC; i++) {
            const idm_dtc_entry_t *e = &dtc->d[i];
            p = idm_obd_put16(out, p, bits(dcal->c[i].code));
            out[p] = obd_byte(bits(e->status));
            out[p + 1] = obd_byte(bits(e->fail_cyc));
            out[p + 2] = obd_byte(bits(e->pass_cyc));
            out[p + 3] = obd_byte(bits(e->warmups));
            out[p + 4] = obd_byte(bits(e->perm));
            p += 5;
        }
        r = p;
    }
    return r;
}

/* DID FD02 (est false): each stored freeze frame, oldest first: u16 DTC, u16 MAP, u16 rpm, u8 speed, u8 coolant
 * + 40, u16 IAC, u32 tick; DID FD05 (est true): the fault estimator's estimates of the same frames: u16 DTC, s16
 * valve bias 0.01 %, s16 MAP bias 0.01 kPa (0x8000: not available). A count byte first. */
static int32_t ff_rows_put(const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal, bool est, uint8_t *out,
                           int32_t pos, int32_t cap)
{
    int32_t r = NO_ROOM;
    int32_t rows = 0;
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        if (dtc->d[i].ff_seq != 0u) {
            rows++;
        }
    }
    if ((pos + 1 + ((est ? 6 : 14) * rows)) <= cap) {
        int32_t p = pos + 1;
        out[pos] = obd_byte((uint32_t)rows);
        i = idm_obd_ff_next(dtc, 0u, -1);
        while (i >= 0) {
            const idm_dtc_entry_t *e = &dtc->d[i];
            p = idm_obd_put16(out, p, bits(dcal->c[i].code));
            if (est) {
                p = idm_obd_put16(out, p, bits(e->ff_fv) & 0xFFFFu);
                p = idm_obd_put16(out, p, bits(e->ff_fp) & 0xFFFFu);
            } else {
                p = idm_obd_put16(out, p, bits(e->ff_map));
                p = idm_obd_put16(out, p, bits(e->ff_rpm));
                out[p] = obd_byte(bits(e->ff_speed));
                out[p + 1] = obd_byte(bits(e->ff_coolant) + 40u);
                p = idm_obd_put16(out, p + 2, bits(e->ff_iac));
                p = put_u32(out, p, e->ff_tick);
            }
            i = idm_obd_ff_next(dtc, e->ff_seq, i);
        }
        r = p;
    }
    return r;
}

/* the data record of one DID (without the DID): FD00-FD05, and with uds F4xx / F6xx / F8xx */
static int32_t did_record_put(uint32_t did, bool uds, const idm_dtc_state_t *dtc, const idm_dtc_cal_t *dcal,
                              const idm_live_f_t *lf, const idm_live_i_t *li, const idm_obd_cal_t *cal,
                              uint8_t *out, int32_t pos, int32_t cap)
{
    int32_t r = NOT_SUPPORTED;
    uint32_t hi = did >> 8u;
    uint32_t lo = did & 0xFFu;
    if (uds && (hi == 0xF4u)) {
        r = pid_01_put(lo, dtc, lf, cal, out, pos, cap);
    } else if (uds && (hi == 0xF6u)) {
        r = mode06_put(lo, dtc, dcal, out, pos, cap);
    } else if (uds && (hi == 0xF8u)) {
        r = ident_put(lo, cal, out, pos, cap);
    } else if (did == DID_COUNTERS) {
        const int32_t v[4] = {li->frames_rx, li->frames_rejected, li->frame_gaps, li->alarms};
        r = counters_put(v, 4, out, pos, cap);
    } else if ((did == DID_SUPERVISION) && (li->have_supervision != 0)) {
        /* the ten counters in obd_service.SUPERVISION_FIELDS order */
        const int32_t v[10] = {li->sup_rx, li->sup_used, li->sup_wrong_dlc, li->sup_wrong_crc, li->sup_repeated,
                               li->sup_out_of_range, li->sup_lost_frames, li->sup_late, li->sup_timeouts,
                               li->sup_resyncs};
        r = counters_put(v, 10, out, pos, cap);
    } else if ((did == DID_ENABLE) && (li->have_enable != 0)) {
        const int32_t v[2] = {li->valve_frames_tested, li->valve_frames_suspended};
        r = counters_put(v, 2, out, pos, cap);
    } else if (did == DID_DTC_RECORDS) {
        r = dtc_records_put(dtc, dcal, out, pos, cap);
    } else if ((did == DID_FREEZE_FRAMES) || (did == DID_FF_ESTIMATES)) {
        r = ff_rows_put(dtc, dcal, did == DID_FF_ESTIMATES, out, pos, cap);
    } else {
        /* not supported */
    }
    return r;
}

/* --- services --------------------------------------------------------------------------------------------- */
static int32_t service_01(const uint8_t *req, int32_t n, bool functional, const idm_dtc_state_t *dtc,
                          const idm_live_f_t *lf, const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    if ((n == 1) || ((n - 1) > cal->i.max_pids)) {
        r = neg_15031(out, 0x01u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else {
        int32_t pos = 1;
        int32_t k;
        out[0] = 0x41u;
        for (k = 1; k < n; k++) {
            int32_t w = pid_01_put((uint32_t)req[k], dtc, lf, cal, out, pos + 1, CAP);
            if (w >= 0) {
                out[pos] = req[k];
                pos = w;
            }
        }
        r = (pos > 1) ? pos : 0; /* nothing supported: no answer */
    }
    return r;
}

static int32_t service_02(const uint8_t *req, int32_t n, bool functional, const idm_dtc_state_t *dtc,
                          const idm_dtc_cal_t *dcal, const idm_obd_cal_t *cal, uint8_t *out)
{
    static const uint32_t pids_02[N_PIDS_02] = {0x00u, 0x02u, 0x05u, 0x0Bu, 0x0Cu, 0x0Du, 0x20u, 0x40u, 0x4Cu};
    int32_t r;
    int32_t nb = n - 1;
    int32_t pairs = 0;
    bool with_frame = false;
    if (nb == 1) {
        pairs = 1;
    } else if ((nb > 0) && ((nb % 2) == 0) && ((nb / 2) <= cal->i.max_pids)) {
        pairs = nb / 2;
        with_frame = true;
    } else {
        /* malformed */
    }
    if (pairs == 0) {
        r = neg_15031(out, 0x02u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else {
        int32_t pos = 1;
        int32_t k;
        out[0] = 0x42u;
        for (k = 0; k < pairs; k++) {
            uint32_t pid = (uint32_t)req[1 + (2 * k)];
            uint32_t frame = with_frame ? (uint32_t)req[2 + (2 * k)] : 0u;
            int32_t row = ff_nth(dtc, frame);
            int32_t at = pos + (with_frame ? 2 : 1);
            int32_t w = NOT_SUPPORTED;
            if ((pid == 0x00u) || (pid == 0x20u) || (pid == 0x40u)) {
                if ((row >= 0) || (frame == 0u)) {
                    w = bitmap_put(out, at, pids_02, N_PIDS_02, pid);
                }
            } else if (pid == 0x02u) {
                if (row >= 0) {
                    w = idm_obd_put16(out, at, bits(dcal->c[row].code));
                } else if (frame == 0u) {
                    w = idm_obd_put16(out, at, 0u);
                } else {
                    /* no such frame */
                }
            } else if (row >= 0) {
                w = idm_obd_ff_pid_put(pid, &dtc->d[row], out, at, CAP);
            } else {
                /* no such frame */
            }
            if (w >= 0) {
                out[pos] = obd_byte(pid);
                if (with_frame) {
                    out[pos + 1] = obd_byte(frame);
                }
                pos = w;
            }
        }
        r = (pos > 1) ? pos : 0; /* nothing supported: no answer */
    }
    return r;
}

/* 03 confirmed, 07 pending, 0A permanent: count byte, then two bytes per DTC */
static int32_t service_dtcs(uint32_t sid, int32_t n, bool functional, const idm_dtc_state_t *dtc,
                            const idm_dtc_cal_t *dcal, uint8_t *out)
{
    int32_t r;
    if (n != 1) {
        r = neg_15031(out, sid, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else {
        int32_t pos = 2;
        int32_t i;
        int32_t bit = (sid == 0x03u) ? IDM_CONFIRMED : IDM_PENDING;
        out[0] = obd_byte(sid + 0x40u);
        for (i = 0; i < IDM_N_DTC; i++) {
            bool hit;
            if (sid == 0x0Au) {
                hit = dtc->d[i].perm != 0;
            } else {
                hit = (dtc->d[i].status & bit) != 0;
            }
            if (hit) {
                pos = idm_obd_put16(out, pos, bits(dcal->c[i].code));
            }
        }
        uint32_t end = (uint32_t)pos;
        out[1] = obd_byte((end - 2u) / 2u);
        r = pos;
    }
    return r;
}

/* the clear of services 04 and 14; false (nothing changed) when refused while the engine runs */
bool idm_obd_clear(idm_dtc_state_t *dtc, const idm_live_i_t *li, const idm_obd_cal_t *cal)
{
    bool done = false;
    if (!((cal->i.refuse_clear_running != 0) && (li->engine_running != 0))) {
        idm_dtc_clear(dtc);
        done = true;
    }
    return done;
}

static int32_t service_04(int32_t n, bool functional, idm_dtc_state_t *dtc, const idm_live_i_t *li,
                          const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    if (n != 1) {
        r = neg_15031(out, 0x04u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else if (!idm_obd_clear(dtc, li, cal)) {
        out[0] = 0x7Fu;
        out[1] = 0x04u;
        out[2] = (uint8_t)NRC_CONDITIONS_NOT_CORRECT;
        r = 3;
    } else {
        out[0] = 0x44u;
        r = 1;
    }
    return r;
}

static int32_t service_06(const uint8_t *req, int32_t n, bool functional, const idm_dtc_state_t *dtc,
                          const idm_dtc_cal_t *dcal, uint8_t *out)
{
    int32_t r;
    int32_t nm = n - 1;
    if ((nm == 0) || (nm > 6)) {
        r = neg_15031(out, 0x06u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else {
        bool bitmaps = true;
        int32_t pos = 1;
        int32_t k;
        for (k = 1; k < n; k++) {
            if ((req[k] % 0x20u) != 0u) {
                bitmaps = false;
            }
        }
        out[0] = 0x46u;
        if (bitmaps) {
            for (k = 1; k < n; k++) {
                if (mid_supported(dcal, (uint32_t)req[k])) {
                    out[pos] = req[k];
                    pos = mid_bitmap_put(out, pos + 1, dcal, (uint32_t)req[k]);
                }
            }
            r = (pos > 1) ? pos : 0; /* nothing supported: no answer */
        } else if (nm != 1) {
            r = neg_15031(out, 0x06u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
        } else {
            int32_t j;
            for (j = 0; j < IDM_N_MON; j++) {
                if (bits(dcal->mon[j].mid) == (uint32_t)req[1]) {
                    out[pos] = req[1];
                    pos = test_put(dtc, dcal, j, out, pos + 1);
                }
            }
            r = (pos > 1) ? pos : 0; /* not a supported MID: no answer */
        }
    }
    return r;
}

static int32_t service_09(const uint8_t *req, int32_t n, bool functional, const idm_obd_cal_t *cal, uint8_t *out)
{
    int32_t r;
    if (n != 2) {
        r = neg_15031(out, 0x09u, NRC_SUBFUNCTION_NOT_SUPPORTED, functional);
    } else {
        out[0] = 0x49u;
        out[1] = req[1];
        if (req[1] == 0x00u) {
            r = ident_put(0u, cal, out, 2, CAP);
        } else {
            out[2] = 0x01u;
            r = ident_put((uint32_t)req[1], cal, out, 3, CAP);
            r = (r >= 0) ? r : 0; /* not a supported InfoType: no answer */
        }
    }
    return r;
}

/* ISO 14229-1 service 22 on a list of DIDs, answered in request order, unsupported DIDs left out; 13 for a bad
 * length or more than max_dids, 31 when none is supported, 14 when the answer does not fit out (out_size bytes)
 * or one ISO-TP message */
int32_t idm_obd_service_22(const uint8_t *req, int32_t n, bool functional, bool uds, idm_dtc_state_t *dtc,
                           const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                           const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size)
{
    int32_t r = 0;
    int32_t nb = n - 1;
    int32_t cap = (out_size < IDM_OBD_MAX_ANSWER) ? (int32_t)out_size : CAP;
    if ((nb == 0) || ((nb % 2) != 0) || ((nb / 2) > cal->i.max_dids)) {
        r = idm_obd_neg_uds(out, 0x22u, NRC_INCORRECT_LENGTH, functional);
    } else {
        int32_t pos = 1;
        int32_t k;
        bool too_long = false;
        out[0] = 0x62u;
        for (k = 1; (k < n) && (!too_long); k += 2) {
            uint32_t did = ((uint32_t)req[k] << 8u) | (uint32_t)req[k + 1];
            int32_t w = did_record_put(did, uds, dtc, dcal, lf, li, cal, out, pos + 2, cap);
            if (w == NO_ROOM) {
                too_long = true;
            } else if (w >= 0) {
                out[pos] = req[k];
                out[pos + 1] = req[k + 1];
                pos = w;
            } else {
                /* not supported: left out */
            }
        }
        if (too_long) {
            r = idm_obd_neg_uds(out, 0x22u, NRC_RESPONSE_TOO_LONG, functional);
        } else if (pos == 1) {
            r = idm_obd_neg_uds(out, 0x22u, NRC_REQUEST_OUT_OF_RANGE, functional);
        } else {
            r = pos;
        }
    }
    return r;
}

bool idm_obd_is_service(uint32_t sid)
{
    return (sid == 0x01u) || (sid == 0x02u) || (sid == 0x03u) || (sid == 0x04u) || (sid == 0x06u) ||
           (sid == 0x07u) || (sid == 0x09u) || (sid == 0x0Au) || (sid == 0x22u);
}

uint32_t idm_obd_j1979(const uint8_t *req, uint32_t n_req, bool functional, idm_dtc_state_t *dtc,
                       const idm_dtc_cal_t *dcal, const idm_live_f_t *lf, const idm_live_i_t *li,
                       const idm_obd_cal_t *cal, uint8_t *out, uint32_t out_size, bool uds_dids)
{
    int32_t r = 0;
    if ((n_req > 0u) && (out_size >= IDM_OBD_MIN_ANSWER)) {
        /* a length beyond INT32_MAX reads as INT32_MAX: every service answers both with the same length NRC */
        int32_t n = (n_req > 0x7FFFFFFFu) ? IDM_I32_MAX : (int32_t)n_req;
        uint32_t sid = (uint32_t)req[0];
        if (sid == 0x01u) {
            r = service_01(req, n, functional, dtc, lf, cal, out);
        } else if (sid == 0x02u) {
            r = service_02(req, n, functional, dtc, dcal, cal, out);
        } else if ((sid == 0x03u) || (sid == 0x07u) || (sid == 0x0Au)) {
            r = service_dtcs(sid, n, functional, dtc, dcal, out);
        } else if (sid == 0x04u) {
            r = service_04(n, functional, dtc, li, cal, out);
        } else if (sid == 0x06u) {
            r = service_06(req, n, functional, dtc, dcal, out);
        } else if (sid == 0x09u) {
            r = service_09(req, n, functional, cal, out);
        } else if (sid == 0x22u) {
            r = idm_obd_service_22(req, n, functional, uds_dids, dtc, dcal, lf, li, cal, out, out_size);
        } else if ((sid == 0x7Fu) || ((sid >= 0x40u) && idm_obd_is_service(sid - 0x40u))) {
            r = 0; /* an answer (another ECU's, or our own echo) is never answered */
        } else {
            r = neg_15031(out, sid, NRC_SERVICE_NOT_SUPPORTED, functional);
        }
    }
    return (uint32_t)r;
}
