/* Vector runner: reads vectors.bin (records of one call each), calls the C core, writes after each call its result
 * and the state it changed to results.bin. Built for the host (gcc) and for the Cortex-M4F (QEMU mps2-an386, files
 * through semihosting): the two results files must be identical byte for byte, and equal to what the Python core
 * gives for the same records (tests/cport/test_target.py, firmware_c/gen/blockvectors.py).
 *
 * Record format (little-endian): op (1 byte), then its arguments. Each op has one handler in the table below: it
 * reads its arguments, brackets the one core call it measures with t0() / t1(), and writes its result. Two groups:
 * the blocks one by one (frame codec, supervision, input check, CUSUM, DTC memory, both detectors, the OBD handler
 * on a DTC memory of its own), and the whole monitor (idm_mon_step / tick / an OBD request through the handler on
 * the monitor's own DTC memory and the live values it computes on request, then poll_clear). On the target build (IDM_TARGET) the SysTick
 * counter is read around every measured call; the runner prints per op (and per frame kind of the monitor's
 * steps) the calls, the sum and the largest count: with QEMU's -icount shift=0 one count is 40 guest
 * instructions. */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "cal_default.h"
#include "cusum.h"
#include "dtc.h"
#include "frames.h"
#include "input_check.h"
#include "lda_detector.h"
#include "model_fdi.h"
#include "mon_cal_default.h"
#include "monitor.h"
#include "supervision.h"
#include "uds_service.h"

enum {
    OP_END = 0, OP_UNPACK = 1, OP_SUP_FRAME = 2, OP_SUP_TIME = 3, OP_SUP_IGN = 4, OP_IC = 5, OP_CUSUM_CAL = 6,
    OP_CUSUM = 7, OP_DTC_REPORT = 8, OP_DTC_START = 9, OP_DTC_END = 10, OP_DTC_CLEAR = 11, OP_DTC_MON = 12,
    OP_CALIBRATE = 13, OP_MFDI = 14, OP_MFDI_RESET = 15, OP_LDA = 16, OP_OBD = 20,
    OP_MON_CAL = 21, OP_MON_IMAGE = 22, OP_MON_LEARNED = 23, OP_MON_OBD_CAL = 24,
    OP_MON_INIT = 30, OP_MON_STEP = 31, OP_MON_TICK = 32, OP_MON_OBD = 33, OP_MON_STATE = 34, OP_N = 35
};
/* the monitor's steps are also counted per frame kind (out.kind) and, for sensor frames, by whether the frame
 * reported test results to the DTC memory: slots OP_N + kind, OP_N + 4 (a sensor frame that reported) */
#define N_SLOT (OP_N + 5)

static idm_sup_state_t sup;
static idm_ic_state_t ic;
static idm_cusum_state_t cs;
static idm_cusum_cal_t ccal;
static idm_dtc_state_t dm;
static idm_mfdi_state_t mst;
static idm_mfdi_istate_t mist;
static idm_lda_state_t lsf;
static idm_lda_istate_t lsi;
static idm_ic_state_t lic;
static idm_mon_t mon;
static idm_mon_cal_t mcal;
/* the block calibrations of a calibration record (OP_MON_CAL: the golden vectors' changes) and the OBD handler's
 * (OP_MON_OBD_CAL); before one, the generated defaults */
static idm_sup_cal_t vsup;
static idm_ic_cal_t vic;
static idm_mfdi_cal_t vmfdi;
static idm_lda_cal_t vlda;
static idm_mfdi_cali_t vmfdi_i;
static idm_lda_cali_t vlda_i;
static idm_obd_cal_t vobd;
static const idm_obd_cal_t *ocal = &idm_obd_cal_default;
static bool have_vcal; /* a calibration record came: its block calibrations hold for the next init too */
static FILE *fin;
static FILE *fout;
static uint8_t obd_req[IDM_OBD_MAX_ANSWER];
static uint8_t obd_out[IDM_OBD_MAX_ANSWER];

static uint32_t rd_u8(void)
{
    int c = fgetc(fin);
    return (c == EOF) ? 0u : (uint32_t)c;
}

static uint32_t rd_u32(void)
{
    uint8_t b[4] = {0u, 0u, 0u, 0u};
    if (fread(b, 1u, 4u, fin) != 4u) {
        return 0u;
    }
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8u) | ((uint32_t)b[2] << 16u) | ((uint32_t)b[3] << 24u);
}

static int32_t rd_i32(void)
{
    uint32_t u = rd_u32();
    int32_t r;
    memcpy(&r, &u, 4u);
    return r;
}

static float rd_f32(void)
{
    uint32_t u = rd_u32();
    float f;
    memcpy(&f, &u, 4u);
    return f;
}

static double rd_f64(void)
{
    uint64_t lo = rd_u32();
    uint64_t hi = rd_u32();
    uint64_t u = lo | (hi << 32u);
    double d;
    memcpy(&d, &u, 8u);
    return d;
}

static void rd(void *p, size_t n)
{
    (void)fread(p, 1u, n, fin);
}

static void wr(const void *p, size_t n)
{
    /* the host and the target are both little-endian with 4-byte int32/float, 8-byte double */
    (void)fwrite(p, 1u, n, fout);
}

static void wr_i32(int32_t v)
{
    wr(&v, 4u);
}

static void wr_dtc_of(const idm_dtc_state_t *d)
{
    uint8_t img[IDM_DTC_IMAGE_SIZE];
    idm_dtc_to_image(d, &idm_dtc_cal_default, img);
    wr(d, sizeof(*d));
    wr(img, sizeof(img));
}

static void wr_dtc(void)
{
    wr_dtc_of(&dm);
}

#ifdef IDM_TARGET
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static uint32_t op_ticks[N_SLOT];
static uint32_t op_max[N_SLOT];
static uint32_t op_count[N_SLOT];
static uint32_t op_argmax[N_SLOT];
static uint32_t n_records;
#define N_HIST 256u
static uint32_t step_hist[N_HIST]; /* the monitor steps' counts, one bin per SysTick count (the last: beyond) */
static uint32_t t_start;
static uint32_t t_last;
static void t0(void) { t_start = SYST_CVR; }
static void count(int slot, uint32_t d)
{
    op_ticks[slot] += d;
    op_count[slot] += 1u;
    if (d > op_max[slot]) {
        op_max[slot] = d;
        op_argmax[slot] = n_records;
    }
}
static void t1(int op)
{
    t_last = (t_start - SYST_CVR) & 0xFFFFFFu; /* down counter, 24 bits */
    count(op, t_last);
}
#else
static void t0(void) {}
static void t1(int op) { (void)op; }
#endif

/* ---- the blocks one by one ---- */
static int h_unpack(void)
{
    uint8_t data[8] = {0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u};
    uint32_t len = rd_u8();
    idm_sensors_t s;
    rd(data, 8u);
    t0();
    idm_unpack_sensors(&idm_frames_cal_default, &idm_frames_scale_default, data, len, &s);
    t1(OP_UNPACK);
    wr_i32(s.status);
    wr_i32(s.counter);
    wr_i32(s.range_flags);
    wr(&s.map_kpa, 8u);
    wr(&s.speed_rpm, 8u);
    wr(&s.iac_pct, 8u);
    return 0;
}

static int h_sup_frame(void)
{
    uint32_t now = rd_u32();
    int32_t e2e = rd_i32();
    int32_t counter = rd_i32();
    int32_t flags = rd_i32();
    int32_t v;
    t0();
    v = idm_sup_step_frame(&sup, &idm_sup_cal_default, now, e2e, counter, flags);
    t1(OP_SUP_FRAME);
    wr_i32(v);
    wr(&sup, sizeof(sup));
    return 0;
}

static int h_sup_time(void)
{
    uint32_t now = rd_u32();
    int32_t v;
    t0();
    v = idm_sup_step_time(&sup, &idm_sup_cal_default, now);
    t1(OP_SUP_TIME);
    wr_i32(v);
    wr(&sup, sizeof(sup));
    return 0;
}

static int h_sup_ign(void)
{
    idm_sup_set_ignition(&sup, rd_u8() != 0u);
    wr(&sup, sizeof(sup));
    return 0;
}

static int h_ic(void)
{
    float y1 = rd_f32();
    float y2 = rd_f32();
    float th = rd_f32();
    int32_t tick = rd_i32();
    int32_t v;
    t0();
    v = idm_ic_step(&ic, &idm_ic_cal_default, y1, y2, th, tick);
    t1(OP_IC);
    wr_i32(v);
    wr(&ic, sizeof(ic));
    return 0;
}

static int h_cusum_cal(void)
{
    ccal.gain = rd_f32();
    ccal.mid = rd_f32();
    ccal.h = rd_f32();
    ccal.smax = rd_f32();
    idm_cusum_reset(&cs, &ccal);
    wr(&cs, sizeof(cs));
    return 0;
}

static int h_cusum(void)
{
    float r = rd_f32();
    bool a;
    t0();
    a = idm_cusum_step(&cs, &ccal, r);
    t1(OP_CUSUM);
    wr_i32(a ? 1 : 0);
    wr(&cs, sizeof(cs));
    return 0;
}

static int h_dtc_report(void)
{
    int32_t idx = rd_i32();
    bool failed = rd_u8() != 0u;
    uint32_t tick = rd_u32();
    double ff[7];
    uint32_t ev;
    int k;
    for (k = 0; k < 7; k++) {
        ff[k] = rd_f64();
    }
    t0();
    ev = idm_dtc_report(&dm, &idm_dtc_cal_default, idx, failed, tick, ff[0], ff[1], ff[2], ff[3], ff[4], ff[5],
                        ff[6]);
    t1(OP_DTC_REPORT);
    wr(&ev, 4u);
    wr_dtc();
    return 0;
}

static int h_dtc_start(void)
{
    uint32_t ev[IDM_N_DTC];
    uint32_t id = rd_u32();
    t0();
    idm_dtc_cycle_start(&dm, &idm_dtc_cal_default, id, ev);
    t1(OP_DTC_START);
    wr(ev, sizeof(ev));
    wr_dtc();
    return 0;
}

static int h_dtc_end(void)
{
    uint32_t ev[IDM_N_DTC];
    bool warm = rd_u8() != 0u;
    t0();
    idm_dtc_cycle_end(&dm, &idm_dtc_cal_default, warm, ev);
    t1(OP_DTC_END);
    wr(ev, sizeof(ev));
    wr_dtc();
    return 0;
}

static int h_dtc_clear(void)
{
    idm_dtc_clear(&dm);
    wr_dtc();
    return 0;
}

static int h_dtc_mon(void)
{
    int32_t mid = rd_i32();
    int32_t tid = rd_i32();
    double v = rd_f64();
    double lo = rd_f64();
    double hi = rd_f64();
    int32_t s;
    t0();
    s = idm_dtc_set_monitor_result(&dm, &idm_dtc_cal_default, &idm_dtc_scale_default, mid, tid, v, lo, hi);
    t1(OP_DTC_MON);
    wr_i32(s);
    wr_dtc();
    return 0;
}

static int h_mfdi(void)
{
    float y1 = rd_f32();
    float y2 = rd_f32();
    float th = rd_f32();
    int32_t tick = rd_i32();
    int32_t v;
    t0();
    v = idm_mfdi_step(&mst, &mist, &idm_mfdi_cal_default, &idm_mfdi_cali_default, y1, y2, th, tick);
    t1(OP_MFDI);
    wr_i32(v);
    wr(&mst, sizeof(mst));
    wr(&mist, sizeof(mist));
    return 0;
}

static int h_mfdi_reset(void)
{
    idm_mfdi_reset(&mst, &mist);
    wr(&mst, sizeof(mst));
    wr(&mist, sizeof(mist));
    return 0;
}

static int h_lda(void)
{
    float y1 = rd_f32();
    float y2 = rd_f32();
    float th = rd_f32();
    int32_t tick = rd_i32();
    int32_t v;
    t0();
    v = idm_lda_step(&lsf, &lsi, &idm_lda_cal_default, &idm_lda_cali_default, &lic, &idm_ic_cal_default, y1, y2, th,
                     tick);
    t1(OP_LDA);
    wr_i32(v);
    wr(&lsf, sizeof(lsf));
    wr(&lsi, sizeof(lsi));
    wr(&lic, sizeof(lic));
    return 0;
}

/* functional (1 byte), the request length (2 bytes), the request */
static uint32_t rd_request(bool *functional)
{
    uint32_t n;
    *functional = rd_u8() != 0u;
    n = rd_u8();
    n |= rd_u8() << 8u;
    if (n <= sizeof(obd_req)) {
        rd(obd_req, n);
    }
    return n;
}

static int h_obd(void)
{
    /* functional, the live values (float then integer structs), the request; writes the answer's length, the
     * answer, the DTC memory and its image */
    idm_live_f_t lf;
    idm_live_i_t li;
    bool functional = rd_u8() != 0u;
    uint32_t n;
    uint32_t k;
    rd(&lf, sizeof(lf));
    rd(&li, sizeof(li));
    n = rd_u8();
    n |= rd_u8() << 8u;
    if (n > sizeof(obd_req)) {
        return 3;
    }
    rd(obd_req, n);
    t0();
    k = idm_uds_handle(obd_req, n, functional, &dm, &idm_dtc_cal_default, &lf, &li, &idm_obd_cal_default, obd_out,
                       sizeof(obd_out));
    t1(OP_OBD);
    wr(&k, 4u);
    wr(obd_out, k);
    wr_dtc();
    return 0;
}

static int h_calibrate(void)
{
    /* a loop of a known length: 2 instructions (subs, bne) per turn, to check the SysTick-to-instruction ratio of
     * the emulator; nothing written (results stay identical to the host's) */
    uint32_t turns = rd_u32();
    t0();
#ifdef IDM_TARGET
    __asm volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(turns) : : "cc");
#endif
    t1(OP_CALIBRATE);
    (void)turns;
    return 0;
}

/* ---- the whole monitor ---- */
static void wr_mon_out(const idm_mon_t *m)
{
    const idm_mon_out_t *o = &m->out;
    int32_t tick;
    float y[3];
    idm_mon_sample(m, &tick, &y[0], &y[1], &y[2]);
    wr_i32(o->kind);
    wr_i32(o->verdict);
    wr_i32(tick);
    wr(y, sizeof(y));
    wr_i32(o->model_bits);
    wr_i32(o->lda_bits);
    wr_i32(o->dec_bits);
    wr_i32(o->valve);
    wr_i32(o->pressure);
    wr_i32(o->valve_low);
    wr_i32(o->valve_suspended);
    wr_i32(o->events);
}

/* the monitor's state blocks in a fixed order (scratch members left out); each block is written as its bytes
 * (blocks without padding) */
static const struct {
    size_t off;
    size_t len;
} mon_blocks[] = {
    {offsetof(idm_mon_t, mi), sizeof(mon.mi)},
    {offsetof(idm_mon_t, sup), sizeof(mon.sup)},
    {offsetof(idm_mon_t, ic), sizeof(mon.ic)},
    {offsetof(idm_mon_t, m_st), sizeof(mon.m_st)},
    {offsetof(idm_mon_t, m_ist), sizeof(mon.m_ist)},
    {offsetof(idm_mon_t, l_sf), sizeof(mon.l_sf)},
    {offsetof(idm_mon_t, l_si), sizeof(mon.l_si)},
    {offsetof(idm_mon_t, dtc), sizeof(mon.dtc)},
    {offsetof(idm_mon_t, learned), sizeof(mon.learned)},
    {offsetof(idm_mon_t, lda_learned), sizeof(mon.lda_learned)},
};
#define N_MON_BLOCKS (sizeof(mon_blocks) / sizeof(mon_blocks[0]))

static idm_live_f_t mon_lf; /* the live values as of the last call (the monitor computes them on request) */
static idm_live_i_t mon_li;

static uint32_t mon_state_crc(void)
{
    const uint8_t *base = (const uint8_t *)&mon;
    uint32_t crc = 0u;
    size_t k;
    for (k = 0u; k < N_MON_BLOCKS; k++) {
        crc = idm_crc32(base + mon_blocks[k].off, (uint32_t)mon_blocks[k].len, crc);
    }
    idm_mon_live(&mon, &mcal, &mon_lf, &mon_li);
    crc = idm_crc32((const uint8_t *)&mon_lf, (uint32_t)sizeof(mon_lf), crc);
    return idm_crc32((const uint8_t *)&mon_li, (uint32_t)sizeof(mon_li), crc);
}

/* after every monitor call: its events, its output and the CRC-32 of the whole state */
static void wr_mon_result(uint32_t ev)
{
    uint32_t crc = mon_state_crc();
    wr(&ev, 4u);
    wr_mon_out(&mon);
    wr(&crc, 4u);
}

/* the monitor's own calibration values as a record gives them, member by member */
static void rd_mon_own(void)
{
    int k;
    mcal.sensor_id = rd_i32();
    mcal.status_id = rd_i32();
    mcal.src_valve = rd_i32();
    mcal.src_pressure = rd_i32();
    mcal.keep_learned = rd_i32();
    mcal.report_ms = rd_i32();
    mcal.stale_ms = rd_i32();
    mcal.estimator = rd_i32(); /* no estimator here: the monitor runs without it (idm_mon_init says so if on) */
    for (k = 0; k < IDM_N_MON; k++) {
        mcal.mid_tid[k][0] = rd_i32();
        mcal.mid_tid[k][1] = rd_i32();
    }
    mcal.warmup_rise_raw = rd_i32();
    mcal.warmup_min_raw = rd_i32();
    for (k = 0; k < IDM_N_MON; k++) {
        mcal.lim[k][0] = rd_i32();
        mcal.lim[k][1] = rd_i32();
    }
    for (k = 0; k < IDM_N_MON; k++) {
        mcal.row[k] = rd_i32();
    }
    mcal.g_valve = rd_f32();
    mcal.g_pressure = rd_f32();
    mcal.g_pressure_low = rd_f32();
    mcal.g_valve_low = rd_f32();
    mcal.q_lda_valve = rd_f32();
    mcal.q_lda_pressure = rd_f32();
    mcal.ge_valve = rd_f32();
    mcal.ge_pressure = rd_f32();
    mcal.ge_pressure_low = rd_f32();
    mcal.ge_valve_low = rd_f32();
    mcal.q_valve_est = rd_f32();
    mcal.q_valve_low_est = rd_f32();
    mcal.q_pressure_est = rd_f32();
}

/* the monitor's calibration points at the block calibrations a calibration record gave (h_mon_cal) */
static void mcal_use_records(void)
{
    mcal.sup = &vsup;
    mcal.ic = &vic;
    mcal.mfdi = &vmfdi;
    mcal.lda = &vlda;
    mcal.mfdi_i = &vmfdi_i;
    mcal.lda_i = &vlda_i;
}

static int h_mon_init(void)
{
    /* the generated calibration (its block calibrations, or a calibration record's), then the monitor's own values
     * as the record gives them */
    mcal = idm_mon_cal_default;
    if (have_vcal) {
        mcal_use_records();
    }
    rd_mon_own();
    idm_mon_init(&mon, &mcal);
    wr_mon_result(0u);
    return 0;
}

/* a block calibration of a record: its length in bytes, then its words, the Python core's array: the C struct is
 * a prefix of it (the data-driven detector's reciprocals, computed at init in C, end the Python array) or the array
 * a prefix of the struct (the OBD calibration's padding: zeros) */
static int rd_block(void *p, size_t n)
{
    uint32_t len = rd_u32();
    uint32_t k;
    memset(p, 0, n);
    if (len > 65536u) {
        return 5;
    }
    rd(p, (len < (uint32_t)n) ? len : (uint32_t)n);
    for (k = (uint32_t)n; k < len; k++) {
        (void)rd_u8();
    }
    return 0;
}

static int h_mon_cal(void)
{
    /* the monitor's calibration as a record gives it, for the next calls (a scenario's, or a change within one):
     * its own values, then the supervision, input check, model-based, data-driven, model-based integer and
     * data-driven integer block calibrations (the frames and DTC calibrations stay the generated ones) */
    int rc;
    mcal = idm_mon_cal_default;
    rd_mon_own();
    rc = rd_block(&vsup, sizeof(vsup));
    rc = (rc != 0) ? rc : rd_block(&vic, sizeof(vic));
    rc = (rc != 0) ? rc : rd_block(&vmfdi, sizeof(vmfdi));
    rc = (rc != 0) ? rc : rd_block(&vlda, sizeof(vlda));
    rc = (rc != 0) ? rc : rd_block(&vmfdi_i, sizeof(vmfdi_i));
    rc = (rc != 0) ? rc : rd_block(&vlda_i, sizeof(vlda_i));
    mcal_use_records();
    have_vcal = true;
    return rc;
}

static int h_mon_image(void)
{
    /* an NVM image loaded into the monitor's DTC memory (after init, as a host restores it at power-on) */
    static uint8_t img[IDM_DTC_IMAGE_SIZE];
    uint32_t n = rd_u32();
    if (n > sizeof(img)) {
        return 5;
    }
    rd(img, n);
    (void)idm_dtc_from_image(&mon.dtc, img, n, mcal.dtc);
    return 0;
}

static int h_mon_learned(void)
{
    /* the model-based detector's learned values (after init, as a host restores them at power-on) */
    return rd_block(&mon.learned, sizeof(mon.learned));
}

static int h_mon_obd_cal(void)
{
    /* the OBD handler's calibration for the next requests */
    int rc = rd_block(&vobd, sizeof(vobd));
    ocal = &vobd;
    return rc;
}

static int h_mon_step(void)
{
    uint8_t data[8] = {0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u};
    uint32_t id = rd_u32();
    uint32_t dlc = rd_u8();
    uint32_t now;
    uint32_t ev;
    rd(data, 8u);
    now = rd_u32();
    t0();
    ev = idm_mon_step(&mon, &mcal, id, dlc, data, now);
    t1(OP_MON_STEP);
#ifdef IDM_TARGET
    step_hist[(t_last < N_HIST) ? t_last : (N_HIST - 1u)] += 1u;
    count(OP_N + mon.out.kind, t_last);
    if ((mon.out.kind == IDM_MON_K_SENSOR) && (mon.mi.last_report_ms == now) && (mon.mi.have_report != 0)) {
        count(OP_N + 4, t_last);
    }
#endif
    wr_mon_result(ev);
    return 0;
}

static int h_mon_tick(void)
{
    uint32_t now = rd_u32();
    uint32_t ev;
    t0();
    ev = idm_mon_tick(&mon, &mcal, now);
    t1(OP_MON_TICK);
    wr_mon_result(ev);
    return 0;
}

static int h_mon_obd(void)
{
    /* a request through the handler on the monitor's DTC memory and live values, then the poll for a clear;
     * writes the answer's length, the answer, then the monitor's result of the poll */
    bool functional;
    uint32_t n = rd_request(&functional);
    uint32_t k;
    uint32_t ev;
    if (n > sizeof(obd_req)) {
        return 3;
    }
    t0();
    idm_mon_live(&mon, &mcal, &mon_lf, &mon_li);
    k = idm_uds_handle(obd_req, n, functional, &mon.dtc, &idm_dtc_cal_default, &mon_lf, &mon_li, ocal,
                       obd_out, sizeof(obd_out));
    t1(OP_MON_OBD);
    ev = idm_mon_poll_clear(&mon, &mcal);
    wr(&k, 4u);
    wr(obd_out, k);
    wr_mon_result(ev);
    return 0;
}

static int h_mon_state(void)
{
    /* the whole state block by block and the NVM image (a check point: the CRC above says where, this what) */
    const uint8_t *base = (const uint8_t *)&mon;
    size_t k;
    for (k = 0u; k < N_MON_BLOCKS; k++) {
        wr(base + mon_blocks[k].off, mon_blocks[k].len);
    }
    idm_mon_live(&mon, &mcal, &mon_lf, &mon_li);
    wr(&mon_lf, sizeof(mon_lf));
    wr(&mon_li, sizeof(mon_li));
    wr_dtc_of(&mon.dtc);
    return 0;
}

typedef int (*handler_t)(void);
static const handler_t handlers[OP_N] = {
    [OP_UNPACK] = h_unpack, [OP_SUP_FRAME] = h_sup_frame, [OP_SUP_TIME] = h_sup_time, [OP_SUP_IGN] = h_sup_ign,
    [OP_IC] = h_ic, [OP_CUSUM_CAL] = h_cusum_cal, [OP_CUSUM] = h_cusum, [OP_DTC_REPORT] = h_dtc_report,
    [OP_DTC_START] = h_dtc_start, [OP_DTC_END] = h_dtc_end, [OP_DTC_CLEAR] = h_dtc_clear, [OP_DTC_MON] = h_dtc_mon,
    [OP_CALIBRATE] = h_calibrate, [OP_MFDI] = h_mfdi, [OP_MFDI_RESET] = h_mfdi_reset, [OP_LDA] = h_lda,
    [OP_OBD] = h_obd, [OP_MON_INIT] = h_mon_init, [OP_MON_STEP] = h_mon_step, [OP_MON_TICK] = h_mon_tick,
    [OP_MON_OBD] = h_mon_obd, [OP_MON_STATE] = h_mon_state, [OP_MON_CAL] = h_mon_cal, [OP_MON_IMAGE] = h_mon_image,
    [OP_MON_LEARNED] = h_mon_learned, [OP_MON_OBD_CAL] = h_mon_obd_cal,
};

static int run(void)
{
    idm_sup_reset(&sup);
    idm_ic_reset(&ic);
    idm_dtc_init(&dm);
    idm_mfdi_reset(&mst, &mist);
    idm_lda_init(&lsf, &lsi, &idm_lda_cal_default, &idm_lda_cali_default);
    idm_ic_reset(&lic);
    ccal.gain = 0.0f;
    ccal.mid = 0.0f;
    ccal.h = 1.0f;
    ccal.smax = 2.0f;
    idm_cusum_reset(&cs, &ccal);
    for (;;) {
        int c = fgetc(fin);
        int rc;
        if ((c == EOF) || (c == OP_END)) {
            break;
        }
        if ((c >= OP_N) || (handlers[c] == NULL)) {
            return 3; /* unknown record */
        }
        rc = handlers[c]();
        if (rc != 0) {
            return rc;
        }
#ifdef IDM_TARGET
        n_records++;
#endif
    }
    return 0;
}

int main(void)
{
    int rc;
#ifdef IDM_TARGET
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enable, processor clock, no interrupt */
#endif
    fin = fopen("vectors.bin", "rb");
    fout = fopen("results.bin", "wb");
    if ((fin == NULL) || (fout == NULL)) {
        return 2;
    }
    rc = run();
    (void)fclose(fin);
    (void)fclose(fout);
#ifdef IDM_TARGET
    {
        int k;
        for (k = 1; k < N_SLOT; k++) {
            if (op_count[k] != 0u) {
                printf("op %d calls %lu systick_sum %lu systick_max %lu at %lu\n", k, (unsigned long)op_count[k],
                       (unsigned long)op_ticks[k], (unsigned long)op_max[k], (unsigned long)op_argmax[k]);
            }
        }
        for (k = 0; k < (int)N_HIST; k++) {
            if (step_hist[k] != 0u) {
                printf("hist %d %lu\n", k, (unsigned long)step_hist[k]);
            }
        }
    }
#endif
    return rc;
}
