/* Vector runner of the fixed-point cores: reads vectors.bin, calls the C fixed-point detectors, writes after each
 * step its result and the detector's whole state to results.bin. Built for the host and for the Cortex-M3 (QEMU
 * mps2-an385, no FPU, files through semihosting): both results files must be identical byte for byte, and equal to
 * what the Python fixed-point models give (tests/cport/test_fixed_target.py). Integer only, as the cores.
 *
 * Records (little-endian int32 words after a one-byte op): 1 model calibration (IDQ_MC_N words), 2 LDA
 * calibration (IDQ_LC_N words), 3 model reset, 4 model step (y1, y2, th, tick: writes the decision, qs, ist),
 * 5 LDA init (and its input check's reset), 6 LDA step (y1, y2, th, tick: writes the status, qf, si, ist),
 * 7 SysTick calibration (a loop of 2 n instructions; writes nothing), 0 end. The whole fixed-point monitor:
 * 8 its calibration (the monitor's own words, then the two detectors'; the codec's, supervision's and the DTC
 * memory's are the generated defaults), 9 init, 10 an NVM image restored (length, bytes), 11 learned values
 * restored (IDQ_M_NL words), 12 a received frame (ID, length, 8 bytes, ms clock), 13 a tick (ms clock), 14 the
 * memory cleared by the host's OBD handler (length, its image's bytes), 15 the poll for a clear: each of 12, 13,
 * 15 writes the events, the output struct and the CRC-32 of the whole state (the monitor's words, every block's
 * words, the learned values, then the DTC memory's NVM image). On the target (IDM_TARGET) the SysTick counter is
 * read around every step and the count per op printed (one count = 40 guest instructions under -icount
 * shift=0); the monitor's frames are counted as op 12 (sensor frames) and op 16 (any other frame), and a
 * histogram of the frames' counts is printed. In the build with the fault estimator (IDQ_WITH_ESTIMATOR 1, build/m3e/):
 * 17 its calibration (IDQ_EC_N words), 18 its reset, 19 its step (y1, y2, th, tick: writes the decision, qs, ist),
 * 20 a new cycle from its learned values (learned, marked valid, restored: as its golden vectors' second cycle),
 * 21 the monitor's estimator calibration (IDQ_EC_N words, then the idq_mon_ecal_t words); the monitor gets an
 * estimator state attached at 9, and the CRC after a monitor call covers its words too; the histogram counts the
 * estimator's steps too (a vector file holds either the monitor's calls or the estimator's). */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "lda_q.h"
#include "model_fdi_q.h"
#include "monitor_q.h"
#include "qcal_default.h"

enum { OP_END = 0, OP_MCAL = 1, OP_LCAL = 2, OP_MRESET = 3, OP_MSTEP = 4, OP_LINIT = 5, OP_LSTEP = 6,
       OP_CALIBRATE = 7, OP_QCAL = 8, OP_QINIT = 9, OP_QIMAGE = 10, OP_QLEARNED = 11, OP_QSTEP = 12, OP_QTICK = 13,
#if IDQ_WITH_ESTIMATOR
       OP_QCLEARED = 14, OP_QPOLL = 15, OP_QSTEP_OTHER = 16, OP_ECAL = 17, OP_ERESET = 18, OP_ESTEP = 19,
       OP_ERESTORE = 20, OP_QECAL = 21, OP_N = 22 };
#else
       OP_QCLEARED = 14, OP_QPOLL = 15, OP_QSTEP_OTHER = 16, OP_N = 17 };
#endif

static idq_mon_t mon; /* the fixed-point monitor's state (its size: the target's state RAM) */
static idq_mon_ical_t qical;
static int32_t qmqc[IDQ_MC_N];
static int32_t qlqc[IDQ_LC_N];
static idq_mon_cal_t qcal;
static uint8_t qimg[IDM_DTC_IMAGE_SIZE];

static int32_t mqc[IDQ_MC_N];
static int32_t lqc[IDQ_LC_N];
static int32_t qs[IDQ_MS_N];
static int32_t mist[IDQ_MI_N];
static int32_t qf[IDQ_LS_N];
static int32_t lsi[IDQ_LI_N];
static int32_t lic[IDQ_IC_N];
#if IDQ_WITH_ESTIMATOR
static int32_t eqc[IDQ_EC_N];
static int32_t eqs[IDQ_ES_N];
static int32_t eist[IDQ_EI_N];
static int32_t qeqc[IDQ_EC_N];
static idq_mon_ecal_t qecal;
static idq_mon_est_t mest; /* the monitor's estimator state */
#endif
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

/* after a monitor call: its events, its output and the CRC-32 of its state and of the memory's image */
static void wr_mon(uint32_t ev)
{
    uint32_t crc = 0u;
    crc = idm_crc32((const uint8_t *)&mon.mi, (uint32_t)sizeof(mon.mi), crc);
    crc = idm_crc32((const uint8_t *)&mon.sup, (uint32_t)sizeof(mon.sup), crc);
    crc = idm_crc32((const uint8_t *)mon.ic, (uint32_t)sizeof(mon.ic), crc);
    crc = idm_crc32((const uint8_t *)mon.m_q, (uint32_t)sizeof(mon.m_q), crc);
    crc = idm_crc32((const uint8_t *)mon.m_ist, (uint32_t)sizeof(mon.m_ist), crc);
    crc = idm_crc32((const uint8_t *)mon.l_q, (uint32_t)sizeof(mon.l_q), crc);
    crc = idm_crc32((const uint8_t *)mon.l_si, (uint32_t)sizeof(mon.l_si), crc);
    crc = idm_crc32((const uint8_t *)mon.learned, (uint32_t)sizeof(mon.learned), crc);
    crc = idm_crc32((const uint8_t *)mon.lda_learned, (uint32_t)sizeof(mon.lda_learned), crc);
#if IDQ_WITH_ESTIMATOR
    crc = idm_crc32((const uint8_t *)mest.q, (uint32_t)sizeof(mest.q), crc);
    crc = idm_crc32((const uint8_t *)mest.ist, (uint32_t)sizeof(mest.ist), crc);
    crc = idm_crc32((const uint8_t *)mest.learned, (uint32_t)sizeof(mest.learned), crc);
#endif
    idm_dtc_to_image(&mon.dtc, qcal.dtc, qimg);
    crc = idm_crc32(qimg, (uint32_t)sizeof(qimg), crc);
    {   /* the output record: tick, the accepted sample's raw values (the monitor's, 0 when none), the bytes */
        const int32_t acc = (mon.out.tick >= 0) ? 1 : 0;
        int32_t head[4];
        head[0] = mon.out.tick;
        head[1] = acc * mon.mi.map_raw;
        head[2] = acc * mon.mi.rpm_raw;
        head[3] = acc * mon.mi.iac_raw;
        wr(&ev, 4u);
        wr(head, sizeof(head));
        wr(&mon.out.kind, sizeof(mon.out) - 4u);
    }
    wr(&crc, 4u);
}

static uint32_t rd_bytes(uint8_t *b, uint32_t cap)
{
    uint32_t n = (uint32_t)rd_i32();
    uint32_t k = (n < cap) ? n : cap;
    if (fread(b, 1u, k, fin) != k) {
        return 0u;
    }
    return k;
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
#define N_HIST 256
static uint32_t step_hist[N_HIST]; /* the monitor frames' counts, one bin per SysTick count (the last: beyond) */
static void t0(void) { t_start = SYST_CVR; }
static void t1(int op)
{
    uint32_t d = (t_start - SYST_CVR) & 0xFFFFFFu;
#if IDQ_WITH_ESTIMATOR
    if ((op == OP_QSTEP) || (op == OP_QSTEP_OTHER) || (op == OP_ESTEP)) { /* a vector file has either kind */
#else
    if ((op == OP_QSTEP) || (op == OP_QSTEP_OTHER)) {
#endif
        step_hist[(d < (uint32_t)N_HIST) ? d : (uint32_t)(N_HIST - 1)] += 1u;
    }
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
        case OP_QCAL:
            rd_words((int32_t *)&qical, (int32_t)(sizeof(qical) / 4u));
            rd_words(qmqc, IDQ_MC_N);
            rd_words(qlqc, IDQ_LC_N);
            qcal.frames = &idq_frames_cal_default;
            qcal.sup = &idq_sup_cal_default;
            qcal.dtc = &idq_dtc_cal_default;
            qcal.mqc = qmqc;
            qcal.lqc = qlqc;
            qcal.mon = &qical;
#if IDQ_WITH_ESTIMATOR
            qcal.eqc = qeqc;
            qcal.emon = &qecal;
#endif
            break;
        case OP_QINIT:
            idq_mon_init(&mon, &qcal);
#if IDQ_WITH_ESTIMATOR
            idq_mon_attach_estimator(&mon, &mest);
#endif
            break;
#if IDQ_WITH_ESTIMATOR
        case OP_QECAL:
            rd_words(qeqc, IDQ_EC_N);
            rd_words((int32_t *)&qecal, (int32_t)(sizeof(qecal) / 4u));
            break;
        case OP_ECAL:
            rd_words(eqc, IDQ_EC_N);
            break;
        case OP_ERESET:
            idq_est_reset(eqs, eist);
            break;
        case OP_ESTEP:
            y1 = rd_i32();
            y2 = rd_i32();
            th = rd_i32();
            tick = rd_i32();
            t0();
            r = idq_est_step(eqs, eist, eqc, y1, y2, th, tick);
            t1(op);
            wr(&r, 4u);
            wr(eqs, sizeof(eqs));
            wr(eist, sizeof(eist));
            break;
        case OP_ERESTORE: {
            int32_t lv[IDQ_E_NL];
            idq_est_learned(eqs, eist, eqc, lv);
            lv[IDQ_E_L_VALID] = 1; /* marked valid */
            idq_est_reset_learned(eqs, eist, eqc, lv);
            break;
        }
#endif
        case OP_QIMAGE: {
            uint32_t n = rd_bytes(qimg, (uint32_t)sizeof(qimg));
            (void)idm_dtc_from_image(&mon.dtc, qimg, n, qcal.dtc);
            break;
        }
        case OP_QLEARNED:
            rd_words(mon.learned, IDQ_M_NL);
            break;
        case OP_QSTEP: {
            uint8_t data[8];
            uint32_t fid = (uint32_t)rd_i32();
            uint32_t dlc = (uint32_t)rd_i32();
            uint32_t now;
            uint32_t ev;
            if (fread(data, 1u, 8u, fin) != 8u) {
                return 4;
            }
            now = (uint32_t)rd_i32();
            t0();
            ev = idq_mon_step(&mon, &qcal, fid, dlc, data, now);
            t1((mon.out.kind == (int8_t)IDQ_MON_K_SENSOR) ? OP_QSTEP : OP_QSTEP_OTHER);
            wr_mon(ev);
            break;
        }
        case OP_QTICK: {
            uint32_t now = (uint32_t)rd_i32();
            uint32_t ev;
            t0();
            ev = idq_mon_tick(&mon, &qcal, now);
            t1(op);
            wr_mon(ev);
            break;
        }
        case OP_QCLEARED: {
            uint32_t n = rd_bytes(qimg, (uint32_t)sizeof(qimg));
            idq_mon_load_cleared(&mon, &qcal, qimg, n);
            break;
        }
        case OP_QPOLL: {
            uint32_t ev;
            t0();
            ev = idq_mon_poll_clear(&mon, &qcal);
            t1(op);
            wr_mon(ev);
            break;
        }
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
        for (k = 0; k < N_HIST; k++) {
            if (step_hist[k] != 0u) {
                iprintf("hist %d %lu\n", k, (unsigned long)step_hist[k]);
            }
        }
    }
#endif
    return rc;
}
