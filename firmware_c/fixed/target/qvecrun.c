/* Vector runner of the fixed-point cores: reads vectors.bin, calls the C fixed-point detectors, writes after each
 * step its result and the detector's whole state to results.bin. Built for the host and for the Cortex-M3 (QEMU
 * mps2-an385, no FPU, files through semihosting): both results files must be identical byte for byte, and equal to
 * what the Python fixed-point models give (tests/cport/test_fixed_target.py). Integer only, as the cores.
 *
 * Records (little-endian int32 words after a one-byte op): 1 model calibration (IDQ_MC_N words), 2 LDA
 * calibration (IDQ_LC_N words), 3 model reset, 4 model step (y1, y2, th, tick: writes the decision, qs, ist),
 * 5 LDA init (and its input check's reset), 6 LDA step (y1, y2, th, tick: writes the status, qf, si, ist),
 * 7 SysTick calibration (a loop of 2 n instructions; writes nothing), 0 end. On the target (IDM_TARGET) the
 * SysTick counter is read around every step and the count per op printed (one count = 40 guest instructions
 * under -icount shift=0). */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "lda_q.h"
#include "model_fdi_q.h"

enum { OP_END = 0, OP_MCAL = 1, OP_LCAL = 2, OP_MRESET = 3, OP_MSTEP = 4, OP_LINIT = 5, OP_LSTEP = 6,
       OP_CALIBRATE = 7, OP_N = 8 };

static int32_t mqc[IDQ_MC_N];
static int32_t lqc[IDQ_LC_N];
static int32_t qs[IDQ_MS_N];
static int32_t mist[IDQ_MI_N];
static int32_t qf[IDQ_LS_N];
static int32_t lsi[IDQ_LI_N];
static int32_t lic[IDQ_IC_N];
static FILE *fin;
static FILE *fout;

static int32_t rd_i32(void)
{
    uint8_t b[4] = {0u, 0u, 0u, 0u};
    uint32_t u;
    int32_t r;
    if (fread(b, 1u, 4u, fin) != 4u) {
        return 0;
    }
    u = (uint32_t)b[0] | ((uint32_t)b[1] << 8u) | ((uint32_t)b[2] << 16u) | ((uint32_t)b[3] << 24u);
    memcpy(&r, &u, 4u);
    return r;
}

static void rd_words(int32_t *w, int32_t n)
{
    int32_t i;
    for (i = 0; i < n; i++) {
        w[i] = rd_i32();
    }
}

static void wr(const void *p, size_t n)
{
    (void)fwrite(p, 1u, n, fout); /* host and target are little-endian with 4-byte int32 */
}

#ifdef IDM_TARGET
int iprintf(const char *fmt, ...); /* newlib's integer-only printf (no floating-point formatting linked) */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static uint32_t op_ticks[OP_N];
static uint32_t op_max[OP_N];
static uint32_t op_count[OP_N];
static uint32_t t_start;
static void t0(void) { t_start = SYST_CVR; }
static void t1(int op)
{
    uint32_t d = (t_start - SYST_CVR) & 0xFFFFFFu;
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
    int32_t y1;
    int32_t y2;
    int32_t th;
    int32_t tick;
    int32_t r;
    for (;;) {
        op = fgetc(fin);
        switch (op) {
        case EOF:
        case OP_END:
            return 0;
        case OP_MCAL:
            rd_words(mqc, IDQ_MC_N);
            break;
        case OP_LCAL:
            rd_words(lqc, IDQ_LC_N);
            break;
        case OP_MRESET:
            idq_mfdi_reset(qs, mist);
            break;
        case OP_MSTEP:
            y1 = rd_i32();
            y2 = rd_i32();
            th = rd_i32();
            tick = rd_i32();
            t0();
            r = idq_mfdi_step(qs, mist, mqc, y1, y2, th, tick);
            t1(op);
            wr(&r, 4u);
            wr(qs, sizeof(qs));
            wr(mist, sizeof(mist));
            break;
        case OP_LINIT:
            idq_lda_init(qf, lsi, lqc);
            idq_ic_reset(lic);
            break;
        case OP_LSTEP:
            y1 = rd_i32();
            y2 = rd_i32();
            th = rd_i32();
            tick = rd_i32();
            t0();
            r = idq_lda_step(qf, lsi, lqc, lic, y1, y2, th, tick);
            t1(op);
            wr(&r, 4u);
            wr(qf, sizeof(qf));
            wr(lsi, sizeof(lsi));
            wr(lic, sizeof(lic));
            break;
        case OP_CALIBRATE: {
            uint32_t turns = (uint32_t)rd_i32();
            t0();
#ifdef IDM_TARGET
            __asm volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(turns) : : "cc");
#endif
            t1(op);
            (void)turns;
            break;
        }
        default:
            return 3;
        }
    }
}

int main(void)
{
    int rc;
#ifdef IDM_TARGET
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u;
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
        for (k = 1; k < OP_N; k++) {
            if (op_count[k] != 0u) {
                iprintf("op %d calls %lu systick_sum %lu systick_max %lu\n", k, (unsigned long)op_count[k],
                        (unsigned long)op_ticks[k], (unsigned long)op_max[k]);
            }
        }
    }
#endif
    return rc;
}
