/* Block-level vector runner: reads vectors.bin (records of one call each), calls the C blocks, writes after each
 * call its result and the block's whole state to results.bin. Built for the host (gcc) and for the Cortex-M4F
 * (QEMU mps2-an386, files through semihosting): the two results files must be identical byte for byte, and equal
 * to what the Python core gives for the same records (tests/cport/test_target.py).
 *
 * Record format (little-endian): op (1 byte), then its arguments; see the OP_* cases below. On the target build
 * (IDM_TARGET) the SysTick counter is read around every call and the mean count per op printed: with QEMU's
 * -icount shift=0 one SysTick count is 40 guest instructions. */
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
#include "supervision.h"
#include "uds_service.h"

enum {
    OP_END = 0, OP_UNPACK = 1, OP_SUP_FRAME = 2, OP_SUP_TIME = 3, OP_SUP_IGN = 4, OP_IC = 5, OP_CUSUM_CAL = 6,
    OP_CUSUM = 7, OP_DTC_REPORT = 8, OP_DTC_START = 9, OP_DTC_END = 10, OP_DTC_CLEAR = 11, OP_DTC_MON = 12,
    OP_CALIBRATE = 13, OP_MFDI = 14, OP_MFDI_RESET = 15, OP_LDA = 16, OP_N = 17
};
enum { OP_OBD = 20, OP_NT = 21 }; /* the OBD handler: one request, the live values it reads */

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
static FILE *fin;
static FILE *fout;
static uint8_t obd_req[IDM_OBD_MAX_ANSWER];
static uint8_t obd_out[IDM_OBD_MAX_ANSWER];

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

static void wr(const void *p, size_t n)
{
    /* the host and the target are both little-endian with 4-byte int32/float, 8-byte double */
    (void)fwrite(p, 1u, n, fout);
}

static void wr_i32(int32_t v)
{
    wr(&v, 4u);
}

static void wr_dtc(void)
{
    uint8_t img[IDM_DTC_IMAGE_SIZE];
    idm_dtc_to_image(&dm, &idm_dtc_cal_default, img);
    wr(&dm, sizeof(dm));
    wr(img, sizeof(img));
}

#ifdef IDM_TARGET
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static uint32_t op_ticks[OP_NT];
static uint32_t op_max[OP_NT];
static uint32_t op_count[OP_NT];
static uint32_t t_start;
static void t0(void) { t_start = SYST_CVR; }
static void t1(int op)
{
    uint32_t d = (t_start - SYST_CVR) & 0xFFFFFFu; /* down counter, 24 bits */
    op_ticks[op] += d;
    op_count[op] += 1u;
    if (d > op_max[op]) {
        op_max[op] = d;
    }
}
#else
static void t0(void) {}
static void t1(int op) { (void)op; }
#endif

static int run(void)
{
    int op;
    idm_sup_reset(&sup);
    idm_ic_reset(&ic);
    idm_dtc_init(&dm);
    idm_mfdi_reset(&mst, &mist);
    idm_lda_init(&lsf, &lsi, &idm_lda_cal_default);
    idm_ic_reset(&lic);
    ccal.gain = 0.0f;
    ccal.mid = 0.0f;
    ccal.h = 1.0f;
    ccal.smax = 2.0f;
    idm_cusum_reset(&cs, &ccal);
    for (;;) {
        int c = fgetc(fin);
        if (c == EOF || c == OP_END) {
            break;
        }
        op = c;
        switch (op) {
        case OP_UNPACK: {
            uint8_t data[8] = {0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u};
            uint32_t len = (uint32_t)fgetc(fin);
            idm_sensors_t s;
            (void)fread(data, 1u, 8u, fin);
            t0();
            idm_unpack_sensors(&idm_frames_cal_default, data, len, &s);
            t1(op);
            wr_i32(s.status);
            wr_i32(s.counter);
            wr_i32(s.range_flags);
            wr(&s.map_kpa, 8u);
            wr(&s.speed_rpm, 8u);
            wr(&s.iac_pct, 8u);
            break;
        }
        case OP_SUP_FRAME: {
            uint32_t now = rd_u32();
            int32_t e2e = rd_i32();
            int32_t counter = rd_i32();
            int32_t flags = rd_i32();
            int32_t v;
            t0();
            v = idm_sup_step_frame(&sup, &idm_sup_cal_default, now, e2e, counter, flags);
            t1(op);
            wr_i32(v);
            wr(&sup, sizeof(sup));
            break;
        }
        case OP_SUP_TIME: {
            uint32_t now = rd_u32();
            int32_t v;
            t0();
            v = idm_sup_step_time(&sup, &idm_sup_cal_default, now);
            t1(op);
            wr_i32(v);
            wr(&sup, sizeof(sup));
            break;
        }
        case OP_SUP_IGN:
            idm_sup_set_ignition(&sup, fgetc(fin) != 0);
            wr(&sup, sizeof(sup));
            break;
        case OP_IC: {
            float y1 = rd_f32();
            float y2 = rd_f32();
            float th = rd_f32();
            int32_t tick = rd_i32();
            int32_t v;
            t0();
            v = idm_ic_step(&ic, &idm_ic_cal_default, y1, y2, th, tick);
            t1(op);
            wr_i32(v);
            wr(&ic, sizeof(ic));
            break;
        }
        case OP_CUSUM_CAL:
            ccal.gain = rd_f32();
            ccal.mid = rd_f32();
            ccal.h = rd_f32();
            ccal.smax = rd_f32();
            idm_cusum_reset(&cs, &ccal);
            wr(&cs, sizeof(cs));
            break;
        case OP_CUSUM: {
            float r = rd_f32();
            bool a;
            t0();
            a = idm_cusum_step(&cs, &ccal, r);
            t1(op);
            wr_i32(a ? 1 : 0);
            wr(&cs, sizeof(cs));
            break;
        }
        case OP_DTC_REPORT: {
            int32_t idx = rd_i32();
            bool failed = fgetc(fin) != 0;
            uint32_t tick = rd_u32();
            double ff[5];
            uint32_t ev;
            int k;
            for (k = 0; k < 5; k++) {
                ff[k] = rd_f64();
            }
            t0();
            ev = idm_dtc_report(&dm, &idm_dtc_cal_default, idx, failed, tick, ff[0], ff[1], ff[2], ff[3], ff[4]);
            t1(op);
            wr(&ev, 4u);
            wr_dtc();
            break;
        }
        case OP_DTC_START:
        case OP_DTC_END: {
            uint32_t ev[IDM_N_DTC];
            if (op == OP_DTC_START) {
                uint32_t id = rd_u32();
                t0();
                idm_dtc_cycle_start(&dm, &idm_dtc_cal_default, id, ev);
            } else {
                bool warm = fgetc(fin) != 0;
                t0();
                idm_dtc_cycle_end(&dm, &idm_dtc_cal_default, warm, ev);
            }
            t1(op);
            wr(ev, sizeof(ev));
            wr_dtc();
            break;
        }
        case OP_DTC_CLEAR:
            idm_dtc_clear(&dm);
            wr_dtc();
            break;
        case OP_DTC_MON: {
            int32_t mid = rd_i32();
            int32_t tid = rd_i32();
            double v = rd_f64();
            double lo = rd_f64();
            double hi = rd_f64();
            int32_t s;
            t0();
            s = idm_dtc_set_monitor_result(&dm, &idm_dtc_cal_default, mid, tid, v, lo, hi);
            t1(op);
            wr_i32(s);
            wr_dtc();
            break;
        }
        case OP_MFDI: {
            float y1 = rd_f32();
            float y2 = rd_f32();
            float th = rd_f32();
            int32_t tick = rd_i32();
            int32_t v;
            t0();
            v = idm_mfdi_step(&mst, &mist, &idm_mfdi_cal_default, y1, y2, th, tick);
            t1(op);
            wr_i32(v);
            wr(&mst, sizeof(mst));
            wr(&mist, sizeof(mist));
            break;
        }
        case OP_LDA: {
            float y1 = rd_f32();
            float y2 = rd_f32();
            float th = rd_f32();
            int32_t tick = rd_i32();
            int32_t v;
            t0();
            v = idm_lda_step(&lsf, &lsi, &idm_lda_cal_default, &lic, &idm_ic_cal_default, y1, y2, th, tick);
            t1(op);
            wr_i32(v);
            wr(&lsf, sizeof(lsf));
            wr(&lsi, sizeof(lsi));
            wr(&lic, sizeof(lic));
            break;
        }
        case OP_MFDI_RESET:
            idm_mfdi_reset(&mst, &mist);
            wr(&mst, sizeof(mst));
            wr(&mist, sizeof(mist));
            break;
        case OP_OBD: {
            /* functional (1 byte), the live values (float then integer structs), the request length (2 bytes),
             * the request; writes the answer's length, the answer, the DTC memory and its image */
            idm_live_f_t lf;
            idm_live_i_t li;
            bool functional = fgetc(fin) != 0;
            uint32_t n;
            uint32_t k;
            (void)fread(&lf, 1u, sizeof(lf), fin);
            (void)fread(&li, 1u, sizeof(li), fin);
            n = (uint32_t)fgetc(fin);
            n |= (uint32_t)fgetc(fin) << 8u;
            if (n > sizeof(obd_req)) {
                return 3;
            }
            (void)fread(obd_req, 1u, n, fin);
            t0();
            k = idm_uds_handle(obd_req, n, functional, &dm, &idm_dtc_cal_default, &lf, &li, &idm_obd_cal_default,
                               obd_out, sizeof(obd_out));
            t1(op);
            wr(&k, 4u);
            wr(obd_out, k);
            wr_dtc();
            break;
        }
        case OP_CALIBRATE: {
            /* a loop of a known length: 2 instructions (subs, bne) per turn, to check the SysTick-to-instruction
             * ratio of the emulator; nothing written (results stay identical to the host's) */
            uint32_t turns = rd_u32();
            t0();
#ifdef IDM_TARGET
            __asm volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(turns) : : "cc");
#endif
            t1(op);
            (void)turns;
            break;
        }
        default:
            return 3; /* unknown record */
        }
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
    if (fin == NULL || fout == NULL) {
        return 2;
    }
    rc = run();
    (void)fclose(fin);
    (void)fclose(fout);
#ifdef IDM_TARGET
    {
        int k;
        for (k = 1; k < OP_NT; k++) {
            if (op_count[k] != 0u) {
                printf("op %d calls %lu systick_sum %lu systick_max %lu\n", k, (unsigned long)op_count[k],
                       (unsigned long)op_ticks[k], (unsigned long)op_max[k]);
            }
        }
    }
#endif
    return rc;
}
