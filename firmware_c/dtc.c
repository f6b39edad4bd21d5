/* DTC memory (see dtc.h; the life cycle and the image layout byte by byte: docs/obd.md). */
#include "dtc.h"

#include <string.h>

#include "csem.h"

#define STATUS_AFTER_CLEAR ((int32_t)0x50) /* IDM_TNCSLC | IDM_TNCTOC */
#define LAYOUT_VERSION 4u
#define HEAD_SIZE 28u
#define ENTRY_SIZE 28u
#define MON_SIZE 10u

static const uint8_t magic[4] = {0x49u, 0x44u, 0x54u, 0x43u}; /* "IDTC" */

/* the low 16 bits of x (two's complement for a negative x), 0 .. 65535 */
static int32_t low16(int32_t x)
{
    uint32_t u = (uint32_t)x & 0xFFFFu;
    return (int32_t)u;
}

/* a 16-bit two's complement field -> its value (the image's signed freeze-frame estimates) */
static int32_t s16(uint32_t r)
{
    int32_t v = (int32_t)r;
    if (r >= 32768u) {
        v = (int32_t)r - 65536;
    }
    return v;
}

static int32_t b2i(bool b)
{
    int32_t r = 0;
    if (b) {
        r = 1;
    }
    return r;
}

static int32_t sat_i32(int32_t x, int32_t lo, int32_t hi)
{
    int32_t r = x;
    if (x < lo) {
        r = lo;
    } else if (x > hi) {
        r = hi;
    } else {
        /* inside */
    }
    return r;
}

static void snapshot(idm_dtc_entry_t *e, uint32_t tick, const idm_dtc_ff_t *ff)
{
    e->ff_map = ff->map;
    e->ff_rpm = ff->rpm;
    e->ff_speed = ff->speed;
    e->ff_iac = ff->iac;
    e->ff_coolant = ff->coolant;
    e->ff_tick = tick;
    e->ff_fv = ff->fv;
    e->ff_fp = ff->fp;
}

static void erase_ff(idm_dtc_entry_t *e)
{
    e->ff_seq = 0u;
    e->ff_map = 0;
    e->ff_rpm = 0;
    e->ff_speed = 0;
    e->ff_coolant = 0;
    e->ff_iac = 0;
    e->ff_tick = 0u;
    e->ff_fv = 0;
    e->ff_fp = 0;
}

void idm_dtc_init(idm_dtc_state_t *st)
{
    int32_t i;
    (void)memset(st, 0, sizeof(*st));
    for (i = 0; i < IDM_N_DTC; i++) {
        st->d[i].status = STATUS_AFTER_CLEAR;
    }
    st->g.ff_seq = 1u;
    st->g.cycle_id = IDM_NO_CYCLE_ID;
}

static uint32_t report_k(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t i, bool failed, uint32_t tick,
                         const idm_dtc_ff_t *ff)
{
    idm_dtc_entry_t *e = &st->d[i];
    const idm_dtc_entry_cal_t *c = &cal->c[i];
    uint32_t ev = IDM_EV_NONE;
    int32_t direction = -1;
    int32_t need = failed ? c->fail_ticks : c->pass_ticks;
    if (failed) {
        direction = 1;
    }
    if (e->deb != direction) {
        e->deb = direction;
        e->deb_t0 = tick;
    }
    if (idm_elapsed_ms(tick, e->deb_t0) >= need) {
        uint32_t s = (uint32_t)e->status;
        uint32_t old = s;
        if (failed) {
            if ((s & (uint32_t)IDM_TF) == 0u) {
                ev |= IDM_EV_FAILED;
            }
            s = (s | (uint32_t)IDM_TF | (uint32_t)IDM_TFTOC | (uint32_t)IDM_TFSLC) &
                ~((uint32_t)IDM_TNCSLC | (uint32_t)IDM_TNCTOC);
            if ((s & (uint32_t)IDM_PENDING) == 0u) {
                s |= (uint32_t)IDM_PENDING;
                ev |= IDM_EV_PENDING;
            }
            if (e->ff_seq == 0u) {
                e->ff_seq = st->g.ff_seq;
                st->g.ff_seq += 1u;
                snapshot(e, tick, ff);
            }
            if (((s & (uint32_t)IDM_WIR) == 0u) && (e->fail_cyc >= ((int32_t)c->confirm - 1))) {
                if ((s & (uint32_t)IDM_CONFIRMED) == 0u) {
                    ev |= IDM_EV_CONFIRMED;
                }
                s |= (uint32_t)IDM_CONFIRMED | (uint32_t)IDM_WIR;
                ev |= IDM_EV_MIL_ON;
                e->perm = 1;
                e->pass_cyc = 0;
                e->warmups = 0;
                snapshot(e, tick, ff);
            }
        } else {
            if ((s & (uint32_t)IDM_TF) != 0u) {
                ev |= IDM_EV_PASSED;
            }
            s = s & ~((uint32_t)IDM_TF | (uint32_t)IDM_TNCSLC | (uint32_t)IDM_TNCTOC);
        }
        if ((s != old) || ((ev & IDM_EV_CONFIRMED) != 0u)) {
            e->status = (int32_t)s;
            st->g.gen += 1u;
        }
    }
    return ev;
}

static void publish_one(idm_dtc_mon_t *m)
{
    m->value = m->c_value;
    m->min = m->c_min;
    m->max = m->c_max;
    m->valid = 1u;
}

uint32_t idm_dtc_report_raw(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t idx, bool failed, uint32_t tick,
                            const idm_dtc_ff_t *ff)
{
    uint32_t ev = IDM_EV_BAD_INDEX;
    if ((idx >= 0) && (idx < IDM_N_DTC)) {
        ev = report_k(st, cal, idx, failed, tick, ff);
        /* the entry's held candidates are published when its testFailed bit changes (dtc._publish_k): every other
         * candidate whose verdict is the entry's testFailed bit was published when it was set (or when the bit last
         * changed), and a clear or an image load leaves no candidate, so the loop is a no-op unless this report
         * changed the bit, which it does exactly when it reports EV_FAILED or EV_PASSED */
        if ((ev & (IDM_EV_FAILED | IDM_EV_PASSED)) != 0u) {
            int32_t j;
            int32_t tf = st->d[idx].status & IDM_TF;
            /* unrolled (the same code per test, the loop's counting gone: some 28 instructions fewer on the
             * Cortex-M4F's failing report that sets testFailed, its worst frame; 234 bytes of ROM) */
#pragma GCC unroll 8
            for (j = 0; j < IDM_N_MON; j++) {
                idm_dtc_mon_t *m = &st->m[j];
                if (((int32_t)cal->mon[j].entry == idx) && (m->c_valid != 0u) && ((int32_t)m->c_fail == tf)) {
                    publish_one(m);
                }
            }
        }
    }
    return ev;
}

static void cycle_end_k(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, bool warm_up, uint32_t events[IDM_N_DTC])
{
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        idm_dtc_entry_t *e = &st->d[i];
        const idm_dtc_entry_cal_t *c = &cal->c[i];
        uint32_t ev = IDM_EV_NONE;
        uint32_t s = (uint32_t)e->status;
        bool failed = (s & (uint32_t)IDM_TFTOC) != 0u;
        bool tested = (s & (uint32_t)IDM_TNCTOC) == 0u;
        bool mil_was_off = (s & (uint32_t)IDM_WIR) == 0u;
        if (failed) {
            e->fail_cyc = sat_i32(e->fail_cyc + 1, 0, 255);
            e->pass_cyc = 0;
            e->warmups = 0;
        } else if (tested) {
            e->fail_cyc = 0;
            if ((s & (uint32_t)IDM_PENDING) != 0u) {
                s &= ~(uint32_t)IDM_PENDING;
                if (((s & (uint32_t)IDM_CONFIRMED) == 0u) && (e->ff_seq != 0u)) {
                    erase_ff(e);
                    ev |= IDM_EV_ERASED;
                }
            }
            if ((s & (uint32_t)IDM_WIR) != 0u) {
                e->pass_cyc = sat_i32(e->pass_cyc + 1, 0, 255);
                if (e->pass_cyc >= (int32_t)c->mil_off) {
                    s &= ~(uint32_t)IDM_WIR;
                    ev |= IDM_EV_MIL_OFF;
                    e->pass_cyc = 0;
                    e->warmups = 0;
                    if (e->perm != 0) {
                        e->perm = 0;
                        ev |= IDM_EV_PERMANENT_ERASED;
                    }
                }
            } else if (e->perm != 0) {
                e->perm = 0;
                ev |= IDM_EV_PERMANENT_ERASED;
            } else {
                /* nothing more */
            }
        } else {
            /* not tested this cycle */
        }
        if ((!failed) && warm_up && mil_was_off && ((s & (uint32_t)IDM_CONFIRMED) != 0u)) {
            e->warmups = sat_i32(e->warmups + 1, 0, 255);
            if (e->warmups >= (int32_t)c->erase) {
                s &= ~((uint32_t)IDM_CONFIRMED | (uint32_t)IDM_PENDING | (uint32_t)IDM_WIR);
                e->warmups = 0;
                e->fail_cyc = 0;
                erase_ff(e);
                ev |= IDM_EV_ERASED;
            }
        }
        e->status = (int32_t)s;
        e->deb = 0;
        events[i] = ev;
    }
    if (warm_up) {
        st->g.warmups_clr = sat_i32(st->g.warmups_clr + 1, 0, 255);
    }
    st->g.in_cycle = 0;
    st->g.cycle_id = IDM_NO_CYCLE_ID;
    st->g.cycles += 1u;
    st->g.gen += 1u;
}

void idm_dtc_cycle_start(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, uint32_t cycle_id,
                         uint32_t events[IDM_N_DTC])
{
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        events[i] = IDM_EV_NONE;
    }
    if ((st->g.in_cycle != 0) && (cycle_id != IDM_NO_CYCLE_ID) && (st->g.cycle_id == cycle_id)) {
        for (i = 0; i < IDM_N_DTC; i++) {
            events[i] = IDM_EV_RESUMED;
        }
    } else {
        if (st->g.in_cycle != 0) {
            cycle_end_k(st, cal, false, events);
        }
        for (i = 0; i < IDM_N_DTC; i++) {
            uint32_t s = ((uint32_t)st->d[i].status & ~(uint32_t)IDM_TFTOC) | (uint32_t)IDM_TNCTOC;
            st->d[i].status = (int32_t)s;
            st->d[i].deb = 0;
        }
        st->g.in_cycle = 1;
        st->g.gen += 1u;
        st->g.cycle_id = cycle_id;
    }
}

void idm_dtc_cycle_end(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, bool warm_up, uint32_t events[IDM_N_DTC])
{
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        events[i] = IDM_EV_NONE;
    }
    if (st->g.in_cycle != 0) {
        cycle_end_k(st, cal, warm_up, events);
    }
}

void idm_dtc_clear(idm_dtc_state_t *st)
{
    int32_t i;
    for (i = 0; i < IDM_N_DTC; i++) {
        int32_t perm = st->d[i].perm;
        (void)memset(&st->d[i], 0, sizeof(st->d[i]));
        st->d[i].status = STATUS_AFTER_CLEAR;
        st->d[i].perm = perm;
    }
    (void)memset(st->m, 0, sizeof(st->m));
    st->g.warmups_clr = 0;
    st->g.clears += 1u;
    st->g.gen += 1u;
}

int32_t idm_dtc_set_monitor_raw(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t j, int32_t r, bool above,
                                bool below, int32_t lo, int32_t hi)
{
    const idm_dtc_mon_cal_t *mc = &cal->mon[j];
    bool sg = mc->is_signed != 0;
    int32_t top = 65535;
    int32_t bottom = 0;
    int32_t status = IDM_MON_REFUSED;
    bool clipped;
    int32_t v;
    bool refused = false;
    if (sg) {
        top = 32767;
        bottom = -32768;
    }
    clipped = (r < bottom) || (r > top);
    v = sat_i32(r, bottom, top);
    /* keep the verdict of the unrounded value in the raw one (J1979 decodes the raw ones) */
    if (above && (v <= hi)) {
        if (clipped || (hi >= top)) {
            refused = true;
        } else {
            v = hi + 1;
        }
    } else if (below && (v >= lo)) {
        if (clipped || (lo <= bottom)) {
            refused = true;
        } else {
            v = lo - 1;
        }
    } else if ((!above) && (!below)) {
        v = sat_i32(v, lo, hi);
    } else {
        /* outside and already failing in raw units */
    }
    if (!refused) {
        idm_dtc_mon_t *m = &st->m[j];
        int32_t fail = 0;
        if ((v < lo) || (v > hi)) {
            fail = 1;
        }
        m->c_value = (uint16_t)low16(v);
        m->c_min = (uint16_t)low16(lo);
        m->c_max = (uint16_t)low16(hi);
        m->c_valid = 1u;
        m->c_fail = (uint8_t)fail;
        status = clipped ? IDM_MON_SATURATED : IDM_MON_OK;
        if (fail == (st->d[mc->entry].status & IDM_TF)) {
            publish_one(m);
        } else {
            status |= IDM_MON_HELD;
        }
    }
    return status;
}

/* CRC-32 IEEE 802.3 (zlib's crc32), bitwise: the image is written on a change, not per frame */
uint32_t idm_crc32(const uint8_t *data, uint32_t n, uint32_t crc)
{
    uint32_t c = crc ^ 0xFFFFFFFFu;
    uint32_t i;
    for (i = 0u; i < n; i++) {
        uint32_t k;
        c ^= (uint32_t)data[i];
        for (k = 0u; k < 8u; k++) {
            if ((c & 1u) != 0u) {
                c = (c >> 1u) ^ 0xEDB88320u;
            } else {
                c = c >> 1u;
            }
        }
    }
    return c ^ 0xFFFFFFFFu;
}

static void put8(uint8_t *out, uint32_t *off, uint32_t v)
{
    out[*off] = (uint8_t)(v & 0xFFu);
    *off += 1u;
}

static void put16(uint8_t *out, uint32_t *off, uint32_t v)
{
    put8(out, off, (v >> 8u) & 0xFFu);
    put8(out, off, v & 0xFFu);
}

static void put32(uint8_t *out, uint32_t *off, uint32_t v)
{
    put16(out, off, (v >> 16u) & 0xFFFFu);
    put16(out, off, v & 0xFFFFu);
}

static uint32_t get8(const uint8_t *p, uint32_t off)
{
    return (uint32_t)p[off];
}

static uint32_t get16(const uint8_t *p, uint32_t off)
{
    return (get8(p, off) << 8u) | get8(p, off + 1u);
}

static uint32_t get32(const uint8_t *p, uint32_t off)
{
    return (get16(p, off) << 16u) | get16(p, off + 2u);
}

void idm_dtc_to_image(const idm_dtc_state_t *st, const idm_dtc_cal_t *cal, uint8_t out[IDM_DTC_IMAGE_SIZE])
{
    uint32_t off = 0u;
    int32_t i;
    uint32_t k;
    for (k = 0u; k < 4u; k++) {
        put8(out, &off, magic[k]);
    }
    put8(out, &off, LAYOUT_VERSION);
    put8(out, &off, (uint32_t)IDM_N_DTC);
    put8(out, &off, (uint32_t)IDM_N_MON);
    put8(out, &off, 0u);
    put32(out, &off, st->g.gen);
    put32(out, &off, st->g.ff_seq);
    put16(out, &off, (uint32_t)st->g.warmups_clr);
    put8(out, &off, (uint32_t)st->g.in_cycle);
    put8(out, &off, 0u);
    put32(out, &off, st->g.cycles);
    put32(out, &off, st->g.cycle_id);
    for (i = 0; i < IDM_N_DTC; i++) {
        const idm_dtc_entry_t *e = &st->d[i];
        put16(out, &off, (uint32_t)cal->c[i].code);
        put8(out, &off, (uint32_t)e->status & 0xFFu);
        put8(out, &off, (uint32_t)e->fail_cyc);
        put8(out, &off, (uint32_t)e->pass_cyc);
        put8(out, &off, (uint32_t)e->warmups);
        put8(out, &off, (uint32_t)e->perm);
        put8(out, &off, 0u);
        put32(out, &off, e->ff_seq);
        put16(out, &off, (uint32_t)e->ff_map);
        put16(out, &off, (uint32_t)e->ff_rpm);
        put8(out, &off, (uint32_t)e->ff_speed);
        int32_t coolant = e->ff_coolant + 40; /* -40 .. 215 degC -> 0 .. 255 */
        put8(out, &off, (uint32_t)coolant);
        put16(out, &off, (uint32_t)e->ff_iac);
        put32(out, &off, e->ff_tick);
        put16(out, &off, (uint32_t)e->ff_fv & 0xFFFFu);
        put16(out, &off, (uint32_t)e->ff_fp & 0xFFFFu);
    }
    for (i = 0; i < IDM_N_MON; i++) {
        const idm_dtc_mon_cal_t *mc = &cal->mon[i];
        const idm_dtc_mon_t *m = &st->m[i];
        put8(out, &off, (uint32_t)mc->mid);
        put8(out, &off, (uint32_t)mc->tid);
        put8(out, &off, (uint32_t)mc->uasid);
        put8(out, &off, (uint32_t)m->valid);
        put16(out, &off, (uint32_t)m->value);
        put16(out, &off, (uint32_t)m->min);
        put16(out, &off, (uint32_t)m->max);
    }
    put32(out, &off, idm_crc32(out, off, 0u));
}

int32_t idm_dtc_check_image(const uint8_t *data, uint32_t len, const idm_dtc_cal_t *cal)
{
    int32_t status = IDM_IMG_OK;
    bool magic_ok = (len >= 4u) && (memcmp(data, magic, 4u) == 0);
    if (len == 0u) {
        status = IDM_IMG_EMPTY;
    } else if (len != IDM_DTC_IMAGE_SIZE) {
        status = IDM_IMG_BAD_MAGIC;
        if (magic_ok) {
            status = IDM_IMG_BAD_SIZE;
        }
    } else if (!magic_ok) {
        status = IDM_IMG_BAD_MAGIC;
    } else if (idm_crc32(data, len - 4u, 0u) != get32(data, len - 4u)) {
        status = IDM_IMG_BAD_CRC;
    } else if ((get8(data, 4u) != LAYOUT_VERSION) || (get8(data, 5u) != (uint32_t)IDM_N_DTC) ||
               (get8(data, 6u) != (uint32_t)IDM_N_MON)) {
        status = IDM_IMG_FOREIGN;
    } else {
        uint32_t off = HEAD_SIZE;
        int32_t i;
        for (i = 0; i < IDM_N_DTC; i++) {
            if (get16(data, off) != (uint32_t)cal->c[i].code) {
                status = IDM_IMG_FOREIGN;
            }
            off += ENTRY_SIZE;
        }
        for (i = 0; i < IDM_N_MON; i++) {
            const idm_dtc_mon_cal_t *mc = &cal->mon[i];
            if ((get8(data, off) != (uint32_t)mc->mid) || (get8(data, off + 1u) != (uint32_t)mc->tid) ||
                (get8(data, off + 2u) != (uint32_t)mc->uasid)) {
                status = IDM_IMG_FOREIGN;
            }
            off += MON_SIZE;
        }
    }
    return status;
}

int32_t idm_dtc_from_image(idm_dtc_state_t *st, const uint8_t *data, uint32_t len, const idm_dtc_cal_t *cal)
{
    int32_t status = idm_dtc_check_image(data, len, cal);
    idm_dtc_init(st);
    if (status == IDM_IMG_OK) {
        uint32_t off = HEAD_SIZE;
        int32_t i;
        uint32_t seq = get32(data, 12u);
        st->g.gen = get32(data, 8u);
        st->g.ff_seq = (seq > 1u) ? seq : 1u;
        st->g.warmups_clr = (int32_t)get16(data, 16u);
        st->g.in_cycle = b2i(get8(data, 18u) != 0u);
        st->g.cycles = get32(data, 20u);
        st->g.cycle_id = get32(data, 24u);
        for (i = 0; i < IDM_N_DTC; i++) {
            idm_dtc_entry_t *e = &st->d[i];
            e->status = (int32_t)get8(data, off + 2u);
            e->fail_cyc = (int32_t)get8(data, off + 3u);
            e->pass_cyc = (int32_t)get8(data, off + 4u);
            e->warmups = (int32_t)get8(data, off + 5u);
            e->perm = (int32_t)get8(data, off + 6u);
            e->ff_seq = get32(data, off + 8u);
            e->ff_map = (int32_t)get16(data, off + 12u);
            e->ff_rpm = (int32_t)get16(data, off + 14u);
            e->ff_speed = (int32_t)get8(data, off + 16u);
            e->ff_coolant = (int32_t)get8(data, off + 17u) - 40;
            e->ff_iac = (int32_t)get16(data, off + 18u);
            e->ff_tick = get32(data, off + 20u);
            e->ff_fv = s16(get16(data, off + 24u));
            e->ff_fp = s16(get16(data, off + 26u));
            off += ENTRY_SIZE; /* (deb and deb_t0 stay idm_dtc_init's zeros) */
        }
        for (i = 0; i < IDM_N_MON; i++) {
            idm_dtc_mon_t *m = &st->m[i];
            m->valid = (get8(data, off + 3u) != 0u) ? 1u : 0u;
            m->value = (uint16_t)get16(data, off + 4u);
            m->min = (uint16_t)get16(data, off + 6u);
            m->max = (uint16_t)get16(data, off + 8u);
            off += MON_SIZE;
        }
    }
    return status;
}
